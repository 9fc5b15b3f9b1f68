"""Small pieces shared by the pose solvers: se(3) increments, robust weights, damped normal equations.

An increment ``xi = (v, w)`` (6,) (translation v in metres, rotation vector w in radians) acts on the
left: ``T <- increment_pose(xi) @ T`` moves a point ``p`` of the frame T maps into to
``R(w) p + v``, whose derivative at xi = 0 is ``[I, -[p]x]``. The residual of a point against a signed
distance with gradient ``g`` at ``p`` (both in that frame) therefore has the Jacobian row
``[g, p x g]`` (:func:`sdf_jacobian`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

from ycbvideo.errors import BadInputError
from ycbvideo.geometry import axis_angle_to_matrix

Loss = Literal["huber", "tukey", "l2"]


def increment_pose(xi: np.ndarray) -> np.ndarray:
    """4x4 pose of an increment ``xi = (v, w)``: rotation R(w) (rotation vector), translation v."""
    T = np.eye(4)
    T[:3, :3] = axis_angle_to_matrix(np.asarray(xi[3:], dtype=np.float64))
    T[:3, 3] = xi[:3]
    return T


def nearest_rigid(T: np.ndarray) -> np.ndarray:
    """``T`` with its 3x3 block replaced by the nearest rotation (SVD): keeps long products of poses
    rigid (extrapolations such as ``A @ inverse(B) @ A`` amplify rounding otherwise)."""
    U, _, Vt = np.linalg.svd(T[:3, :3])
    out = np.array(T, dtype=np.float64)
    out[:3, :3] = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    out[3] = [0.0, 0.0, 0.0, 1.0]
    return out


def sdf_jacobian(points: np.ndarray, gradients: np.ndarray) -> np.ndarray:
    """N x 6 Jacobian rows ``[g, p x g]`` of signed distances at points p (N x 3) with gradients g
    (N x 3, same frame) with respect to a left increment (v, w) of that frame."""
    return np.concatenate([gradients, np.cross(points, gradients)], axis=1)


def robust_weights(residuals: np.ndarray, scale: float, loss: Loss) -> np.ndarray:
    """IRLS weights (N,) of residuals for a loss with scale ``scale`` (m).

    huber: 1 inside ``scale``, ``scale / |r|`` beyond; tukey (biweight): ``(1 - (r / scale)^2)^2`` inside,
    0 beyond; l2: all ones.
    """
    a = np.abs(residuals)
    if loss == "huber":
        return np.where(a <= scale, 1.0, scale / np.maximum(a, 1e-300))
    if loss == "tukey":
        u = np.minimum(a / scale, 1.0)
        return (1.0 - u * u) ** 2
    if loss == "l2":
        return np.ones_like(a)
    raise BadInputError("loss", f"unknown robust loss {loss!r} (huber, tukey, l2)")


def normal_equations(J: np.ndarray, r: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(J^T W J, J^T W r) for Jacobian J (N x k), residuals r (N,), weights w (N,)."""
    Jw = J * w[:, None]
    return Jw.T @ J, Jw.T @ r


def solve_damped(H: np.ndarray, b: np.ndarray, damping: float = 1e-6) -> np.ndarray:
    """The step ``-(H + damping (diag(H) + eps)) ^-1 b`` (Levenberg-Marquardt style damping); zeros
    where the system is singular."""
    d = np.diag(H)
    A = H + np.diag(damping * (d + 1e-9 * (d.max() if d.size and d.max() > 0 else 1.0)))
    try:
        return -np.linalg.solve(A, b)
    except np.linalg.LinAlgError:
        return np.zeros_like(b)


@dataclass(frozen=True)
class WeakDirections:
    """The directions of a 6-DoF pose increment (v m, w rad) that normal equations leave (nearly) free.

    Attributes:
        basis: 6 x k orthonormal basis of the weak directions in scaled coordinates (rotations times
            ``scale[3:]``, metres at the prior radius); k may be 0.
        information: the prior information per weak direction (scaled coordinates).
        scale: (6,) the coordinate scaling (1, 1, 1, radius, radius, radius).
    """

    basis: np.ndarray
    information: float
    scale: np.ndarray

    def project_out(self, J: np.ndarray) -> np.ndarray:
        """Jacobian rows (N x 6) with their components along the weak directions removed."""
        if self.basis.shape[1] == 0:
            return J
        Js = J / self.scale
        return (Js - (Js @ self.basis) @ self.basis.T) * self.scale

    def prior_terms(self, T_offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P 6x6, e 6): the prior information in (m, rad) and the offset ``T_offset`` = T @ T_init^-1 as
        (translation, rotation vector); the prior's energy is ``e P e / 2`` (zero P where none is weak)."""
        e = np.concatenate([T_offset[:3, 3], Rotation.from_matrix(T_offset[:3, :3]).as_rotvec()])
        if self.basis.shape[1] == 0:
            return np.zeros((6, 6)), e
        P = (self.basis * self.information) @ self.basis.T  # scaled coordinates
        return P * np.outer(self.scale, self.scale), e

    def add_prior(self, H: np.ndarray, b: np.ndarray, T_offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(H, b) plus a pull of the weak directions towards zero offset ``T_offset`` = T @ T_init^-1."""
        P, e = self.prior_terms(T_offset)
        return H + P, b + P @ e


def weak_directions(H: np.ndarray, threshold: float, prior: float, radius: float) -> WeakDirections:
    """The eigendirections of H (6x6, in coordinates where rotations are scaled by ``radius`` m/rad)
    whose information is below ``threshold`` x the largest; each gets a prior of ``prior`` x the
    largest (small, so that a weakly but truly observed direction is hardly biased)."""
    D = np.array([1.0, 1.0, 1.0, radius, radius, radius])
    if threshold <= 0:
        return WeakDirections(np.zeros((6, 0)), 0.0, D)
    lam, V = np.linalg.eigh(H / np.outer(D, D))
    top = max(float(lam[-1]), 1e-12)
    return WeakDirections(V[:, lam < threshold * top], prior * top, D)
