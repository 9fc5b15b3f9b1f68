"""The state of one pose-tool session and the operations the page asks for.

One frame (colour, depth, K), the objects to annotate, and per object: its pose ``T_cam_from_obj``
(or none yet), the points clicked on the frame and on rendered views of its model, and the result of
the last rigid fit and SDF refinement. Frame clicks and model clicks pair up in order (the i-th frame
click with the i-th model click); three or more pairs give the pose by a least-squares rigid fit.

One click is enough where the depth shows the object: :meth:`ToolSession.capture` runs the global
search (:func:`annotate.capture.capture`) at a frame pixel on the object's visible surface, with the
objects already posed owning their pixels, and *proposes* the pose it finds (the object's pose, drawn in
the overlay like any other, with ``proposal`` set); the person accepts it (:meth:`ToolSession.accept`),
adjusts it with the nudges or the refinement (which accept it), or rejects it (:meth:`ToolSession.reject`:
the pose before the capture comes back). A capture that finds no supported pose changes nothing. The
SDF grids and the frame's support plane are computed on first use and kept for the session.

The session owns the process's one Renderer and is not thread-safe: call it from one thread (the
server runs every call in its single rendering thread).
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Sequence

import numpy as np

from annotate.correspondences import (
    Correspondences,
    InitObject,
    InitPoses,
    pose_from_correspondences,
    points_at_pixels,
    write_init_json,
)
from annotate.capture import CaptureConfig, CaptureResult, CaptureScene
from annotate.refine import RefineConfig, refine_frame
from annotate.support import Observed, SupportConfig
from ycbvideo.errors import BadInputError
from ycbvideo.formats.frame import instance_model_name, parse_instance_key
from ycbvideo.formats.frame import Frame
from ycbvideo.geometry import inverse, project, rotation_angle
from ycbvideo.render.renderer import Look
from ycbvideo.vis.overlay import STYLES, annotation_overlay, class_color

from .poses import NudgeMode, ViewCamera, model_view_cameras, nudge_pose

if TYPE_CHECKING:
    from ycbvideo.models.model_set import ModelSet
    from ycbvideo.models.sdf import SdfGrid
    from ycbvideo.render import Renderer, RenderResult

ClickTarget = Literal["frame", "model"]

#: how the model views are shaded: the renderer's lights on a dark grey background
VIEW_LOOK = Look(background=(0.15, 0.15, 0.15))


class NotReadyError(BadInputError):
    """A request that is well formed but cannot be done in the session's present state (e.g. nudging an
    object that has no pose yet)."""


@dataclass(frozen=True)
class ToolConfig:
    """Settings of a pose-tool session.

    Attributes:
        view_size: width = height (pixels) of the rendered model views.
        depth_window: a frame click takes the median valid depth in a (2 depth_window + 1)^2 window.
        fine_translation, coarse_translation: key steps, metres.
        fine_rotation_deg, coarse_rotation_deg: key steps, degrees.
        max_translation, max_rotation_deg: largest accepted single nudge (guards against typos).
        sdf_cache: folder for cached SDF grids (None: computed in memory only).
        sdf_voxel_size: SDF grid spacing, metres.
        refine: settings of the SDF refinement (annotate.refine).
        refine_seed: seed of the refinement's RANSAC support-plane fit.
        overlay_style: default overlay ("edges" or "silhouette").
        capture: the one-click capture (annotate.capture), the pipeline's own settings by default. On
            three 320 x 240 simulated frames (proxies of 8 YCB objects: boxes, bottle, cans, bowl, mug) a
            click at each object's visible centre came within 1.1 mm ADD-S of the truth every time, in
            3.9-8.3 s per click on a shared 2-core machine. A coarser search (700 rotations) took 1.3-2.6 s
            but turned a box 12.8 mm off, so the tool keeps the pipeline's.
        support: the support checks a captured pose must pass (annotate.support).
    """

    view_size: int = 240
    depth_window: int = 2
    fine_translation: float = 0.001
    coarse_translation: float = 0.01
    fine_rotation_deg: float = 1.0
    coarse_rotation_deg: float = 10.0
    max_translation: float = 0.5
    max_rotation_deg: float = 180.0
    sdf_cache: Path | None = None
    sdf_voxel_size: float = 0.002
    refine: RefineConfig = RefineConfig()
    refine_seed: int = 0
    overlay_style: str = "edges"
    capture: CaptureConfig = field(default_factory=CaptureConfig)
    support: SupportConfig = SupportConfig()



@dataclass
class Click:
    """One clicked point.

    Attributes:
        target: "frame" (``point`` in the camera frame, from the depth) or "model" (``point`` in the
            model frame, from a view's vertex map).
        point: (3,) metres.
        uv: (u, v) clicked pixel in the frame or in the view; None for points read from init.json
            without pixels.
        view: index of the model view clicked (model clicks), else None.
    """

    target: ClickTarget
    point: np.ndarray
    uv: tuple[float, float] | None = None
    view: int | None = None

    def to_json(self) -> dict[str, Any]:
        return {"target": self.target, "point_m": [float(x) for x in self.point],
                "uv": None if self.uv is None else [float(self.uv[0]), float(self.uv[1])], "view": self.view}


@dataclass
class ObjectState:
    """One object being annotated: pose (None until placed or fitted), clicks, last fit and refinement."""

    name: str
    T_cam_from_obj: np.ndarray | None = None
    clicks: list[Click] = field(default_factory=list)
    fit_rms: float | None = None
    fit_error: str | None = None
    refined: dict[str, Any] | None = None
    proposal: dict[str, Any] | None = None
    before_proposal: np.ndarray | None = None
    captured: dict[str, Any] | None = None

    def settle(self) -> None:
        """The pose is the person's now (accepted, adjusted or replaced): a proposal is no longer open."""
        self.proposal = self.before_proposal = None

    def points(self, target: ClickTarget) -> list[Click]:
        return [c for c in self.clicks if c.target == target]

    def pairs(self) -> tuple[list[Click], list[Click]]:
        """(frame clicks, model clicks) of the complete pairs, in click order."""
        f, m = self.points("frame"), self.points("model")
        n = min(len(f), len(m))
        return f[:n], m[:n]


def _png(rgb: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb)).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


