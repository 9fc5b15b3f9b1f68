"""The one-pass pipeline: colour, instance ids, depth and vertex map from one draw into four render targets.

Imports PyOpenGL at import time: import this module only after ``gl_platform.ensure_gl_platform()`` has
fixed the platform, and use it inside the OpenGL context of the Renderer's pyrender OffscreenRenderer
(OpenGL 3.3 core or later; pyrender asks EGL for 4.1 core, OSMesa for 3.3 core).

One framebuffer with four colour attachments, all written by one fragment shader run per pixel:

====  ============  ==========================================================================
0     RGBA8         shaded colour (textures, ambient + lights, see Shading), gamma 2.2
1     R32I          instance id (the id the caller gives each draw; 0 = nothing drawn)
2     R32F          depth (m) along the OpenCV optical axis, 0 = nothing drawn
3     RGBA32F       object-frame coordinates (m) of the surface (the vertex map), rgb
====  ============  ==========================================================================

Every pixel is sampled once, at its centre (no multisampling): the ids are exact codes, and depth and
vertex map are the perspective-correct interpolation of the camera-frame and model-frame positions at the
pixel centre, i.e. exact for the triangle seen there (float32). Outputs not asked for are not drawn
(``glDrawBuffers`` leaves them out) nor read back; without colour, a program without lighting runs.

Rows: the projection is flipped vertically (``ROWS_TOP_FIRST``), so that ``glReadPixels`` returns image
row 0 (the top, v = 0) first and no copy is needed to flip the images; the flip reverses the winding of
every triangle on screen, hence ``glFrontFace(GL_CW)`` when back faces are culled.

Shading (the look of ``shading="phong"``), in linear RGB, per pixel: ``v_color * (albedo * ambient + sum_lights
radiance * max(n.l, 0) * matte(n, v, l)) + sum_lights radiance * max(n.l, 0) * specular * (s + 8) / (8 pi) *
(n.h)^s``, with albedo = material base colour x decoded texture and normals facing the camera (two-sided).
``matte`` is the BRDF pyrender's PBR shader gives the material every Renderer mesh has (``pyrender_mesh``: a
dielectric, metallic 0, roughness 0.8): Lambert diffuse ``(1 - F) (1 - 0.04) albedo / pi`` plus a GGX lobe
``F G D / (4 n.l n.v)``, Schlick's Fresnel ``F`` with F0 = 0.04, Smith-Schlick ``G`` with k = (0.8 + 1)^2 / 8,
GGX ``D`` with alpha = 0.8^2. So the one-pass colour is the "pbr" colour without its multisampling (measured
on 24 synth frames at 320 x 240: 1.4 grey levels mean absolute difference on object pixels, the same share of
clipped pixels); the Blinn-Phong lobe on top is optional (``specular`` = 0 leaves it out of the program), for
randomising highlights. Textures are sampled trilinearly from their mipmaps, like pyrender's.
Chosen for llvmpipe, where every instruction of a fragment costs CPU time: no ``pow``. Texture decoding is a
cubic fitted to the sRGB curve (at most 1.4 grey levels off after encoding), output encoding ``c^(1/2.2)``
(pyrender's) is fitted with two square roots (at most 0.0021 off), ``(n.h)^s`` is Schlick's rational
``t / (s - s t + t)``, ``(1 - v.h)^5`` is multiplied out, and the light loops are unrolled (one program per
number of directional and point lights and specular on/off, compiled on first use).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np
from OpenGL import GL as gl

from ycbvideo.errors import ResourceError
from ycbvideo.render.lights import PhongLights

if TYPE_CHECKING:
    import pyrender

ROWS_TOP_FIRST = np.diag([1.0, -1.0, 1.0, 1.0])  # clip-space y flip: glReadPixels yields the top row first

_VERTEX_SHADER = """
#version 330 core
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec2 a_uv;
layout(location = 3) in vec4 a_color;
uniform mat4 u_clip_from_obj;
uniform mat4 u_cam_from_obj;
out vec3 v_obj;
out vec3 v_cam;
out vec3 v_normal;
out vec2 v_uv;
out vec4 v_color;
void main() {
    v_obj = a_position;
    v_cam = (u_cam_from_obj * vec4(a_position, 1.0)).xyz;
    v_normal = mat3(u_cam_from_obj) * a_normal;
    v_uv = a_uv;
    v_color = a_color;
    gl_Position = u_clip_from_obj * vec4(a_position, 1.0);
}
"""

_FRAGMENT_SHADER = """
#version 330 core
in vec3 v_obj;
in vec3 v_cam;
in vec3 v_normal;
in vec2 v_uv;
in vec4 v_color;
uniform int u_instance;
layout(location = 0) out vec4 o_color;
layout(location = 1) out int o_instance;
layout(location = 2) out float o_depth;
layout(location = 3) out vec4 o_vertmap;
#ifndef SHADED
uniform vec4 u_fill;  // the colour of unshaded draws (the background colour)
#endif
#ifdef SHADED
uniform vec4 u_base_color;
uniform sampler2D u_texture;
uniform vec3 u_ambient;
#if N_DIRECTIONAL > 0
uniform vec3 u_dir_towards[N_DIRECTIONAL];  // unit vectors towards the lights
uniform vec3 u_dir_radiance[N_DIRECTIONAL];
#endif
#if N_POINT > 0
uniform vec3 u_point_position[N_POINT];
uniform vec3 u_point_radiance[N_POINT];
#endif
#ifdef SPECULAR
uniform float u_specular_norm;  // specular strength x (s + 8) / (8 pi)
uniform float u_shininess;
#endif
const float INV_PI = 0.3183098861837907;
const float F0 = 0.04;  // a dielectric's reflectance at normal incidence
const float SMITH_K = 0.405;  // Smith-Schlick k of roughness 0.8: (0.8 + 1)^2 / 8
const float ALPHA2 = 0.4096;  // GGX alpha^2, alpha = roughness^2 = 0.64

