"""Geometric symmetries of a model, found from its points (for BOP ``models_info.json``).

Candidates are turns about the principal axes of the points through their bounding-box centre: discrete
180-degree turns, and continuous rotation (tested at several angles). A candidate is kept when the turned
points lie within ``tolerance`` (mean closest-point distance, m) of the originals.
"""

from __future__ import annotations

import numpy as np

from ycbvideo.geometry import axis_angle_to_matrix


def _turn_about(axis: np.ndarray, angle: float, centre: np.ndarray) -> np.ndarray:
    """4x4 rotation by ``angle`` about ``axis`` through ``centre`` (model frame)."""
    T = np.eye(4)
    R = axis_angle_to_matrix(axis * angle)
    T[:3, :3] = R
    T[:3, 3] = centre - R @ centre
    return T


def _mean_closest(tree, points: np.ndarray, T: np.ndarray) -> float:
    moved = points @ T[:3, :3].T + T[:3, 3]
    return float(tree.query(moved)[0].mean())


def find_symmetries(points: np.ndarray, tolerance: float, reference: np.ndarray | None = None) -> tuple[list[np.ndarray], list[dict]]:
    """Symmetries of N x 3 model points (metres); distances are measured to ``reference`` (M x 3, a denser
    sample of the same surface, so that sampling gaps do not read as asymmetry) where given, else to
    ``points`` themselves.

    About each principal axis (snapped to a model axis within 3 degrees) and each model axis, through the
    bounding-box centre:
    continuous rotation where turns of 30, 45,
    90, 135 and 180 degrees all keep the points within ``tolerance``; otherwise the largest order n in
    (6, 4, 3, 2) whose turn of 360/n degrees does (orders above 2 only where the spread of the points is
    the same in every direction across the axis, as such a turn requires). The discrete turns found generate a group, which is
    returned whole (every composition, identity excluded), as BOP's models_info lists it. A body of
    revolution has at most one discrete symmetry left: the flip about one perpendicular axis.

    Returns:
        (discrete: list of 4x4 transforms (metres), continuous: list of {"axis": (3,), "offset": (3,) m}).
        An axis with continuous symmetry is not repeated among the discrete ones.
    """
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=np.float64)
    centre = (pts.max(axis=0) + pts.min(axis=0)) / 2.0
    cov = np.cov((pts - centre).T)
    _, vecs = np.linalg.eigh(cov)
    tree = cKDTree(pts if reference is None else np.asarray(reference, dtype=np.float64))
    angles = np.deg2rad([30.0, 45.0, 90.0, 135.0, 180.0])
    axes: list[np.ndarray] = []
    for a in [*np.eye(3), *(_snap_to_model_axis(v / np.linalg.norm(v)) for v in vecs.T)]:
        if not any(abs(a @ b) > np.cos(np.deg2rad(10.0)) for b in axes):  # the model axes first: principal
            axes.append(a)  # axes of a square section or a cube are arbitrary in their plane
    continuous = [{"axis": a, "offset": centre} for a in axes
                  if all(_mean_closest(tree, pts, _turn_about(a, t, centre)) < tolerance for t in angles)]
    generators = []
    if continuous:  # a body of revolution: at most a flip about one perpendicular axis is left to find
        c = continuous[0]["axis"]
        perp = max((a for a in axes if abs(a @ c) < 0.9), key=lambda a: -abs(a @ c))
        perp = perp - (perp @ c) * c
        flip = _turn_about(perp / np.linalg.norm(perp), np.pi, centre)
        if _mean_closest(tree, pts, flip) < tolerance:
            generators.append(flip)
    else:
        for axis in axes:
            # a turn of order >= 3 about an axis needs equal spreads across it (an isotropic cross-section)
            P = np.eye(3) - np.outer(axis, axis)
            a, b = np.linalg.eigvalsh(P @ cov @ P)[1:]
            orders = (6, 4, 3, 2) if abs(a - b) <= 0.05 * max(a, b) else (2,)
            for order in orders:
                T = _turn_about(axis, 2.0 * np.pi / order, centre)
                if _mean_closest(tree, pts, T) < tolerance:
                    generators.append(T)
                    break
    discrete = [T for T in _group_closure(generators) if _mean_closest(tree, pts, T) < tolerance]
    return discrete, continuous


def _snap_to_model_axis(axis: np.ndarray, max_deg: float = 3.0) -> np.ndarray:
    """``axis`` replaced by the model axis (+-x, y or z) within ``max_deg`` of it, where there is one: a
    principal axis estimated from samples wobbles by a degree or so about the axis the model was built on."""
    i = int(np.argmax(np.abs(axis)))
    if abs(axis[i]) >= np.cos(np.deg2rad(max_deg)):
        snapped = np.zeros(3)
        snapped[i] = np.sign(axis[i])
        return snapped
    return axis


def _group_closure(generators: list[np.ndarray], limit: int = 48) -> list[np.ndarray]:
    """Every product of the 4x4 ``generators`` (at most ``limit``), identity excluded, duplicates merged.

    Products that turn by less than 50 degrees are dropped: turns of order <= 6 never compose to them, so
    they only come from generator axes that disagree slightly, and would let the group grow without end.
    """
    group = [np.eye(4)]
    frontier = list(generators)
    while frontier and len(group) < limit:
        T = frontier.pop()
        angle = np.degrees(np.arccos(np.clip((np.trace(T[:3, :3]) - 1) / 2, -1, 1)))
        if angle < 50.0 or any(np.allclose(T, G, atol=1e-4) for G in group):
            continue
        group.append(T)
        frontier.extend(T @ g for g in generators)
    return group[1:]


def hold_spin(T: np.ndarray, T_ref: np.ndarray, axis: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """``T`` (4x4 ``T_a_from_obj``) turned about the object's continuous symmetry axis so that its spin about
    that axis equals ``T_ref``'s: the same surface in frame a (the turn maps the model onto itself), with the
    unobservable angle taken from the reference (the manual pose) instead of wherever a fit left it.

    Args:
        T, T_ref: 4x4 poses of the object in the same frame (metres).
        axis: (3,) the symmetry axis in the model frame; offset: (3,) a point on it (metres, model frame).
    Returns:
        4x4 ``T @ S`` with ``S`` the turn about the axis (through ``offset``) that removes the twist of
        ``T_ref^-1 T`` about the axis (swing-twist decomposition).
    """
    from ycbvideo.geometry import matrix_to_quat

    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    R_delta = np.asarray(T_ref, dtype=np.float64)[:3, :3].T @ np.asarray(T, dtype=np.float64)[:3, :3]
    q = matrix_to_quat(R_delta)  # (w, x, y, z)
    twist = 2.0 * np.arctan2(float(q[1:] @ a), float(q[0]))
    return np.asarray(T, dtype=np.float64) @ _turn_about(a, -twist, np.asarray(offset, dtype=np.float64))
