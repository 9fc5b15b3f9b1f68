"""The pyrender side of the Renderer: one offscreen context, one scene, each model uploaded once.

Imports pyrender (and so OpenGL) at import time: import this module only after
``gl_platform.ensure_gl_platform()`` has fixed the platform.

How models stay uploaded: pyrender frees a mesh's GPU buffers as soon as no node of the scene refers to
it. So every model keeps one anchor node in the scene for the renderer's lifetime; a model absent from a
frame is hidden (``mesh.is_visible = False``), and nodes for further instances of a class are added and
removed as frames need them (nodes cost nothing on the GPU).

The same context serves the one-pass pipeline (``_gl_onepass.OnePass``, shading "phong"): it keeps its own
vertex arrays and textures of the same pyrender meshes. Each pipeline uploads its copy of the models on
first use (``upload``), so a renderer that only shades one way holds one copy.
"""

from __future__ import annotations

from collections import Counter
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np
import pyrender

from ycbvideo.render._gl_onepass import OnePass, OnePassOutput
from ycbvideo.render.lights import Light, PhongLights, ambient_rgb, light_pose

if TYPE_CHECKING:
    import trimesh


class ProjectionCamera(pyrender.Camera):
    """A pyrender camera with a given 4x4 OpenGL projection matrix (see gl_camera.opengl_camera)."""

    def __init__(self, P: np.ndarray, znear: float, zfar: float) -> None:
        super().__init__(znear=znear, zfar=zfar)
        self.P = P

    def get_projection_matrix(self, width: int | None = None, height: int | None = None) -> np.ndarray:
        return self.P


def pyrender_mesh(mesh: "trimesh.Trimesh") -> pyrender.Mesh:
    """A pyrender mesh of a trimesh, with its texture or colours, shaded as a matte dielectric.

    trimesh turns an .obj material into a fully metallic PBR material (dark without an environment
    map) and scales textures by the .mtl's default 0.4 grey; scanned objects look right with
    metallic 0, roughness 0.8 and the texture taken as it is.
    """
    out = pyrender.Mesh.from_trimesh(mesh)
    for primitive in out.primitives:
        material = primitive.material
        if isinstance(material, pyrender.MetallicRoughnessMaterial):
            material.metallicFactor = 0.0
            material.roughnessFactor = 0.8
            if material.baseColorTexture is not None:
                material.baseColorFactor = np.ones(4)
    return out


