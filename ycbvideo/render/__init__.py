"""Headless rendering of object models: colour, metric depth, labels, visible/full masks, vertex maps.

``Renderer`` (one per process) uploads the models once and renders any number of frames; pyrender and
OpenGL are imported only when the first Renderer is created (after the platform is chosen).
"""

from ycbvideo.render.gl_camera import opengl_camera
from ycbvideo.render.gl_platform import choose_gl_platform, ensure_gl_platform, probe_gl_platform
from ycbvideo.render.lights import Light, default_lights
from ycbvideo.render.renderer import DEFAULT_ZFAR, DEFAULT_ZNEAR, SHADINGS, Look, Renderer, RenderResult, Shading

__all__ = [
    "DEFAULT_ZFAR",
    "DEFAULT_ZNEAR",
    "Light",
    "Look",
    "RenderResult",
    "Renderer",
    "SHADINGS",
    "Shading",
    "choose_gl_platform",
    "default_lights",
    "ensure_gl_platform",
    "opengl_camera",
    "probe_gl_platform",
]