// BRDF x max(n.l, 0) of the matte dielectric (module docstring); n.v >= 0.001
vec3 matte(vec3 n, vec3 v, vec3 l, float nv, vec3 albedo) {
    float nl = max(dot(n, l), 0.0);
    vec3 h = normalize(l + v);
    float nh = max(dot(n, h), 0.0);
    float m = 1.0 - max(dot(v, h), 0.0);
    float m2 = m * m;
    float F = F0 + (1.0 - F0) * (m2 * m2 * m);
    float G = nl / (nl * (1.0 - SMITH_K) + SMITH_K) * nv / (nv * (1.0 - SMITH_K) + SMITH_K);
    float d = nh * nh * (ALPHA2 - 1.0) + 1.0;
    float D = ALPHA2 * INV_PI / (d * d);
    return nl * ((1.0 - F) * (1.0 - F0) * INV_PI * albedo + vec3(F * G * D / (4.0 * nl * nv + 0.001)));
}

#ifdef SPECULAR
// the white Blinn-Phong lobe x max(n.l, 0)
float blinn(vec3 n, vec3 v, vec3 l) {
    float t = max(dot(n, normalize(l + v)), 0.0);
    return max(dot(n, l), 0.0) * u_specular_norm * t / (u_shininess - u_shininess * t + t);  // Schlick's (n.h)^s
}
#endif

vec3 srgb_to_linear(vec3 t) {  // cubic fit, exact at 0 and 1
    return t * (0.05030006 + t * (0.53891728 + t * 0.41078266));
}

vec3 linear_to_display(vec3 c) {  // c^(1/2.2) from two square roots, exact at 0 and 1
    vec3 s = sqrt(c);
    return 0.99957240 * s + 0.07248830 * sqrt(s) - 0.07206070 * c;
}
#endif

