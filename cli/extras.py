"""Which pip extra of ycbv installs a missing optional module, so that a command run on a core-only
install (``pip install ycbv``: the format, the metrics, BOP, eval) says what to install instead of
printing a traceback."""

from __future__ import annotations

# top-level module -> (pip package, the ycbv extras that install it)
OPTIONAL_MODULES: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("pyrender", "pyrender-maintained", ("render",)),
    ("OpenGL", "pyrender-maintained", ("render",)),
    ("open3d", "open3d-cpu", ("annotate", "synth", "posecnn")),
    ("networkx", "networkx", ("synth",)),
    ("torch", "torch", ("posecnn",)),
    ("ray", "ray", ("ray",)),
    ("rosbags", "rosbags", ("recording",)),
)


def extra_hint(error: ModuleNotFoundError) -> str | None:
    """What to install for a missing module of an extra (``"torch is not installed ...: pip install
    'ycbv[posecnn]'"``), or None for any other missing module."""
    top = (error.name or "").split(".", 1)[0]
    for module, package, extras in OPTIONAL_MODULES:
        if top == module:
            which = extras[0] if len(extras) == 1 else f"{', '.join(extras[:-1])} or {extras[-1]}"
            return f"{package} is not installed (this command needs it): pip install 'ycbv[full]' (or the extra {which})"
    return None
