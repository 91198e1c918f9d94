"""The scene as the viewer edits it: the TOML file's own keys, every change the
page asks for checked by the scene schema (``scene/schema.py``), and the
:class:`~deltafield.scene.model.Scene` built from them by the loader's own
functions, so that the file :meth:`SceneDocument.to_toml` writes loads back to
exactly the scene the viewer renders (and so renders the same bytes).

What the page may change: a synthetic object's placement (:class:`Placement`),
a light's direction and intensity, a probe's or environment's rotation and
scale, and the settings. It names no file: the only files the document reads
are the scene's own (a probe re-sampled when it turns), and it writes only
under the output folder, by name (:func:`checked_name`).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import TypeAdapter, ValidationError

from ..errors import InputError
from ..scene import loader
from ..scene.model import DirectionalLight, Scene, SpotLight
from ..scene.reading import object_transform, read_scene_text
from ..scene.schema import FORMAT_VERSION, LightSpec, ObjectSpec, scene_spec_model
from ..scene.settings import common_declarations, method_declarations, unused_settings
from ..scene.settings_schema import settings_model

# Every key of the schema that names a file, as (table, [index,] key) paths; a
# saved scene lives in the output folder, so these are rewritten relative to it.
# tests/test_viewer.py checks this against the schema's string fields.
PATH_FIELDS = (("camera", "calibration"), ("camera", "from_marker", "image"), ("camera", "from_marker", "marker"),
               ("background", "image"), ("real", "*", "mesh"), ("synthetic", "*", "mesh"),
               ("lights", "*", "path"), ("lights", "*", "calibration"))

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")
_LIGHT = TypeAdapter(LightSpec)
_UNION_TAGS = {"directional", "spot", "probe", "environment"}


def checked_name(name: str) -> str:
    """A file name the page gives (save, screenshot): letters, digits, ``_`` and
    ``-`` only, so that it can name nothing outside the output folder."""
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise InputError(f"name {name!r}: use 1-64 letters, digits, '_' or '-' (a name, not a path)")
    return name


def describe(prefix: str, exc: ValidationError) -> str:
    """The first schema error as one line naming the field (``lights[0].irradiance[1]: ...``)."""
    err = exc.errors()[0]
    field = prefix
    for part in err["loc"]:
        if isinstance(part, int):
            field += f"[{part}]"
        elif part not in _UNION_TAGS:
            field += f".{part}" if field else str(part)
    message = err["msg"].removeprefix("Value error, ")
    return f"{field}: {message}" if field else message


@dataclass(frozen=True)
class Placement:
    """Where the page has put a synthetic object, relative to the file's
    placement: its pivot (the middle of its footprint, on its lowest point)
    moved to ``x_m``, ``z_m`` in the ground plane (world +y up, so y stays), the
    object turned by ``yaw_deg`` about +y (positive turns +z towards +x) and
    scaled by ``scale`` about the pivot."""

    x_m: float
    z_m: float
    yaw_deg: float = 0.0
    scale: float = 1.0


def pivot_world(mesh) -> np.ndarray:
    """The middle of a mesh's footprint at its lowest point (where it stands)."""
    lo, hi = mesh.bounds_world()
    return np.array([0.5 * (lo[0] + hi[0]), lo[1], 0.5 * (lo[2] + hi[2])])


def placed_transform(object_to_world: np.ndarray, pivot: np.ndarray, placement: Placement) -> np.ndarray:
    """``T(placement) R_y(yaw) S(scale) T(-pivot)`` applied after the file's transform."""
    yaw = math.radians(placement.yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    turn = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]) * placement.scale
    m = np.eye(4)
    m[:3, :3] = turn
    target = np.array([placement.x_m, pivot[1], placement.z_m])
    m[:3, 3] = target - turn @ pivot
    return m @ object_to_world


def towards_light(direction) -> tuple[float, float]:
    """(azimuth, elevation) in degrees of the direction towards a light that
    travels along ``direction``: azimuth from +z towards +x, elevation above the
    ground plane."""
    d = -np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    return math.degrees(math.atan2(d[0], d[2])), math.degrees(math.asin(max(-1.0, min(1.0, d[1]))))


