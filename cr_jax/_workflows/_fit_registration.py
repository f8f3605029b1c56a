"""The rigid registration of a fit (`params=(..., "registration")`): the measured positions are
p_meas = R p_base + t, with R and t unknown. R = exp(hat ω) R0 and t = t0 + shift, where
(R0, t0) is the initial guess (`initial_registration`: a Kabsch fit of all measured markers
against the model at the starting parameters) and (ω (3,) rad, shift (3,) mm-scaled) are the
fitted unknowns. `Frame` applies a transform to predicted positions and their Jacobian;
`rotation_report` turns the covariance of ω into that of the rotation vector of R."""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np

from .._model import arc_coefficients
from ._fit_specs import OFFSET_SCALE
from ._inverse import rotation_vector

#: The Kabsch guess warns when the measured points are this close to collinear (the second
#: singular value of their cross-covariance, relative to the first): the roll about the robot
#: axis is then not fixed by the data.
COLLINEAR = 1e-6


def _hat(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def exp_rotation(w) -> tuple[np.ndarray, np.ndarray]:
    """exp(hat w) (3, 3) for a rotation vector w (3,) rad, and the left Jacobian J_l(w) (3, 3):
    d exp(hat(w + dw)) = hat(J_l dw) exp(hat w) (series near 0 through `arc_coefficients`)."""
    w = np.asarray(w, dtype=np.float64)
    s, a, b, _ = (float(x) for x in arc_coefficients(np.float64(w @ w)))
    h = _hat(w)
    h2 = h @ h
    return np.eye(3) + s * h + a * h2, np.eye(3) + a * h + b * h2


def kabsch(base: np.ndarray, measured: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rotation R (3, 3) and translation t (3,) minimising Σ |R b + t − m|² over point pairs
    (K, 3) (Kabsch's SVD solution, a proper rotation)."""
    cb, cm = base.mean(axis=0), measured.mean(axis=0)
    u, sv, vt = np.linalg.svd((base - cb).T @ (measured - cm))
    if sv[1] <= COLLINEAR * max(sv[0], 1e-300):
        warnings.warn("fit: the measured points are (nearly) on one line: the registration's "
                      "roll about it is not determined by these data", stacklevel=4)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, cm - r @ cb


def initial_registration(base: np.ndarray, measured: np.ndarray, present: np.ndarray):
    """The initial guess (R0, t0): `kabsch` of the predicted base-frame positions `base`
    (S, D, 3) against the measured ones (S, D, 3), over the present markers (S, D)."""
    return kabsch(base[present], measured[present])


class Frame(NamedTuple):
    """The transform base -> measurement frame at the current unknowns: R = exp(hat ω) R0,
    t = t0 + shift, and J_l(ω); `rotated` says whether R is applied at all (False for the
    plain offset, whose positions are then added to bit for bit as before)."""

    rotation: np.ndarray
    translation: np.ndarray
    left_jacobian: np.ndarray
    rotated: bool

    @classmethod
    def at(cls, start, omega, shift, rotated: bool) -> Frame:
        r0, t0 = start
        e, jl = exp_rotation(omega)
        return cls(e @ r0, t0 + shift, jl, rotated)

    def positions(self, base: np.ndarray) -> np.ndarray:
        """Base-frame positions (..., 3) in the measurement frame."""
        if not self.rotated:
            return base + self.translation
        return base @ self.rotation.T + self.translation

    def jacobian(self, base: np.ndarray, columns: np.ndarray, specs) -> np.ndarray:
        """The Jacobian (..., 3, P) in the measurement frame of positions `base` (..., 3) whose
        base-frame Jacobian is `columns` (..., 3, P), the frame unknowns' columns filled in."""
        cols = np.einsum("ab,...bp->...ap", self.rotation, columns) if self.rotated else columns
        cols = cols.copy()
        rotated = base @ self.rotation.T
        for k, (_, spec) in enumerate(specs):
            if spec.kind in ("offset", "translation"):
                cols[..., spec.index, k] = OFFSET_SCALE
            elif spec.kind == "rotation":
                cols[..., k] = np.cross(self.left_jacobian[:, spec.index], rotated)
        return cols


def rotation_report(frame: Frame) -> tuple[np.ndarray, np.ndarray]:
    """The rotation vector φ = log R (3,) rad and the matrix A (3, 3) that maps a change of the
    fitted ω to the change of φ: dφ = J_l(φ)⁻¹ J_l(ω) dω (so cov φ = A cov ω Aᵀ)."""
    phi = rotation_vector(frame.rotation)
    _, jl_phi = exp_rotation(phi)
    return phi, np.linalg.solve(jl_phi, frame.left_jacobian)
