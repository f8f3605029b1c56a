"""cr_jax: a differentiable JAX simulator of cable-driven continuum robots.

The model is Rone & Ben-Tzvi, "Continuum Robot Dynamics Utilizing the Principle of Virtual Power"
(IEEE T-RO 2014), with the corrections described in docs/model.md.

Importing cr_jax turns on `jax_enable_x64` (in `_config`, imported first): the model mixes
stiffnesses of 1e-2 N m² with displacements of 1e-6 m, and float32 loses the equilibria and the
energy balance.

The layout, bottom to top (each layer imports only from the ones below it): `_inputs` (the
typed inputs `Tensions`, `Displacements`) and `_batching` (`Batching`), then
`_model` (robot, kinematics, cables, forces, Kane's terms) -> `_statics` -> `_dynamics` ->
`_io` -> `_workflows` (sweeps, derivatives, inverse statics, identification, modes) ->
`_sysid` (identification from recordings) -> `_control` (path following) -> `_plots` ->
`_paper` -> `cli`. This file is the whole public API, with `cr_jax.model` (the model's
low-level functions) and `cr_jax.paper` (the paper's reproduction).
"""

from ._config import XLA_CPU_FLAGS as XLA_CPU_FLAGS
from ._config import __version__ as __version__
from ._config import add_xla_cpu_flags as add_xla_cpu_flags
from ._config import enable_compilation_cache as enable_compilation_cache

# -- the robot, its model options and its inputs ---------------------------------------------
from ._model import (
    AbstractFrictionLaw as AbstractFrictionLaw,
    AbstractPresliding as AbstractPresliding,
    AbstractRateLaw as AbstractRateLaw,
    ExternalLoad as ExternalLoad,
    FrictionStateRates as FrictionStateRates,
    ModelOptions as ModelOptions,
    NoFriction as NoFriction,
    Robot as Robot,
    SaturatedFriction as SaturatedFriction,
    SmoothFriction as SmoothFriction,
    Stiction as Stiction,
    paper_robot as paper_robot,
)
from ._inputs import Displacements as Displacements
from ._inputs import Tensions as Tensions
from ._batching import Batching as Batching
from ._status import RESULTS as RESULTS
from . import model as model  # noqa: F401 (the namespace cr_jax.model: Kane's terms and parts)

# -- statics ------------------------------------------------------------------------------------
from ._statics import (
    CompiledStatics as CompiledStatics,
    HistorySolution as HistorySolution,
    NonConvergenceError as NonConvergenceError,
    OverconstrainedWarning as OverconstrainedWarning,
    StaticsSolution as StaticsSolution,
    StaticsSolver as StaticsSolver,
    compile_statics as compile_statics,
    solve_statics as solve_statics,
    solve_statics_history as solve_statics_history,
)

# -- dynamics -----------------------------------------------------------------------------------
from ._dynamics import (
    DERIVATIVE_DT0 as DERIVATIVE_DT0,
    DERIVATIVE_DTMAX as DERIVATIVE_DTMAX,
    DERIVATIVE_INTEGRATOR as DERIVATIVE_INTEGRATOR,
    SOLVERS as SOLVERS,
    BatchSimulationResult as BatchSimulationResult,
    ConstantDisplacement as ConstantDisplacement,
    ConstantTension as ConstantTension,
    DisplacementProfile as DisplacementProfile,
    Energies as Energies,
    FunctionDisplacement as FunctionDisplacement,
    FunctionTension as FunctionTension,
    IntegrationError as IntegrationError,
    Integrator as Integrator,
    KaneChord as KaneChord,
    KaneRosenbrock as KaneRosenbrock,
    RampDisplacement as RampDisplacement,
    RampTension as RampTension,
    SampledDisplacement as SampledDisplacement,
    SampledTension as SampledTension,
    SimulationResult as SimulationResult,
    StepDisplacement as StepDisplacement,
    StepTension as StepTension,
    TensionProfile as TensionProfile,
    as_profile as as_profile,
    initial_state as initial_state,
    make_solver as make_solver,
    output_times as output_times,
    simulate as simulate,
    stack_profiles as stack_profiles,
    tip_trajectory_fn as tip_trajectory_fn,
)

