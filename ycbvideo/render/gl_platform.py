"""Choosing the headless OpenGL platform (EGL, else OSMesa) before OpenGL is first imported.

PyOpenGL fixes its platform from ``PYOPENGL_PLATFORM`` the first time ``OpenGL.platform`` is imported
(pyrender imports it), so the choice is made once per process, in :func:`ensure_gl_platform`, and
recorded in the environment, where worker processes started afterwards inherit it.
"""

from __future__ import annotations

import os
import subprocess
import sys
from typing import Callable, Mapping

from ycbvideo.errors import ResourceError

PLATFORM_ENV = "PYOPENGL_PLATFORM"
HEADLESS_PLATFORMS: tuple[str, ...] = ("egl", "osmesa")  # in order of preference

_PROBE_CODE = "import pyrender; r = pyrender.OffscreenRenderer(1, 1); r.delete()"


def probe_gl_platform(name: str, timeout_s: float = 120.0) -> str | None:
    """Try a 1 x 1 pyrender offscreen context under ``PYOPENGL_PLATFORM=name`` in a fresh Python process.

    A subprocess, because a failed attempt in this process would leave PyOpenGL bound to that platform.
    Returns None where it works, else the reason (the last line of the child's error output).
    """
    env = dict(os.environ)
    env[PLATFORM_ENV] = name
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _PROBE_CODE], env=env, capture_output=True, text=True, timeout=timeout_s
        )
    except subprocess.TimeoutExpired:
        return f"no context within {timeout_s:.0f} s"
    if proc.returncode == 0:
        return None
    lines = proc.stderr.strip().splitlines()
    return lines[-1] if lines else f"probe exited with code {proc.returncode}"


def choose_gl_platform(
    environ: Mapping[str, str], probe: Callable[[str], str | None] = probe_gl_platform
) -> str:
    """The OpenGL platform to use: the user's ``PYOPENGL_PLATFORM`` where set (not probed), else the first
    of ``HEADLESS_PLATFORMS`` whose ``probe`` succeeds.

    Raises:
        ResourceError listing why each platform failed, where none works.
    """
    user = environ.get(PLATFORM_ENV, "").strip()
    if user:
        return user
    problems = []
    for name in HEADLESS_PLATFORMS:
        why = probe(name)
        if why is None:
            return name
        problems.append(f"{name}: {why}")
    raise ResourceError(
        "no headless OpenGL platform works (" + "; ".join(problems) + "). Install Mesa's EGL (libegl1) or "
        f"OSMesa (libosmesa6), or set {PLATFORM_ENV} to a platform that works here"
    )


def ensure_gl_platform() -> str:
    """Decide this process's OpenGL platform (once: the decision is stored in ``os.environ``) and return it.

    Must run before OpenGL is first imported; the Renderer calls it before importing pyrender.

    Raises:
        ResourceError where OpenGL was already imported without ``PYOPENGL_PLATFORM`` (its platform is
        then fixed to a windowing one), or where no headless platform works.
    """
    if not os.environ.get(PLATFORM_ENV, "").strip() and "OpenGL.platform" in sys.modules:
        raise ResourceError(
            "OpenGL was imported before a headless platform was chosen: set "
            f"{PLATFORM_ENV}=egl (or osmesa) before importing OpenGL or pyrender, or create the "
            "ycbvideo Renderer first"
        )
    name = choose_gl_platform(os.environ)
    os.environ[PLATFORM_ENV] = name
    return name