class ToolSession:
    """A pose-tool session over one frame (see module doc).

    Args:
        frame: the frame shown (its depth lifts frame clicks to 3D and feeds the refinement).
        models: the object models; ``names`` must all be in it.
        renderer: a Renderer holding (at least) those models; the session closes it in ``close()``.
        names: the objects to annotate, in display order.
        init_path: where ``save`` writes init.json.
        config: settings.
        init: poses and clicks to start from (e.g. a previous init.json), or None.
    """

    def __init__(self, frame: Frame, models: "ModelSet", renderer: "Renderer", names: Sequence[str],
                 init_path: str | Path, *, config: ToolConfig = ToolConfig(), init: InitPoses | None = None) -> None:
        if not names:
            raise BadInputError("objects", "no objects to annotate")
        if len(set(names)) != len(names):
            raise BadInputError("objects", f"an object is named twice: {', '.join(names)}")
        for n in names:
            models.objects.info(instance_model_name(n))  # UnknownObjectError for a name outside the models' object set
            models[instance_model_name(n)]  # MissingFileError for an object without a model
        if frame.depth is None:
            raise BadInputError(f"frame {frame.key}", "has no depth image: clicks and the refinement need one")
        if config.overlay_style not in STYLES:
            raise BadInputError("overlay_style", f"expected one of {', '.join(STYLES)}, got {config.overlay_style!r}")
        self.frame = frame
        self.models = models
        self.renderer = renderer
        self.config = config
        self.init_path = Path(init_path)
        self.objects: dict[str, ObjectState] = {n: ObjectState(n) for n in names}
        self.version = 0  # bumped on every change; the page reloads the overlay when it changes
        self.saved_version: int | None = None
        self._centres = {n: models[instance_model_name(n)].mesh.bounds.mean(axis=0) for n in names}
        self._extents = {n: np.asarray(models[instance_model_name(n)].mesh.extents, dtype=np.float64) for n in names}
        self._views: dict[str, list[ViewCamera]] = {
            n: model_view_cameras(*models[instance_model_name(n)].mesh.bounds, config.view_size) for n in names}
        self._view_renders: dict[tuple[str, int], "RenderResult"] = {}
        self._grids: dict[str, "SdfGrid"] = {}
        self._observed: Observed | None = None
        if init is not None:
            self._load_init(init)

    @classmethod
    def open(cls, frame: Frame, models: "ModelSet", names: Sequence[str], init_path: str | Path,
             config: ToolConfig = ToolConfig(), init: InitPoses | None = None) -> "ToolSession":
        """A session with its own Renderer of the ``names`` models; create it in the thread that will
        call the session (the OpenGL context belongs to it)."""
        from ycbvideo.models.model_set import ModelSet
        from ycbvideo.render import Renderer

        subset = ModelSet([models[m] for m in dict.fromkeys(instance_model_name(n) for n in names)], models.root, models.objects)
        renderer = Renderer(subset, width=frame.width, height=frame.height)
        try:
            return cls(frame, subset, renderer, names, init_path, config=config, init=init)
        except BaseException:
            renderer.close()
            raise

    def close(self) -> None:
        """Free the renderer."""
        self.renderer.close()

    # ------------------------------------------------------------------ look-ups

    def object(self, name: Any) -> ObjectState:
        """The object ``name``; BadInputError naming the known ones otherwise."""
        if not isinstance(name, str) or name not in self.objects:
            raise BadInputError("object", f"{name!r} is not an object of this session ({', '.join(self.objects)})")
        return self.objects[name]

    def _posed(self, name: str) -> ObjectState:
        o = self.object(name)
        if o.T_cam_from_obj is None:
            raise NotReadyError("object", f"{name} has no pose yet: click 3 or more point pairs, or place it")
        return o

    def view_cameras(self, name: str) -> list[ViewCamera]:
        """The cameras of ``name``'s model views."""
        return self._views[self.object(name).name]

    def _changed(self) -> None:
        self.version += 1

    # ------------------------------------------------------------------ state

    def state(self) -> dict[str, Any]:
        """Everything the page shows, as plain JSON types."""
        objs = []
        for o in self.objects.values():
            f, m = o.pairs()
            objs.append({
                "name": o.name,
                "class_id": self.models.objects.id_of(instance_model_name(o.name)),
                "color": list(class_color(self.models.objects.id_of(instance_model_name(o.name)))),
                "pose": None if o.T_cam_from_obj is None else o.T_cam_from_obj.tolist(),
                "clicks": [c.to_json() for c in o.clicks],
                "pairs": len(f),
                "fit_rms_m": o.fit_rms,
                "fit_error": o.fit_error,
                "refined": o.refined,
                "proposal": o.proposal,
                "captured": o.captured,
                "views": len(self._views[o.name]),
            })
        c = self.config
        return {
            "frame": {"id": self.frame.key, "width": self.frame.width, "height": self.frame.height},
            "objects": objs,
            "view_size": c.view_size,
            "steps": {"fine_translation_m": c.fine_translation, "coarse_translation_m": c.coarse_translation,
                      "fine_rotation_deg": c.fine_rotation_deg, "coarse_rotation_deg": c.coarse_rotation_deg},
            "overlay_style": c.overlay_style,
            "init_path": str(self.init_path),
            "version": self.version,
            "saved": self.saved_version == self.version,
        }

    # ------------------------------------------------------------------ clicks and fits

    def click(self, name: str, target: ClickTarget, u: float, v: float, view: int | None = None) -> Click:
        """Add a clicked point: on the frame (its 3D point from the median depth around the pixel) or on
        model view ``view`` (the model point from the view's vertex map). Refits the pose when this
        completes a third or later pair. BadInputError for a pixel outside the image, without depth, or
        on the background of a view."""
        o = self.object(name)
        u, v = _number("u", u), _number("v", v)
        if target == "frame":
            point = points_at_pixels(self.frame.depth, self.frame.K, np.array([[u, v]]), self.config.depth_window)[0]
            click = Click("frame", point, (u, v))
        elif target == "model":
            view = self._view_index(name, view)
            res = self._view_render(name, view)
            size = self.config.view_size
            iu, iv = int(round(u)), int(round(v))
            if not (0 <= iu < size and 0 <= iv < size):
                raise BadInputError("uv", f"pixel ({u:g}, {v:g}) is outside the {size}x{size} view")
            if res.instance[iv, iu] == 0:
                raise BadInputError("uv", f"pixel ({u:g}, {v:g}) of view {view} shows no model surface")
            click = Click("model", res.vertmap[iv, iu].astype(np.float64), (u, v), view)
        else:
            raise BadInputError("target", f"expected 'frame' or 'model', got {target!r}")
        o.clicks.append(click)
        self._refit(o)
        self._changed()
        return click

    def undo(self, name: str) -> None:
        """Remove the object's last click (and refit)."""
        o = self.object(name)
        if not o.clicks:
            raise NotReadyError("object", f"{name} has no clicks to undo")
        o.clicks.pop()
        self._refit(o)
        self._changed()

    def clear(self, name: str) -> None:
        """Remove all of the object's clicks (its pose stays)."""
        o = self.object(name)
        o.clicks.clear()
        o.fit_rms = o.fit_error = None
        self._changed()

    def _refit(self, o: ObjectState) -> None:
        """Rigid fit of the complete pairs (3 or more); a degenerate set keeps the pose and says why."""
        f, m = o.pairs()
        o.fit_error = None
        o.fit_rms = None
        if len(f) < 3:
            return
        try:
            T, rms = pose_from_correspondences(np.stack([c.point for c in m]), np.stack([c.point for c in f]))
        except BadInputError as e:
            o.fit_error = e.problem
            return
        o.T_cam_from_obj, o.fit_rms, o.refined = T, rms, None
        o.settle()

    def place(self, name: str, u: float, v: float) -> np.ndarray:
        """Put the object's box centre behind the frame point at pixel (u, v) (the clicked surface moved
        back along the viewing ray by half the model's smallest extent), unrotated (model axes along
        the camera axes); for a coarse start to nudge from."""
        o = self.object(name)
        u, v = _number("u", u), _number("v", v)
        p = points_at_pixels(self.frame.depth, self.frame.K, np.array([[u, v]]), self.config.depth_window)[0]
        centre = p + p / np.linalg.norm(p) * float(self._extents[name].min()) / 2
        T = np.eye(4)
        T[:3, 3] = centre - self._centres[name]
        o.T_cam_from_obj, o.refined = T, None
        o.settle()
        self._changed()
        return T

    # ------------------------------------------------------------------ nudges and refinement

    def nudge(self, name: str, mode: NudgeMode, axis: str, step: float) -> np.ndarray:
        """Move the object by one step along (``mode`` "translate", ``step`` metres) or about
        ("rotate", ``step`` degrees) a camera axis; rotations turn about the model's box centre."""
        o = self._posed(name)
        step = _number("step", step)
        if mode == "translate":
            if abs(step) > self.config.max_translation:
                raise BadInputError("step", f"{step:g} m is larger than the largest nudge, {self.config.max_translation:g} m")
            amount = step
        elif mode == "rotate":
            if abs(step) > self.config.max_rotation_deg:
                raise BadInputError("step", f"{step:g} degrees is larger than the largest nudge, {self.config.max_rotation_deg:g}")
            amount = np.deg2rad(step)
        else:
            raise BadInputError("mode", f"expected 'translate' or 'rotate', got {mode!r}")
        o.T_cam_from_obj = nudge_pose(o.T_cam_from_obj, mode, axis, amount, self._centres[name])
        o.refined = None
        o.settle()  # adjusting a proposed pose accepts it
        self._changed()
        return o.T_cam_from_obj

    def grid(self, name: str) -> "SdfGrid":
        """The object's SDF grid (computed, or read from the cache, on first use)."""
        from ycbvideo.models.sdf import model_sdf

        if name not in self._grids:
            self._grids[name] = model_sdf(self.models[instance_model_name(name)], self.config.sdf_cache, self.config.sdf_voxel_size)
        return self._grids[name]

    def refine(self, names: Sequence[str] | None = None) -> dict[str, dict[str, Any]]:
        """SDF refinement (annotate.refine.refine_frame) of ``names`` (default: every object with a pose)
        together, on this frame's depth; returns per object the claimed points, RMS distance (m), and
        how far the pose moved (m, degrees)."""
        if names is None:
            names = [n for n, o in self.objects.items() if o.T_cam_from_obj is not None]
            if not names:
                raise NotReadyError("objects", "no object has a pose yet")
        poses = {n: self._posed(n).T_cam_from_obj for n in names}
        results = refine_frame(self.frame.depth, self.frame.K, {n: self.grid(n) for n in names}, poses,
                               self.config.refine, rng=np.random.default_rng(self.config.refine_seed))
        out = {}
        for n, r in results.items():
            delta = r.T_cam_from_obj @ inverse(poses[n])
            c = self._centres[n]
            moved = float(np.linalg.norm(r.T_cam_from_obj[:3, :3] @ c + r.T_cam_from_obj[:3, 3]
                                         - poses[n][:3, :3] @ c - poses[n][:3, 3]))
            summary = {"inliers": int(r.inliers), "rms_m": float(r.rms), "iterations": int(r.iterations),
                       "centre_moved_m": moved, "rotated_deg": float(np.rad2deg(rotation_angle(delta[:3, :3])))}
            o = self.objects[n]
            o.T_cam_from_obj, o.refined = r.T_cam_from_obj, summary
            o.settle()
            out[n] = summary
        self._changed()
        return out

    # ------------------------------------------------------------------ one click: the global search

    def observed(self) -> Observed:
        """The frame as the support checks see it: depth, the support plane (RANSAC as the annotation
        pipeline fits it, seed 0; None where no plane fits) and colour; fitted on first use."""
        from annotate.refine import frame_plane

        if self._observed is None:
            f = self.frame
            try:
                plane = frame_plane(f.depth, f.K, self.config.refine)
            except BadInputError:  # too few points for a plane: the search goes without it
                plane = None
            self._observed = Observed(f.depth, plane, f.rgb)
        return self._observed

    def capture(self, name: str, u: float, v: float) -> dict[str, Any]:
        """Capture object ``name`` from one click at frame pixel (u, v) on its visible surface (the
        objects already posed own their pixels). Where the search finds a supported pose, it becomes the
        object's pose as a proposal (the earlier pose is kept for :meth:`reject`); otherwise nothing
        changes. Returns the summary (:func:`capture_summary`). BadInputError for a pixel outside the
        image or without depth near it."""
        from annotate.capture import capture

        o = self.object(name)
        u, v = _number("u", u), _number("v", v)
        f = self.frame
        others = tuple((instance_model_name(n), p.T_cam_from_obj) for n, p in self.objects.items()
                       if n != name and p.T_cam_from_obj is not None)
        scene = CaptureScene(self.observed(), f.camera, self.renderer, others)
        model = self.models[instance_model_name(name)]
        found = capture(scene, instance_model_name(name), self.grid(name), model.diameter, click=(u, v),
                        symmetry=model.info.symmetry, support=self.config.support, cfg=self.config.capture)
        summary = capture_summary(name, (u, v), found, [n for n in self.objects if n != name and
                                                        self.objects[n].T_cam_from_obj is not None])
        if found.best is not None:
            before = o.before_proposal if o.proposal is not None else o.T_cam_from_obj
            o.T_cam_from_obj, o.refined = found.best.T_cam_from_obj.copy(), None
            o.proposal, o.before_proposal = summary, None if before is None else before.copy()
            self._changed()
        return summary

    def accept(self, name: str) -> None:
        """Keep the proposed pose of ``name`` (NotReadyError where there is none)."""
        self._decide(name, keep=True)

    def reject(self, name: str) -> None:
        """Drop the proposed pose of ``name``: its pose before the capture (or none) comes back."""
        self._decide(name, keep=False)

    def _decide(self, name: str, keep: bool) -> None:
        o = self.object(name)
        if o.proposal is None:
            raise NotReadyError("object", f"{name} has no proposed pose to {'accept' if keep else 'reject'}: "
                                          "click on it with 'finds the pose' chosen")
        if keep:
            o.captured = o.proposal
        else:
            o.T_cam_from_obj = o.before_proposal
        o.settle()
        self._changed()

    # ------------------------------------------------------------------ init.json

    def init_poses(self) -> InitPoses:
        """The session as init.json records: every object's pose, and its clicked pairs where three or
        more of them were fitted without error. NotReadyError names the objects without a pose."""
        missing = [n for n, o in self.objects.items() if o.T_cam_from_obj is None]
        if missing:
            raise NotReadyError("objects", f"no pose yet for {', '.join(missing)}: every object needs one before saving")
        open_ = [n for n, o in self.objects.items() if o.proposal is not None]
        if open_:
            raise NotReadyError("objects", f"proposed poses not yet accepted for {', '.join(open_)}: accept "
                                           "(Enter), adjust or reject each before saving")
        out = []
        for o in self.objects.values():
            f, m = o.pairs()
            corr = None
            if len(f) >= 3 and o.fit_error is None:
                model = np.stack([c.point for c in m])
                if all(c.uv is not None for c in f):
                    corr = Correspondences(model, frame_pixels=np.array([c.uv for c in f], dtype=np.float64))
                else:
                    corr = Correspondences(model, frame_points=np.stack([c.point for c in f]))
            model, instance = parse_instance_key(o.name)
            out.append(InitObject(model, o.T_cam_from_obj.copy(), corr, instance))
        return InitPoses(out, self.frame.key)

    def save(self) -> Path:
        """Write init.json to ``init_path`` (atomically); returns the path."""
        path = write_init_json(self.init_path, self.init_poses())
        self.saved_version = self.version
        return path

    def _load_init(self, init: InitPoses) -> None:
        for i, io_ in enumerate(init.objects):
            o = self.object(io_.key)
            c = io_.correspondences
            if c is not None:
                if c.frame_pixels is not None:
                    pts = points_at_pixels(self.frame.depth, self.frame.K, c.frame_pixels, self.config.depth_window)
                    uvs: list[tuple[float, float] | None] = [(float(a), float(b)) for a, b in c.frame_pixels]
                else:
                    pts = np.asarray(c.frame_points, dtype=np.float64)
                    uvs = [(float(a), float(b)) for a, b in project(self.frame.K, pts)]
                for p, uv, q in zip(pts, uvs, c.model_points):
                    o.clicks.append(Click("frame", np.asarray(p, dtype=np.float64), uv))
                    o.clicks.append(Click("model", np.asarray(q, dtype=np.float64)))
                self._refit(o)
            if io_.T_cam_from_obj is not None:
                o.T_cam_from_obj = np.asarray(io_.T_cam_from_obj, dtype=np.float64)
            elif o.T_cam_from_obj is None:
                raise BadInputError(f"init objects[{i}] ({o.name})", f"no pose, and its correspondences give none: {o.fit_error}")
        self._changed()

    # ------------------------------------------------------------------ images

    def overlay(self, style: str | None = None) -> np.ndarray:
        """H x W x 3 uint8: the frame with every posed object's model drawn over it ("edges",
        "silhouette", or "none" for the bare frame)."""
        style = self.config.overlay_style if style is None else style
        if style not in (*STYLES, "none"):
            raise BadInputError("style", f"expected one of {', '.join(STYLES)}, none; got {style!r}")
        placed = [(instance_model_name(n), o.T_cam_from_obj) for n, o in self.objects.items() if o.T_cam_from_obj is not None]
        if style == "none" or not placed:
            return self.frame.rgb.copy()
        res = self.renderer.render(self.frame.camera, placed, visible_masks=True)
        return annotation_overlay(self.frame.rgb, res.visible_masks, res.class_ids, style)  # type: ignore[arg-type]

    def overlay_png(self, style: str | None = None) -> bytes:
        return _png(self.overlay(style))

    def _view_index(self, name: str, view: Any) -> int:
        n = len(self._views[self.object(name).name])
        if isinstance(view, bool) or not isinstance(view, (int, np.integer)) or not 0 <= int(view) < n:
            raise BadInputError("view", f"expected a view index 0..{n - 1}, got {view!r}")
        return int(view)

    def _view_render(self, name: str, view: int) -> "RenderResult":
        key = (name, view)
        if key not in self._view_renders:
            cam = self._views[name][view]
            self._view_renders[key] = self.renderer.render(
                cam.camera, [(instance_model_name(name), cam.T_cam_from_obj)], vertmap=True, color=True,
                look=VIEW_LOOK, znear=cam.znear, zfar=cam.zfar)
        return self._view_renders[key]

    def model_view(self, name: str, view: Any) -> np.ndarray:
        """S x S x 3 uint8 shaded render of the model alone from view ``view``."""
        return self._view_render(name, self._view_index(name, view)).color

    def model_view_png(self, name: str, view: Any) -> bytes:
        return _png(self.model_view(name, view))


