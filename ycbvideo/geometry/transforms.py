"""Rigid transforms and quaternions (projection and depth <-> points: ``ycbvideo.geometry.camera``).

Conventions (docs/conventions.md):
- A pose is a 4x4 float64 homogeneous matrix ``T_a_from_b``: ``p_a = T_a_from_b @ p_b``.
- Quaternions are (w, x, y, z), real part first; q and -q are the same rotation.
  scipy's (x, y, z, w) order appears only in ``_to_scipy`` / ``_from_scipy``.
- Units: metres and radians.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ycbvideo.errors import BadInputError
from ycbvideo.validate import check_array

# ----------------------------------------------------------------------------- poses


def make_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """4x4 pose from rotation ``R`` (3x3) and translation ``t`` (3,), metres."""
    R = check_array("R", R, (3, 3), "fiu")
    t = check_array("t", t, (3,), "fiu")
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def inverse(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 pose (or a stack ...x4x4): ``T_b_from_a`` from ``T_a_from_b``."""
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    Rt = np.swapaxes(R, -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1.0
    return out


def compose(*poses: np.ndarray) -> np.ndarray:
    """Product of poses left to right: ``compose(T_a_from_b, T_b_from_c) = T_a_from_c``."""
    out = np.eye(4)
    for T in poses:
        out = out @ np.asarray(T, dtype=np.float64)
    return out


def transform_points(T_a_from_b: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """Map Nx3 points from frame b to frame a."""
    T = check_array("T_a_from_b", T_a_from_b, (4, 4), "fiu")
    points_b = check_array("points", points_b, (None, 3), "fiu")
    return points_b @ T[:3, :3].T + T[:3, 3]


def is_rotation(R: np.ndarray, atol: float = 1e-6) -> bool:
    """Whether ``R`` (3x3) is orthonormal with determinant +1 within ``atol``."""
    R = np.asarray(R, dtype=np.float64)
    return bool(np.allclose(R @ R.T, np.eye(3), atol=atol) and abs(np.linalg.det(R) - 1.0) < atol)


#: Largest max |R R^T - I| that rounding of a released rotation explains (BOP's LM-O ground truth misses
#: orthonormality by up to 1e-2): such a matrix is projected to the nearest rotation; beyond, it is refused.
ROUNDED_ROTATION_TOLERANCE = 0.05


def nearest_rotation(R: np.ndarray, where: str = "rotation matrix",
                     tolerance: float = ROUNDED_ROTATION_TOLERANCE) -> tuple[np.ndarray, float]:
    """(the rotation nearest to ``R`` (3x3 or ...x3x3) in the Frobenius norm (SVD, determinant +1), the
    largest correction max |R_nearest - R| over all entries) for a matrix within rounding of a rotation.

    Raises:
        BadInputError naming ``where``: not finite numbers, not ...x3x3, a determinant <= 0, or
        max |R R^T - I| above ``tolerance`` (more than rounding explains).
    """
    R = check_array(where, R, None, "fiu", finite=True).astype(np.float64)
    if R.ndim < 2 or R.shape[-2:] != (3, 3):
        raise BadInputError(where, f"a rotation matrix is 3x3 (or ...x3x3), got shape {R.shape or 'scalar'}")
    det = np.linalg.det(R)
    off = np.abs(R @ np.swapaxes(R, -1, -2) - np.eye(3)).max(axis=(-2, -1)) if R.size else np.zeros(R.shape[:-2])
    if np.any(det <= 0):
        raise BadInputError(where, f"not a rotation: determinant {float(np.min(det)):.3g} (a reflection or degenerate)")
    if np.any(off > tolerance):
        raise BadInputError(where, f"not a rotation: max |R R^T - I| = {float(np.max(off)):.3g} "
                                   f"(> {tolerance:g}, more than rounding explains)")
    U, _, Vt = np.linalg.svd(R)
    nearest = U @ Vt
    correction = float(np.abs(nearest - R).max()) if R.size else 0.0
    return nearest, correction


# ----------------------------------------------------------------------------- quaternions


def _to_scipy(q_wxyz: np.ndarray) -> np.ndarray:
    """The one adapter to scipy's scalar-last order: (w, x, y, z) -> (x, y, z, w)."""
    return np.asarray(q_wxyz)[..., [1, 2, 3, 0]]


def _from_scipy(q_xyzw: np.ndarray) -> np.ndarray:
    """The one adapter from scipy's scalar-last order: (x, y, z, w) -> (w, x, y, z)."""
    return np.asarray(q_xyzw)[..., [3, 0, 1, 2]]


def quat_to_matrix(q_wxyz: np.ndarray, where: str = "quaternion (w, x, y, z)") -> np.ndarray:
    """Rotation matrix (3x3, or ...x3x3) of unit quaternion(s) (w, x, y, z); normalises first.

    Raises:
        BadInputError naming ``where`` (the field the quaternion came from): not numbers, not finite,
        not 4 components, or of zero length.
    """
    q = check_array(where, q_wxyz, None, "fiu", finite=True)
    if q.ndim == 0 or q.shape[-1] != 4:
        raise BadInputError(where, f"a quaternion (w, x, y, z) has 4 components, got shape {q.shape or 'scalar'}")
    if np.any(np.linalg.norm(q.astype(np.float64), axis=-1) < 1e-12):
        raise BadInputError(where, "zero quaternion: no rotation")
    return Rotation.from_quat(_to_scipy(q.astype(np.float64))).as_matrix()


def matrix_to_quat(R: np.ndarray, where: str = "rotation matrix") -> np.ndarray:
    """Unit quaternion(s) (w, x, y, z) of rotation matrix (3x3 or ...x3x3), with w >= 0.

    Raises:
        BadInputError naming ``where``: not numbers, not finite, not ...x3x3, or not a rotation (a
        determinant <= 0: a reflection or a degenerate matrix, which has no quaternion).
    """
    R = check_array(where, R, None, "fiu", finite=True).astype(np.float64)
    if R.ndim < 2 or R.shape[-2:] != (3, 3):
        raise BadInputError(where, f"a rotation matrix is 3x3 (or ...x3x3), got shape {R.shape or 'scalar'}")
    det = np.linalg.det(R)
    if np.any(det <= 0):
        raise BadInputError(where, f"not a rotation: determinant {float(np.min(det)):.3g} (a reflection or degenerate)")
    q = _from_scipy(Rotation.from_matrix(R).as_quat())
    return canonical_quat(q)


def canonical_quat(q_wxyz: np.ndarray) -> np.ndarray:
    """The representative of {q, -q} whose first non-zero component (w first) is positive."""
    q = np.array(q_wxyz, dtype=np.float64)
    nonzero = np.abs(q) > 1e-12
    first = np.argmax(nonzero, axis=-1)[..., None]
    lead = np.take_along_axis(q, first, axis=-1)
    return np.where(lead < 0, -q, q)


def quat_angle_between(q1_wxyz: np.ndarray, q2_wxyz: np.ndarray) -> np.ndarray:
    """Rotation angle (radians) between unit quaternions, modulo sign: 2 acos |<q1, q2>|."""
    q1 = np.asarray(q1_wxyz, dtype=np.float64)
    q2 = np.asarray(q2_wxyz, dtype=np.float64)
    q1 = q1 / np.linalg.norm(q1, axis=-1, keepdims=True)
    q2 = q2 / np.linalg.norm(q2, axis=-1, keepdims=True)
    d = np.clip(np.abs(np.sum(q1 * q2, axis=-1)), 0.0, 1.0)
    return 2.0 * np.arccos(d)


def quats_equal(q1_wxyz: np.ndarray, q2_wxyz: np.ndarray, atol: float = 1e-9) -> bool:
    """Whether two quaternions are the same rotation (q and -q are equal)."""
    q1 = np.asarray(q1_wxyz, dtype=np.float64)
    q2 = np.asarray(q2_wxyz, dtype=np.float64)
    return bool(np.allclose(q1, q2, atol=atol) or np.allclose(q1, -q2, atol=atol))


def pose_from_quat_t(q_wxyz: np.ndarray, t: np.ndarray) -> np.ndarray:
    """4x4 pose from a quaternion (w, x, y, z) and a translation (3,), metres."""
    return make_pose(quat_to_matrix(q_wxyz), t)


def rotation_angle(R: np.ndarray) -> float:
    """Angle (radians, in [0, pi]) of rotation matrix R."""
    R = np.asarray(R, dtype=np.float64)
    return float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


def axis_angle_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (axis * angle, radians)."""
    return Rotation.from_rotvec(np.asarray(rotvec, dtype=np.float64)).as_matrix()


def perturb_pose(
    T: np.ndarray, rng: np.random.Generator, max_translation: float, max_angle: float, exact: bool = False
) -> np.ndarray:
    """``T`` moved by a random translation of length <= ``max_translation`` (m) and a rotation about
    a random axis through the object origin by an angle <= ``max_angle`` (radians); with ``exact``, by
    exactly that length and angle (random directions)."""
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    length = rng.uniform(0.0, max_translation)
    angle = rng.uniform(0.0, max_angle)
    if exact:
        length, angle = max_translation, max_angle
    dt = direction * length
    dR = axis_angle_to_matrix(axis * angle)
    out = np.array(T, dtype=np.float64)
    out[:3, :3] = out[:3, :3] @ dR
    out[:3, 3] = out[:3, 3] + dt
    return out
