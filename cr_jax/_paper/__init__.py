"""The reproduction of the paper's results (`cr-jax paper`): statics (Table II, Figs. 17 and 19)
and dynamics (Figs. 6-11, 13, 14, 19), and the analysis of trajectories they use.

Public as the namespace `cr_jax.paper` (`cr_jax.paper.reproduce_dynamics`,
`cr_jax.paper.fft_magnitude`, ...): the names below.
"""

from ._analysis import FFT_POINTS as FFT_POINTS
from ._analysis import FFT_RATE as FFT_RATE
from ._analysis import disk_errors_percent as disk_errors_percent
from ._analysis import fft_magnitude as fft_magnitude
from ._analysis import first_extremum as first_extremum
from ._analysis import spectral_peaks as spectral_peaks
from ._analysis import step_timings as step_timings
from ._analysis import window_mean as window_mean
from ._analysis import zero_actuation_timings as zero_actuation_timings
from ._comparison import comparison_table as comparison_table
from ._dynamics import reproduce_dynamics as reproduce_dynamics
from ._reference import PAPER_DYNAMICS as PAPER_DYNAMICS
from ._reference import PAPER_TABLE2 as PAPER_TABLE2
from ._statics import reproduce_statics as reproduce_statics
from ._statics import tip_bend_deg as tip_bend_deg
from ._table2 import table2_errors as table2_errors
