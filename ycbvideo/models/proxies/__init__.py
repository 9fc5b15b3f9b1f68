"""Procedural proxy models of the 21 YCB-Video objects: the embedded default when no real models exist.

Each proxy is a watertight textured mesh with the real object's size and rough shape (cans as cylinders,
the boxes at their real sizes, an open bowl and mug, a bent banana, a drill, clamps, ...), written in the
YCB model layout. Everything is deterministic: two runs write byte-identical files.

    make_proxies(out_dir, names=None) -> ModelSet   # write models/<name>/..., load them back
    ensure_proxies(out_dir) -> Path                 # make all 21 unless a finished set is there
    proxy_mesh(name, textured=False) -> trimesh.Trimesh
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Iterable

from ycbvideo.models.classes import CLASS_NAMES, class_id
from ycbvideo.models.model_set import POINTS_FILE
from ycbvideo.models.proxies.build import POINT_COUNT, Proxy, build_proxy
from ycbvideo.models.proxies.catalogue import CATALOGUE, ProxySpec, proxy_spec

if TYPE_CHECKING:
    import trimesh

    from ycbvideo.models.model_set import ModelSet

__all__ = ["ensure_proxies", "make_proxies", "proxy_mesh", "build_proxy", "proxy_spec", "Proxy", "ProxySpec", "CATALOGUE", "POINT_COUNT"]


def make_proxies(out_dir: str | Path, names: Iterable[str] | None = None) -> "ModelSet":
    """Write the proxies of ``names`` (default: all 21 classes) to ``out_dir/<name>/`` in the YCB model
    layout (textured.obj, textured.mtl, texture_map.png, points.xyz with 2,620 points) and return them
    loaded as a ModelSet. Raises UnknownObjectError for an unknown class name."""
    from ycbvideo.models.model_set import ModelSet
    from ycbvideo.models.proxies.export import write_proxy

    wanted = list(CLASS_NAMES if names is None else names)
    for n in wanted:
        class_id(n)
    out_dir = Path(out_dir)
    for n in wanted:
        write_proxy(build_proxy(n), out_dir / n)
    return ModelSet.load(out_dir, names=wanted)


def ensure_proxies(out_dir: str | Path) -> Path:
    """``out_dir`` holding all 21 proxies: made there unless a finished set is (the last class's points.xyz
    is written last); returns ``out_dir``."""
    out_dir = Path(out_dir)
    if not (out_dir / CLASS_NAMES[-1] / POINTS_FILE).is_file():
        make_proxies(out_dir)
    return out_dir


def proxy_mesh(name: str, textured: bool = False) -> "trimesh.Trimesh":
    """Class ``name``'s proxy as a trimesh in the model frame (metres).

    By default the watertight solid (one vertex per surface point, no texture); with ``textured`` the
    mesh a renderer takes: vertices split at texture seams, ``visual`` a TextureVisuals with the atlas.
    """
    proxy = build_proxy(name)
    return proxy.textured_mesh() if textured else proxy.mesh()