def travel_direction(azimuth_deg: float, elevation_deg: float) -> list[float]:
    """The inverse of :func:`towards_light`: the unit travel direction."""
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    return [-math.sin(az) * math.cos(el), -math.sin(el), -math.cos(az) * math.cos(el)]


def _intensity_key(spec: dict) -> str | None:
    return {"directional": "irradiance", "spot": "intensity"}.get(spec["type"])


class SceneDocument:
    """A TOML scene and the changes the page made to it (not thread-safe: the
    viewer holds a lock around it)."""

    def __init__(self, raw: dict, scene: Scene, base_dir: Path, text: str | None = None):
        self.raw = copy.deepcopy(raw)
        self.text = text  # the file's own text (its comments are kept when saving)
        self.path: Path | None = None  # the file (None: the demo)
        self.base_dir = Path(os.path.abspath(base_dir))
        self.source = scene.source
        self.loaded = scene
        spec = scene_spec_model().model_validate(raw)
        self.light_specs = copy.deepcopy(raw["lights"])  # as the file gives them; changes replace entries
        self._light_groups = [self._build_light(i, light) for i, light in enumerate(spec.lights)]
        self.placements: list[Placement | None] = [None] * len(scene.synthetic)
        self.pivots = [pivot_world(m) for m in scene.synthetic]
        self.synthetic = list(scene.synthetic)
        self.real = list(scene.real)
        self.settings = scene.settings
        self._own_settings: dict = {}  # method -> its own settings when last left, for a switch back
        self.albedo_from_photo = scene.albedo_from_photo
        self._baked_albedos: dict[int, list[float]] = {}  # real index: albedo the photo gave
        # Bumped by each accepted change: a renderer compares them with the ones it has.
        self.versions = {"lights": 0, "synthetic": 0, "settings": 0, "environment": 0}

    @classmethod
    def from_file(cls, path: str | Path) -> "SceneDocument":
        """A TOML scene, loaded (and so checked) as ``render`` loads it."""
        path = Path(path)
        if path.suffix.lower() == ".json":
            raise InputError(f"{path}: the viewer edits TOML scenes (docs/scene-format.md), not validation JSON")
        scene = loader.load_scene(path)
        text = read_scene_text(path)
        document = cls(tomllib.loads(text), scene, path.parent, text)
        document.path = path.resolve()
        return document

    @classmethod
    def from_dict(cls, raw: dict, base_dir: str | Path, source: str) -> "SceneDocument":
        """A scene given as the TOML file's tables (the built-in demo)."""
        try:
            spec = scene_spec_model().model_validate(raw)
        except ValidationError as exc:
            raise InputError(f"{source}: {describe('', exc)}") from None
        return cls(raw, loader.build_scene(spec, Path(base_dir), source), Path(base_dir))

    # -- building the scene, as the loader does ---------------------------------
    def _resolve(self, p: str) -> Path:
        q = Path(p)
        return q if q.is_absolute() else self.base_dir / q

    def _build_light(self, index: int, spec):
        """The model lights of one ``[[lights]]`` entry (an EnvironmentLight for an environment)."""
        if spec.type == "environment":
            return loader.environment_from_spec(spec, self._resolve, f"lights[{index}]", self.source)
        return loader.lights_from_spec(spec, self._resolve, f"lights[{index}]", self.source)

    @property
    def lights(self) -> list:
        return [light for group, spec in zip(self._light_groups, self.light_specs) if spec["type"] != "environment"
                for light in group]

    @property
    def environment(self):
        return next((group for group, spec in zip(self._light_groups, self.light_specs)
                     if spec["type"] == "environment"), None)

    def scene(self) -> Scene:
        """The scene as it stands now (a new object; its arrays are shared, never changed)."""
        changes = dict(synthetic=list(self.synthetic), real=list(self.real), lights=self.lights,
                       settings=self.settings, albedo_from_photo=self.albedo_from_photo)
        if any(spec["type"] == "environment" for spec in self.light_specs):
            changes["environment"] = self.environment
        return dataclasses.replace(self.loaded, **changes)

    # -- changes the page asks for ----------------------------------------------
    def move_object(self, index: int, placement: Placement) -> bool:
        """Place synthetic object ``index``; False where nothing changed."""
        self._check_index(index, self.synthetic, "synthetic")
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in dataclasses.astuple(placement)):
            raise InputError(f"synthetic[{index}]: the placement must be finite numbers, got {placement}")
        if not placement.scale > 0.0:
            raise InputError(f"synthetic[{index}]: scale must be > 0, got {placement.scale:g}")
        if placement == self.placements[index]:
            return False
        original = self.loaded.synthetic[index]
        rows = placed_transform(original.object_to_world, self.pivots[index], placement).tolist()
        raw_object = self.raw["synthetic"][index] | {"object_to_world": rows}
        try:
            ObjectSpec.model_validate(raw_object)
        except ValidationError as exc:
            raise InputError(describe(f"synthetic[{index}]", exc)) from None
        matrix = object_transform(rows, f"synthetic[{index}].object_to_world")
        self.placements[index] = placement
        self.synthetic[index] = original.with_transform(matrix)
        self.versions["synthetic"] += 1
        return True

    def set_light(self, index: int, **values) -> bool:
        """Change light ``index``: ``azimuth_deg`` / ``elevation_deg`` (towards the
        light) and ``intensity`` (its brightest channel, W/m^2 or W/sr, colour
        kept) for directional and spot lights, ``angular_radius_deg`` (its disc)
        for directional ones; ``rotate_deg`` for a probe,
        ``rotate_deg`` and ``scale`` for an environment. False where nothing changed."""
        self._check_index(index, self.light_specs, "lights")
        spec = dict(self.light_specs[index])
        allowed = {"directional": {"azimuth_deg", "elevation_deg", "intensity", "angular_radius_deg"},
                   "spot": {"azimuth_deg", "elevation_deg", "intensity"},
                   "probe": {"rotate_deg"}, "environment": {"rotate_deg", "scale"}}[spec["type"]]
        unknown = sorted(set(values) - allowed)
        if unknown:
            raise InputError(f"lights[{index}]: a {spec['type']} light has no {', '.join(unknown)}")
        for key in values.keys() & {"azimuth_deg", "elevation_deg", "intensity"}:
            if not isinstance(values[key], (int, float)) or not math.isfinite(values[key]):
                raise InputError(f"lights[{index}].{key}: must be a finite number, got {values[key]!r}")
        if values.keys() & {"azimuth_deg", "elevation_deg"}:
            azimuth, elevation = towards_light(spec["direction"])
            spec["direction"] = travel_direction(values.get("azimuth_deg", azimuth),
                                                 values.get("elevation_deg", elevation))
        if "intensity" in values:
            key = _intensity_key(spec)
            rgb = np.asarray(spec[key], dtype=np.float64)
            peak = float(rgb.max())
            colour = rgb / peak if peak > 0.0 else np.ones(3)
            spec[key] = [float(c * values["intensity"]) for c in colour]
        spec.update({k: values[k] for k in values.keys() & {"rotate_deg", "scale", "angular_radius_deg"}})
        if spec == self.light_specs[index]:
            return False
        try:
            model = _LIGHT.validate_python(spec)
        except ValidationError as exc:
            raise InputError(describe(f"lights[{index}]", exc)) from None
        group = self._build_light(index, model)
        self.light_specs[index] = spec
        self._light_groups[index] = group
        self.versions["environment" if spec["type"] == "environment" else "lights"] += 1
        return True

    def set_settings(self, **values) -> bool:
        """Change settings (by name); checked by the ``[settings]`` schema, and a
        setting the method does not read is refused. False where nothing changed."""
        merged = self.settings.flat() | values
        try:
            spec = settings_model().model_validate(merged)
        except ValidationError as exc:
            raise InputError(describe("settings", exc)) from None
        for name in unused_settings(spec.method, [n for n in values if n != "method"]):
            raise InputError(f"settings.{name}: the {spec.method} method does not read it")
        base = self.settings
        if spec.method != base.method and spec.method in self._own_settings:  # back to a method: as it was left
            base = dataclasses.replace(base, method=spec.method, method_settings=self._own_settings[spec.method])
        try:
            settings = base.replace(**values)
        except ValueError as exc:  # a rule between the method's settings
            raise InputError(f"settings: {exc}") from None
        self._own_settings[self.settings.method] = self.settings.method_settings
        if settings == self.settings:
            return False
        self.settings = settings
        self.versions["settings"] += 1
        return True

    @staticmethod
    def _check_index(index, items, table: str) -> None:
        if not isinstance(index, int) or not 0 <= index < len(items):
            raise InputError(f"{table}[{index}]: there is no such entry (the scene has {len(items)})")

    # -- the photo's registration, made part of the scene -------------------------
    def bake_registration(self, registered: Scene) -> None:
        """Take the lights and albedos a renderer registered to the photo as the
        scene's own (explicit lights, ``light_registration = "off"``, albedo values):
        the registration fits the pixels inside the light volume, which follows
        O, so registering again after each move would change the lights under
        the user's hands, and a saved scene would not render what was shown."""
        if self.settings.light_registration != "off":
            if any(spec["type"] in ("probe", "environment") for spec in self.light_specs):
                raise InputError(f"{self.source}: the viewer takes light_registration with directional and spot "
                                 "lights only (register the probe's lights with `deltafield render` first)")
            specs = []
            for light in registered.lights:
                if isinstance(light, DirectionalLight):
                    specs.append({"type": "directional", "direction": light.direction_world.tolist(),
                                  "irradiance": light.irradiance_w_m2.tolist(),
                                  "angular_radius_deg": float(light.angular_radius_deg)})
                elif isinstance(light, SpotLight):
                    specs.append({"type": "spot", "position": light.position_world.tolist(),
                                  "direction": light.direction_world.tolist(),
                                  "intensity": light.intensity_w_sr.tolist(), "inner_deg": float(light.inner_deg),
                                  "outer_deg": float(light.outer_deg)})
            self.light_specs = specs
            self._light_groups = [self._build_light(i, _LIGHT.validate_python(s)) for i, s in enumerate(specs)]
            self.settings = dataclasses.replace(self.settings, light_registration="off")
        for i in self.albedo_from_photo:
            albedo = [float(c) for c in registered.real[i].albedo_rgb]
            self._baked_albedos[i] = albedo
            self.real[i] = dataclasses.replace(self.real[i], albedo_rgb=np.array(albedo, dtype=np.float64))
        self.albedo_from_photo = ()

    # -- the scene file ------------------------------------------------------------
    def saved_settings(self) -> dict:
        """``[settings]``: the method, and each setting it reads that differs from
        its default or that the file gave; the method's own by flat key, or in its
        ``[settings.<method>]`` table where the file has one (as a dict there)."""
        given = self.raw.get("settings", {})
        method = self.settings.method
        in_table = isinstance(given.get(method), dict)
        table_given = set(given[method]) if in_table else set()
        out, own = {}, {}
        for d in common_declarations():
            value = getattr(self.settings, d.name)
            if value != d.default or d.name in given:
                out[d.name] = value
        for d in method_declarations(method):
            value = getattr(self.settings.method_settings, d.name)
            if value != d.default or d.flat in given or d.name in table_given:
                if in_table:
                    own[d.name] = value
                else:
                    out[d.flat] = value
        if own:
            out[method] = own
        return out

    def to_toml(self, out_dir: str | Path) -> str:
        """The scene as a TOML file to be saved in ``out_dir``: the original file
        with its comments and layout (tomlkit), the changed values put in, the
        paths relative to ``out_dir`` (absolute ones stay)."""
        import tomlkit

        if self.text is not None:
            doc = tomlkit.parse(self.text)
        else:
            doc = tomlkit.document()
            doc.update(copy.deepcopy(self.raw))
        doc.pop("format_version", None)
        original = self.raw["lights"]
        if len(self.light_specs) == len(original) and all(a["type"] == b["type"] for a, b in
                                                          zip(self.light_specs, original)):
            for table, spec, old in zip(doc["lights"], self.light_specs, original):
                for key, value in spec.items():
                    if old.get(key) != value:
                        table[key] = value
        else:  # the registration made explicit lights of them
            lights = tomlkit.aot()
            for spec in self.light_specs:
                table = tomlkit.table()
                table.update(spec)
                lights.append(table)
            doc["lights"] = lights
        for i, placement in enumerate(self.placements):
            if placement is not None:
                doc["synthetic"][i]["object_to_world"] = self.synthetic[i].object_to_world.tolist()
        for i, albedo in self._baked_albedos.items():
            doc["real"][i]["albedo"] = albedo
        settings = self.saved_settings()
        if "settings" in doc:
            table = doc["settings"]
            for key in [k for k in table if k not in settings]:
                del table[key]
            for key, value in settings.items():
                if isinstance(value, dict) and isinstance(table.get(key), dict):  # the method's own table
                    for name in [k for k in table[key] if k not in value]:
                        del table[key][name]
                    for name, own in value.items():
                        if table[key].get(name) != own:
                            table[key][name] = own
                elif table.get(key) != value:
                    table[key] = value
        elif settings:
            doc["settings"] = settings
        out_dir = Path(os.path.abspath(out_dir))
        for path in PATH_FIELDS:
            _rewrite_paths(doc, path, lambda p: self._relative_to(p, out_dir))
        return (f"# Saved by deltafield view from {self.source} (docs/viewer.md).\n"
                f"format_version = {FORMAT_VERSION}\n\n" + tomlkit.dumps(doc))

    def _relative_to(self, value: str, out_dir: Path) -> str:
        if value.upper().startswith("DICT_") or Path(value).is_absolute():  # a marker dictionary; a fixed place
            return value
        return Path(os.path.relpath(self._resolve(value), out_dir)).as_posix()


