"""ycbvideo: the YCB-Video dataset core, in wings (docs/architecture.md):

- ``errors``, ``atomic``, ``validate``, ``provenance``, ``progress``, ``resume``, ``ray_session``: the base
  every wing stands on;
- ``geometry``: transforms, the camera, ray casting, symmetry;
- ``models``: the object set, model sets, SDFs, procedural proxies;
- ``render``: the offscreen renderer;
- ``formats``: the frame record, YCB-Video native, image sets, indexes, packs, BOP, keyframes, mesh import;
- ``eval``: predictions, matching, ADD / ADD-S metrics, evaluation, overlays.

Conventions (docs/conventions.md): metres and radians; poses are 4x4 ``T_a_from_b``; quaternions
(w, x, y, z); cameras in the OpenCV convention; classes 1-based in files (0 = background).

This package stays light to import: torch, pyrender and open3d are imported only inside the
functions that need them. The flat module paths of 0.1 (``ycbvideo.ycbv_format``, ...) still import,
with a DeprecationWarning, through ``ycbvideo._legacy``.
"""

from ycbvideo import _legacy

__version__ = "0.1.0"

_legacy.install()
