"""Write a proxy in the YCB model layout: ``<folder>/textured.obj`` + ``textured.mtl`` (referencing
``texture_map.png``), ``texture_map.png`` and ``points.xyz``; every file written atomically and
byte-for-byte reproducibly (no time stamps, fixed number formats)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ycbvideo.atomic import write_atomic, write_text_atomic
from ycbvideo.models.model_set import MESH_FILE, POINTS_FILE, TEXTURE_FILE, write_points_xyz
from ycbvideo.models.proxies.build import VERTEX_DECIMALS, Proxy

MATERIAL_FILE = "textured.mtl"
MATERIAL_NAME = "material_0"


def obj_text(proxy: Proxy) -> str:
    """The OBJ file: the solid's vertices once each (so the file is watertight by index), the unique
    texture coordinates, and faces as ``v/vt`` triples (1-based)."""
    uvs, corner_uv = proxy.corner_texture_indices()
    fmt = f"%.{VERTEX_DECIMALS}f"
    lines = [
        f"# ycbv procedural proxy of {proxy.name}: metres, model frame centred on its bounding box",
        f"mtllib {MATERIAL_FILE}",
        *(("v " + " ".join([fmt] * 3)) % tuple(p) for p in proxy.solid.vertices),
        *(("vt " + " ".join([fmt] * 2)) % tuple(t) for t in uvs),
        f"usemtl {MATERIAL_NAME}",
    ]
    f = proxy.solid.faces + 1
    t = corner_uv + 1
    lines += [f"f {a}/{ta} {b}/{tb} {c}/{tc}" for (a, b, c), (ta, tb, tc) in zip(f.tolist(), t.tolist())]
    return "\n".join(lines) + "\n"


def mtl_text() -> str:
    """The material file: a white diffuse material textured by ``texture_map.png``."""
    return f"newmtl {MATERIAL_NAME}\nKa 1.000000 1.000000 1.000000\nKd 1.000000 1.000000 1.000000\nKs 0.000000 0.000000 0.000000\nmap_Kd {TEXTURE_FILE}\n"


def write_png(path: Path, image: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 image as PNG (no time stamp or other varying chunk)."""
    from PIL import Image

    Image.fromarray(np.ascontiguousarray(image)).save(path, format="PNG", compress_level=3)


def write_proxy(proxy: Proxy, folder: str | Path) -> Path:
    """Write ``proxy`` into ``folder`` (created if missing); returns the folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_atomic(folder / TEXTURE_FILE, lambda p: write_png(p, proxy.texture))
    write_text_atomic(folder / MATERIAL_FILE, mtl_text())
    write_text_atomic(folder / MESH_FILE, obj_text(proxy))
    points = proxy.surface_points()
    write_atomic(folder / POINTS_FILE, lambda p: write_points_xyz(p, points))
    return folder