def capture_summary(name: str, click: tuple[float, float], found: CaptureResult, others: Sequence[str]) -> dict[str, Any]:
    """What the page shows of a capture: ``found``, ``message`` (one line), ``click`` (u, v), ``seconds``,
    ``hypotheses``, ``others`` (the objects that owned their pixels) and, for the best refined hypothesis
    (the supported one where found, else the highest search score), its ``score``, ``status`` and
    ``reasons`` and its support measures (agree_fraction, silhouette_iou, core_rms_m)."""
    pick = found.best or max(found.tried, key=lambda t: t.score, default=None)
    out: dict[str, Any] = {"found": found.best is not None, "click": [float(click[0]), float(click[1])],
                           "seconds": round(found.seconds, 3), "hypotheses": int(found.hypotheses), "others": list(others)}
    where = f"at pixel ({click[0]:.0f}, {click[1]:.0f})"
    if pick is None:
        out["message"] = f"{name}: no pose found {where} ({found.hypotheses} hypotheses scored): nothing kept"
        return out
    sup = pick.support
    out.update({"score": round(pick.score, 4), "status": sup.status, "reasons": list(sup.reasons),
                "agree_fraction": round(sup.agree_fraction, 4), "silhouette_iou": round(sup.silhouette_iou, 4),
                "core_rms_m": None if np.isnan(sup.core_rms_m) else round(sup.core_rms_m, 5)})
    if found.best is not None:
        out["message"] = (f"{name}: pose proposed from the click {where} in {found.seconds:.1f} s (score {pick.score:.2f}, "
                          f"{sup.agree_fraction:.0%} of its visible depth agrees): accept, adjust or reject")
    else:
        why = "; ".join(sup.reasons) or sup.status
        out["message"] = (f"{name}: no supported pose found {where} ({len(found.tried)} refined hypotheses, the best "
                          f"{sup.status}: {why}): nothing kept; click elsewhere on it, or use point pairs")
    return out


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not np.isfinite(value):
        raise BadInputError(where, f"must be a finite number, got {value!r}")
    return float(value)
