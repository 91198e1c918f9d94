"""Read the validation scenes' ``scene.json`` (format ``gt-scene/1``, see
``shared/validation/SCHEMA.md``) into the in-memory :class:`~deltafield.scene.model.Scene`:
the ``.json`` branch of :func:`deltafield.scene.loader.load_scene`, which callers use.

Every renderer (the real-time one and the Mitsuba reference) then works from the
same Scene object, so a validation scene cannot be described twice in two ways.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ..errors import InputError
from .model import Camera, DirectionalLight, MeshInstance, Scene, SpotLight
from .reading import (intrinsic_matrix, object_transform, placed_mesh, read_mesh, read_scene_text, rigid_pose,
                      shape_mesh, unit_vector)
from .environment import load_environment
from .schema import RGB, CameraSpec, DirectionalSpec, Finite, Intrinsics, Matrix4, NonNeg, ObjectSpec, Vec3

# A camera pose must be a rigid motion; JSON files carry ~16 digits, so anything
# looser than this is a mistake in the file rather than rounding.
_ROTATION_TOLERANCE = 1e-6


class _Model(BaseModel):
    # Unknown keys are ignored (SCHEMA.md), wrong types are errors.
    model_config = ConfigDict(extra="ignore")


def _as_in(model: type[BaseModel], name: str):
    """The TOML schema's declaration of ``model.name`` (type, constraints, default), for
    a gt-scene key that means the same."""
    info = model.model_fields[name]
    return Annotated[info.annotation, info]


# Keys and values that mean what they mean in a TOML scene are declared by its schema
# (.schema): Vec3, RGB, Matrix4 (all finite), the camera's size and intrinsics, an
# analytic shape's size, a directional light. The rest is this format's own.


class _CameraJSON(_Model):
    width: _as_in(CameraSpec, "width")
    height: _as_in(CameraSpec, "height")
    fx: _as_in(Intrinsics, "fx")
    fy: _as_in(Intrinsics, "fy")
    cx: _as_in(Intrinsics, "cx")
    cy: _as_in(Intrinsics, "cy")
    world_to_camera: Matrix4


class _ObjectJSON(_Model):
    name: str | None = None
    type: Literal["mesh", "quad", "box"]
    file: str | None = None
    size: _as_in(ObjectSpec, "size")  # its count for the type is checked in _object
    object_to_world: Matrix4
    albedo: RGB  # and <= 1, checked in _object


class _DirectionalJSON(DirectionalSpec):
    model_config = ConfigDict(extra="ignore")


class _SpotJSON(_Model):
    type: Literal["spot"]
    position: Vec3
    direction: Vec3
    intensity: RGB
    cutoff_angle_deg: float = Field(strict=True, gt=0, le=180, allow_inf_nan=False)
    falloff_start_deg: float = Field(strict=True, ge=0, le=180, allow_inf_nan=False)


class _EnvironmentJSON(_Model):
    type: Literal["environment"]
    file: str
    scale: NonNeg = 1.0
    rotation_deg: Finite = 0.0


class _PointJSON(_Model):
    type: Literal["point"]
    position: Vec3
    intensity: RGB


class _SceneJSON(_Model):
    camera: _CameraJSON
    real: list[_ObjectJSON] = []
    synthetic: list[_ObjectJSON] = []
    lights: list[dict] = []


def load_gt_scene(path: str | Path, background: Literal["mu"] | None = "mu") -> Scene:
    """Load a gt-scene/1 JSON file: the ``.json`` branch of
    :func:`deltafield.scene.loader.load_scene` (call that one).

    ``background="mu"``: the background image is ``mu`` from the ``gt.npz`` next to the
    JSON (the path-traced "photo", float32); ``None``: a black background.
    """
    path = Path(path)
    text = read_scene_text(path)
    try:
        raw = json.loads(text, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    except _DuplicateKey as exc:
        raise InputError(f"{path}: key '{exc}' appears twice in one object (which one is meant?)") from None
    except RecursionError:
        raise InputError(f"{path}: not a scene: nested too deeply to read") from None
    if not isinstance(raw, dict):
        raise InputError(f"{path}: top level must be a JSON object")
    units = raw.get("units", "meters")
    if units != "meters":
        raise InputError(f"{path}: units: only \"meters\" is supported, got {units!r}")

    doc = _validate(_SceneJSON, raw, path, "")
    camera = _camera(doc.camera, path)
    real = [_object(o, path, f"real[{i}]") for i, o in enumerate(doc.real)]
    synthetic = [_object(o, path, f"synthetic[{i}]") for i, o in enumerate(doc.synthetic)]
    if not real and not synthetic:
        raise InputError(f"{path}: real, synthetic: the scene has no objects")
    lights, environment = [], None
    for i, light in enumerate(doc.lights):
        field = f"lights[{i}]"
        if isinstance(light, dict) and light.get("type") == "environment":
            if environment is not None:
                raise InputError(f"{path}: {field}: at most one environment light")
            environment = _environment(light, path, field)
        else:
            lights.append(_light(light, path, field))
    if not lights and environment is None:
        raise InputError(f"{path}: lights: the scene has no lights")

    if background == "mu":
        background_rgb = _gt_mu(path, camera)
    elif background is None:
        background_rgb = np.zeros((camera.height, camera.width, 3), dtype=np.float32)
    else:
        raise ValueError(f"background must be 'mu' or None, not {background!r}")

    return Scene(
        camera=camera,
        background_rgb=background_rgb,
        real=real,
        synthetic=synthetic,
        lights=lights,
        source=str(path),
        environment=environment,
    )


class _DuplicateKey(Exception):
    pass


def _unique_keys(pairs: list[tuple[str, object]]) -> dict:
    """A JSON object's dict; a key given twice is an error (json keeps the last one silently)."""
    out = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(key)
        out[key] = value
    return out


