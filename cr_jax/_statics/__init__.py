"""Static equilibria: the options object, the globalised quasi-Newton solve and its implicit
derivatives.

`_options` (StaticsSolver) -> `_solution` (StaticsSolution, status codes) -> `_residual` (Q and
its scale) -> `_broyden` (quasi-Newton), `_plausibility` (disk collisions) -> `_load_path` (the
quasi-Newton solve with its fallback, load continuation from straight, in one loop) and
`_implicit` (implicit JVP) -> `_solve` (the solve under tensions). Displacement control:
`_stretch` (cable stretch and slack complementarity) -> `_joint_newton` (its quasi-Newton solve)
-> `_displacement` (the solve under displacements). Then `_entry` (solve_statics, dispatching on
the input kind), `_compiled` (compile_statics: a fixed robot's solve as a compiled callable of
either kind), `_history` (solve_statics_history: a tension sequence with the contacts' friction
carried along).
"""

from ._compiled import CompiledStatics as CompiledStatics
from ._compiled import compile_statics as compile_statics
from ._displacement import OverconstrainedWarning as OverconstrainedWarning
from ._displacement import displacement_arguments as displacement_arguments
from ._displacement import pretension_argument as pretension_argument
from ._displacement import solve_displaced as solve_displaced
from ._displacement import warn_if_overconstrained as warn_if_overconstrained
from ._entry import solve_statics as solve_statics
from ._history import HISTORY_MAX_ITERATIONS as HISTORY_MAX_ITERATIONS
from ._history import HISTORY_TOLERANCE as HISTORY_TOLERANCE
from ._history import HistorySolution as HistorySolution
from ._history import march as march
from ._history import solve_statics_history as solve_statics_history
from ._options import StaticsSolver as StaticsSolver
from ._options import resolve_solver as resolve_solver
from ._solution import CONTINUATION_FAILED as CONTINUATION_FAILED
from ._solution import CONVERGED as CONVERGED
from ._solution import IMPLAUSIBLE_SHAPE as IMPLAUSIBLE_SHAPE
from ._solution import INVALID_INPUT as INVALID_INPUT
from ._solution import NON_FINITE as NON_FINITE
from ._solution import RESTART_LIMIT as RESTART_LIMIT
from ._solution import STEP_LIMIT as STEP_LIMIT
from ._solution import NonConvergenceError as NonConvergenceError
from ._solution import StaticsSolution as StaticsSolution
from ._solution import check_converged as check_converged
from ._solve import CONTINUATION as CONTINUATION
from ._solve import QUASI_NEWTON as QUASI_NEWTON
from ._solve import RETRY_STATUSES as RETRY_STATUSES
from ._solve import solve_tensioned as solve_tensioned
from ._solve import statics_arguments as statics_arguments
from ._stretch import GAP_STIFFNESS as GAP_STIFFNESS
from ._stretch import SLACK_SMOOTHING as SLACK_SMOOTHING
from ._stretch import joint_residual as joint_residual
from ._stretch import rest_lengths as rest_lengths
from ._stretch import stretch as stretch
