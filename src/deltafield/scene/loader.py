"""Scene file -> Scene: :func:`load_scene` reads both formats, TOML scenes
(docs/scene-format.md, read here) and gt-scene/1 JSON (``shared/validation/SCHEMA.md``,
read by :mod:`.gtjson`). Every bad input becomes one InputError naming the file, the
field (and, in TOML, its line) at fault."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import ValidationError

from ..capture.calibration import fit_intrinsics_to_image, read_camera_calibration
from ..capture.marker import pose_from_marker
from .environment import lights_from_probe, load_environment
from ..errors import InputError
from ..imageio import read_image_linear, srgb_to_linear
from .gtjson import load_gt_scene
from .model import Camera, DirectionalLight, MeshInstance, Scene, Settings, SpotLight, VolumeBounds
from .reading import (intrinsic_matrix, object_transform, placed_mesh, read_mesh, read_scene_text, rigid_pose,
                      shape_mesh, shape_normals, unit_vector)
from .schema import FromMarkerSpec, ObjectSpec, scene_spec_model
from .settings_schema import SettingsProblem, resolve_settings

# A hand-written camera pose carries a few digits: its rotation may be this far from orthonormal.
_ROTATION_TOLERANCE = 1e-4


def load_scene(path: str | Path, background: Literal["mu"] | None = "mu") -> Scene:
    """Load a scene file: ``.json`` a gt-scene/1 file, any other suffix a TOML scene.

    ``background`` is for gt-scene files (see :func:`.gtjson.load_gt_scene`): "mu" (the
    default) the ``mu`` of the ``gt.npz`` beside the JSON, None a black background. A
    TOML scene names its own background (``[background]``) and ignores it.
    """
    path = Path(path)
    if path.suffix.lower() == ".json":
        return load_gt_scene(path, background=background)
    text = read_scene_text(path)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None
    except RecursionError:
        raise InputError(f"{path}: not a scene: nested too deeply to read") from None
    try:
        spec = scene_spec_model().model_validate(raw)
    except ValidationError as exc:
        raise InputError(_describe(path, text, exc, raw)) from None
    try:
        settings = resolve_settings(spec.settings)
    except SettingsProblem as problem:
        line = _line_of(text, ["settings", *problem.loc])
        where = f"{path}:{line}" if line else str(path)
        raise InputError(f"{where}: {settings_key(problem)}: {problem.message}") from None
    return build_scene(spec, path.parent, str(path), settings)


def settings_key(problem: SettingsProblem) -> str:
    """The key a settings problem names, as the file writes it (``settings.dvct.cones``)."""
    return ".".join(["settings", *problem.loc])


def _describe(path: Path, text: str, exc: ValidationError, raw=None) -> str:
    errors = exc.errors()
    # A misspelled required key shows as both missing and unknown: name the typo.
    err = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
    loc = _keys_of(err["loc"], raw)
    field = ".".join(f"[{p}]" if isinstance(p, int) else _shown_key(p) for p in loc).replace(".[", "[")
    line = _line_of(text, loc)
    where = f"{path}:{line}" if line else str(path)
    if err["type"] == "extra_forbidden":
        return f"{where}: unknown key '{field}'"
    if err["type"] == "missing":
        return f"{where}: missing required key '{field}'"
    message = err["msg"].removeprefix("Value error, ")
    return f"{where}: {field or 'scene'}: {message}"


# Tags pydantic adds to locations inside discriminated unions (the lights' types);
# a union's other members are tagged by their type, never a key's name
# ("tuple[constrained-float, ...]", "literal['mesh']").
_UNION_TAGS = {"directional", "spot", "probe", "environment"}


def _is_union_tag(part: str) -> bool:
    return part in _UNION_TAGS or not part.isidentifier()


def _keys_of(loc, raw) -> list:
    """The parts of a pydantic location that are the file's keys and indices:
    walked through the parsed file where there is one (a key may be any
    string, "has space" too), else without the union tags."""
    if raw is None:
        return [p for p in loc if not (isinstance(p, str) and _is_union_tag(p))]
    keys, node = [], raw
    for part in loc:
        if isinstance(part, int) and isinstance(node, list) and 0 <= part < len(node):
            keys.append(part)
            node = node[part]
        elif isinstance(part, str) and isinstance(node, dict) and part in node:
            keys.append(part)
            node = node[part]
        elif isinstance(part, str) and _is_union_tag(part):
            continue
        else:  # below the data (a missing key): what pydantic names
            keys.append(part)
            node = None
    return keys


def _shown_key(key: str) -> str:
    """A key as the file would write it: bare where it can be, else quoted, with
    anything unprintable escaped (a message is one line, and no terminal codes)."""
    if re.fullmatch(r"[A-Za-z0-9_\-]+", key):
        return key
    return '"' + key.encode("unicode_escape").decode("ascii").replace('"', '\\"') + '"'


_HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.\-]+)\s*\]\]?")
_KEY = re.compile(r"""("[^"\n]*"|'[^'\n]*'|[A-Za-z0-9_\-]+)\s*=""")


