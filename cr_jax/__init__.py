"""cr_jax: a differentiable JAX simulator of cable-driven continuum robots.

The model is Rone & Ben-Tzvi, "Continuum Robot Dynamics Utilizing the Principle of Virtual Power"
(IEEE T-RO 2014), with the corrections listed in the docstrings of each module.

Importing cr_jax turns on `jax_enable_x64`: the model mixes stiffnesses of 1e-2 N m² with
displacements of 1e-6 m, and float32 loses the equilibria and the energy balance.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from ._cables import cable_lengths as cable_lengths  # noqa: E402
from ._cables import cable_segments as cable_segments  # noqa: E402
from ._cables import contact_angles as contact_angles  # noqa: E402
from ._cables import friction_sign as friction_sign  # noqa: E402
from ._cables import hole_positions as hole_positions  # noqa: E402
from ._cables import segment_tensions as segment_tensions  # noqa: E402
from ._cables import segment_tensions_exact as segment_tensions_exact  # noqa: E402
from ._cables import segment_tensions_iterated as segment_tensions_iterated  # noqa: E402
from ._forces import ExternalLoad as ExternalLoad  # noqa: E402
from ._forces import ForceTerms as ForceTerms  # noqa: E402
from ._forces import cable_forces as cable_forces  # noqa: E402
from ._forces import elastic_energy as elastic_energy  # noqa: E402
from ._forces import elastic_forces as elastic_forces  # noqa: E402
from ._forces import external_forces as external_forces  # noqa: E402
from ._forces import force_terms as force_terms  # noqa: E402
from ._forces import generalized_forces as generalized_forces  # noqa: E402
from ._forces import gravity_energy as gravity_energy  # noqa: E402
from ._forces import gravity_forces as gravity_forces  # noqa: E402
from ._kinematics import Kinematics as Kinematics  # noqa: E402
from ._kinematics import forward_kinematics as forward_kinematics  # noqa: E402
from ._kinematics import local_transform as local_transform  # noqa: E402
from ._kinematics import partial_velocities as partial_velocities  # noqa: E402
from ._paper_statics import PAPER_TABLE2 as PAPER_TABLE2  # noqa: E402
from ._paper_statics import reproduce_statics as reproduce_statics  # noqa: E402
from ._paper_statics import table2_errors as table2_errors  # noqa: E402
from ._robot import Robot as Robot  # noqa: E402
from ._robot import load_robot as load_robot  # noqa: E402
from ._robot import paper_robot as paper_robot  # noqa: E402
from ._robot import save_robot as save_robot  # noqa: E402
from ._statics import NonConvergenceError as NonConvergenceError  # noqa: E402
from ._statics import StaticsSolution as StaticsSolution  # noqa: E402
from ._statics import solve_statics as solve_statics  # noqa: E402

from ._sweep import SweepResult as SweepResult  # noqa: E402
from ._sweep import sweep_statics as sweep_statics  # noqa: E402
from ._sweep import sweep_grid as sweep_grid  # noqa: E402
from ._sweep import tension_grid as tension_grid  # noqa: E402
from ._sweep import tension_path as tension_path  # noqa: E402
from ._sweep import cycle_path as cycle_path  # noqa: E402
from ._sweep import continuation as continuation  # noqa: E402
from ._sweep import hysteresis_loop as hysteresis_loop  # noqa: E402
from ._sweep import loop_area as loop_area  # noqa: E402
from ._sweep import tip_bend_angles as tip_bend_angles  # noqa: E402
from ._sweep import write_sweep_csv as write_sweep_csv  # noqa: E402
from ._sweep import sweep_figure as sweep_figure  # noqa: E402
from ._derivatives import TipJacobian as TipJacobian  # noqa: E402
from ._derivatives import ParameterJacobian as ParameterJacobian  # noqa: E402
from ._derivatives import PARAMETER_LEAVES as PARAMETER_LEAVES  # noqa: E402
from ._derivatives import tip_jacobian as tip_jacobian  # noqa: E402
from ._derivatives import tip_jacobians as tip_jacobians  # noqa: E402
from ._derivatives import parameter_jacobian as parameter_jacobian  # noqa: E402
from ._derivatives import parameter_jacobians as parameter_jacobians  # noqa: E402
from ._derivatives import manipulability as manipulability  # noqa: E402
from ._identify import Measurements as Measurements  # noqa: E402
from ._identify import FitResult as FitResult  # noqa: E402
from ._identify import FIT_PARAMETERS as FIT_PARAMETERS  # noqa: E402
from ._identify import read_measurements as read_measurements  # noqa: E402
from ._identify import write_measurements as write_measurements  # noqa: E402
from ._identify import check_measurements as check_measurements  # noqa: E402
from ._identify import fit_parameters as fit_parameters  # noqa: E402
from ._identify import fit_figure as fit_figure  # noqa: E402
from ._inverse import InverseResult as InverseResult  # noqa: E402
from ._inverse import inverse_statics as inverse_statics  # noqa: E402
from ._inverse import rotation_vector as rotation_vector  # noqa: E402
from ._dynamics import simulate as simulate  # noqa: E402
from ._dynamics import TensionProfile as TensionProfile  # noqa: E402
from ._dynamics import ConstantTension as ConstantTension  # noqa: E402
from ._dynamics import StepTension as StepTension  # noqa: E402
from ._dynamics import RampTension as RampTension  # noqa: E402
from ._dynamics import SampledTension as SampledTension  # noqa: E402
from ._dynamics import FunctionTension as FunctionTension  # noqa: E402
from ._dynamics import SimulationResult as SimulationResult  # noqa: E402
from ._dynamics import Energies as Energies  # noqa: E402
from ._dynamics import IntegrationError as IntegrationError  # noqa: E402
from ._dynamics import ModelOptions as ModelOptions  # noqa: E402
from ._dynamics import initial_state as initial_state  # noqa: E402
from ._dynamics import output_times as output_times  # noqa: E402
from ._dynamics import make_solver as make_solver  # noqa: E402
from ._kane import mass_matrix as mass_matrix  # noqa: E402
from ._kane import kinetic_energy as kinetic_energy  # noqa: E402
from ._kane import potential_energy as potential_energy  # noqa: E402
from ._kane import forcing_vector as forcing_vector  # noqa: E402
from ._kane import accelerations as accelerations  # noqa: E402
from ._kane import kane_state as kane_state  # noqa: E402
from ._kane import KaneState as KaneState  # noqa: E402
from ._kane import observables as observables  # noqa: E402
from ._modal import ModalResult as ModalResult  # noqa: E402
from ._modal import modal_analysis as modal_analysis  # noqa: E402
from ._modal import static_stiffness as static_stiffness  # noqa: E402
from ._dynamics import KaneChord as KaneChord  # noqa: E402
from ._kane import jacobian_blocks as jacobian_blocks  # noqa: E402
from ._modal import MODE_KINDS as MODE_KINDS  # noqa: E402
from ._dynamics_batch import simulate_batch as simulate_batch  # noqa: E402
from ._dynamics_batch import BatchSimulationResult as BatchSimulationResult  # noqa: E402
from ._dynamics_batch import stack_profiles as stack_profiles  # noqa: E402
from ._dynamics_batch import tip_trajectory_fn as tip_trajectory_fn  # noqa: E402
from . import _plotting as plotting  # noqa: E402

__version__ = "0.1.0"
