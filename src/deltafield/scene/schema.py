"""The TOML scene file's schema (pydantic, unknown keys rejected).

Documented field by field in docs/scene-format.md. Every number must be finite
and within what float32 and the pipeline carry (one rule, below).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, create_model, model_validator

from .settings import registry_generation
from .settings_schema import settings_model

# What the GPU's float32 carries, with room for the products the pipeline forms:
# lengths, coordinates and matrix entries within a million (metres: a float32
# coordinate there still resolves centimetres); radiometric values within a
# billion (a million suns) so that flux x area x albedo sums stay far below
# float32's 3.4e38; lens distortion coefficients within a thousand (a real lens's
# are of order 1; beyond, the undistortion map leaves the image).
MAX_COORDINATE = 1e6
MAX_RADIOMETRIC = 1e9
MAX_DISTORTION = 1e3
# Every number and flag is strict: a quoted "640" or a `true` where a number is meant is
# an error, not a conversion (an integer still is a float), and 1 is not a flag.
Finite = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-MAX_COORDINATE, le=MAX_COORDINATE)]
Vec3 = tuple[Finite, Finite, Finite]
NonNeg = Annotated[float, Field(strict=True, ge=0.0, le=MAX_RADIOMETRIC, allow_inf_nan=False)]
Flag = Annotated[bool, Field(strict=True)]
RGB = tuple[NonNeg, NonNeg, NonNeg]
Matrix4 = tuple[tuple[Finite, Finite, Finite, Finite], tuple[Finite, Finite, Finite, Finite],
                tuple[Finite, Finite, Finite, Finite], tuple[Finite, Finite, Finite, Finite]]
IDENTITY = ((1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0))


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Intrinsics(Strict):
    fx: Annotated[float, Field(strict=True, gt=0.0, le=MAX_COORDINATE, allow_inf_nan=False)]
    fy: Annotated[float, Field(strict=True, gt=0.0, le=MAX_COORDINATE, allow_inf_nan=False)]
    cx: Finite
    cy: Finite
    distortion: list[Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-MAX_DISTORTION,
                                            le=MAX_DISTORTION)]] = \
        Field(default_factory=list)


class FromMarkerSpec(Strict):
    """The camera pose from a square marker in a photo (docs/marker.md)."""

    image: str
    marker: str  # "DICT_<name>:<id>" or a pattern marker file
    size_m: Annotated[float, Field(gt=0.0, le=MAX_COORDINATE, strict=True, allow_inf_nan=False)]


class CameraSpec(Strict):
    width: Annotated[int, Field(ge=1, le=16384, strict=True)]
    height: Annotated[int, Field(ge=1, le=16384, strict=True)]
    intrinsics: Intrinsics | None = None
    calibration: str | None = None  # OpenCV FileStorage file (XML/YAML)
    world_to_camera: Matrix4 | None = None
    from_marker: FromMarkerSpec | None = None

    @model_validator(mode="after")
    def _one_source(self):
        if (self.intrinsics is None) == (self.calibration is None):
            raise ValueError("give exactly one of 'intrinsics' or 'calibration'")
        if (self.world_to_camera is None) == (self.from_marker is None):
            raise ValueError("give exactly one of 'world_to_camera' or 'from_marker'")
        return self


class BackgroundSpec(Strict):
    image: str | None = None  # PNG/JPEG (sRGB) or EXR/HDR (linear)
    render_real_scene: Flag = False  # use a render of the real scene alone as the photo

    @model_validator(mode="after")
    def _one_source(self):
        if (self.image is None) == (not self.render_real_scene):
            raise ValueError("give exactly one of 'image' or 'render_real_scene = true'")
        return self


class ObjectSpec(Strict):
    name: str = ""
    mesh: str | None = None  # OBJ/PLY/glTF/GLB path
    shape: Literal["quad", "box", "sphere"] | None = None
    size: list[Annotated[float, Field(strict=True, gt=0.0, le=MAX_COORDINATE, allow_inf_nan=False)]] | None = None
    object_to_world: Matrix4 = IDENTITY
    # "from_photo" (real objects only): estimated from the background photo under the
    # (registered) lights, one RGB value per mesh (deltafield.capture.registration).
    albedo: RGB | Literal["mesh", "from_photo"] = (0.8, 0.8, 0.8)
    # Shading normals: "smooth", the mesh's own vertex normals (a file's; the sphere's
    # analytic ones) or, where it has none, computed with a crease angle; "flat", its
    # face normals (scene/normals.py).
    normals: Literal["smooth", "flat"] = "smooth"

    @model_validator(mode="after")
    def _one_geometry(self):
        if (self.mesh is None) == (self.shape is None):
            raise ValueError("give exactly one of 'mesh' or 'shape'")
        expected = {"quad": 2, "box": 3, "sphere": 1}.get(self.shape or "", None)
        if self.shape is not None and (self.size is None or len(self.size) != expected):
            raise ValueError(f"shape '{self.shape}' needs size with {expected} value(s)")
        if isinstance(self.albedo, tuple) and max(self.albedo) > 1.0:
            raise ValueError("albedo must be 3 values in [0, 1], \"mesh\" or \"from_photo\"")
        return self


class DirectionalSpec(Strict):
    type: Literal["directional"]
    direction: Vec3  # travel direction
    irradiance: RGB  # W/m^2
    # a disc seen from the scene, for soft shadows (docs/scene-format.md; the shadow maps' penumbra model
    # is made for small discs: 30 degrees at most, a window near the scene)
    angular_radius_deg: Annotated[float, Field(strict=True, ge=0.0, le=30.0)] = 0.0


class SpotSpec(Strict):
    type: Literal["spot"]
    position: Vec3
    direction: Vec3
    intensity: RGB  # W/sr
    inner_deg: Annotated[float, Field(strict=True, ge=0.0, le=89.0)] = 30.0
    outer_deg: Annotated[float, Field(strict=True, gt=0.0, le=89.0)] = 40.0


class _ProbeImage(Strict):
    """A probe image and how its pixels map to world directions (docs/probe.md)."""

    path: str
    model: str = "latlong"
    rotate_deg: Finite = 0.0  # about world +y, positive turns +z towards +x (docs/probe.md)
    # The fisheye camera's orientation: 3x3 camera-to-world rotation (rows), default
    # looking straight up (docs/probe.md); mirror reads the image flipped left-right.
    camera_to_world: tuple[Vec3, Vec3, Vec3] | None = None
    mirror: Flag = False
    min_elevation_deg: Annotated[float, Field(strict=True, ge=-90.0, le=90.0)] | None = None
    center: tuple[Finite, Finite] | None = None
    radius: Annotated[float, Field(strict=True, gt=0.0, le=MAX_COORDINATE, allow_inf_nan=False)] | None = None
    calibration: str | None = None


class ProbeSpec(_ProbeImage):
    """The probe median-cut into K directional lights at load, for every method."""

    type: Literal["probe"]
    lights: Annotated[int, Field(strict=True, ge=1, le=4096)] = 16


class EnvironmentSpec(_ProbeImage):
    """The probe as one light at infinity: dvct's cones read it; the methods that
    need point lights get its median cut into ``settings.environment_lights``."""

    type: Literal["environment"]
    scale: NonNeg = 1.0  # multiplies the image (exposure)


LightSpec = Annotated[DirectionalSpec | SpotSpec | ProbeSpec | EnvironmentSpec, Field(discriminator="type")]


class VolumeSpec(Strict):
    min: Vec3
    max: Vec3

    @model_validator(mode="after")
    def _ordered(self):
        if any(hi <= lo for lo, hi in zip(self.min, self.max)):
            raise ValueError("max must exceed min on every axis")
        return self


# The scene format's version. A file written by a newer deltafield (``deltafield view``
# writes it) says so, and this one refuses it with that reason, before it reports any
# key it does not know. Files without it are version 1.
FORMAT_VERSION = 1


class _SceneSpec(Strict):
    """The scene file but its ``[settings]``, whose model follows the registered
    methods (:func:`scene_spec_model` adds it)."""

    format_version: Annotated[int, Field(ge=1, le=FORMAT_VERSION, strict=True)] = FORMAT_VERSION
    camera: CameraSpec
    background: BackgroundSpec

    @model_validator(mode="before")
    @classmethod
    def _newer_format(cls, data):
        version = data.get("format_version") if isinstance(data, dict) else None
        if isinstance(version, int) and not isinstance(version, bool) and version > FORMAT_VERSION:
            raise ValueError(f"format_version = {version}: saved by a newer deltafield (this one reads format "
                             f"{FORMAT_VERSION}); update deltafield to read it")
        return data
    real: list[ObjectSpec] = Field(min_length=1)
    synthetic: list[ObjectSpec] = Field(default_factory=list)
    lights: list[LightSpec] = Field(min_length=1)
    settings: BaseModel = Field(default=None)  # replaced by scene_spec_model
    volume: VolumeSpec | None = None

    @model_validator(mode="after")
    def _one_environment(self):
        if sum(light.type == "environment" for light in self.lights) > 1:
            raise ValueError("lights: at most one environment light")
        return self

    @model_validator(mode="after")
    def _photo_registration(self):
        for i, o in enumerate(self.synthetic):
            if o.albedo == "from_photo":
                raise ValueError(f"synthetic[{i}].albedo = \"from_photo\" is only for real objects")
        uses_photo = self.settings.light_registration != "off" or any(o.albedo == "from_photo" for o in self.real)
        if uses_photo and self.background.image is None:
            raise ValueError("light_registration and albedo = \"from_photo\" need a background image")
        return self


_SCENE_MODELS: dict = {}


def scene_spec_model():
    """The scene file's model with ``[settings]`` for the methods registered now."""
    generation = registry_generation()
    if generation not in _SCENE_MODELS:
        _SCENE_MODELS.clear()
        settings = settings_model()
        _SCENE_MODELS[generation] = create_model(
            "SceneSpec", __base__=_SceneSpec, settings=(settings, Field(default_factory=settings)))
    return _SCENE_MODELS[generation]


def __getattr__(name: str):
    # SceneSpec and SettingsSpec as they are for the methods registered now.
    if name == "SceneSpec":
        return scene_spec_model()
    if name == "SettingsSpec":
        return settings_model()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
