"""`cr_jax.model`: the model's low-level functions, for users who build on Kane's terms
themselves (their own integrator, controller or energy check). `cr_jax` itself holds what a
user calls to solve, simulate and identify; these are what those calls are made of.

Kinematics (`forward_kinematics`, `local_transform`, `chain_motion`, `partial_velocities`,
`arc_coefficients`, `hat`, `vee`), cables and friction (`cable_lengths`, `hole_positions`,
`contact_angles`, `cable_segments`, `segment_tensions`, `friction_sign`, `saturation`,
`smooth_saturation`, presliding), generalized forces and energies, and Kane's terms
(`mass_matrix`, `kane_state`, `forcing_vector`, `accelerations`, `jacobian_blocks`,
`newton_blocks`, `observables`). Shapes and units are in each docstring; the equations in
docs/model.md.
"""

from ._model import (
    PRESLIDING_REFERENCE_LOAD as PRESLIDING_REFERENCE_LOAD,
    SERIES_SWITCH_THETA2 as SERIES_SWITCH_THETA2,
    SMOOTH_CORNER as SMOOTH_CORNER,
    ForceTerms as ForceTerms,
    KaneState as KaneState,
    Kinematics as Kinematics,
    PreslidingCoupling as PreslidingCoupling,
    accelerations as accelerations,
    arc_coefficients as arc_coefficients,
    cable_forces as cable_forces,
    cable_lengths as cable_lengths,
    cable_segments as cable_segments,
    chain_motion as chain_motion,
    contact_angles as contact_angles,
    elastic_energy as elastic_energy,
    elastic_forces as elastic_forces,
    external_forces as external_forces,
    force_terms as force_terms,
    forcing_vector as forcing_vector,
    forward_kinematics as forward_kinematics,
    friction_sign as friction_sign,
    generalized_forces as generalized_forces,
    generalized_forces_from_wrenches as generalized_forces_from_wrenches,
    gravity_energy as gravity_energy,
    gravity_forces as gravity_forces,
    hat as hat,
    hole_positions as hole_positions,
    jacobian_blocks as jacobian_blocks,
    kane_state as kane_state,
    kinetic_energy as kinetic_energy,
    local_transform as local_transform,
    mass_matrix as mass_matrix,
    mass_matrix_composite as mass_matrix_composite,
    mass_matrix_from as mass_matrix_from,
    newton_blocks as newton_blocks,
    observables as observables,
    partial_velocities as partial_velocities,
    potential_energy as potential_energy,
    presliding_energy as presliding_energy,
    presliding_scale as presliding_scale,
    saturation as saturation,
    segment_tensions as segment_tensions,
    segment_tensions_exact as segment_tensions_exact,
    segment_tensions_iterated as segment_tensions_iterated,
    smooth_saturation as smooth_saturation,
    vee as vee,
)
from ._statics import GAP_STIFFNESS as GAP_STIFFNESS
from ._statics import SLACK_SMOOTHING as SLACK_SMOOTHING