# -- files ----------------------------------------------------------------------------------------
from ._io import (
    Measurements as Measurements,
    check_measurements as check_measurements,
    dynamics_columns as dynamics_columns,
    load_robot as load_robot,
    OpenCRRecording as OpenCRRecording,
    OpenCRRobot as OpenCRRobot,
    OpenCRSession as OpenCRSession,
    opencr_example_dir as opencr_example_dir,
    read_measurements as read_measurements,
    read_opencr_config as read_opencr_config,
    read_opencr_marker as read_opencr_marker,
    read_opencr_recording as read_opencr_recording,
    read_opencr_session as read_opencr_session,
    save_robot as save_robot,
    sweep_columns as sweep_columns,
    to_mjcf as to_mjcf,
    write_measurements as write_measurements,
    write_sweep_csv as write_sweep_csv,
)

# -- workflows ------------------------------------------------------------------------------------
from ._workflows import (
    FIT_FLAG_MULTIPLE as FIT_FLAG_MULTIPLE,
    FIT_LOSSES as FIT_LOSSES,
    FIT_PARAMETERS as FIT_PARAMETERS,
    MODE_KINDS as MODE_KINDS,
    PARAMETER_LEAVES as PARAMETER_LEAVES,
    FitOptions as FitOptions,
    FitResult as FitResult,
    InverseOptions as InverseOptions,
    InverseResult as InverseResult,
    ModalResult as ModalResult,
    ParameterJacobian as ParameterJacobian,
    SweepResult as SweepResult,
    TipJacobian as TipJacobian,
    continuation as continuation,
    cycle_path as cycle_path,
    fit_parameters as fit_parameters,
    hysteresis_loop as hysteresis_loop,
    inverse_statics as inverse_statics,
    loop_area as loop_area,
    manipulability as manipulability,
    modal_analysis as modal_analysis,
    parameter_jacobian as parameter_jacobian,
    parameter_jacobians as parameter_jacobians,
    rotation_vector as rotation_vector,
    static_stiffness as static_stiffness,
    sweep_grid as sweep_grid,
    sweep_statics as sweep_statics,
    tension_grid as tension_grid,
    tension_path as tension_path,
    tip_bend_angles as tip_bend_angles,
    tip_jacobian as tip_jacobian,
    tip_jacobians as tip_jacobians,
)

# -- identification from recordings --------------------------------------------------------------
from ._sysid import (
    DEFAULT_RECORDING_PARAMETERS as DEFAULT_RECORDING_PARAMETERS,
    RECORDING_PARAMETERS as RECORDING_PARAMETERS,
    RecordingFit as RecordingFit,
    RecordingModel as RecordingModel,
    fit_recording as fit_recording,
    prediction_summary as prediction_summary,
)

# -- control: path following with hysteresis compensation, trajectory optimisation -------------
from ._control import TRAJECTORY_INTEGRATOR as TRAJECTORY_INTEGRATOR
from ._control import PathOptions as PathOptions
from ._control import PathPlan as PathPlan
from ._control import TrajectoryObjective as TrajectoryObjective
from ._control import TrajectoryOptions as TrajectoryOptions
from ._control import TrajectoryPlan as TrajectoryPlan
from ._control import optimise_trajectory as optimise_trajectory
from ._control import plan_path as plan_path
from ._control import trajectory_objective as trajectory_objective

# -- figures and the paper's reproduction ---------------------------------------------------------
from . import _paper as paper  # noqa: F401 (the namespace cr_jax.paper: reproduction, analysis)
from ._plots import drawing as plotting  # noqa: F401 (the module cr_jax.plotting)
from ._plots import fit_figure as fit_figure
from ._plots import sweep_figure as sweep_figure
from ._paper import PAPER_TABLE2 as PAPER_TABLE2
from ._paper import reproduce_dynamics as reproduce_dynamics
from ._paper import reproduce_statics as reproduce_statics
from ._paper import table2_errors as table2_errors