void main() {
    o_instance = u_instance;
    o_depth = v_cam.z;
    o_vertmap = vec4(v_obj, 1.0);
#ifdef SHADED
    vec3 albedo = u_base_color.rgb * srgb_to_linear(texture(u_texture, v_uv).rgb);
    vec3 v = normalize(-v_cam);
    vec3 n = normalize(v_normal);
    n = dot(n, v) < 0.0 ? -n : n;
    float nv = max(dot(n, v), 0.001);
    vec3 c = albedo * u_ambient;
    vec3 s = vec3(0.0);  // the white lobe, not tinted by vertex colours
#if N_DIRECTIONAL > 0
    for (int i = 0; i < N_DIRECTIONAL; ++i) {
        c += u_dir_radiance[i] * matte(n, v, u_dir_towards[i], nv, albedo);
#ifdef SPECULAR
        s += blinn(n, v, u_dir_towards[i]) * u_dir_radiance[i];
#endif
    }
#endif
#if N_POINT > 0
    for (int i = 0; i < N_POINT; ++i) {
        vec3 d = u_point_position[i] - v_cam;
        float inv_d2 = 1.0 / max(dot(d, d), 1e-8);
        vec3 l = d * sqrt(inv_d2);
        vec3 radiance = u_point_radiance[i] * inv_d2;
        c += radiance * matte(n, v, l, nv, albedo);
#ifdef SPECULAR
        s += blinn(n, v, l) * radiance;
#endif
    }
#endif
    o_color = vec4(linear_to_display(clamp(c * v_color.rgb + s, 0.0, 1.0)), 1.0);
#else
    o_color = u_fill;
#endif
}
"""


@dataclass
class OnePassOutput:
    """What one draw produced (H x W images, top row first); None where not asked for.

    Attributes:
        instance: int32 id given to the draw seen at each pixel, 0 where nothing.
        color: H x W x 3 uint8 shaded colour (the background colour where nothing).
        depth: float32 metres along the optical axis, 0 where nothing.
        vertmap: H x W x 3 float32 object-frame coordinates (m), 0 where nothing.
    """

    instance: np.ndarray
    color: np.ndarray | None = None
    depth: np.ndarray | None = None
    vertmap: np.ndarray | None = None


@dataclass
class _GpuPrimitive:
    vao: int
    buffers: tuple[int, ...]
    count: int  # indices (or vertices where not indexed)
    indexed: bool
    texture: int  # 0: the white texture
    base_color: np.ndarray  # (4,) float32


def _compile(kind: int, source: str) -> int:
    shader = gl.glCreateShader(kind)
    gl.glShaderSource(shader, source)
    gl.glCompileShader(shader)
    if not gl.glGetShaderiv(shader, gl.GL_COMPILE_STATUS):
        log = gl.glGetShaderInfoLog(shader)
        raise ResourceError(f"the one-pass renderer's shader does not compile here: {log!r}")
    return shader


def _program(defines: str) -> int:
    vs = _compile(gl.GL_VERTEX_SHADER, _VERTEX_SHADER)
    fs = _compile(gl.GL_FRAGMENT_SHADER, _FRAGMENT_SHADER.replace("#version 330 core", "#version 330 core\n" + defines, 1))
    prog = gl.glCreateProgram()
    gl.glAttachShader(prog, vs)
    gl.glAttachShader(prog, fs)
    gl.glLinkProgram(prog)
    gl.glDeleteShader(vs)
    gl.glDeleteShader(fs)
    if not gl.glGetProgramiv(prog, gl.GL_LINK_STATUS):
        raise ResourceError(f"the one-pass renderer's program does not link here: {gl.glGetProgramInfoLog(prog)!r}")
    return prog


def _texture(image: np.ndarray, wrap_s: int, wrap_t: int) -> int:
    """A mipmapped RGBA8 texture of an H x W x C uint8 image (row 0 = the top, as pyrender's sources)."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = (np.clip(img, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    if img.ndim == 2:
        img = img[..., None]
    gray = img.shape[2] < 3  # L or LA
    rgb = np.repeat(img[..., :1], 3, axis=2) if gray else img[..., :3]
    alpha = img[..., -1:] if img.shape[2] in (2, 4) else np.full(img.shape[:2] + (1,), 255, np.uint8)
    img = np.concatenate([rgb, alpha], axis=2)
    data = np.ascontiguousarray(img[::-1])  # OpenGL's texture row 0 is t = 0, the bottom of the image
    tex = gl.glGenTextures(1)
    gl.glBindTexture(gl.GL_TEXTURE_2D, tex)
    gl.glPixelStorei(gl.GL_UNPACK_ALIGNMENT, 1)
    gl.glTexImage2D(gl.GL_TEXTURE_2D, 0, gl.GL_RGBA8, data.shape[1], data.shape[0], 0, gl.GL_RGBA,
                    gl.GL_UNSIGNED_BYTE, data)
    gl.glGenerateMipmap(gl.GL_TEXTURE_2D)
    gl.glTexParameteri(gl.GL_TEXTURE_2D, gl.GL_TEXTURE_MIN_FILTER, gl.GL_LINEAR_MIPMAP_LINEAR)
    gl.glTexParameteri(gl.GL_TEXTURE_2D, gl.GL_TEXTURE_MAG_FILTER, gl.GL_LINEAR)
    gl.glTexParameteri(gl.GL_TEXTURE_2D, gl.GL_TEXTURE_WRAP_S, wrap_s)
    gl.glTexParameteri(gl.GL_TEXTURE_2D, gl.GL_TEXTURE_WRAP_T, wrap_t)
    gl.glBindTexture(gl.GL_TEXTURE_2D, 0)
    return tex


def _upload_primitive(prim: "pyrender.Primitive") -> _GpuPrimitive:
    """Vertex array of one pyrender primitive (triangles): positions, normals, uvs, colours, indices, texture."""
    if prim.mode != gl.GL_TRIANGLES:
        raise ResourceError(f"the one-pass renderer draws triangles only (primitive mode {prim.mode})")
    pos = np.asarray(prim.positions, dtype=np.float32)
    n = len(pos)
    normals = np.zeros((n, 3), np.float32) if prim.normals is None else np.asarray(prim.normals, np.float32)
    uv = np.zeros((n, 2), np.float32) if prim.texcoord_0 is None else np.asarray(prim.texcoord_0, np.float32)[:, :2]
    if prim.color_0 is None:
        colors = np.ones((n, 4), np.float32)
    else:
        c = np.asarray(prim.color_0)
        c = c.astype(np.float32) / 255.0 if c.dtype == np.uint8 else c.astype(np.float32)
        colors = np.concatenate([c, np.ones((n, 1), np.float32)], axis=1) if c.shape[1] == 3 else c[:, :4]
    interleaved = np.ascontiguousarray(np.concatenate([pos, normals, uv, colors], axis=1), dtype=np.float32)
    vao = gl.glGenVertexArrays(1)
    gl.glBindVertexArray(vao)
    vbo = gl.glGenBuffers(1)
    gl.glBindBuffer(gl.GL_ARRAY_BUFFER, vbo)
    gl.glBufferData(gl.GL_ARRAY_BUFFER, interleaved.nbytes, interleaved, gl.GL_STATIC_DRAW)
    stride = interleaved.shape[1] * 4
    offset = 0
    for loc, width in enumerate((3, 3, 2, 4)):
        gl.glEnableVertexAttribArray(loc)
        gl.glVertexAttribPointer(loc, width, gl.GL_FLOAT, gl.GL_FALSE, stride, gl.ctypes.c_void_p(offset))
        offset += width * 4
    buffers = [vbo]
    indexed = prim.indices is not None
    count = n
    if indexed:
        idx = np.ascontiguousarray(np.asarray(prim.indices).reshape(-1), dtype=np.uint32)
        ebo = gl.glGenBuffers(1)
        gl.glBindBuffer(gl.GL_ELEMENT_ARRAY_BUFFER, ebo)
        gl.glBufferData(gl.GL_ELEMENT_ARRAY_BUFFER, idx.nbytes, idx, gl.GL_STATIC_DRAW)
        buffers.append(ebo)
        count = idx.size
    gl.glBindVertexArray(0)
    material = prim.material
    factor = None if material is None else getattr(material, "baseColorFactor", None)
    base = np.ones(4, np.float32) if factor is None else np.asarray(factor, np.float32).reshape(4)
    texture = 0
    source = getattr(material, "baseColorTexture", None)
    if source is not None:
        sampler = source.sampler
        texture = _texture(source.source, sampler.wrapS, sampler.wrapT)
    return _GpuPrimitive(vao, tuple(buffers), count, indexed, texture, base)


class _Targets:
    """The framebuffer of one image size: four colour attachments and a depth buffer."""

    FORMATS = ((gl.GL_RGBA8,), (gl.GL_R32I,), (gl.GL_R32F,), (gl.GL_RGBA32F,))

    def __init__(self, width: int, height: int) -> None:
        self.size = (width, height)
        self.fbo = gl.glGenFramebuffers(1)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, self.fbo)
        self.renderbuffers = list(gl.glGenRenderbuffers(5))
        for i, (fmt,) in enumerate(self.FORMATS):
            gl.glBindRenderbuffer(gl.GL_RENDERBUFFER, self.renderbuffers[i])
            gl.glRenderbufferStorage(gl.GL_RENDERBUFFER, fmt, width, height)
            gl.glFramebufferRenderbuffer(gl.GL_FRAMEBUFFER, gl.GL_COLOR_ATTACHMENT0 + i, gl.GL_RENDERBUFFER,
                                         self.renderbuffers[i])
        gl.glBindRenderbuffer(gl.GL_RENDERBUFFER, self.renderbuffers[4])
        gl.glRenderbufferStorage(gl.GL_RENDERBUFFER, gl.GL_DEPTH_COMPONENT24, width, height)
        gl.glFramebufferRenderbuffer(gl.GL_FRAMEBUFFER, gl.GL_DEPTH_ATTACHMENT, gl.GL_RENDERBUFFER, self.renderbuffers[4])
        gl.glBindRenderbuffer(gl.GL_RENDERBUFFER, 0)
        status = gl.glCheckFramebufferStatus(gl.GL_FRAMEBUFFER)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, 0)
        if status != gl.GL_FRAMEBUFFER_COMPLETE:
            self.delete()
            raise ResourceError(f"this OpenGL cannot render into four targets (framebuffer status {status:#x})")

    def delete(self) -> None:
        gl.glDeleteFramebuffers(1, [self.fbo])
        gl.glDeleteRenderbuffers(len(self.renderbuffers), self.renderbuffers)


