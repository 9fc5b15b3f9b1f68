"""The global stage: where a local fit has no support, search poses around the start (or a click) by
render-and-compare, and hand the best few to the local refinement.

Hypotheses. Rotations: a grid of the rotation group around the start's rotation (an axis-angle ball of
``max_angle``, spacing ``rotation_step``), or the whole group for a click or a wide search (a super-Fibonacci
set of unit quaternions, Alexa 2022, uniform on the group), reduced by the object's symmetry (a continuous axis
leaves the axis direction only; a discrete group of order m needs 1/m of the rotations for the same coverage of
the quotient). Translations: a square grid of centres across the viewing ray through the start's centre (or the
clicked pixel), kept where they could lie inside the object (near a pixel above the plane that no other object
owns, or outside the image); the position along each ray is fitted to the depth (the median depth residual of
the hypothesis's free samples, in a wide window, then a narrow one).

Score (render-and-compare, batched: every hypothesis's surface samples projected at once, no render per
hypothesis): each camera-facing model surface sample (about evenly spread, with its outward normal) that projects
into the image onto a measured depth ``z_obs`` has the residual ``r = z_obs - z``:

- ``|r| < tolerance``: the depth shows the surface there: ``+ (1 - (r / tolerance)^2)``;
- ``r > violation_margin``: the sensor saw through the model (it stands in observed free space, off the
  object's silhouette or floating in front of it): ``- violation_weight``;
- over a pixel of the support plane while more than ``raised`` above the plane: seen-through as well (the
  silhouette of an object lying on the table, thinner than the depth tolerance); plane pixels give no agreement;
- ``r < -violation_margin``: something stands in front (an occluder): nothing;
- samples landing on pixels that another object explains (``owned``) count no agreement.

The score is the sum over the samples, over the number of samples: the share of the model the frame shows where
the hypothesis puts it, less the share in seen-through space. Coarse to fine: the grid is scored with
``coarse_samples`` samples at ``coarse_tolerance``; around the best ``seeds`` distinct ones, the ``local_rounds``
(finer rotations and centres, all ``samples``, ``agree_tolerance``). The best ``keep`` that differ by more than
``distinct`` x the diameter go to the local refinement (:mod:`annotate.refine`, by :mod:`annotate.capture`), which
accepts the best one the support checks (:mod:`annotate.support`) back.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.geometry import axis_angle_to_matrix, pixel_rays, project, quat_to_matrix
from ycbvideo.geometry.camera import Camera
from ycbvideo.models.objects import Symmetry
from ycbvideo.validate import check_array

from .free_space import SurfaceSamples


@dataclass(frozen=True)
class SearchConfig:
    """Settings of the global search.

    Attributes:
        max_angle: around a start, rotations up to this angle (rad) from the start's rotation.
        rotation_step: spacing (rad) of the rotation grid around a start.
        click_rotations: rotations of the whole group searched from a click (before the symmetry reduction).
        wide_rotations: rotations of the whole group in a wide search (before the symmetry reduction): fewer
            than a click's, its region being larger (3,000 took 12-110 s per object at load 8-12).
        wide_lateral: lateral search radius (m) of a wide search (:func:`search_wide`).
        wide_step: spacing (m) of a wide search's lateral grid.
        click_step: a click's lateral grid spacing as a fraction of the diameter (at least ``lateral_step``).
        lateral_radius: centres across the viewing ray up to this fraction of the diameter away, at least
            ``min_lateral`` (m).
        min_lateral: smallest lateral search radius (m): a start may be this far off whatever the size.
        max_lateral: largest lateral search radius (m).
        lateral_step: spacing (m) of the lateral grid of centres, at most ``lateral_radius / 2``.
        samples: model surface samples scored per hypothesis of the local rounds.
        coarse_samples: about this many of them score the grid (a coarser look, with the coarse tolerance).
        agree_tolerance: a sample agrees with the depth within this distance (m).
        violation_margin: a sample stands in seen-through space when the depth is more than this behind it (m).
        violation_weight: the cost of a sample in seen-through space, against 1 for an agreeing one.
        depth_window: the first depth fit along the ray uses residuals within this fraction of the
            diameter (then within ``agree_tolerance`` x 3).
        keep: hypotheses handed to the local refinement.
        distinct: kept hypotheses differ by at least this fraction of the diameter (mean sample move).
        coarse_tolerance: the first scoring of the grid agrees within this distance (m): wider than
            ``agree_tolerance``, so that a grid point a half step off its object still scores.
        seeds: the best distinct grid hypotheses that the local rounds search around.
        local_rounds: (rotation step rad, lateral step m) of each local round: every seed's rotations within
            1.5 steps and centres within 1.5 steps of it, scored, and the best distinct kept as the next seeds.
        plane_band: measured pixels within this (m) of the support plane are the plane: they explain no
            sample, and one standing more than ``raised`` above the plane over them is in seen-through space
            (the silhouette of an object lying on the table).
        raised: see ``plane_band`` (m).
        chunk: hypotheses scored per array operation (memory: chunk x samples x 3 doubles, several times).
    """

    max_angle: float = np.deg2rad(45.0)
    rotation_step: float = np.deg2rad(15.0)
    click_rotations: int = 3000
    wide_rotations: int = 1000
    wide_lateral: float = 0.15
    wide_step: float = 0.02
    click_step: float = 0.12
    lateral_radius: float = 0.35
    min_lateral: float = 0.06
    max_lateral: float = 0.10
    lateral_step: float = 0.015
    samples: int = 250
    coarse_samples: int = 60
    agree_tolerance: float = 0.01
    violation_margin: float = 0.01
    violation_weight: float = 1.5
    depth_window: float = 0.5
    keep: int = 6
    distinct: float = 0.1
    coarse_tolerance: float = 0.02
    seeds: int = 24
    local_rounds: tuple[tuple[float, float], ...] = ((np.deg2rad(7.5), 0.0075), (np.deg2rad(3.75), 0.004))
    plane_band: float = 0.004
    raised: float = 0.006
    chunk: int = 2048


@dataclass(frozen=True)
class SearchFrame:
    """The frame a search scores against (make it with :func:`search_frame`).

    Attributes:
        depth: H x W measured depth, metres (0 = none).
        camera: the frame's camera (K, size).
        owned: H x W bool, pixels another object already explains (None: none).
        plane_cam: the support plane (4,) (n, d) in the camera frame, n towards the camera (None: none).
        on_plane: H x W bool, measured pixels on that plane (None without one).
        reach: H x W float32, distance (pixels) to the nearest pixel that may show the object (measured,
            above the plane, not owned); None where there is no plane.
    """

    depth: np.ndarray
    camera: Camera
    owned: np.ndarray | None = None
    plane_cam: np.ndarray | None = None
    on_plane: np.ndarray | None = None
    reach: np.ndarray | None = None


def search_frame(depth: np.ndarray, camera: Camera, owned: np.ndarray | None = None, plane_cam: np.ndarray | None = None,
                 cfg: SearchConfig | None = None) -> SearchFrame:
    """A checked SearchFrame of a depth image (H x W, m, 0 = none) seen by ``camera``: ``on_plane``, the measured
    pixels within ``cfg.plane_band`` of ``plane_cam``, and ``reach``, each pixel's distance to the nearest one
    that may show the object (both None without a plane)."""
    import cv2

    cfg = cfg or SearchConfig()
    h, w = camera.height, camera.width
    depth = check_array("depth", depth, (h, w), "fiu").astype(np.float64)
    if owned is not None:
        check_array("owned", owned, (h, w), "b")
    on_plane = reach = None
    if plane_cam is not None:
        plane_cam = check_array("plane_cam", plane_cam, (4,), "fiu", finite=True).astype(np.float64)
        v, u = np.mgrid[0:h, 0:w]
        valid = np.isfinite(depth) & (depth > 0)
        points = pixel_rays(camera.K, np.stack([u, v], axis=-1)) * np.where(valid, depth, 0.0)[..., None]
        height = points @ plane_cam[:3] + plane_cam[3]
        on_plane = valid & (np.abs(height) < cfg.plane_band)
        may_show = valid & (height >= cfg.plane_band) & (True if owned is None else ~owned)
        reach = cv2.distanceTransform((~may_show).astype(np.uint8), cv2.DIST_L2, 3)
    return SearchFrame(depth, camera, owned, plane_cam, on_plane, reach)


@dataclass(frozen=True)
class Candidate:
    """A kept hypothesis: T_cam_from_obj (4x4) and its score (see the module doc)."""

    T_cam_from_obj: np.ndarray
    score: float


@dataclass(frozen=True)
class SearchResult:
    """What one search found.

    Attributes:
        candidates: the kept hypotheses, best first.
        hypotheses: how many were scored.
        start_score: the start pose's score (NaN for a click).
    """

    candidates: list[Candidate]
    hypotheses: int
    start_score: float


# ----------------------------------------------------------------------------- rotations


def rotations_around(R0: np.ndarray, max_angle: float, step: float) -> np.ndarray:
    """(N, 3, 3) rotations ``R0 @ exp(w)`` for the axis-angle vectors ``w`` of a cubic grid of spacing
    ``step`` (rad) inside the ball of radius ``max_angle`` (rad); the first is ``R0`` itself."""
    n = int(np.floor(max_angle / step + 1e-9))
    g = np.arange(-n, n + 1) * step
    w = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    w = w[np.linalg.norm(w, axis=1) <= max_angle + 1e-9]
    w = w[np.argsort(np.linalg.norm(w, axis=1), kind="stable")]
    return np.asarray(R0, dtype=np.float64) @ axis_angle_to_matrix(w)


def super_fibonacci_quats(n: int) -> np.ndarray:
    """(n, 4) unit quaternions (w, x, y, z) spread evenly over the rotation group: the super-Fibonacci
    spiral (M. Alexa, "Super-Fibonacci Spirals", CVPR 2022), with its constants sqrt(2) and the root
    1.5337... of x^4 = x + 4."""
    phi, psi = np.sqrt(2.0), 1.533751168755204288118041
    s = np.arange(n) + 0.5
    r, R = np.sqrt(s / n), np.sqrt(1.0 - s / n)
    alpha, beta = 2.0 * np.pi * s / phi, 2.0 * np.pi * s / psi
    return np.stack([r * np.sin(alpha), r * np.cos(alpha), R * np.sin(beta), R * np.cos(beta)], axis=1)


def fibonacci_directions(n: int) -> np.ndarray:
    """(n, 3) unit vectors spread evenly over the sphere (the Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    a = np.pi * (3.0 - np.sqrt(5.0)) * i
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(a), r * np.sin(a), z], axis=1)


