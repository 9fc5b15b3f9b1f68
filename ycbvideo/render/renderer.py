"""The headless renderer: colour, metric depth, labels, visible and full masks, vertex maps.

Conventions: OpenCV camera (x right, y down, z forward), pixel centres at integer coordinates, metres,
poses ``T_cam_from_obj`` (4x4), class ids 1-based (0 = background).
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Iterable, Iterator, Literal, Mapping, Sequence

import numpy as np

from ycbvideo.errors import BadInputError, ResourceError
from ycbvideo.geometry import nearest_rotation
from ycbvideo.geometry.camera import Camera
from ycbvideo.models.classes import default_objects
from ycbvideo.models.objects import ObjectSet
from ycbvideo.render.gl_camera import opengl_camera
from ycbvideo.render.lights import Light, PhongLights, default_lights
from ycbvideo.render.maps import decode_instances, instance_colors, label_from_instances, masks_from_instances, vertmap_from_depth
from ycbvideo.validate import check_array

if TYPE_CHECKING:
    import trimesh

    from ycbvideo.models.model_set import ModelSet

DEFAULT_ZNEAR = 0.1
DEFAULT_ZFAR = 10.0

Shading = Literal["pbr", "phong"]
SHADINGS: tuple[str, ...] = ("pbr", "phong")


@dataclass
class RenderResult:
    """What one ``Renderer.render`` call produced; fields not asked for are None.

    N is the number of objects passed, in the caller's order; H x W the image size.

    Attributes:
        class_ids: (N,) int64 1-based class id of each object.
        instance: H x W int32, i + 1 where object i is the nearest surface, 0 where empty (present
            whenever any of depth, label, masks or vertmap was asked for, and always with "phong").
        depth: H x W float32 metric depth (m) along the optical axis, 0 where empty.
        label: H x W uint8 class id of the nearest surface, 0 where empty.
        visible_masks: N x H x W bool, where each object is the nearest surface.
        full_masks: N x H x W bool, each object's silhouette as if alone (unoccluded).
        vertmap: H x W x 3 float32 object-frame coordinates (m) of the surface seen at each pixel, in the
            frame of the object ``instance`` names (like YCB-Video meta ``vertmap``); 0 where empty.
        color: H x W x 3 uint8 RGB shaded render.
        scenery_mask: H x W bool, where a scenery mesh (support plane, distractor) is the nearest surface;
            present with the geometric outputs. Scenery counts as background in instance, label, masks
            and vertmap, but occludes objects and appears in depth and colour (drawn unlit, in the background
            colour, with ``Look.shade_scenery=False``).
    """

    class_ids: np.ndarray
    instance: np.ndarray | None = None
    depth: np.ndarray | None = None
    label: np.ndarray | None = None
    visible_masks: np.ndarray | None = None
    full_masks: np.ndarray | None = None
    vertmap: np.ndarray | None = None
    color: np.ndarray | None = None
    scenery_mask: np.ndarray | None = None

    def visible_fraction(self) -> np.ndarray:
        """(N,) float64 visible pixels / unoccluded pixels per object (0 where the object is not in view);
        needs ``visible_masks`` and ``full_masks``."""
        if self.visible_masks is None or self.full_masks is None:
            raise BadInputError("RenderResult", "visible_fraction needs visible_masks=True and full_masks=True")
        full = self.full_masks.sum(axis=(1, 2)).astype(np.float64)
        vis = self.visible_masks.sum(axis=(1, 2)).astype(np.float64)
        return np.divide(vis, full, out=np.zeros_like(vis), where=full > 0)


@dataclass(frozen=True)
class Look:
    """How a render is shaded: its pipeline, and the lights, background and highlights of its colour.

    The defaults are the renderer's own: its pipeline, ``default_lights()``, a black background, no
    highlight, no supersampling.

    Attributes:
        shading: "pbr" (two passes) or "phong" (one pass), see ``Renderer``; None: the renderer's ``shading``.
        lights: the lights of ``color`` (camera frame); None: ``default_lights()``.
        background: RGB in [0, 1] behind the objects in ``color``.
        specular, shininess: "phong" only: strength of the extra white Blinn-Phong lobe (0 = none, the look
            of "pbr") and its exponent.
        antialias: "phong" only: colour supersampled antialias x antialias times per pixel (an odd number;
            1 = off). The geometric outputs are the centre samples, i.e. exactly those of antialias = 1:
            labels are never blended.
        shade_scenery: "phong" only: False draws the scenery meshes unlit, in the ``background`` colour (their
            depth, scenery mask and occlusion as ever), for callers that paint over the scenery's pixels
            (synth composites its background image there): the shading of every pixel they cover is saved.
            Objects' pixels are the same either way where ``antialias`` is 1.
    """

    shading: Shading | None = None
    lights: Sequence[Light] | None = None
    background: tuple[float, float, float] = (0.0, 0.0, 0.0)
    specular: float = 0.0
    shininess: float = 32.0
    antialias: int = 1
    shade_scenery: bool = True

    def __post_init__(self) -> None:
        if self.shading is not None:
            _check_shading(self.shading)
        if int(self.antialias) != self.antialias or self.antialias < 1 or self.antialias % 2 == 0:
            raise BadInputError("antialias", f"must be an odd number >= 1, got {self.antialias}")
        if self.lights is not None:
            object.__setattr__(self, "lights", tuple(self.lights))

    def resolved_lights(self) -> tuple[Light, ...]:
        """The lights of the colour output: ``lights``, else ``default_lights()``."""
        return default_lights() if self.lights is None else tuple(self.lights)


@dataclass(frozen=True)
class _Outputs:
    """Which outputs one render produces (see RenderResult)."""

    depth: bool
    label: bool
    visible_masks: bool
    full_masks: bool
    vertmap: bool
    color: bool

    @property
    def geometry(self) -> bool:
        """Whether any geometric output (all but colour) is asked for."""
        return self.depth or self.label or self.visible_masks or self.full_masks or self.vertmap


def _poses(placed: list[tuple[str, np.ndarray]]) -> np.ndarray:
    """(N, 4, 4) float64 T_cam_from_obj of resolved (name, pose) pairs."""
    return np.stack([T for _, T in placed]) if placed else np.zeros((0, 4, 4))


def _as_meshes(models: "ModelSet | Mapping[str, trimesh.Trimesh]", objects: ObjectSet) -> dict[str, "trimesh.Trimesh"]:
    """name -> trimesh of a ModelSet (meshes loaded now) or of a mapping; names must be objects of ``objects``."""
    if isinstance(models, Mapping):
        items = list(models.items())
    else:
        items = [(m.name, m.mesh) for m in models]
    if not items:
        raise BadInputError("models", "no object models to render")
    out = {}
    for name, mesh in items:
        objects.info(name)  # UnknownObjectError for a name that is not in the object set
        if not hasattr(mesh, "vertices") or not hasattr(mesh, "faces") or len(mesh.faces) == 0:
            raise BadInputError(f"models[{name!r}]", "not a triangle mesh with faces")
        out[name] = mesh
    return out


def _check_shading(shading: str) -> None:
    if shading not in SHADINGS:
        raise BadInputError("shading", f"expected one of {', '.join(SHADINGS)}, got {shading!r}")


def _is_gl_error(e: BaseException) -> bool:
    """Whether ``e`` comes from PyOpenGL (OpenGL.error / OpenGL.raw.EGL...)."""
    return type(e).__module__.startswith("OpenGL")


@contextmanager
def _gl_errors_as_resource_errors() -> Iterator[None]:
    """Turn a PyOpenGL error inside the block into a ResourceError that says what usually causes it."""
    try:
        yield
    except Exception as e:
        if not _is_gl_error(e):
            raise
        first = str(e).strip().splitlines()[0] if str(e).strip() else ""
        raise ResourceError(
            f"OpenGL failed while rendering ({type(e).__name__}: {first}). A common cause: another Renderer "
            "of this process was closed, which terminates the EGL display they all share; keep one "
            "Renderer per process"
        ) from e


class Renderer:
    """Headless OpenGL renderer of object models at given poses, one per process.

    Construct it once with the models (a ModelSet, whose meshes are loaded now, or a dict class name ->
    trimesh in the model frame, metres); each mesh and texture is uploaded once, and every ``render``
    only moves nodes. The OpenGL platform is chosen on first construction (EGL, else OSMesa; a
    user-set ``PYOPENGL_PLATFORM`` is respected), see ``gl_platform.ensure_gl_platform``.

    Each ``render`` takes the camera whole (a ``Camera``: K and image size) and its shading options in one
    :class:`Look` record.

    Two pipelines, chosen per render by ``Look.shading``:

    - "pbr" (two passes, pyrender): geometric outputs (depth, label, masks, vertex map) from one flat,
      non-multisampled pass that samples every pixel at its centre; colour from a separate physically
      based, 4x multisampled pass, run only when asked for.
    - "phong" (one pass, ``_gl_onepass``): colour (pyrender's matte PBR look with the textures, not
      multisampled, plus an optional Blinn-Phong highlight), instance ids, depth and
      the vertex map from one draw into four render targets, every pixel sampled once at its centre, read
      back once. The geometric outputs agree with "pbr"'s (same pixel-centre sampling; depth and vertex
      map are interpolated exactly instead of read from the 24-bit depth buffer). Colour is not
      antialiased unless ``Look.antialias`` > 1 (supersampling; the geometric outputs keep the centre sample).

    In both, full masks add one geometric pass per object.

    Processes: a process that has created an EGL (or OSMesa) context must not fork workers: a forked
    child inherits a context it cannot use and hangs. Create renderers inside the workers, and start the
    workers with the "spawn" or "forkserver" method (``multiprocessing.get_context("spawn")``).
    Not thread-safe: use one renderer from one thread.

    Use as a context manager, or call ``close()``, to free the OpenGL context: only one offscreen
    context at a time is reliable per process.

    Args:
        models: the object models.
        znear, zfar: default clipping distances (m) along the optical axis. The depth buffer has 24 bits:
            its step at distance z is about z^2 / znear * 2^-23 (1.2e-6 m at 1 m and 8.6e-6 m at 2.7 m for
            znear = 0.1), so keep znear as large as the scenes allow and lower it per render for close-ups.
        width, height: initial viewport size; each render may use another size.
        cull_back_faces: skip back-facing triangles (faster; wrong for open or inconsistently wound
            meshes, which then show holes). Off by default.
        scenery: optional meshes that are not object classes (support planes, distractors), by a key that
            is not a class name; ``render(..., scenery=[(key, T_cam_from_mesh)])`` places them.
        shading: the default pipeline of ``render`` ("pbr" or "phong"); its copy of the models is uploaded
            now, the other pipeline's on its first use.
    """

    def __init__(
        self,
        models: "ModelSet | Mapping[str, trimesh.Trimesh]",
        znear: float = DEFAULT_ZNEAR,
        zfar: float = DEFAULT_ZFAR,
        width: int = 640,
        height: int = 480,
        cull_back_faces: bool = False,
        scenery: "Mapping[str, trimesh.Trimesh] | None" = None,
        shading: Shading = "pbr",
    ) -> None:
        from ycbvideo.render.gl_platform import PLATFORM_ENV, ensure_gl_platform

        _check_shading(shading)
        if not 0.0 < znear < zfar:
            raise BadInputError("znear/zfar", f"need 0 < znear < zfar, got znear={znear}, zfar={zfar}")
        #: the object set whose ids the labels hold: the ModelSet's, or YCB-Video for a mapping of meshes
        self.objects: ObjectSet = getattr(models, "objects", None) or default_objects()
        meshes = _as_meshes(models, self.objects)
        scenery = dict(scenery or {})
        for key, mesh in scenery.items():
            if key in meshes or not hasattr(mesh, "faces") or len(mesh.faces) == 0:
                raise BadInputError(f"scenery[{key!r}]", "must be a triangle mesh under a key that is not a model name")
        platform = ensure_gl_platform()
        try:
            from ycbvideo.render._gl_scene import GLScene

            gl_scene = GLScene({**meshes, **scenery}, int(width), int(height), cull_back_faces)
        except Exception as e:  # pyrender/PyOpenGL raise many types when a context cannot be made
            raise ResourceError(
                f"cannot create an offscreen OpenGL context with {PLATFORM_ENV}={platform} "
                f"({type(e).__name__}: {e}); try {PLATFORM_ENV}=osmesa or egl, and close other renderers "
                "of this process first"
            ) from e
        try:
            with _gl_errors_as_resource_errors():
                gl_scene.upload("onepass" if shading == "phong" else "pyrender")
        except BaseException:
            gl_scene.delete()
            raise
        self._gl: Any = gl_scene
        self.platform = platform
        self.znear = float(znear)
        self.zfar = float(zfar)
        self.names: tuple[str, ...] = tuple(meshes)
        self.scenery_keys: tuple[str, ...] = tuple(scenery)
        self.shading: Shading = shading

    # ------------------------------------------------------------------ lifecycle

    def close(self) -> None:
        """Free the OpenGL context (pyrender's OffscreenRenderer.delete()); the renderer is unusable after."""
        gl = getattr(self, "_gl", None)
        self._gl = None
        if gl is not None:
            try:
                gl.delete()
            except Exception as e:  # the display may already be gone (see _gl_error): nothing left to free
                if not _is_gl_error(e):
                    raise

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ rendering

    def render(
        self,
        camera: Camera,
        objects: Iterable[Any],
        *,
        depth: bool = False,
        label: bool = False,
        visible_masks: bool = False,
        full_masks: bool = False,
        vertmap: bool = False,
        color: bool = False,
        scenery: Iterable[tuple[str, np.ndarray]] = (),
        look: Look = Look(),
        znear: float | None = None,
        zfar: float | None = None,
    ) -> RenderResult:
        """Render objects seen by an OpenCV camera.

        Args:
            camera: the camera (its K and image size; ycbvideo.geometry.camera.Camera).
            objects: each a (class name or 1-based id, T_cam_from_obj 4x4) pair, or an object with
                ``.name`` and ``.T_cam_from_obj`` (a frame's ObjectAnnotation). A class may repeat. A
                rotation block within rounding of a rotation (max |R R^T - I| <= 0.05, as released data
                such as BOP's) is drawn as the nearest rotation (ycbvideo.geometry.nearest_rotation).
            depth, label, visible_masks, full_masks, vertmap, color: which outputs to produce (see
                RenderResult); at least one.
            scenery: (key, T_cam_from_mesh) pairs of scenery meshes given at construction.
            look: the pipeline and the colour's lights, background and highlights (see :class:`Look`).
            znear, zfar: clipping distances (m) for this render; the renderer's defaults where None.
        Returns:
            RenderResult.
        Raises:
            BadInputError naming the argument or ``objects[i]`` that is wrong; UnknownObjectError for an
            unknown class.
        """
        if self._gl is None:
            raise BadInputError("Renderer", "render() after close()")
        wanted = _Outputs(depth, label, visible_masks, full_masks, vertmap, color)
        shading = self._check_request(wanted, look)
        clip = (self.znear if znear is None else float(znear), self.zfar if zfar is None else float(zfar))
        opengl_camera(camera.K, camera.width, camera.height, *clip)  # checks the camera and the clip range first
        placed = self._resolve_objects(objects)
        extra = self._resolve_scenery(scenery)
        result = RenderResult(class_ids=np.array([self.objects.id_of(n) for n, _ in placed], dtype=np.int64))
        with _gl_errors_as_resource_errors():
            if shading == "phong":
                self._render_phong(result, camera, clip, placed, extra, wanted, look)
            else:
                self._render_pbr(result, camera, clip, placed, extra, wanted, look)
        return result

    def _check_request(self, wanted: "_Outputs", look: Look) -> Shading:
        """The pipeline of a render (``look.shading``, else the renderer's), after checking that some output
        is asked for and that supersampling goes with "phong"."""
        shading = self.shading if look.shading is None else look.shading
        if not (wanted.geometry or wanted.color):
            raise BadInputError("Renderer.render", "no output asked for (depth, label, masks, vertmap or color)")
        if look.antialias > 1 and shading != "phong":
            raise BadInputError("antialias", 'supersampling is for shading="phong" ("pbr" colour is multisampled already)')
        if not look.shade_scenery and shading != "phong":
            raise BadInputError("shade_scenery", 'unlit scenery is for shading="phong"')
        return shading

    def _render_pbr(self, result: RenderResult, camera: Camera, clip: tuple[float, float], placed: list, extra: list,
                    wanted: "_Outputs", look: Look) -> None:
        """The two-pass pipeline: the geometric outputs from one flat pass (full masks one more per object),
        colour from pyrender's multisampled PBR pass."""
        width, height = int(camera.width), int(camera.height)
        P, T_cv_from_gl = opengl_camera(camera.K, width, height, *clip)
        self._gl.set_camera(P, T_cv_from_gl, clip[0], clip[1], width, height)
        all_nodes = self._gl.place(placed + extra)
        nodes = all_nodes[: len(placed)]
        if wanted.geometry:
            codes = instance_colors(len(all_nodes))
            rgb, z = self._gl.render_geometry({node: codes[i] for i, node in enumerate(all_nodes)})
            inst = self._set_instance(result, decode_instances(rgb), len(placed), wanted)
            if wanted.depth:
                result.depth = z
            if wanted.vertmap:
                result.vertmap = vertmap_from_depth(z, inst, camera.K, _poses(placed))
            if wanted.full_masks:
                white = np.array([255, 255, 255], dtype=np.uint8)
                result.full_masks = np.zeros((len(nodes), height, width), dtype=bool)
                for i, node in enumerate(nodes):
                    alone, _ = self._gl.render_geometry({node: white})
                    result.full_masks[i] = alone[..., 0] > 0
        if wanted.color:
            result.color = self._gl.render_color(look.resolved_lights(), look.background)

    @staticmethod
    def _set_instance(result: RenderResult, inst: np.ndarray, n_objects: int, wanted: "_Outputs") -> np.ndarray:
        """Store the instance image (scenery ids > n_objects become 0 and ``scenery_mask``), the label and
        the visible masks derived from it; returns the instance image."""
        result.scenery_mask = inst > n_objects
        inst[result.scenery_mask] = 0
        result.instance = inst
        if wanted.label:
            result.label = label_from_instances(inst, result.class_ids)
        if wanted.visible_masks:
            result.visible_masks = masks_from_instances(inst, n_objects)
        return inst

    def _render_phong(self, result: RenderResult, camera: Camera, clip: tuple[float, float], placed: list, extra: list,
                      wanted: "_Outputs", look: Look) -> None:
        """The one-pass pipeline: every output but the full masks from one draw (see ``_gl_onepass``)."""
        s = int(look.antialias)
        width, height = int(camera.width), int(camera.height)
        # s x s samples per pixel: sample (i, j) of pixel (u, v) is pixel (s u + i, s v + j) of the camera of
        # the image scaled s times (Camera.scaled: s times the focal lengths, principal point s c + (s - 1) / 2),
        # so sample (s // 2, s // 2) is the pixel centre itself.
        P, T_cv_from_gl = opengl_camera(camera.scaled(s, s).K, s * width, s * height, *clip)
        clip_from_cam = P @ T_cv_from_gl  # T_cv_from_gl is its own inverse
        draws = [(name, T, i + 1) for i, (name, T) in enumerate(placed + extra)]
        lights = PhongLights.from_lights(look.resolved_lights(), look.specular, look.shininess) if wanted.color else None
        out = self._gl.render_onepass(clip_from_cam, draws, s * width, s * height, color=wanted.color,
                                      depth=wanted.depth, vertmap=wanted.vertmap, lights=lights, background=look.background,
                                      shaded=None if look.shade_scenery else len(placed))
        c = s // 2

        def centre(img: np.ndarray) -> np.ndarray:
            return img if s == 1 else np.ascontiguousarray(img[c::s, c::s])

        inst = self._set_instance(result, centre(out.instance), len(placed), wanted)
        if wanted.depth:
            result.depth = centre(out.depth)
        if wanted.vertmap:
            vm = centre(out.vertmap)
            vm[inst == 0] = 0.0  # scenery counts as background
            result.vertmap = vm
        if wanted.color:
            rgb = out.color
            if s > 1:
                rgb = rgb.reshape(height, s, width, s, 3).mean(axis=(1, 3), dtype=np.float32)
                rgb = (rgb + 0.5).astype(np.uint8)
            result.color = rgb
        if wanted.full_masks:
            result.full_masks = self._full_masks_onepass(camera, clip, placed)

    def _full_masks_onepass(self, camera: Camera, clip: tuple[float, float], placed: list) -> np.ndarray:
        """N x H x W bool: each placed object's silhouette alone, one "phong" instance pass per object."""
        width, height = int(camera.width), int(camera.height)
        P, T_cv_from_gl = opengl_camera(camera.K, width, height, *clip)
        masks = np.zeros((len(placed), height, width), dtype=bool)
        for i, (name, T) in enumerate(placed):
            alone = self._gl.render_onepass(P @ T_cv_from_gl, [(name, T, 1)], width, height, color=False, depth=False,
                                            vertmap=False)
            masks[i] = alone.instance > 0
        return masks

    def _resolve_scenery(self, scenery: Iterable[tuple[str, np.ndarray]]) -> list[tuple[str, np.ndarray]]:
        """[(scenery key, 4x4 float64 T_cam_from_mesh)], validated."""
        out = []
        for i, (key, T) in enumerate(scenery):
            if key not in self.scenery_keys:
                raise BadInputError(f"scenery[{i}]", f"unknown scenery key {key!r} (known: {', '.join(self.scenery_keys) or 'none'})")
            out.append((key, check_array(f"scenery[{i}] pose", T, (4, 4), "fiu", finite=True).astype(np.float64)))
        return out

    def _resolve_objects(self, objects: Iterable[Any]) -> list[tuple[str, np.ndarray]]:
        """[(class name, 4x4 float64 T_cam_from_obj)], validated, in the caller's order."""
        out = []
        for i, item in enumerate(objects):
            where = f"objects[{i}]"
            if hasattr(item, "T_cam_from_obj") and hasattr(item, "name"):
                cls, T = item.name, item.T_cam_from_obj
            else:
                try:
                    cls, T = item
                except (TypeError, ValueError):
                    raise BadInputError(where, "expected a (class, T_cam_from_obj) pair") from None
            name = self.objects.name_of(cls) if isinstance(cls, (int, np.integer)) else str(cls)
            self.objects.info(name)
            if name not in self.names:
                raise BadInputError(where, f"class {name} has no model in this renderer (models: {', '.join(self.names)})")
            T = check_array(f"{where} T_cam_from_obj", T, (4, 4), "fiu", finite=True).astype(np.float64)
            if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]):
                raise BadInputError(f"{where} T_cam_from_obj", "not a rigid pose (last row not 0 0 0 1)")
            out.append((name, T))
        # a released (rounded) rotation is drawn as its nearest rotation; more than rounding is refused. One
        # call for all (numpy's stacked SVD: the same matrices as one call each), each again to name a bad one.
        if out:
            try:
                nearest = nearest_rotation(np.stack([T[:3, :3] for _, T in out]), "objects T_cam_from_obj")[0]
            except BadInputError:
                for i, (_, T) in enumerate(out):
                    nearest_rotation(T[:3, :3], f"objects[{i}] T_cam_from_obj")
                raise
            for (_, T), R in zip(out, nearest):
                T[:3, :3] = R
        return out
