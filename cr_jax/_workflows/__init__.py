"""What users do with the model: sweeps and continuation, derivatives of equilibria, inverse
statics, identification and modal analysis."""

from ._continuation import continuation as continuation
from ._continuation import hysteresis_loop as hysteresis_loop
from ._continuation import loop_area as loop_area
from ._derivatives import PARAMETER_LEAVES as PARAMETER_LEAVES
from ._derivatives import ParameterJacobian as ParameterJacobian
from ._derivatives import TipJacobian as TipJacobian
from ._derivatives import derivative_kernel as derivative_kernel
from ._derivatives import manipulability as manipulability
from ._derivatives import parameter_jacobian as parameter_jacobian
from ._derivatives import parameter_jacobians as parameter_jacobians
from ._derivatives import tip_jacobians as tip_jacobians
from ._displacement_jacobian import tip_jacobian as tip_jacobian
from ._fit_options import FitOptions as FitOptions
from ._fit_result import FIT_FLAG_MULTIPLE as FIT_FLAG_MULTIPLE
from ._fit_result import FitResult as FitResult
from ._fit_robust import FIT_LOSSES as FIT_LOSSES
from ._fit_specs import FIT_PARAMETERS as FIT_PARAMETERS
from ._identify import IMPLAUSIBLE_RMS as IMPLAUSIBLE_RMS
from ._identify import fit_parameters as fit_parameters
from ._inverse import InverseOptions as InverseOptions
from ._inverse import InverseResult as InverseResult
from ._inverse import inverse_statics as inverse_statics
from ._inverse import rotation_vector as rotation_vector
from ._modal import MODE_KINDS as MODE_KINDS
from ._modal import ModalResult as ModalResult
from ._modal import modal_analysis as modal_analysis
from ._modal import static_stiffness as static_stiffness
from ._paths import cycle_path as cycle_path
from ._paths import tension_grid as tension_grid
from ._paths import tension_path as tension_path
from ._sweep import SweepResult as SweepResult
from ._sweep import sweep_grid as sweep_grid
from ._sweep import sweep_statics as sweep_statics
from ._sweep import tip_bend_angles as tip_bend_angles
