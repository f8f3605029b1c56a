"""Dynamics: tension profiles, integration of Kane's equations with diffrax (single runs and
batches), and differentiable trajectories."""

from ._batch import DEFAULT_CHUNK as DEFAULT_CHUNK
from ._batch import BatchSimulationResult as BatchSimulationResult
from ._batch import simulate_batch as simulate_batch
from ._batch import stack_profiles as stack_profiles
from ._batch import tip_trajectory_fn as tip_trajectory_fn
from ._simulate import DEFAULT_SOLVER as DEFAULT_SOLVER
from ._simulate import SOLVERS as SOLVERS
from ._simulate import ConstantTension as ConstantTension
from ._simulate import Energies as Energies
from ._simulate import FunctionTension as FunctionTension
from ._simulate import IntegrationError as IntegrationError
from ._simulate import KaneChord as KaneChord
from ._simulate import ModelOptions as ModelOptions
from ._simulate import RampTension as RampTension
from ._simulate import SampledTension as SampledTension
from ._simulate import SimulationResult as SimulationResult
from ._simulate import StepTension as StepTension
from ._simulate import TensionProfile as TensionProfile
from ._simulate import initial_state as initial_state
from ._simulate import make_solver as make_solver
from ._simulate import output_times as output_times
from ._simulate import simulate as simulate
