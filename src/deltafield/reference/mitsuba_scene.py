"""Translate a :class:`~deltafield.scene.model.Scene` into a Mitsuba 3 scene dictionary.

The path-traced reference is built from the very Scene object the real-time renderer
draws, so the two can never describe different scenes. Everything here follows
``shared/validation/SCHEMA.md`` ("Ground-truth rendering definition"): an OpenCV pinhole
camera with a box filter over each pixel's square; two-sided Lambertian surfaces with
the shading normals the real-time renderer draws (``scene/normals.py``: flat face
normals for the validation scenes, a mesh's smooth normals where its scene asks for
them); ``directional``, ``spot`` and (for a 180 degree spot) ``point``
lights; the ``path`` integrator with ``max_depth`` (default 3: camera ray, direct light
and one diffuse bounce) and ``hide_emitters``. Each in full: docs/reference.md, "What is
rendered".

A Mitsuba variant must be set before calling :func:`mitsuba_scene_dict` (meshes are
built as Mitsuba objects); :func:`deltafield.reference.render.select_variant` does it.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..scene.model import Camera, DirectionalLight, MeshInstance, Scene, SpotLight
from ..scene.normals import corner_normals, face_normals

# Camera ray, direct light, one diffuse bounce: what the validation scenes' gt.npz holds.
DEFAULT_MAX_DEPTH = 3

# Shape ids in the Mitsuba scene start with these, so a ray hit can be told apart.
REAL_PREFIX = "real"
SYNTHETIC_PREFIX = "synthetic"

# Near clip of the sensor, metres. Mitsuba's default (1 cm) could cut off a
# close-up object; rays simply start this far in front of the camera centre.
_NEAR_CLIP_M = 1e-4
_FAR_CLIP_M = 1e5

# Mitsuba's spot divides by (cutoff - beam_width): keep them this far apart (degrees)
# so that a hard-edged spot does not produce inf * 0 at its rim.
_MIN_SPOT_TRANSITION_DEG = 1e-3

_PINHOLE_PLUGIN = "deltafield_opencv_pinhole"


def mitsuba_scene_dict(scene: Scene, include_synthetic: bool, *, max_depth: int = DEFAULT_MAX_DEPTH) -> dict:
    """The Mitsuba scene of ``scene`` (real objects, plus the synthetic ones when
    ``include_synthetic``), ready for ``mi.load_dict``.

    mu = ``include_synthetic=False``, rho = ``include_synthetic=True``; both have the
    same sensor, lights and integrator, so rendered with the same seed they share
    their random numbers wherever a path does not touch a synthetic object.
    """
    if max_depth == 0 or max_depth < -1:
        raise InputError(f"max depth must be -1 (unlimited) or >= 1, got {max_depth}")
    out: dict = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": int(max_depth), "hide_emitters": True},
        "sensor": sensor_dict(scene.camera),
    }
    for i, mesh in enumerate(scene.real):
        key = _shape_key(REAL_PREFIX, i, mesh.name)
        out[key] = mitsuba_mesh(mesh, key)
    if include_synthetic:
        for i, mesh in enumerate(scene.synthetic):
            key = _shape_key(SYNTHETIC_PREFIX, i, mesh.name)
            out[key] = mitsuba_mesh(mesh, key)
    if not scene.lights and scene.environment is None:
        raise InputError(f"{scene.source}: the scene has no lights")
    bounds = [m.bounds_world() for m in scene.real + scene.synthetic]
    lo, hi = np.min([b[0] for b in bounds], axis=0), np.max([b[1] for b in bounds], axis=0)
    for i, light in enumerate(scene.lights):
        out[f"light_{i}"] = emitter_dict(light, 0.5 * (lo + hi), float(np.max(hi - lo)))
    if scene.environment is not None:
        out["environment"] = environment_dict(scene.environment)
    return out


def environment_dict(environment) -> dict:
    """Mitsuba's ``envmap`` of an environment light. Its image is indexed with
    column c at phi = 2 pi (c + 0.5) / W and row r at theta = pi r / (H - 1)
    (../shared/validation/SCHEMA.md, checked there against envmap.eval), in its
    own frame, turned into the world by ``to_world``. A latlong probe with the
    default orientation is passed as it is, turned by ``rotate_deg``; any other
    probe is resampled onto that grid in world directions first."""
    import mitsuba as mi

    from ..capture.fisheye.mapping import rotation_about_up

    mapping = environment.mapping
    if mapping.is_latlong and not mapping.mirror and np.allclose(mapping.camera_to_world, np.eye(3)) \
            and environment.min_elevation_deg <= -90.0:
        image = environment.scale * np.asarray(environment.image_rgb, dtype=np.float32)
        to_world = np.eye(4)
        to_world[:3, :3] = rotation_about_up(mapping.rotate_deg)
    else:
        w = int(min(2048, max(512, mapping.width)))
        h = w // 2
        phi = 2.0 * np.pi * (np.arange(w) + 0.5) / w
        theta = np.pi * np.arange(h) / (h - 1)
        st = np.sin(theta)[:, None]
        dirs = np.stack([st * np.sin(phi), np.broadcast_to(np.cos(theta)[:, None], (h, w)), -st * np.cos(phi)], -1)
        image = environment.radiance(dirs).astype(np.float32)
        to_world = np.eye(4)
    return {"type": "envmap", "bitmap": mi.Bitmap(np.ascontiguousarray(image)),
            "to_world": mi.ScalarTransform4f(to_world.tolist())}


def is_synthetic_shape_id(shape_id: str) -> bool:
    return shape_id.startswith(SYNTHETIC_PREFIX + "_")


def _shape_key(prefix: str, index: int, name: str) -> str:
    # Mitsuba ids are free-form, but keep them readable in its messages.
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in name)
    return f"{prefix}_{index}_{safe}"


# --------------------------------------------------------------------------- camera


def camera_to_world_mitsuba(camera: Camera) -> np.ndarray:
    """4x4 camera-to-world of a Mitsuba sensor that sees what the OpenCV camera sees.

    OpenCV camera axes are x right, y down, z forward; Mitsuba's are x left, y up,
    z forward (its image x grows towards -x). Both flips together are a rotation by
    180 degrees about the viewing axis, so the result is still a proper rotation.
    """
    w2c = np.asarray(camera.world_to_camera, dtype=np.float64)
    r = w2c[:3, :3]
    t = w2c[:3, 3]
    c2w_cv = np.eye(4)
    c2w_cv[:3, :3] = r.T
    c2w_cv[:3, 3] = -r.T @ t
    return c2w_cv @ np.diag([-1.0, -1.0, 1.0, 1.0])


def sensor_dict(camera: Camera, crop: tuple[int, int, int, int] | None = None) -> dict:
    """Perspective sensor matching the OpenCV intrinsics exactly; with ``crop``
    = (x0, y0, width, height) in pixels, its film renders that window of the
    image only (the same rays for those pixels: a tile of the reference).

    Square pixels (fx == fy) use Mitsuba's own ``perspective`` sensor; fx != fy cannot
    be expressed by it (its pixels are always square and it rejects a scaled
    to_world), so a small registered pinhole sensor evaluates the SCHEMA.md ray
    formula directly.
    """
    import mitsuba as mi

    if camera.has_distortion:
        raise InputError(
            f"camera has lens distortion {[round(float(c), 6) for c in camera.distortion]}; the path-traced "
            "reference models an ideal pinhole only (undistort the photo and give zero distortion)"
        )
    width, height = int(camera.width), int(camera.height)
    film = {
        "type": "hdrfilm",
        "width": width,
        "height": height,
        "pixel_format": "rgb",
        "component_format": "float32",
        # SCHEMA.md: a pixel is the radiance averaged uniformly over its square.
        "rfilter": {"type": "box"},
    }
    if crop is not None:
        film.update(crop_offset_x=int(crop[0]), crop_offset_y=int(crop[1]), crop_width=int(crop[2]),
                    crop_height=int(crop[3]))
    sampler = {"type": "independent"}
    if math.isclose(camera.fx, camera.fy, rel_tol=1e-12, abs_tol=0.0):
        # Mitsuba spreads the full film width over 2 tan(fov_x / 2) at unit depth.
        fov_x_deg = math.degrees(2.0 * math.atan(0.5 * width / camera.fx))
        # Mitsuba's film coordinates run over [0, W] with pixel i centred at i + 0.5,
        # OpenCV's pixel i is centred at i. Mitsuba shifts the film sample by the offset
        # (a fraction of the film size) before projecting, so the optical axis passes
        # through film fraction 0.5 - offset; it must be (cx + 0.5) / W.
        return {
            "type": "perspective",
            "to_world": mi.ScalarTransform4f(camera_to_world_mitsuba(camera).tolist()),
            "fov": fov_x_deg,
            "fov_axis": "x",
            "principal_point_offset_x": 0.5 - (camera.cx + 0.5) / width,
            "principal_point_offset_y": 0.5 - (camera.cy + 0.5) / height,
            "near_clip": _NEAR_CLIP_M,
            "far_clip": _FAR_CLIP_M,
            "film": film,
            "sampler": sampler,
        }
    register_pinhole_plugin()
    w2c = np.asarray(camera.world_to_camera, dtype=np.float64)
    return {
        "type": _PINHOLE_PLUGIN,
        "world_to_camera": mi.ScalarTransform4f(w2c.tolist()),
        "fx": camera.fx,
        "fy": camera.fy,
        "cx": camera.cx,
        "cy": camera.cy,
        "film": film,
        "sampler": sampler,
    }


_registered_for_variants: set[str] = set()


def register_pinhole_plugin() -> None:
    """Register the OpenCV pinhole sensor for the current Mitsuba variant (once)."""
    import drjit as dr
    import mitsuba as mi

    variant = mi.variant()
    if variant in _registered_for_variants:
        return

    class OpenCVPinhole(mi.Sensor):
        """Pinhole with separate fx, fy: the ray of image point (u, v) is
        ``normalize(R^T [(u - cx)/fx, (v - cy)/fy, 1])`` from the camera centre."""

        def __init__(self, props):
            super().__init__(props)
            w2c = np.array(props["world_to_camera"].matrix, dtype=np.float64).reshape(4, 4)
            r = w2c[:3, :3]
            self._r_t = r.T  # camera-to-world rotation
            self._centre = -r.T @ w2c[:3, 3]
            self._fx = float(props["fx"])
            self._fy = float(props["fy"])
            self._cx = float(props["cx"])
            self._cy = float(props["cy"])
            # The integrator's position samples are fractions of the film's crop
            # window (the whole film unless it renders a tile).
            crop_size, crop_offset = self.film().crop_size(), self.film().crop_offset()
            self._width = float(crop_size[0])
            self._height = float(crop_size[1])
            self._u_offset = float(crop_offset[0]) - 0.5
            self._v_offset = float(crop_offset[1]) - 0.5

        def _ray(self, time, position_sample):
            # Film fraction -> OpenCV pixel coordinates (pixel i centred at u = i).
            u = position_sample.x * self._width + self._u_offset
            v = position_sample.y * self._height + self._v_offset
            xc = (u - self._cx) / self._fx
            yc = (v - self._cy) / self._fy
            rt = self._r_t
            d = mi.Vector3f(
                rt[0, 0] * xc + rt[0, 1] * yc + rt[0, 2],
                rt[1, 0] * xc + rt[1, 1] * yc + rt[1, 2],
                rt[2, 0] * xc + rt[2, 1] * yc + rt[2, 2],
            )
            ray = mi.Ray3f(mi.Point3f(*(float(c) for c in self._centre)), dr.normalize(d))
            ray.time = time
            return ray

        def sample_ray(self, time, sample1, sample2, sample3, active=True):
            return self._ray(time, sample2), mi.Color3f(1.0)

        def sample_ray_differential(self, time, sample1, sample2, sample3, active=True):
            # Diffuse surfaces need no ray differentials.
            ray = mi.RayDifferential3f(self._ray(time, sample2))
            ray.has_differentials = False
            return ray, mi.Color3f(1.0)

        def bbox(self):
            c = mi.ScalarPoint3f(*(float(x) for x in self._centre))
            return mi.ScalarBoundingBox3f(c, c)

        def traverse(self, callback):
            pass

        def to_string(self):
            return f"OpenCVPinhole[fx={self._fx}, fy={self._fy}, cx={self._cx}, cy={self._cy}]"

    mi.register_sensor(_PINHOLE_PLUGIN, lambda props: OpenCVPinhole(props))
    _registered_for_variants.add(variant)


# --------------------------------------------------------------------------- shapes


def mitsuba_mesh(mesh: MeshInstance, shape_id: str):
    """A Mitsuba mesh in world space with a two-sided Lambertian BSDF and the mesh's
    shading normals: flat (``face_normals``, the mesh as it is) or smooth (the
    real-time renderer's triangle soup, each corner with its normal: a crease gives a
    vertex two normals, which Mitsuba's one normal per vertex holds only split)."""
    import mitsuba as mi

    vertices_world = np.asarray(mesh.vertices_world, dtype=np.float32)
    faces = np.asarray(mesh.faces)
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise InputError(f"{shape_id}: mesh needs (F, 3) triangle indices, got shape {faces.shape}")
    if faces.min() < 0 or faces.max() >= len(vertices_world):
        raise InputError(f"{shape_id}: triangle indices out of range (mesh has {len(vertices_world)} vertices)")
    textured = mesh.texture_rgb is not None and mesh.uv is not None
    smooth = mesh.normals != "flat"
    uv = None if not textured else np.asarray(mesh.uv, dtype=np.float32)
    normals = None
    if smooth:
        # The soup: every face with an area, its corners' own vertices (as gpu/geometry.py draws it).
        _, keep = face_normals(mesh.vertices_obj, faces)
        corners = faces[keep].reshape(-1)
        m = np.asarray(mesh.object_to_world, dtype=np.float64)
        normals = corner_normals(mesh)[keep].reshape(-1, 3) @ np.linalg.inv(m[:3, :3])  # the inverse transpose
        normals = (normals / np.linalg.norm(normals, axis=1, keepdims=True)).astype(np.float32)
        vertices_world, faces = vertices_world[corners], np.arange(len(corners)).reshape(-1, 3)
        uv = None if uv is None else uv[corners]

    props = mi.Properties()
    # Flat: SCHEMA.md's shading, the geometric normal (which Mitsuba takes without
    # vertex normals already; face_normals states the intent).
    props["face_normals"] = not smooth
    props["bsdf"] = mi.load_dict(_two_sided_diffuse(mesh))
    out = mi.Mesh(
        shape_id,
        len(vertices_world),
        len(faces),
        props=props,
        has_vertex_normals=smooth,
        has_vertex_texcoords=textured,
    )
    params = mi.traverse(out)
    float_array = type(params["vertex_positions"])
    index_array = type(params["faces"])
    params["vertex_positions"] = float_array(vertices_world.ravel())
    params["faces"] = index_array(faces.astype(np.uint32).ravel())
    if smooth:
        params["vertex_normals"] = float_array(normals.ravel())
    if textured:
        params["vertex_texcoords"] = float_array(uv.ravel())
    params.update()
    return out


def _two_sided_diffuse(mesh: MeshInstance) -> dict:
    import mitsuba as mi

    if mesh.texture_rgb is not None and mesh.uv is not None:
        # Linear float texels, row 0 = top; uv (0, 0) reads row 0, as in the GL renderer
        # (which uploads row 0 first). float32 bitmaps are not gamma-decoded.
        texels = np.ascontiguousarray(np.clip(mesh.texture_rgb, 0.0, 1.0), dtype=np.float32)
        reflectance = {"type": "bitmap", "bitmap": mi.Bitmap(texels), "filter_type": "bilinear", "raw": True}
    else:
        albedo = np.asarray(mesh.albedo_rgb, dtype=np.float64)
        reflectance = {"type": "rgb", "value": [float(c) for c in albedo]}
    return {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": reflectance}}


# --------------------------------------------------------------------------- lights


# A soft directional light is a disc this many scene extents away: its direction
# changes across the scene by under 1/1000 of a radian.
SOFT_LIGHT_DISTANCE_EXTENTS = 1000.0


def emitter_dict(light, scene_centre_world=(0.0, 0.0, 0.0), scene_extent_m: float = 1.0) -> dict:
    """One light's emitter. A directional light with an angular radius a is a
    distant disc (an area emitter facing the scene) of that angular radius and
    radiance E / (pi sin^2 a), which gives a surface facing it the irradiance E."""
    if isinstance(light, DirectionalLight) and light.angular_radius_deg > 0.0:
        travel = np.asarray(_unit_list(light.direction_world, "directional light direction"))
        alpha = math.radians(light.angular_radius_deg)
        distance = SOFT_LIGHT_DISTANCE_EXTENTS * max(scene_extent_m, 1e-3)
        centre = np.asarray(scene_centre_world, dtype=np.float64) - distance * travel
        # Mitsuba's disk: unit radius in z = 0, emitting along +z; +z turned onto the travel direction.
        helper = np.array([0.0, 1.0, 0.0]) if abs(travel[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
        x_axis = np.cross(helper, travel)
        x_axis /= np.linalg.norm(x_axis)
        y_axis = np.cross(travel, x_axis)
        radius = distance * math.tan(alpha)
        to_world = np.eye(4)
        to_world[:3, 0], to_world[:3, 1], to_world[:3, 2] = radius * x_axis, radius * y_axis, travel
        to_world[:3, 3] = centre
        radiance = np.asarray(light.irradiance_w_m2, dtype=np.float64) / (math.pi * math.sin(alpha) ** 2)
        import mitsuba as mi

        return {"type": "disk", "to_world": mi.ScalarTransform4f(to_world.tolist()),
                "emitter": {"type": "area", "radiance": _rgb(radiance)}}
    if isinstance(light, DirectionalLight):
        return {
            "type": "directional",
            # Mitsuba's direction is the one the light travels in, as in the Scene.
            "direction": _unit_list(light.direction_world, "directional light direction"),
            "irradiance": _rgb(light.irradiance_w_m2),
        }
    if isinstance(light, SpotLight):
        if light.outer_deg >= 180.0 and light.inner_deg >= 180.0:
            # A 180 degree cone lights every direction fully: an isotropic point light.
            return {
                "type": "point",
                "position": [float(c) for c in light.position_world],
                "intensity": _rgb(light.intensity_w_sr),
            }
        return spot_dict(light)
    raise InputError(f"unsupported light type {type(light).__name__}")


def spot_dict(light: SpotLight) -> dict:
    import mitsuba as mi

    if not (0.0 < light.outer_deg <= 180.0) or not (0.0 <= light.inner_deg <= light.outer_deg):
        raise InputError(
            f"spot light: need 0 <= inner ({light.inner_deg}) <= outer ({light.outer_deg}) <= 180 degrees"
        )
    position = np.asarray(light.position_world, dtype=np.float64)
    axis = np.asarray(_unit_list(light.direction_world, "spot light direction"))
    # The spot is symmetric about its axis; any up vector not parallel to it will do.
    up = np.array([0.0, 1.0, 0.0]) if abs(axis[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    to_world = mi.ScalarTransform4f().look_at(
        origin=position.tolist(), target=(position + axis).tolist(), up=up.tolist()
    )
    beam_width_deg = min(light.inner_deg, light.outer_deg - _MIN_SPOT_TRANSITION_DEG)
    return {
        "type": "spot",
        "to_world": to_world,
        "intensity": _rgb(light.intensity_w_sr),
        # Mitsuba: full intensity inside beam_width, linear in angle to zero at cutoff.
        "cutoff_angle": float(light.outer_deg),
        "beam_width": float(max(beam_width_deg, 0.0)),
    }


def _rgb(values) -> dict:
    rgb = [float(c) for c in np.asarray(values, dtype=np.float64).reshape(3)]
    return {"type": "rgb", "value": rgb}


def _unit_list(v, what: str) -> list[float]:
    d = np.asarray(v, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(d))
    if not math.isfinite(n) or n < 1e-12:
        raise InputError(f"{what} must be a non-zero vector, got {d.tolist()}")
    return (d / n).tolist()