def _line_of(text: str, loc: list) -> int | None:
    """Best-effort line number of the key at ``loc`` (TOML parsers keep none)."""
    keys = [p for p in loc if isinstance(p, str)]
    indices = [p for p in loc if isinstance(p, int)]
    if not keys:
        return None
    counts: dict[str, int] = {}
    table: list[str] = []
    table_index: int | None = None
    best = None
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.split("#", 1)[0]
        header = _HEADER.match(stripped)
        if header:
            table = header.group(2).split(".")
            if header.group(1) == "[[":
                counts[header.group(2)] = counts.get(header.group(2), -1) + 1
                table_index = counts[header.group(2)]
            else:
                table_index = None
            if table == keys and (not indices or table_index == indices[0]):
                best = best or number
            continue
        for key in _KEY.findall(stripped):
            if key[:1] in "\"'":
                key = key[1:-1] if key[:1] == "'" else _toml_basic_string(key[1:-1])
            path = table + [key]
            if table_index is not None and indices and table_index != indices[0]:
                continue
            if path == keys[: len(path)] and key == keys[-1]:
                return number
            if key == keys[-1] and set(table) <= set(keys):
                best = best or number
    return best


def _toml_basic_string(body: str) -> str:
    """A TOML basic string's value (its escapes read), or the body as it is."""
    try:
        return tomllib.loads(f'k = "{body}"')["k"]
    except tomllib.TOMLDecodeError:
        return body


def build_scene(spec, base: Path, source: str, settings: Settings | None = None) -> Scene:
    """The Scene of a validated file (``spec``, of :func:`.schema.scene_spec_model`);
    ``settings`` its resolved ``[settings]`` (default: resolved here, InputError naming the key)."""
    if settings is None:
        try:
            settings = resolve_settings(spec.settings)
        except SettingsProblem as problem:
            raise InputError(f"{source}: {settings_key(problem)}: {problem.message}") from None

    def resolve(p: str) -> Path:
        q = Path(p)
        return q if q.is_absolute() else base / q

    camera = _camera(spec, resolve, source)
    real = [_object(o, resolve, f"real[{i}]", source) for i, o in enumerate(spec.real)]
    synthetic = [_object(o, resolve, f"synthetic[{i}]", source) for i, o in enumerate(spec.synthetic)]
    lights, environment = [], None
    for i, light in enumerate(spec.lights):
        if light.type == "environment":
            environment = environment_from_spec(light, resolve, f"lights[{i}]", source)
        else:
            lights.extend(lights_from_spec(light, resolve, f"lights[{i}]", source))
    volume = None if spec.volume is None else VolumeBounds(np.array(spec.volume.min), np.array(spec.volume.max))
    h, w = camera.height, camera.width
    if spec.background.image is not None:
        image_path = resolve(spec.background.image)
        background = read_image_linear(image_path)
        if background.shape[:2] != (h, w):
            raise InputError(f"{image_path}: background is {background.shape[1]}x{background.shape[0]} "
                             f"but camera.width x camera.height is {w}x{h}")
    else:
        background = np.zeros((h, w, 3), np.float32)
    return Scene(camera, background, real, synthetic, lights, settings, volume, source,
                 render_background=spec.background.render_real_scene,
                 albedo_from_photo=tuple(i for i, o in enumerate(spec.real) if o.albedo == "from_photo"),
                 environment=environment)


def _camera(spec, resolve, source: str) -> Camera:
    c = spec.camera
    if c.calibration is not None:
        calibration = read_camera_calibration(resolve(c.calibration))
        # The renderer's camera is fx, fy, cx, cy (model.Camera): a skew would be dropped
        # from the render but kept by the lens remap.
        if abs(calibration.K[0, 1]) > 1e-6 * calibration.K[0, 0]:
            raise InputError(f"{calibration.source}: camera matrix has a skew ({calibration.K[0, 1]:g} px); "
                             f"{source}: camera.calibration needs a camera without one")
        # The camera matrix must be in pixels of camera.width x camera.height (the background's size).
        k = fit_intrinsics_to_image(calibration.K, calibration.image_size, c.width, c.height,
                                    calibration_name=calibration.source,
                                    image_name=f"the camera ({source}: camera.width, camera.height)")
        dist = calibration.distortion
    else:
        i = c.intrinsics
        k = intrinsic_matrix(i.fx, i.fy, i.cx, i.cy)
        dist = np.array(i.distortion, dtype=np.float64) if i.distortion else np.zeros(5)
        if dist.size not in (4, 5, 8, 12, 14):
            raise InputError(f"{source}: camera.intrinsics.distortion: needs 4, 5, 8, 12 or 14 values")
    if c.world_to_camera is not None:
        pose = rigid_pose(c.world_to_camera, f"{source}: camera.world_to_camera", _ROTATION_TOLERANCE)
    else:
        pose = _pose_from_marker(c.from_marker, k, dist, (c.width, c.height), resolve, source)
    return Camera(c.width, c.height, k, dist, pose)


