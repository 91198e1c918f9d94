"""The in-memory scene: what every renderer (DLPV, baselines, Mitsuba) consumes.

Loading (TOML, validation scenes, the built-in demo) produces these objects; the
renderers never look at files. Units are SI: metres, W/m^2, W/sr. Colours are
linear RGB. Matrices are 4x4 row-major acting on column vectors.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Literal

import numpy as np

from .lights import DirectionalLight, Light, SpotLight  # noqa: F401  (the scene's lights, importable from here too)
from .settings import Settings

if TYPE_CHECKING:
    from .environment import EnvironmentLight


@dataclass(frozen=True)
class Camera:
    """OpenCV pinhole camera: pixel (i, j) has its centre at (u, v) = (i, j)."""

    width: int
    height: int
    K: np.ndarray  # 3x3 intrinsics
    distortion: np.ndarray  # OpenCV (k1, k2, p1, p2[, k3, ...]); zeros = none
    world_to_camera: np.ndarray  # 4x4, OpenCV axes: x right, y down, z forward

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self.distortion != 0.0))

    @property
    def centre_world(self) -> np.ndarray:
        r = self.world_to_camera[:3, :3]
        t = self.world_to_camera[:3, 3]
        return -r.T @ t


@dataclass(frozen=True)
class MeshInstance:
    """A triangle mesh placed in the world with a Lambertian, two-sided material.

    ``texture_rgb`` (linear, row 0 = top of the image) with ``uv`` overrides
    ``albedo_rgb`` where present. ``normals`` is how it is shaded: "smooth", with
    ``normals_obj`` (its own vertex normals: a file's, a shape's analytic ones; rows of
    NaN where it has none) or, without, normals computed with a crease angle; "flat",
    its face normals (``scene/normals.py``). Geometry (volumes, surfels, occlusion)
    always takes the faces' own.
    """

    name: str
    vertices_obj: np.ndarray  # (V, 3) float64, object space, metres
    faces: np.ndarray  # (F, 3) int
    object_to_world: np.ndarray  # 4x4
    albedo_rgb: np.ndarray  # (3,) linear diffuse reflectance in [0, 1]
    uv: np.ndarray | None = None  # (V, 2)
    texture_rgb: np.ndarray | None = None  # (H, W, 3) float32 linear
    normals: Literal["smooth", "flat"] = "smooth"
    normals_obj: np.ndarray | None = None  # (V, 3) object space, for "smooth"

    @property
    def vertices_world(self) -> np.ndarray:
        v = np.asarray(self.vertices_obj, dtype=np.float64)
        m = self.object_to_world
        return v @ m[:3, :3].T + m[:3, 3]

    def bounds_world(self) -> tuple[np.ndarray, np.ndarray]:
        v = self.vertices_world
        return v.min(axis=0), v.max(axis=0)

    def with_transform(self, object_to_world: np.ndarray) -> "MeshInstance":
        return replace(self, object_to_world=np.asarray(object_to_world, dtype=np.float64))


@dataclass(frozen=True)
class VolumeBounds:
    """Axis-aligned box the volume must cover (it is snapped to whole cells)."""

    min_world: np.ndarray
    max_world: np.ndarray


@dataclass
class Scene:
    camera: Camera
    background_rgb: np.ndarray  # (H, W, 3) float32 linear radiance, row 0 = top
    real: list[MeshInstance]
    synthetic: list[MeshInstance]
    lights: list[Light]
    settings: Settings = field(default_factory=Settings)
    volume: VolumeBounds | None = None  # None: derived from O (see lpv grid)
    source: str = "<memory>"  # where the scene came from, for messages
    # True: the "photo" is a render of the real scene alone (demo, examples).
    render_background: bool = False
    # Indices into ``real`` whose albedo is estimated from the photo (albedo = "from_photo").
    albedo_from_photo: tuple[int, ...] = ()
    # The probe as one light at infinity (scene.environment), beside ``lights``.
    environment: EnvironmentLight | None = None

    def with_settings(self, **overrides) -> "Scene":
        """The scene with settings changed by flat key (``dvct_cones=16``)."""
        return replace(self, settings=self.settings.replace(**overrides))