class GLScene:
    """Offscreen context + scene with one pyrender mesh per model (name -> trimesh, model frame, metres).

    The scene's world frame is the OpenCV camera frame: nodes are posed at ``T_cam_from_obj``.
    """

    def __init__(self, meshes: Mapping[str, "trimesh.Trimesh"], width: int, height: int, cull_back_faces: bool) -> None:
        self._offscreen = pyrender.OffscreenRenderer(width, height)
        self._geometry_flags = pyrender.RenderFlags.SEG
        self._color_flags = pyrender.RenderFlags.NONE
        if not cull_back_faces:
            self._geometry_flags |= pyrender.RenderFlags.SKIP_CULL_FACES
            self._color_flags |= pyrender.RenderFlags.SKIP_CULL_FACES
        self._scene = pyrender.Scene(bg_color=(0.0, 0.0, 0.0, 0.0), ambient_light=(0.0, 0.0, 0.0))
        self._camera = ProjectionCamera(np.eye(4), 0.05, 10.0)
        self._camera_node = self._scene.add(self._camera, pose=np.eye(4))
        self._meshes = {name: pyrender_mesh(m) for name, m in meshes.items()}
        self._pools: dict[str, list[pyrender.Node]] = {}
        self._in_scene: dict[str, int] = {}  # how many of each pool's nodes are in the scene (>= 1)
        for name, mesh in self._meshes.items():
            node = pyrender.Node(mesh=mesh, matrix=np.eye(4))
            self._scene.add_node(node)
            self._pools[name] = [node]
            self._in_scene[name] = 1
            mesh.is_visible = False
        self._light_nodes: list[pyrender.Node] = []
        self._cull_back_faces = cull_back_faces
        self._onepass = OnePass(self._meshes)

    def upload(self, pipeline: str) -> None:
        """Upload every mesh and texture now for ``pipeline`` ("pyrender" or "onepass"); otherwise each
        pipeline uploads on its first render."""
        if pipeline == "pyrender":  # pyrender uploads what the scene holds on its first render
            self._offscreen.render(self._scene, self._geometry_flags, {})
        else:
            self._offscreen._platform.make_current()
            self._onepass.upload()

    def render_onepass(self, clip_from_cam: np.ndarray, draws: Sequence[tuple[str, np.ndarray, int]], width: int,
                       height: int, *, color: bool, depth: bool, vertmap: bool, lights: PhongLights | None = None,
                       background: tuple[float, float, float] = (0.0, 0.0, 0.0), shaded: int | None = None,
                       ) -> OnePassOutput:
        """Every asked-for output of ``draws`` ((model name, T_cam_from_obj, instance id)) from one draw, the
        first ``shaded`` of them shaded (None: all); see ``OnePass.render``."""
        self._offscreen._platform.make_current()
        return self._onepass.render(clip_from_cam, draws, width, height, color=color, depth=depth, vertmap=vertmap,
                                    lights=lights, background=background, cull_back_faces=self._cull_back_faces,
                                    shaded=shaded)

    def set_camera(self, P: np.ndarray, T_world_from_gl: np.ndarray, znear: float, zfar: float, width: int, height: int) -> None:
        """Projection, camera pose, clipping planes and viewport of the next renders."""
        self._camera.P = P
        self._camera.znear = znear  # first: pyrender checks zfar > znear when zfar is set
        self._camera.zfar = zfar
        self._scene.set_pose(self._camera_node, T_world_from_gl)
        self._offscreen.viewport_width = width
        self._offscreen.viewport_height = height

    def place(self, objects: Sequence[tuple[str, np.ndarray]]) -> list[pyrender.Node]:
        """Pose one node per (model name, T_cam_from_obj); returns the nodes in the same order."""
        counts = Counter(name for name, _ in objects)
        for name, pool in self._pools.items():
            want = max(counts.get(name, 0), 1)
            while len(pool) < want:
                pool.append(pyrender.Node(mesh=self._meshes[name], matrix=np.eye(4)))
            for node in pool[self._in_scene[name]:want]:
                self._scene.add_node(node)
            for node in pool[want:self._in_scene[name]]:
                self._scene.remove_node(node)
            self._in_scene[name] = want
            self._meshes[name].is_visible = name in counts
        used: Counter[str] = Counter()
        nodes = []
        for name, T in objects:
            node = self._pools[name][used[name]]
            used[name] += 1
            self._scene.set_pose(node, T)
            nodes.append(node)
        return nodes

    def render_geometry(self, node_colors: Mapping[pyrender.Node, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """One flat pass drawing only ``node_colors``' nodes, each in its uint8 RGB colour.

        Returns (H x W x 3 uint8 colours, black = empty; H x W float32 depth in metres, 0 = empty).
        Uses pyrender's SEG mode, which turns multisampling off: every pixel is sampled at its centre,
        so colours are exact codes and the depth is the surface's depth at the pixel centre (the
        multisampled colour and DEPTH_ONLY passes read depth at a sub-pixel sample position instead).
        """
        rgb, depth = self._offscreen.render(self._scene, self._geometry_flags, dict(node_colors))
        return np.ascontiguousarray(rgb[..., :3]), np.ascontiguousarray(depth, dtype=np.float32)

    def render_color(self, lights: Sequence[Light], background: tuple[float, float, float]) -> np.ndarray:
        """H x W x 3 uint8 shaded, textured, anti-aliased colour image of the placed objects."""
        for node in self._light_nodes:
            self._scene.remove_node(node)
        self._light_nodes = []
        for light in lights:
            color = np.asarray(light.color, dtype=np.float64)
            if light.kind == "directional":
                pl = pyrender.DirectionalLight(color=color, intensity=light.intensity)
            elif light.kind == "point":
                pl = pyrender.PointLight(color=color, intensity=light.intensity)
            else:
                continue  # ambient: a scene property
            self._light_nodes.append(self._scene.add(pl, pose=light_pose(light)))
        self._scene.ambient_light = ambient_rgb(lights)
        self._scene.bg_color = np.array([*background, 1.0])
        rgb, _ = self._offscreen.render(self._scene, self._color_flags)
        return np.ascontiguousarray(rgb[..., :3])

    def delete(self) -> None:
        """Free the OpenGL context and everything uploaded to it."""
        if self._offscreen is not None:
            self._offscreen._platform.make_current()
            self._onepass.delete()  # while its context lives
            self._offscreen.delete()
            self._offscreen = None
