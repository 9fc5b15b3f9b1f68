"""Lights for colour renders, specified in the OpenCV camera frame."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np

from ycbvideo.errors import BadInputError

LightKind = Literal["ambient", "directional", "point"]


@dataclass(frozen=True)
class Light:
    """One light of a colour render. Positions and directions are in the OpenCV camera frame
    (x right, y down, z forward), so a light given once moves with the camera.

    Attributes:
        kind: "ambient" (uniform, everywhere), "directional" (parallel rays, like the sun) or
            "point" (radiates from ``position``, falling off with the square of the distance).
        intensity: pyrender units: for "directional" the irradiance (W/m^2-like; 2-4 lights a scene
            well), for "point" candela-like (about 1-5 at 1 m), for "ambient" the added fraction of
            each surface's base colour (0.2-0.5).
        color: RGB in [0, 1].
        direction: the way a directional light's rays travel, camera frame; (0, 0, 1) is a headlight
            shining from the camera into the scene. Need not be unit length.
        position: a point light's position in metres, camera frame.
    """

    kind: LightKind = "directional"
    intensity: float = 3.0
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    direction: tuple[float, float, float] = (0.0, 0.0, 1.0)
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.kind not in ("ambient", "directional", "point"):
            raise BadInputError("Light.kind", f"expected 'ambient', 'directional' or 'point', got {self.kind!r}")
        if not np.isfinite(self.intensity) or self.intensity < 0:
            raise BadInputError("Light.intensity", f"must be a finite number >= 0, got {self.intensity}")
        c = np.asarray(self.color, dtype=np.float64)
        if c.shape != (3,) or np.any(c < 0) or np.any(c > 1):
            raise BadInputError("Light.color", f"expected RGB in [0, 1], got {self.color}")
        if self.kind == "directional" and not np.linalg.norm(np.asarray(self.direction, dtype=np.float64)) > 0:
            raise BadInputError("Light.direction", "a directional light needs a non-zero direction")


def default_lights() -> tuple[Light, ...]:
    """A soft ambient term, a headlight along the optical axis and a fill light from the upper left."""
    return (
        Light("ambient", intensity=0.35),
        Light("directional", intensity=2.5, direction=(0.0, 0.0, 1.0)),
        Light("directional", intensity=1.5, direction=(0.5, 0.6, 0.6)),
    )


def light_pose(light: Light) -> np.ndarray:
    """4x4 pose (camera frame) of a pyrender light node: pyrender lights shine along their local -z axis
    and sit at their local origin."""
    T = np.eye(4)
    T[:3, 3] = np.asarray(light.position, dtype=np.float64)
    if light.kind == "directional":
        z = -np.asarray(light.direction, dtype=np.float64)
        z /= np.linalg.norm(z)
        helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = np.cross(helper, z)
        x /= np.linalg.norm(x)
        T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    return T


def ambient_rgb(lights: Sequence[Light]) -> np.ndarray:
    """(3,) sum of the ambient lights' colour x intensity."""
    out = np.zeros(3)
    for light in lights:
        if light.kind == "ambient":
            out += np.asarray(light.color, dtype=np.float64) * light.intensity
    return out


MAX_LIGHTS = 8  # directional plus point lights of one phong render (ambient lights are summed apart)


@dataclass(frozen=True)
class PhongLights:
    """Lights of a ``shading="phong"`` render as the one-pass shader takes them (camera frame, OpenCV axes).

    The shader is compiled per (number of directional lights, number of point lights, specular or not),
    so its light loops are unrolled.

    Attributes:
        dir_towards: (D, 3) float32 unit vectors towards each directional light (minus its ``direction``).
        dir_radiance: (D, 3) float32 colour x intensity.
        point_position: (Q, 3) float32 point-light positions (m).
        point_radiance: (Q, 3) float32 colour x intensity (falls off with 1 / distance^2).
        ambient: (3,) float32 sum of the ambient lights' colour x intensity.
        specular: Blinn-Phong specular strength (0: matte).
        shininess: Blinn-Phong exponent.
    """

    dir_towards: np.ndarray
    dir_radiance: np.ndarray
    point_position: np.ndarray
    point_radiance: np.ndarray
    ambient: np.ndarray
    specular: float = 0.0
    shininess: float = 32.0

    @property
    def program_key(self) -> tuple[int, int, bool]:
        """(D, Q, specular > 0): what the shader is compiled for."""
        return len(self.dir_towards), len(self.point_position), self.specular > 0

    @classmethod
    def from_lights(cls, lights: Sequence[Light], specular: float = 0.0, shininess: float = 32.0) -> "PhongLights":
        """The shader's arrays of ``lights``.

        Raises:
            BadInputError for more than MAX_LIGHTS directional/point lights, or specular < 0 or shininess <= 0.
        """
        if not (np.isfinite(specular) and specular >= 0):
            raise BadInputError("specular", f"must be a finite number >= 0, got {specular}")
        if not (np.isfinite(shininess) and shininess > 0):
            raise BadInputError("shininess", f"must be a finite number > 0, got {shininess}")
        directional = [light for light in lights if light.kind == "directional"]
        point = [light for light in lights if light.kind == "point"]
        if len(directional) + len(point) > MAX_LIGHTS:
            raise BadInputError("lights", f"at most {MAX_LIGHTS} directional or point lights, got {len(directional) + len(point)}")

        def radiance(ls: list[Light]) -> np.ndarray:
            return np.array([np.asarray(x.color, dtype=np.float64) * x.intensity for x in ls], np.float32).reshape(-1, 3)

        towards = np.array([-np.asarray(x.direction, dtype=np.float64) / np.linalg.norm(x.direction) for x in directional],
                           np.float32).reshape(-1, 3)
        positions = np.array([x.position for x in point], np.float32).reshape(-1, 3)
        return cls(towards, radiance(directional), positions, radiance(point), ambient_rgb(lights).astype(np.float32),
                   float(specular), float(shininess))
