"""`cr_jax.model`: the model's low-level functions, for users who build on Kane's terms
themselves (their own integrator, controller or energy check). `cr_jax` itself holds what a
user calls to solve, simulate and identify; these are what those calls are made of.

Kinematics (`forward_kinematics`, `local_transform`, `chain_motion`, `partial_velocities`,
`arc_coefficients`, `hat`, `vee`), cables and friction (`cable_lengths`, `hole_positions`,
`contact_angles`, `cable_segments`, `segment_tensions`, `friction_sign`, `saturation`,
`smooth_saturation`, presliding), generalized forces and energies, and Kane's terms
(`mass_matrix`, `kane_state`, `forcing_vector`, `accelerations`, `jacobian_blocks`,
`newton_blocks`, `observables`). Shapes and units are in each docstring; the equations in
docs/model.md. What `fit_recording` is made of: `recording_blocks` (the unknowns of a choice
of parameters), `recording_values` (their physical values), `recording_markers` (the rows'
marker positions), `recording_jacobian` (their exact Jacobian), `friction_states` (the
friction state of every row from the motor history).
"""

from ._model import PRESLIDING_REFERENCE_LOAD as PRESLIDING_REFERENCE_LOAD
from ._model import SERIES_SWITCH_THETA2 as SERIES_SWITCH_THETA2
from ._model import SMOOTH_CORNER as SMOOTH_CORNER
from ._model import ForceTerms as ForceTerms
from ._model import KaneState as KaneState
from ._model import Kinematics as Kinematics
from ._model import PreslidingCoupling as PreslidingCoupling
from ._model import accelerations as accelerations
from ._model import arc_coefficients as arc_coefficients
from ._model import cable_forces as cable_forces
from ._model import cable_lengths as cable_lengths
from ._model import cable_segments as cable_segments
from ._model import chain_motion as chain_motion
from ._model import contact_angles as contact_angles
from ._model import elastic_energy as elastic_energy
from ._model import elastic_forces as elastic_forces
from ._model import external_forces as external_forces
from ._model import force_terms as force_terms
from ._model import forcing_vector as forcing_vector
from ._model import forward_kinematics as forward_kinematics
from ._model import friction_sign as friction_sign
from ._model import generalized_forces as generalized_forces
from ._model import generalized_forces_from_wrenches as generalized_forces_from_wrenches
from ._model import gravity_energy as gravity_energy
from ._model import gravity_forces as gravity_forces
from ._model import hat as hat
from ._model import hole_positions as hole_positions
from ._model import jacobian_blocks as jacobian_blocks
from ._model import kane_state as kane_state
from ._model import kinetic_energy as kinetic_energy
from ._model import local_transform as local_transform
from ._model import mass_matrix as mass_matrix
from ._model import mass_matrix_composite as mass_matrix_composite
from ._model import mass_matrix_from as mass_matrix_from
from ._model import newton_blocks as newton_blocks
from ._model import observables as observables
from ._model import partial_velocities as partial_velocities
from ._model import plastic_fraction as plastic_fraction
from ._model import potential_energy as potential_energy
from ._model import presliding_energy as presliding_energy
from ._model import presliding_scale as presliding_scale
from ._model import saturation as saturation
from ._model import segment_tensions as segment_tensions
from ._model import segment_tensions_exact as segment_tensions_exact
from ._model import segment_tensions_iterated as segment_tensions_iterated
from ._model import smooth_saturation as smooth_saturation
from ._model import vee as vee
from ._statics import GAP_STIFFNESS as GAP_STIFFNESS
from ._statics import SLACK_SMOOTHING as SLACK_SMOOTHING
from ._sysid import friction_states as friction_states
from ._sysid import recording_blocks as recording_blocks
from ._sysid import recording_jacobian as recording_jacobian
from ._sysid import recording_markers as recording_markers
from ._sysid import recording_values as recording_values
