"""Capturing one object in one frame: the global search (:mod:`annotate.search`) around a rough pose or a
click, the local SDF refinement (:mod:`annotate.refine`) of its best hypotheses, and the support check
(:mod:`annotate.support`) of each refined pose with the other objects in place; the best supported one wins.

The other objects' pixels (where their rendered depth agrees with the measured one) are taken out of the
points the object may claim and out of the search's agreement, so that an object is not captured onto its
neighbour. Used by the refinement stage (objects whose local fit is unsupported) and by the pose tool (one
click per object).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ycbvideo.errors import BadInputError
from ycbvideo.geometry.camera import Camera
from ycbvideo.models.objects import Symmetry
from ycbvideo.models.sdf import SdfGrid

from .free_space import DepthView, SurfaceSamples, surface_samples
from .plane import plane_distance
from .refine import RefineConfig, frame_points, refine_poses
from .search import SearchConfig, SearchResult, even_samples, score_poses, search_around, search_at_click, search_frame, search_wide
from .support import Observed, Support, SupportConfig, render_support


@dataclass(frozen=True)
class CaptureConfig:
    """Settings of a capture.

    Attributes:
        search: the global search's settings.
        refine: the local refinement of each kept hypothesis (one start each, one pass).
        owned_tolerance: a pixel belongs to another object where its rendered depth is within this of
            the measured depth (m).
        seed: the draw of the search's surface samples.
        enabled: the refinement stage captures the objects whose local fit is refused or not strongly
            supported (False: they keep the manual pose, as before the search existed).
        wide: where the search near the start finds no supported pose for an object without a supported
            pose, search the whole rotation group and a wider region (:func:`annotate.search.search_wide`).
        rounds: passes over those objects; a later one owns the pixels of every object captured before.
        replace_margin: a locally refined pose that the frame supports is replaced by a searched one only
            where the search's score is higher by this much.
    """

    search: SearchConfig = field(default_factory=SearchConfig)
    refine: RefineConfig = field(default_factory=lambda: RefineConfig(start_offsets=((0.0, 0.0, 0.0),), passes=1))
    owned_tolerance: float = 0.01
    seed: int = 0
    enabled: bool = True
    wide: bool = True
    rounds: int = 2
    replace_margin: float = 0.03


@dataclass(frozen=True)
class CaptureScene:
    """One frame and what is already known in it.

    Attributes:
        observed: the measured depth (m), support plane (camera frame) and colour.
        camera: the frame's camera.
        renderer: a ycbvideo.render.Renderer of the models.
        others: (model name, T_cam_from_obj) of the objects already placed; they own their pixels.
    """

    observed: Observed
    camera: Camera
    renderer: object
    others: tuple[tuple[str, np.ndarray], ...] = ()


@dataclass(eq=False)
class Tried:
    """One refined hypothesis: its pose, search score before and after refinement, inliers and support."""

    T_cam_from_obj: np.ndarray
    search_score: float
    score: float
    inliers: int
    support: Support

    def to_json(self) -> dict:
        return {"T_cam_from_obj": np.asarray(self.T_cam_from_obj).tolist(), "search_score": round(self.search_score, 4),
                "score": round(self.score, 4), "inliers": int(self.inliers), "support": self.support.to_json()}


@dataclass
class CaptureResult:
    """What a capture found.

    Attributes:
        best: the best refined hypothesis that the frame supports, or None (then ``tried`` says why).
        tried: every refined hypothesis, best search score first (the near search's, then the wide one's).
        hypotheses: how many the search scored.
        start_score: the start's search score (NaN for a click).
        seconds: the capture's wall time.
        incumbent_score: the search score of the ``incumbent`` pose given to :func:`capture` (NaN: none).
    """

    best: Tried | None
    tried: list[Tried]
    hypotheses: int
    start_score: float
    seconds: float
    incumbent_score: float = float("nan")

    def to_json(self) -> dict:
        def num(x: float):
            return None if np.isnan(x) else round(x, 4)

        return {"found": self.best is not None, "hypotheses": self.hypotheses, "start_score": num(self.start_score),
                "incumbent_score": num(self.incumbent_score),
                "seconds": round(self.seconds, 3), "tried": [t.to_json() for t in self.tried],
                "best": next((i for i, t in enumerate(self.tried) if t is self.best), None)}


def owned_pixels(scene: CaptureScene, tolerance: float) -> np.ndarray | None:
    """H x W bool: pixels where one of ``scene.others``, rendered, agrees with the measured depth
    (None without others)."""
    if not scene.others:
        return None
    res = scene.renderer.render(scene.camera, list(scene.others), depth=True)
    depth = scene.observed.depth
    return (res.depth > 0) & (depth > 0) & (np.abs(depth - res.depth) < tolerance)


def _claimable_points(scene: CaptureScene, owned: np.ndarray | None, refine: RefineConfig) -> np.ndarray:
    """N x 3 camera-frame points the object may claim: the depth's, less the others' pixels and the plane."""
    depth = scene.observed.depth if owned is None else np.where(owned, 0.0, scene.observed.depth)
    pts = frame_points(depth, scene.camera.K, refine.pixel_stride)
    plane = scene.observed.plane_cam
    if refine.exclude_plane and plane is not None and len(pts):
        pts = pts[plane_distance(np.asarray(plane, dtype=np.float64), pts) > refine.plane_threshold]
    return pts


def search_samples(grid: SdfGrid, n: int, seed: int) -> SurfaceSamples:
    """About ``n`` evenly spread surface samples of an object's SDF grid (the search's model)."""
    return even_samples(surface_samples(grid, max(grid.voxel_size, 0.002)), n, np.random.default_rng(seed))


def capture(scene: CaptureScene, name: str, grid: SdfGrid, diameter: float, *, start: np.ndarray | None = None,
            click: tuple[float, float] | None = None, symmetry: Symmetry | None = None, incumbent: np.ndarray | None = None,
            support: SupportConfig = SupportConfig(), cfg: CaptureConfig = CaptureConfig()) -> CaptureResult:
    """Capture object ``name`` (its SDF grid, diameter m) in the scene's frame from a rough ``start``
    (4x4 T_cam_from_obj) or a ``click`` (u, v) on its visible surface (then ``symmetry``, the object's
    ycbvideo.models.objects.Symmetry, reduces the rotations searched). Returns every refined hypothesis and
    the best one the frame supports (the highest search score at its refined pose among the supported),
    and the score of an ``incumbent`` pose (4x4) in the same frame, to compare with."""
    if (start is None) == (click is None):
        raise BadInputError("capture", f"{name}: give either a start pose or a click, not {'both' if click else 'neither'}")
    t0 = time.perf_counter()
    owned = owned_pixels(scene, cfg.owned_tolerance)
    frame = search_frame(scene.observed.depth, scene.camera, owned, scene.observed.plane_cam, cfg.search)
    samples = search_samples(grid, cfg.search.samples, cfg.seed)
    symmetry = symmetry or Symmetry()
    pts = _claimable_points(scene, owned, cfg.refine)
    view = DepthView(np.asarray(scene.observed.depth), np.asarray(scene.camera.K, dtype=np.float64))
    plane = None if scene.observed.plane_cam is None else np.asarray(scene.observed.plane_cam, dtype=np.float64)
    if click is not None:
        searches = [lambda: search_at_click(samples, diameter, frame, click, symmetry, cfg.search)]
    else:
        searches = [lambda: search_around(samples, diameter, frame, start, cfg.search)]
        if cfg.wide and incumbent is None:
            searches.append(lambda: search_wide(samples, diameter, frame, start, symmetry, cfg.search))
    tried: list[Tried] = []
    hypotheses, start_score = 0, float("nan")
    for run_search in searches:  # a wide search only where the near one found nothing supported
        found: SearchResult = run_search()
        hypotheses += found.hypotheses
        start_score = found.start_score
        for cand in found.candidates:
            res = refine_poses(pts, {name: grid}, {name: cand.T_cam_from_obj}, cfg.refine, view, plane)[name]
            T, score = res.T_cam_from_obj, float(score_poses(samples, res.T_cam_from_obj, frame, cfg.search)[0])
            if score < cand.score:  # the refinement made it worse (pulled onto something else): keep the hypothesis
                T, score = cand.T_cam_from_obj, cand.score
            sup = render_support(scene.renderer, scene.camera, list(scene.others) + [(name, T)], scene.observed, support)[0][-1]
            tried.append(Tried(T, cand.score, score, res.inliers, sup))
        if any(t.support.supported for t in tried):
            break
    supported = [t for t in tried if t.support.supported]
    best = max(supported, key=lambda t: t.score) if supported else None
    incumbent_score = float("nan") if incumbent is None else float(score_poses(samples, incumbent, frame, cfg.search)[0])
    return CaptureResult(best, tried, hypotheses, start_score, time.perf_counter() - t0, incumbent_score)
