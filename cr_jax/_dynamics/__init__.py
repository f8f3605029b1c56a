"""Dynamics: tension and displacement profiles, the options of the equations and of their
integration, the integration of Kane's equations with diffrax (single runs and batches), and
differentiable trajectories.

Modules, bottom to top: `_profiles` (tension and displacement profiles) and `_profile_batch`
(batches of them); `_tendon` (the tendons of a displacement run: base tensions from the
stretch, their energy and stiffness); `_state` (scaled state, vector field, approximate
Jacobian); `_diffrax_adapter` (all reliance on diffrax internals); `_chord` (`KaneChord`, the
Newton of the ESDIRK solvers); `_rosenbrock` (`KaneRosenbrock`, the linearly implicit solver);
`_options` (`Integrator`; `ModelOptions` lives in `_model`); `_solve` (solvers, the one
`diffeqsolve` call); `_results`; `_setup` (checks and initial state shared by the entry
points); `_run` (one compiled integration and its result); `_single` (one run, and the checks
and start of a displacement drive), `_batch` (a batch in chunks); the entry points `_simulate`
(`simulate`) and `_trajectory` (`tip_trajectory_fn`).
"""

from ._batch import DEFAULT_CHUNK as DEFAULT_CHUNK
from ._chord import KaneChord as KaneChord
from ._options import DEFAULT_SOLVER as DEFAULT_SOLVER
from ._options import DERIVATIVE_DT0 as DERIVATIVE_DT0
from ._options import DERIVATIVE_DTMAX as DERIVATIVE_DTMAX
from ._options import DERIVATIVE_INTEGRATOR as DERIVATIVE_INTEGRATOR
from ._options import SOLVERS as SOLVERS
from ._options import Integrator as Integrator
from ._profile_batch import stack_profiles as stack_profiles
from ._profiles import ConstantDisplacement as ConstantDisplacement
from ._profiles import ConstantTension as ConstantTension
from ._profiles import DisplacementProfile as DisplacementProfile
from ._profiles import FunctionDisplacement as FunctionDisplacement
from ._profiles import FunctionTension as FunctionTension
from ._profiles import RampDisplacement as RampDisplacement
from ._profiles import RampTension as RampTension
from ._profiles import SampledDisplacement as SampledDisplacement
from ._profiles import SampledTension as SampledTension
from ._profiles import StepDisplacement as StepDisplacement
from ._profiles import StepTension as StepTension
from ._profiles import TensionProfile as TensionProfile
from ._profiles import as_profile as as_profile
from ._results import BatchSimulationResult as BatchSimulationResult
from ._results import Energies as Energies
from ._results import IntegrationError as IntegrationError
from ._results import SimulationResult as SimulationResult
from ._rosenbrock import KaneRosenbrock as KaneRosenbrock
from ._setup import initial_state as initial_state
from ._setup import output_times as output_times
from ._simulate import simulate as simulate
from ._solve import make_solver as make_solver
from ._trajectory import tip_trajectory_fn as tip_trajectory_fn