def _environment(raw: dict, path: Path, field: str):
    """SCHEMA.md's environment: an equirectangular file, scale, rotation about +y
    (the latlong probe mapping is that convention exactly, docs/probe.md)."""
    e = _validate(_EnvironmentJSON, raw, path, field)
    file = path.parent / e.file
    if not file.is_file():
        raise InputError(f"{path}: {field}.file: {file} not found")
    return load_environment(file, model="latlong", scale=e.scale, rotate_deg=e.rotation_deg)


def _validate(model: type[BaseModel], data, path: Path, where: str):
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = _format_loc(where, err["loc"])
        raise InputError(f"{path}: {loc}: {err['msg']}") from None


def _format_loc(where: str, loc: tuple) -> str:
    out = where
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out or "<top level>"


def _camera(cam: _CameraJSON, path: Path) -> Camera:
    return Camera(
        width=cam.width,
        height=cam.height,
        K=intrinsic_matrix(cam.fx, cam.fy, cam.cx, cam.cy),
        distortion=np.zeros(5, dtype=np.float64),
        world_to_camera=rigid_pose(cam.world_to_camera, f"{path}: camera.world_to_camera", _ROTATION_TOLERANCE),
    )


def _object(obj: _ObjectJSON, path: Path, field: str) -> MeshInstance:
    name = obj.name or field
    o2w = object_transform(obj.object_to_world, f"{path}: {field}.object_to_world")
    albedo = np.asarray(obj.albedo, dtype=np.float64)
    if np.any(albedo > 1.0):
        raise InputError(f"{path}: {field}.albedo: each component must lie in [0, 1], got {list(obj.albedo)}")

    if obj.type == "mesh":
        if not obj.file:
            raise InputError(f"{path}: {field}.file: a mesh object needs a file")
        _, vertices, faces, _ = read_mesh(path.parent / obj.file, f"{path}: {field}.file")
    else:
        want = 2 if obj.type == "quad" else 3
        if obj.size is None or len(obj.size) != want:
            raise InputError(f"{path}: {field}.size: a {obj.type} needs {want} sizes in metres")
        vertices, faces = shape_mesh(obj.type, obj.size)
    placed_mesh(name, vertices, faces, o2w, f"{path}: {field}" if obj.type != "mesh" else
                f"{path}: {field}.file: {path.parent / obj.file}")

    return MeshInstance(
        name=name,
        vertices_obj=vertices,
        faces=faces,
        object_to_world=o2w,
        albedo_rgb=albedo,
        # SCHEMA.md: the shading normal is the geometric face normal (flat shading),
        # whatever normals a mesh file holds.
        normals="flat",
    )


def _light(raw: dict, path: Path, field: str):
    kind = raw.get("type") if isinstance(raw, dict) else None
    if kind == "directional":
        d = _validate(_DirectionalJSON, raw, path, field)
        return DirectionalLight(
            direction_world=unit_vector(d.direction, f"{path}: {field}.direction"),
            irradiance_w_m2=np.asarray(d.irradiance, dtype=np.float64),
        )
    if kind == "spot":
        s = _validate(_SpotJSON, raw, path, field)
        if s.falloff_start_deg > s.cutoff_angle_deg:
            raise InputError(
                f"{path}: {field}: falloff_start_deg ({s.falloff_start_deg}) must not exceed "
                f"cutoff_angle_deg ({s.cutoff_angle_deg})"
            )
        return SpotLight(
            position_world=np.asarray(s.position, dtype=np.float64),
            direction_world=unit_vector(s.direction, f"{path}: {field}.direction"),
            intensity_w_sr=np.asarray(s.intensity, dtype=np.float64),
            inner_deg=float(s.falloff_start_deg),
            outer_deg=float(s.cutoff_angle_deg),
        )
    if kind == "point":
        # docs/design.md §3: a point light is a spot with a 180 degree cone; its axis is
        # then irrelevant.
        p = _validate(_PointJSON, raw, path, field)
        return SpotLight(
            position_world=np.asarray(p.position, dtype=np.float64),
            direction_world=np.array([0.0, -1.0, 0.0]),
            intensity_w_sr=np.asarray(p.intensity, dtype=np.float64),
            inner_deg=180.0,
            outer_deg=180.0,
        )
    raise InputError(
        f"{path}: {field}.type: unknown light type {kind!r} (expected directional, spot, point or environment)"
    )


def _gt_mu(path: Path, camera: Camera) -> np.ndarray:
    npz_path = path.parent / "gt.npz"
    if not npz_path.is_file():
        raise InputError(f"{npz_path}: not found (needed for the background 'mu' of {path})")
    try:
        with np.load(npz_path) as gt:
            mu = gt["mu"]
    except KeyError:
        raise InputError(f"{npz_path}: has no 'mu' array") from None
    except Exception as exc:  # zipfile / pickle errors of a damaged file
        raise InputError(f"{npz_path}: not a readable .npz file ({exc})") from None
    if mu.dtype.kind not in "fiu":  # complex, strings, objects: not radiance
        raise InputError(f"{npz_path}: mu holds {mu.dtype} values, not real numbers")
    if mu.shape != (camera.height, camera.width, 3):
        raise InputError(
            f"{npz_path}: mu is {mu.shape}, but the camera of {path} is {camera.height}x{camera.width}x3"
        )
    with np.errstate(over="ignore", invalid="ignore"):
        mu = mu.astype(np.float32)  # beyond float32's range becomes Inf, refused here
    if not np.all(np.isfinite(mu)):
        raise InputError(f"{npz_path}: mu holds NaN or Inf values (or values beyond float32's range)")
    return np.ascontiguousarray(mu)
