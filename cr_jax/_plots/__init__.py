"""Figures: drawing robot shapes (`_drawing`, public as `cr_jax.plotting`) and result figures."""

from . import _drawing as drawing  # noqa: F401  (re-exported as cr_jax.plotting)
from ._drawing import disk_segments as disk_segments
from ._drawing import draw_cables as draw_cables
from ._drawing import draw_shape as draw_shape
from ._drawing import draw_timelapse as draw_timelapse
from ._drawing import fill_between_shapes as fill_between_shapes
from ._drawing import hole_paths as hole_paths
from ._drawing import new_figure as new_figure
from ._drawing import save_figure as save_figure
from ._drawing import setup_axes as setup_axes
from ._drawing import shape_figure as shape_figure
from ._drawing import with_base as with_base
from ._figures import dynamics_sweep_figure as dynamics_sweep_figure
from ._figures import fit_figure as fit_figure
from ._figures import sweep_figure as sweep_figure
