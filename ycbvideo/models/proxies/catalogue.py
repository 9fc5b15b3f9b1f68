"""What each YCB-Video class's proxy is: its size, its shape recipe and its texture painter.

Sizes are the model frame's axis-aligned extents (x, y, z) in metres, z up as the object stands.
They come from the published dimensions of the YCB objects: Calli et al., "The YCB object and model set:
towards common benchmarks for manipulation research", ICAR 2015, Table I (and the YCB website's object
facts), in millimetres, as diameter x height for round objects and as the three box sizes otherwise.
Where that table gives no size for an axis (the banana's curve, the drill's height and width, the
pitcher's handle), the value is an estimate chosen so that the proxy's diameter lies near the YCB-Video
model diameter (BOP ycbv models_info: e.g. 198.4 mm banana, 230.4 mm drill, 263.6 mm pitcher).
The mug's width and diameter are measured from the YCB-Video model points of 025_mug (116 x 93 x 81 mm).
Axes follow the YCB-Video model frames where known: the foam brick long along y, the wood block along z,
the large clamp along y, the extra-large clamp along x (BOP ycbv symmetry axes); flat objects lie in x-y.

Symmetry of the two truly symmetric proxies (mesh and texture), a dihedral group of order 8 each:
036_wood_block (85 x 85 x 200, square across z): rotations by k x 90 degrees about z, and half turns about
x, y and the two diagonals x = +-y; 061_foam_brick (50 x 75 x 50, square across y): rotations by
k x 90 degrees about y, and half turns about x, z and the diagonals x = +-z.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ycbvideo.models.classes import class_id
from ycbvideo.models.proxies import shapes
from ycbvideo.models.proxies import textures as tx
from ycbvideo.models.proxies.atlas import Painter
from ycbvideo.models.proxies.mesh import Solid


@dataclass(frozen=True)
class ProxySpec:
    """One class's proxy recipe.

    Attributes:
        name: the YCB-Video class name.
        dims: (x, y, z) bounding-box extents of the model, metres.
        shape: builds the watertight solid from ``dims``.
        painter: paints its texture.
        texture_size: the atlas's side in texels.
        symmetry_axis: for the symmetric square prisms, the axis of their 4-fold rotation; else None.
    """

    name: str
    dims: tuple[float, float, float]
    shape: Callable[[np.ndarray], Solid]
    painter: Painter
    texture_size: int = 512
    symmetry_axis: int | None = None

    @property
    def seed(self) -> int:
        """The class's fixed seed (its 1-based class id)."""
        return class_id(self.name)


def _prism(axis: int) -> Callable[[np.ndarray], Solid]:
    return lambda d: shapes.square_prism(d, axis)


def _clamp(length_axis: int) -> Callable[[np.ndarray], Solid]:
    return lambda d: shapes.spring_clamp(d, length_axis)


CATALOGUE: tuple[ProxySpec, ...] = (
    # 102 x 139 mm (diameter x height)
    ProxySpec("002_master_chef_can", (0.102, 0.102, 0.139), shapes.can, tx.can_painter(tx.paint_master_chef_can, 2)),
    # 60 x 158 x 210 mm, standing, the big faces towards -y (front) and +y
    ProxySpec("003_cracker_box", (0.158, 0.060, 0.210), shapes.box, tx.paint_cracker_box, 1024),
    # 38 x 89 x 175 mm, standing
    ProxySpec("004_sugar_box", (0.089, 0.038, 0.175), shapes.box, tx.paint_sugar_box),
    # 66 x 101 mm
    ProxySpec("005_tomato_soup_can", (0.066, 0.066, 0.101), shapes.can, tx.can_painter(tx.paint_tomato_soup_can, 5)),
    # 50 x 85 x 175 mm, an oval bottle
    ProxySpec("006_mustard_bottle", (0.085, 0.050, 0.175), shapes.mustard_bottle, tx.paint_mustard_bottle),
    # 85 x 33 mm
    ProxySpec("007_tuna_fish_can", (0.085, 0.085, 0.033), shapes.can, tx.can_painter(tx.paint_tuna_fish_can, 7, rim=0.003)),
    # 35 x 110 x 89 mm, lying on its back (front up)
    ProxySpec("008_pudding_box", (0.110, 0.089, 0.035), shapes.box, tx.paint_pudding_box),
    # 28 x 85 x 73 mm, lying on its back
    ProxySpec("009_gelatin_box", (0.085, 0.073, 0.028), shapes.box, tx.paint_gelatin_box),
    # 50 x 97 x 82 mm, a rounded-rectangle can
    ProxySpec("010_potted_meat_can", (0.097, 0.050, 0.082), shapes.rounded_can, tx.paint_potted_meat_can),
    # 36 x 190 mm; the curve's width (70 mm) estimated
    ProxySpec("011_banana", (0.190, 0.070, 0.036), shapes.banana, tx.paint_banana),
    # 108 x 235 mm (body diameter x height); 160 mm across handle and lip estimated
    ProxySpec("019_pitcher_base", (0.160, 0.108, 0.235), shapes.pitcher, tx.paint_pitcher_base),
    # 250 x 98 x 65 mm
    ProxySpec("021_bleach_cleanser", (0.098, 0.065, 0.250), shapes.cleanser_bottle, tx.paint_bleach_cleanser, 1024),
    # 159 x 53 mm
    ProxySpec("024_bowl", (0.159, 0.159, 0.053), shapes.bowl, tx.paint_bowl),
    # 116 mm with handle, 93 mm diameter, 81 mm high (YCB-Video model points; Table I: 80 x 82 mm)
    ProxySpec("025_mug", (0.116, 0.093, 0.081), shapes.mug, tx.paint_mug),
    # 184 mm long (Table I); 66 mm battery width and 190 mm height estimated
    ProxySpec("035_power_drill", (0.184, 0.066, 0.190), shapes.drill, tx.paint_power_drill),
    # 85 x 85 x 200 mm, standing
    ProxySpec("036_wood_block", (0.085, 0.085, 0.200), _prism(2), tx.paint_wood_block, symmetry_axis=2),
    # 87 x 200 x 14 mm, lying flat
    ProxySpec("037_scissors", (0.200, 0.087, 0.014), shapes.scissors, tx.paint_scissors),
    # 18 x 121 mm, lying along x
    ProxySpec("040_large_marker", (0.121, 0.018, 0.018), shapes.marker, tx.paint_large_marker),
    # 125 x 165 x 32 mm, lying flat, long along y
    ProxySpec("051_large_clamp", (0.125, 0.165, 0.032), _clamp(1), tx.clamp_painter(1, tx.colour(0.95, 0.45, 0.05), 51)),
    # 165 x 213 x 37 mm, lying flat, long along x
    ProxySpec(
        "052_extra_large_clamp", (0.213, 0.165, 0.037), _clamp(0), tx.clamp_painter(0, tx.colour(0.80, 0.12, 0.10), 52)
    ),
    # 50 x 75 x 50 mm, long along y
    ProxySpec("061_foam_brick", (0.050, 0.075, 0.050), _prism(1), tx.paint_foam_brick, symmetry_axis=1),
)

def proxy_spec(name: str) -> ProxySpec:
    """The recipe of class ``name``; raises UnknownObjectError for an unknown name."""
    return CATALOGUE[class_id(name) - 1]