class OnePass:
    """The one-pass drawer of a set of models (name -> pyrender Mesh), uploaded on first use.

    Needs the OpenGL context it draws in to be current (the Renderer's OffscreenRenderer makes it so).
    """

    def __init__(self, meshes: Mapping[str, "pyrender.Mesh"]) -> None:
        self._meshes = dict(meshes)
        self._uploaded: dict[str, list[_GpuPrimitive]] | None = None
        self._programs: dict[tuple[int, int, bool] | None, tuple[int, dict[str, int]]] = {}
        self._white = 0
        self._targets: dict[tuple[int, int], _Targets] = {}

    def upload(self) -> None:
        """Upload every mesh and texture (once)."""
        if self._uploaded is not None:
            return
        self._white = _texture(np.full((1, 1, 4), 255, np.uint8), gl.GL_REPEAT, gl.GL_REPEAT)
        self._uploaded = {name: [_upload_primitive(p) for p in mesh.primitives] for name, mesh in self._meshes.items()}
        self._program_for(None)

    def _program_for(self, lights: PhongLights | None) -> tuple[int, dict[str, int]]:
        """The program (and its uniform locations) of ``lights``' key, or the unshaded one for None;
        compiled on first use."""
        key = None if lights is None else lights.program_key
        if key not in self._programs:
            names = ["u_clip_from_obj", "u_cam_from_obj", "u_instance"]
            names += ["u_fill"] if key is None else []
            defines = ""
            if key is not None:
                n_dir, n_point, specular = key
                defines = f"#define SHADED\n#define N_DIRECTIONAL {n_dir}\n#define N_POINT {n_point}\n"
                defines += "#define SPECULAR\n" if specular else ""
                names += ["u_base_color", "u_texture", "u_ambient", "u_dir_towards", "u_dir_radiance",
                          "u_point_position", "u_point_radiance", "u_specular_norm", "u_shininess"]
            prog = _program(defines)
            self._programs[key] = (prog, {k: gl.glGetUniformLocation(prog, k) for k in names})
        return self._programs[key]

    def _targets_for(self, width: int, height: int) -> _Targets:
        """The framebuffer of this size; the two last used sizes are kept (a supersampled render and its
        full masks alternate between two)."""
        size = (width, height)
        if size not in self._targets:
            if len(self._targets) >= 2:
                self._targets.pop(next(iter(self._targets))).delete()
            self._targets[size] = _Targets(width, height)
        self._targets[size] = self._targets.pop(size)  # most recently used last
        return self._targets[size]

    def render(
        self,
        clip_from_cam: np.ndarray,
        draws: Sequence[tuple[str, np.ndarray, int]],
        width: int,
        height: int,
        *,
        color: bool,
        depth: bool,
        vertmap: bool,
        lights: PhongLights | None = None,
        background: tuple[float, float, float] = (0.0, 0.0, 0.0),
        cull_back_faces: bool = False,
        shaded: int | None = None,
    ) -> OnePassOutput:
        """Draw ``draws`` ((model name, 4x4 T_cam_from_obj in the OpenCV camera frame, instance id > 0)), in
        their order, and read back the asked-for images (the instance image always).

        ``clip_from_cam``: 4x4 OpenGL projection of OpenCV camera-frame points (``P @ T_gl_from_cv``);
        the vertical flip of ``ROWS_TOP_FIRST`` is applied here. ``lights``: for ``color``.
        ``shaded``: with ``color``, only the first ``shaded`` draws are shaded; the others are drawn by the
        unlit program in the ``background`` colour (their ids, depth and vertex map as ever), which saves
        the shading of every pixel they cover. None: all are shaded.
        """
        self.upload()
        if color:
            lights = lights if lights is not None else PhongLights.from_lights(())
        n_shaded = len(draws) if shaded is None or not color else max(0, min(int(shaded), len(draws)))
        t = self._targets_for(width, height)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, t.fbo)
        try:
            self._begin(width, height, (color, True, depth, vertmap), background, cull_back_faces)
            clip = ROWS_TOP_FIRST @ np.asarray(clip_from_cam, dtype=np.float64)
            if n_shaded:
                prog, loc = self._program_for(lights if color else None)
                gl.glUseProgram(prog)
                if color:
                    self._set_lights(loc, lights)
                self._draw(loc, clip, draws[:n_shaded], color)
            if n_shaded < len(draws):  # the unlit program: ids, depth and vertex map, colour the background
                prog, loc = self._program_for(None)
                gl.glUseProgram(prog)
                gl.glUniform4f(loc["u_fill"], *(float(c) for c in background), 1.0)
                self._draw(loc, clip, draws[n_shaded:], False)
            out = OnePassOutput(instance=self._read(1, gl.GL_RED_INTEGER, gl.GL_INT, np.int32, 1, height, width))
            if color:
                out.color = self._read(0, gl.GL_RGB, gl.GL_UNSIGNED_BYTE, np.uint8, 3, height, width)
            if depth:
                out.depth = self._read(2, gl.GL_RED, gl.GL_FLOAT, np.float32, 1, height, width)
            if vertmap:
                out.vertmap = self._read(3, gl.GL_RGB, gl.GL_FLOAT, np.float32, 3, height, width)
        finally:  # leave the state pyrender's passes expect
            gl.glBindVertexArray(0)
            gl.glUseProgram(0)
            gl.glBindTexture(gl.GL_TEXTURE_2D, 0)
            gl.glFrontFace(gl.GL_CCW)
            gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, 0)
        return out

    @staticmethod
    def _begin(width: int, height: int, wanted: tuple[bool, bool, bool, bool], background: tuple[float, float, float],
               cull_back_faces: bool) -> None:
        """Viewport, the draw buffers of the ``wanted`` targets (colour, instance, depth, vertex map), their
        clear values, depth test and culling."""
        gl.glViewport(0, 0, width, height)
        gl.glDrawBuffers(4, [gl.GL_COLOR_ATTACHMENT0 + i if w else gl.GL_NONE for i, w in enumerate(wanted)])
        gl.glDisable(gl.GL_BLEND)
        gl.glDisable(gl.GL_SCISSOR_TEST)
        gl.glEnable(gl.GL_DEPTH_TEST)
        gl.glDepthFunc(gl.GL_LESS)
        gl.glDepthMask(gl.GL_TRUE)
        gl.glColorMask(gl.GL_TRUE, gl.GL_TRUE, gl.GL_TRUE, gl.GL_TRUE)
        if wanted[0]:
            gl.glClearBufferfv(gl.GL_COLOR, 0, np.array([*background, 1.0], np.float32))
        gl.glClearBufferiv(gl.GL_COLOR, 1, np.zeros(4, np.int32))
        for i in (2, 3):
            if wanted[i]:
                gl.glClearBufferfv(gl.GL_COLOR, i, np.zeros(4, np.float32))
        gl.glClearBufferfv(gl.GL_DEPTH, 0, np.ones(1, np.float32))
        if cull_back_faces:
            gl.glEnable(gl.GL_CULL_FACE)
            gl.glCullFace(gl.GL_BACK)
            gl.glFrontFace(gl.GL_CW)  # the row flip mirrors the screen
        else:
            gl.glDisable(gl.GL_CULL_FACE)

    @staticmethod
    def _set_lights(loc: dict[str, int], lights: PhongLights) -> None:
        """The shaded program's light uniforms (its program is in use)."""
        gl.glUniform1i(loc["u_texture"], 0)
        gl.glUniform3fv(loc["u_ambient"], 1, lights.ambient)
        for name, values in (("u_dir_towards", lights.dir_towards), ("u_dir_radiance", lights.dir_radiance),
                             ("u_point_position", lights.point_position), ("u_point_radiance", lights.point_radiance)):
            if len(values):
                gl.glUniform3fv(loc[name], len(values), np.ascontiguousarray(values, np.float32))
        if lights.specular > 0:
            gl.glUniform1f(loc["u_specular_norm"], lights.specular * (lights.shininess + 8.0) / (8.0 * np.pi))
            gl.glUniform1f(loc["u_shininess"], lights.shininess)
        gl.glActiveTexture(gl.GL_TEXTURE0)

    def _draw(self, loc: dict[str, int], clip_from_cam: np.ndarray, draws: Sequence[tuple[str, np.ndarray, int]],
              color: bool) -> None:
        """Every primitive of every draw, with its matrices, instance id and (for colour) material."""
        assert self._uploaded is not None
        for name, T_cam_from_obj, instance in draws:
            T = np.asarray(T_cam_from_obj, dtype=np.float64)
            # column-major upload: pass the transposes of the row-major matrices
            gl.glUniformMatrix4fv(loc["u_clip_from_obj"], 1, gl.GL_FALSE, np.ascontiguousarray((clip_from_cam @ T).T, np.float32))
            gl.glUniformMatrix4fv(loc["u_cam_from_obj"], 1, gl.GL_FALSE, np.ascontiguousarray(T.T, np.float32))
            gl.glUniform1i(loc["u_instance"], int(instance))
            for prim in self._uploaded[name]:
                if color:
                    gl.glUniform4fv(loc["u_base_color"], 1, prim.base_color)
                    gl.glBindTexture(gl.GL_TEXTURE_2D, prim.texture or self._white)
                gl.glBindVertexArray(prim.vao)
                if prim.indexed:
                    gl.glDrawElements(gl.GL_TRIANGLES, prim.count, gl.GL_UNSIGNED_INT, None)
                else:
                    gl.glDrawArrays(gl.GL_TRIANGLES, 0, prim.count)

    @staticmethod
    def _read(attachment: int, fmt: int, kind: int, dtype: type, channels: int, height: int, width: int) -> np.ndarray:
        out = np.empty((height, width, channels) if channels > 1 else (height, width), dtype=dtype)
        gl.glReadBuffer(gl.GL_COLOR_ATTACHMENT0 + attachment)
        gl.glPixelStorei(gl.GL_PACK_ALIGNMENT, 1)
        gl.glReadPixels(0, 0, width, height, fmt, kind, out)
        return out

    def delete(self) -> None:
        """Free what was uploaded (the context must still be current)."""
        for t in self._targets.values():
            t.delete()
        self._targets = {}
        for prims in (self._uploaded or {}).values():
            for p in prims:
                gl.glDeleteVertexArrays(1, [p.vao])
                gl.glDeleteBuffers(len(p.buffers), list(p.buffers))
                if p.texture:
                    gl.glDeleteTextures([p.texture])
        if self._white:
            gl.glDeleteTextures([self._white])
        for prog, _ in self._programs.values():
            gl.glDeleteProgram(prog)
        self._uploaded, self._programs, self._white = None, {}, 0