def _pose_from_marker(spec: FromMarkerSpec, k, dist, size, resolve, source: str) -> np.ndarray:
    marker = spec.marker
    if not marker.upper().startswith("DICT_"):
        marker = str(resolve(marker))
    # k is in pixels of the camera's size: a marker photo of another size gets it scaled or refused.
    result = pose_from_marker(resolve(spec.image), (k, dist), marker, spec.size_m, calibration_image_size=size,
                              calibration_name=f"{source}: camera")
    return np.asarray(result.world_to_camera, dtype=np.float64)


def _object(o: ObjectSpec, resolve, field: str, source: str) -> MeshInstance:
    uv = texture = None
    # "from_photo": a placeholder until registration (any positive value; see api.prepare).
    albedo = np.array(o.albedo if isinstance(o.albedo, tuple) else (0.8, 0.8, 0.8), dtype=np.float64)
    if o.shape is not None:
        verts, faces = shape_mesh(o.shape, o.size)
        normals = shape_normals(o.shape, verts)
    else:
        mesh, verts, faces, normals = read_mesh(resolve(o.mesh), f"{source}: {field}.mesh",
                                                material=o.albedo == "mesh")
        uv, texture, mesh_albedo = _mesh_appearance(mesh, len(verts))
        if o.albedo == "mesh":
            if texture is None and mesh_albedo is None:
                raise InputError(f"{resolve(o.mesh)}: {field}.albedo = \"mesh\" but the mesh has no material colour "
                                 "or texture")
            if mesh_albedo is not None:
                albedo = mesh_albedo
        else:
            uv = texture = None
    m = object_transform(o.object_to_world, f"{source}: {field}.object_to_world")
    # A mesh file's degenerate or far-flung geometry is the file's: name it.
    where = f"{source}: {field}" if o.mesh is None else f"{source}: {field}.mesh: {resolve(o.mesh)}"
    placed_mesh(o.name or field, verts, faces, m, where)
    return MeshInstance(o.name or field, verts, faces, m, albedo, uv, texture, normals=o.normals,
                        normals_obj=normals if o.normals == "smooth" else None)


def _mesh_appearance(mesh, n_vertices: int):
    """(uv, texture, albedo) of a loaded mesh's material, each None where it has none."""
    uv = texture = albedo = None
    visual = mesh.visual
    material = getattr(visual, "material", None)
    if material is not None:
        image = getattr(material, "baseColorTexture", None) or getattr(material, "image", None)
        uv_attr = getattr(visual, "uv", None)
        if image is not None and uv_attr is not None and len(uv_attr) == n_vertices:
            rgb = np.asarray(image.convert("RGB"), dtype=np.float32) / 255.0
            texture, uv = srgb_to_linear(rgb), np.asarray(uv_attr, dtype=np.float64)
        colour = getattr(material, "baseColorFactor", None)
        if colour is None:
            colour = getattr(material, "diffuse", None)
        if colour is not None:
            c = np.asarray(colour)[:3]
            # trimesh keeps colours as 8-bit values: 1 is 1/255 (a Kd of 0.003), not 1.0
            albedo = c / 255.0 if np.issubdtype(c.dtype, np.integer) or c.max() > 1.0 else c.astype(np.float64)
    return uv, texture, albedo


def lights_from_spec(spec, resolve, field: str, source: str):
    if spec.type == "directional":
        direction = unit_vector(spec.direction, f"{source}: {field}.direction")
        return [DirectionalLight(direction, np.array(spec.irradiance), float(spec.angular_radius_deg))]
    if spec.type == "spot":
        if spec.inner_deg > spec.outer_deg:
            raise InputError(f"{source}: {field}.inner_deg: must not exceed outer_deg")
        return [SpotLight(np.array(spec.position), unit_vector(spec.direction, f"{source}: {field}.direction"),
                          np.array(spec.intensity), spec.inner_deg, spec.outer_deg)]
    return lights_from_probe(_probe_path(spec, resolve, field, source), model=spec.model, lights=spec.lights,
                             center=spec.center, radius=spec.radius, rotate_deg=spec.rotate_deg, mirror=spec.mirror,
                             camera_to_world=None if spec.camera_to_world is None else np.array(spec.camera_to_world),
                             min_elevation_deg=spec.min_elevation_deg,
                             calibration=None if spec.calibration is None else resolve(spec.calibration))


def _probe_path(spec, resolve, field: str, source: str) -> Path:
    """A probe or environment light's image file, which must be there."""
    path = resolve(spec.path)
    if not path.is_file():
        raise InputError(f"{source}: {field}.path: {path} not found" if not path.exists() else
                         f"{source}: {field}.path: {path} is not a file")
    return path


def environment_from_spec(spec, resolve, field: str, source: str):
    """The probe as one EnvironmentLight (its image read and its mapping checked now)."""
    return load_environment(_probe_path(spec, resolve, field, source), model=spec.model, scale=spec.scale,
                            rotate_deg=spec.rotate_deg,
                            camera_to_world=None if spec.camera_to_world is None else np.array(spec.camera_to_world),
                            mirror=spec.mirror, min_elevation_deg=spec.min_elevation_deg, center=spec.center,
                            radius=spec.radius,
                            calibration=None if spec.calibration is None else resolve(spec.calibration))