def rotations_to(directions: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations taking the unit ``axis`` (3,) onto each of the unit ``directions`` (N x 3) by
    the smallest turn (a half turn about a perpendicular where they are opposite)."""
    axis = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    cross = np.cross(axis, directions)
    sin = np.linalg.norm(cross, axis=1)
    cos = directions @ axis
    angle = np.arctan2(sin, cos)
    perp = np.cross(axis, [1.0, 0.0, 0.0])
    if np.linalg.norm(perp) < 1e-6:
        perp = np.cross(axis, [0.0, 1.0, 0.0])
    unit = np.where(sin[:, None] > 1e-9, cross / np.maximum(sin, 1e-12)[:, None], perp / np.linalg.norm(perp))
    return axis_angle_to_matrix(unit * angle[:, None])


def whole_group(count: int, symmetry: Symmetry) -> np.ndarray:
    """(N, 3, 3) object rotations covering the whole group up to ``symmetry``: for a continuous axis, the
    axis turned to ``count ** (2/3)`` directions (its spin is unobservable); for a discrete group of order
    m, ``count / m`` rotations (each stands for its m equivalents); else ``count``."""
    if symmetry.continuous:
        n = max(24, int(round(count ** (2.0 / 3.0))))
        return rotations_to(fibonacci_directions(n), np.asarray(symmetry.continuous[0].axis))
    order = 1 + len(symmetry.discrete)
    return quat_to_matrix(super_fibonacci_quats(max(24, int(round(count / order)))))


# ----------------------------------------------------------------------------- scoring


def even_samples(samples: SurfaceSamples, n: int, rng: np.random.Generator) -> SurfaceSamples:
    """About ``n`` of the surface samples, evenly spread (one per cell of a grid sized for ``n``), drawn
    from ``rng``."""
    p = samples.points
    if len(p) <= n:
        return samples
    extent = p.max(axis=0) - p.min(axis=0)
    area_guess = 2.0 * (extent[0] * extent[1] + extent[1] * extent[2] + extent[0] * extent[2])
    cell = np.sqrt(area_guess / n)
    order = rng.permutation(len(p))
    _, first = np.unique(np.floor(p[order] / cell).astype(np.int64), axis=0, return_index=True)
    pick = order[np.sort(first)]
    if len(pick) > n:
        pick = rng.choice(pick, n, replace=False)
    return SurfaceSamples(p[pick], samples.normals[pick])


@dataclass(frozen=True)
class _Looked:
    """Per hypothesis and sample (H x S): its depth residual z_obs - z (m, 0 where unmeasured), whether it
    is measured (facing, in the image, with depth), whether it may agree (measured, on neither another
    object's nor the plane's pixels), and whether it stands raised over a plane pixel."""

    residual: np.ndarray
    measured: np.ndarray
    free: np.ndarray
    over_plane: np.ndarray


def _look(samples: SurfaceSamples, R: np.ndarray, t: np.ndarray, frame: SearchFrame, raised: float) -> _Looked:
    """Project the samples at H poses (R: H x 3 x 3, t: H x 3) and read the depth under them. A sample p
    with normal n faces the camera where n . (R p + t) < 0 in the camera frame, i.e. n . p + n . R^T t < 0."""
    pc = np.matmul(R, samples.points.T) + t[:, :, None]  # H x 3 x S
    Rt_t = np.einsum("hji,hj->hi", R, t)  # R^T t, H x 3
    facing = np.einsum("si,si->s", samples.normals, samples.points)[None] + Rt_t @ samples.normals.T < 0
    z = pc[:, 2]
    uv = np.rint(project(frame.camera.K, np.moveaxis(pc, 1, -1)))
    u, v = uv[..., 0], uv[..., 1]
    h, w = frame.depth.shape
    inside = facing & (z > 1e-3) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    iu = np.where(inside, u, 0).astype(np.int64)
    iv = np.where(inside, v, 0).astype(np.int64)
    z_obs = frame.depth[iv, iu]
    measured = inside & (z_obs > 0) & np.isfinite(z_obs)
    free = measured if frame.owned is None else measured & ~frame.owned[iv, iu]
    over_plane = np.zeros_like(measured)
    if frame.on_plane is not None:
        on = measured & frame.on_plane[iv, iu]
        free = free & ~on
        n, d = frame.plane_cam[:3], frame.plane_cam[3]
        height = (R.transpose(0, 2, 1) @ n) @ samples.points.T + (t @ n + d)[:, None]  # n . (R p + t) + d
        over_plane = on & (height > raised)
    return _Looked(np.where(measured, z_obs - z, 0.0), measured, free, over_plane)


def _scores(looked: _Looked, n_samples: int, tolerance: float, cfg: SearchConfig) -> np.ndarray:
    """(H,) score of each hypothesis (module doc), agreement within ``tolerance`` (m)."""
    r = looked.residual
    agree = looked.free & (np.abs(r) < tolerance)
    gain = np.where(agree, 1.0 - (r / tolerance) ** 2, 0.0).sum(axis=1)
    seen_through = ((looked.measured & (r > cfg.violation_margin)) | looked.over_plane).sum(axis=1)
    return (gain - cfg.violation_weight * seen_through) / n_samples


def _fit_along_rays(samples: SurfaceSamples, R: np.ndarray, t: np.ndarray, frame: SearchFrame,
                    windows: tuple[float, ...], cfg: SearchConfig) -> np.ndarray:
    """(H, 3) centres ``t`` moved along their viewing rays so that the median depth residual of each
    hypothesis's free samples within each window (m) in turn is zero (five such samples at least)."""
    t = t.copy()
    ray = t / np.linalg.norm(t, axis=1, keepdims=True)
    for window in windows:
        looked = _look(samples, R, t, frame, cfg.raised)
        r = looked.residual
        use = looked.free & (np.abs(r) < window)
        count = use.sum(axis=1)
        ordered = np.sort(np.where(use, r, np.inf), axis=1)  # each row's used residuals first, in order
        lower = np.take_along_axis(ordered, (np.maximum(count, 1) - 1)[:, None] // 2, axis=1)[:, 0]
        upper = np.take_along_axis(ordered, (count // 2)[:, None], axis=1)[:, 0]
        shift = np.where(count >= 5, 0.5 * (lower + upper), 0.0)  # the median where five are used
        t = t + (shift / ray[:, 2])[:, None] * ray
    return t


def score_poses(samples: SurfaceSamples, T_cam_from_obj: np.ndarray, frame: SearchFrame,
                cfg: SearchConfig = SearchConfig()) -> np.ndarray:
    """(H,) scores of poses (H x 4 x 4 T_cam_from_obj, or one 4x4) as they are (module doc)."""
    T = np.asarray(T_cam_from_obj, dtype=np.float64).reshape(-1, 4, 4)
    looked = _look(samples, T[:, :3, :3], T[:, :3, 3], frame, cfg.raised)
    return _scores(looked, len(samples.points), cfg.agree_tolerance, cfg)


# ----------------------------------------------------------------------------- the search


def lateral_centres(centre: np.ndarray, radius: float, step: float) -> np.ndarray:
    """(N, 3) points on a square grid of spacing ``step`` (m) within ``radius`` (m) of ``centre`` (3,,
    camera frame) in the plane through it perpendicular to its viewing ray; ``centre`` first."""
    ray = centre / np.linalg.norm(centre)
    a = np.cross(ray, [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(ray, a)
    n = int(np.floor(radius / step + 1e-9))
    g = np.arange(-n, n + 1) * step
    ij = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
    ij = ij[np.linalg.norm(ij, axis=1) <= radius + 1e-9]
    ij = ij[np.argsort(np.linalg.norm(ij, axis=1), kind="stable")]
    return centre + ij[:, :1] * a + ij[:, 1:] * b


def _keep_distinct(T: np.ndarray, scores: np.ndarray, points: np.ndarray, min_move: float, count: int) -> list[Candidate]:
    """The ``count`` best hypotheses (T: H x 4 x 4, scores: H), each moving ``points`` (P x 3) by more than
    ``min_move`` (m, mean) from every one kept before it."""
    kept: list[Candidate] = []
    placed: list[np.ndarray] = []
    for i in np.argsort(-scores, kind="stable"):
        p = points @ T[i, :3, :3].T + T[i, :3, 3]
        if all(np.linalg.norm(p - q, axis=1).mean() > min_move for q in placed):
            kept.append(Candidate(T[i].copy(), float(scores[i])))
            placed.append(p)
            if len(kept) >= count:
                break
    return kept


def _score_pairs(samples: SurfaceSamples, frame: SearchFrame, R_all: np.ndarray, t_all: np.ndarray,
                 tolerance: float, windows: tuple[float, ...], cfg: SearchConfig) -> tuple[np.ndarray, np.ndarray]:
    """(H x 4 x 4 poses with their centres fitted along the rays within ``windows`` (m), (H,) scores within
    ``tolerance``) of the rotations R_all (H x 3 x 3) at the centres t_all (H x 3), in chunks."""
    T_all = np.zeros((len(R_all), 4, 4))
    T_all[:, 3, 3] = 1.0
    scores = np.zeros(len(R_all))
    for s in range(0, len(R_all), cfg.chunk):
        R, t = R_all[s:s + cfg.chunk], t_all[s:s + cfg.chunk]
        t = _fit_along_rays(samples, R, t, frame, windows, cfg)
        T_all[s:s + cfg.chunk, :3, :3], T_all[s:s + cfg.chunk, :3, 3] = R, t
        scores[s:s + cfg.chunk] = _scores(_look(samples, R, t, frame, cfg.raised), len(samples.points), tolerance, cfg)
    return T_all, scores


def search_poses(samples: SurfaceSamples, diameter: float, frame: SearchFrame, rotations: np.ndarray,
                 centres: np.ndarray, cfg: SearchConfig = SearchConfig()) -> tuple[list[Candidate], int]:
    """(the best distinct hypotheses, the number scored): every pairing of ``rotations`` (N x 3 x 3, object
    to camera) with ``centres`` (M x 3, camera frame, m; each moved along its ray to the depth) scored with
    the coarse tolerance; around the best ``cfg.seeds`` of them, the local rounds (finer rotations and
    centres, the final tolerance); the ``cfg.keep`` best distinct of the last round."""
    R_all = np.repeat(rotations, len(centres), axis=0)
    t_all = np.tile(centres, (len(rotations), 1))
    fine = (3.0 * cfg.agree_tolerance,)
    stride = max(1, len(samples.points) // max(cfg.coarse_samples, 1))
    coarse = SurfaceSamples(samples.points[::stride], samples.normals[::stride])
    T, scores = _score_pairs(coarse, frame, R_all, t_all, cfg.coarse_tolerance, (cfg.depth_window * diameter,) + fine, cfg)
    n = len(T)
    seeds = _keep_distinct(T, scores, samples.points, 0.5 * cfg.distinct * diameter, cfg.seeds)
    for rot_step, lat_step in cfg.local_rounds:
        R_parts, t_parts = [], []
        for c in seeds:
            rots = rotations_around(c.T_cam_from_obj[:3, :3], 1.5 * rot_step, rot_step)
            cents = lateral_centres(c.T_cam_from_obj[:3, 3], 1.5 * lat_step, lat_step)
            R_parts.append(np.repeat(rots, len(cents), axis=0))
            t_parts.append(np.tile(cents, (len(rots), 1)))
        T, scores = _score_pairs(samples, frame, np.concatenate(R_parts), np.concatenate(t_parts), cfg.agree_tolerance,
                                 fine, cfg)
        n += len(T)
        seeds = _keep_distinct(T, scores, samples.points, 0.5 * cfg.distinct * diameter, cfg.seeds)
    return _keep_distinct(np.stack([c.T_cam_from_obj for c in seeds]), np.array([c.score for c in seeds]),
                          samples.points, cfg.distinct * diameter, cfg.keep), n


def _search_region(samples: SurfaceSamples, diameter: float, frame: SearchFrame, rotations: np.ndarray,
                   centre: np.ndarray, radius: float, step: float, cfg: SearchConfig) -> tuple[list[Candidate], int]:
    """:func:`search_poses` of ``rotations`` with the lateral centres within ``radius`` (m, grid ``step``) of
    ``centre`` (3,) that could lie inside the object: those projecting within 0.3 x its projected diameter
    of a pixel that may show it (:attr:`SearchFrame.reach`), or outside the image."""
    centres = lateral_centres(centre, radius, min(step, radius / 2))
    if frame.reach is not None:
        K, (h, w) = frame.camera.K, frame.reach.shape
        u, v = np.rint(project(K, centres)).T
        inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        near = np.ones(len(centres), dtype=bool)
        reach = frame.reach[np.where(inside, v, 0).astype(int), np.where(inside, u, 0).astype(int)]
        near[inside] = reach[inside] <= 0.3 * K[0, 0] * diameter / centres[inside, 2]
        centres = centres[near]
    if not len(centres):
        return [], 0
    return search_poses(samples, diameter, frame, rotations, centres, cfg)


def _check_start(T_start: np.ndarray) -> np.ndarray:
    T_start = check_array("T_start", T_start, (4, 4), "fiu", finite=True).astype(np.float64)
    if T_start[2, 3] <= 0:
        raise BadInputError("T_start", f"the object's centre is behind the camera (z = {T_start[2, 3]:.3f} m)")
    return T_start


def search_around(samples: SurfaceSamples, diameter: float, frame: SearchFrame, T_start: np.ndarray,
                  cfg: SearchConfig = SearchConfig()) -> SearchResult:
    """Search near a rough pose ``T_start`` (4x4 T_cam_from_obj): rotations within ``cfg.max_angle`` of
    its rotation, centres across its viewing ray within the lateral radius."""
    T_start = _check_start(T_start)
    radius = float(np.clip(cfg.lateral_radius * diameter, cfg.min_lateral, cfg.max_lateral))
    rotations = rotations_around(T_start[:3, :3], cfg.max_angle, cfg.rotation_step)
    kept, n = _search_region(samples, diameter, frame, rotations, T_start[:3, 3], radius, cfg.lateral_step, cfg)
    return SearchResult(kept, n, float(score_poses(samples, T_start, frame, cfg)[0]))


def search_wide(samples: SurfaceSamples, diameter: float, frame: SearchFrame, T_start: np.ndarray, symmetry: Symmetry,
                cfg: SearchConfig = SearchConfig()) -> SearchResult:
    """Search far from a rough pose ``T_start`` (4x4): the whole rotation group up to ``symmetry``, centres
    within ``cfg.wide_lateral`` of its centre across its viewing ray (where :func:`search_around` found no
    supported pose: a start farther off than its region)."""
    T_start = _check_start(T_start)
    kept, n = _search_region(samples, diameter, frame, whole_group(cfg.wide_rotations, symmetry), T_start[:3, 3],
                             cfg.wide_lateral, cfg.wide_step, cfg)
    return SearchResult(kept, n, float(score_poses(samples, T_start, frame, cfg)[0]))


def search_at_click(samples: SurfaceSamples, diameter: float, frame: SearchFrame, pixel: tuple[float, float],
                    symmetry: Symmetry, cfg: SearchConfig = SearchConfig()) -> SearchResult:
    """Search from one click at ``pixel`` (u, v) on the object's visible surface: the whole rotation group
    (up to the symmetry), centres around the point a quarter of the diameter behind the clicked surface,
    within half the diameter across the ray."""
    h, w = frame.depth.shape
    u, v = float(pixel[0]), float(pixel[1])
    if not (0 <= u < w and 0 <= v < h):
        raise BadInputError("click", f"pixel ({u:.0f}, {v:.0f}) is outside the {w} x {h} image")
    z = _depth_near(frame.depth, int(round(u)), int(round(v)))
    if z is None:
        raise BadInputError("click", f"no measured depth at or near pixel ({u:.0f}, {v:.0f}): click on the object's surface")
    centre = pixel_rays(frame.camera.K, np.array([u, v])) * (z + 0.25 * diameter)
    radius = float(np.clip(0.5 * diameter, 0.5 * cfg.min_lateral, cfg.max_lateral))
    step = max(cfg.lateral_step, cfg.click_step * diameter)
    kept, n = _search_region(samples, diameter, frame, whole_group(cfg.click_rotations, symmetry), centre, radius, step, cfg)
    return SearchResult(kept, n, float("nan"))


def _depth_near(depth: np.ndarray, u: int, v: int, radius: int = 4) -> float | None:
    """The median measured depth (m) within ``radius`` pixels of (u, v), None where there is none."""
    patch = depth[max(v - radius, 0):v + radius + 1, max(u - radius, 0):u + radius + 1].astype(np.float64)
    good = patch[np.isfinite(patch) & (patch > 0)]
    return float(np.median(good)) if len(good) else None