def _rewrite_paths(node, path: tuple, rewrite) -> None:
    """Apply ``rewrite`` to the string at ``path`` (``"*"``: every list item) where present."""
    key, rest = path[0], path[1:]
    if key == "*":
        items = node if isinstance(node, list) else []
        for item in items:
            _rewrite_paths(item, rest, rewrite)
        return
    if not isinstance(node, dict) or key not in node:
        return
    if rest:
        _rewrite_paths(node[key], rest, rewrite)
    elif isinstance(node[key], str):
        node[key] = rewrite(node[key])


def demo_document(width: int = 640, height: int = 480) -> SceneDocument:
    """The built-in demo scene (``deltafield.scene.demo``) as a scene document:
    its shapes, camera and light written as a TOML file's tables."""
    from ..scene.demo import demo_scene

    demo = demo_scene(width, height)
    cam = demo.camera

    def shape(mesh) -> dict:
        v = np.asarray(mesh.vertices_obj)
        if len(v) == 4:  # the demo's quads: corners (+-a, 0, +-b)
            size = [2.0 * float(np.abs(v[:, 0]).max()), 2.0 * float(np.abs(v[:, 2]).max())]
            kind = "quad"
        else:  # its sphere: an icosphere as the schema's "sphere" makes it
            size, kind = [float(np.round(np.linalg.norm(v, axis=1).max(), 9))], "sphere"
        return {"name": mesh.name, "shape": kind, "size": size, "object_to_world": mesh.object_to_world.tolist(),
                "albedo": [float(c) for c in mesh.albedo_rgb]}

    light = demo.lights[0]
    raw = {
        "camera": {"width": width, "height": height,
                   "intrinsics": {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy},
                   "world_to_camera": cam.world_to_camera.tolist()},
        "background": {"render_real_scene": True},
        "real": [shape(m) for m in demo.real],
        "synthetic": [shape(m) for m in demo.synthetic],
        "lights": [{"type": "directional", "direction": light.direction_world.tolist(),
                    "irradiance": light.irradiance_w_m2.tolist()}],
    }
    return SceneDocument.from_dict(raw, Path.cwd(), "<demo>")
