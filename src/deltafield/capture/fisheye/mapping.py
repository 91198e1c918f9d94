"""Light-probe lens models: the world direction each pixel of a probe image sees.

Two kinds of probe image are understood: a fisheye photo (equidistant, equisolid,
stereographic, orthographic, and ``opencv``: cv2.fisheye's model, inverted exactly) and an
equirectangular (latitude-longitude) panorama. For both, a pixel (SCHEMA.md's convention:
column ``u``, row ``v``, pixel (i, j) centred at (u, v) = (i, j)) first maps to a unit
direction in the probe's *local* frame (fisheye: the OpenCV camera frame, x right, y down,
z = optical axis; latlong: SCHEMA.md's environment frame), and one 3x3 rotation, possibly
with a mirror, takes it into the world (right-handed, metres, +y up):
``d_world = Ry(rotate_deg) @ camera_to_world @ Mx @ d_local``.

Each model's r(theta), the defaults of ``camera_to_world`` and the convention of
``rotate_deg`` (the environment light's ``rotation_deg``): docs/probe.md, "Pixel -> world
direction". Solid angles are in :mod:`.solid_angle`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from ...errors import InputError

FISHEYE_MODELS = ("equidistant", "equisolid", "stereographic", "orthographic", "opencv")
RADIAL_MODELS = ("equidistant", "equisolid", "stereographic", "orthographic")
PROBE_MODELS = FISHEYE_MODELS + ("latlong",)

#: SCHEMA.md's upward fisheye: columns = image x, image y (down), optical axis in world.
UPWARD_CAMERA_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def rotation_about_up(rotate_deg: float) -> np.ndarray:
    """Ry(a): right-handed rotation about world +y; positive turns +z towards +x."""
    a = math.radians(rotate_deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _theta_of_rho(model: str, rho: np.ndarray) -> np.ndarray:
    """Angle from the optical axis for a radius in units of R90 (rho <= 1)."""
    if model == "equidistant":
        return rho * (math.pi / 2.0)
    if model == "equisolid":
        return 2.0 * np.arcsin(rho / math.sqrt(2.0))
    if model == "stereographic":
        return 2.0 * np.arctan(rho)
    if model == "orthographic":
        return np.arcsin(rho)
    raise ValueError(model)


def _rho_of_theta(model: str, theta: np.ndarray) -> np.ndarray:
    if model == "equidistant":
        return theta / (math.pi / 2.0)
    if model == "equisolid":
        return math.sqrt(2.0) * np.sin(theta / 2.0)
    if model == "stereographic":
        return np.tan(theta / 2.0)
    if model == "orthographic":
        return np.sin(theta)
    raise ValueError(model)


def _opencv_theta_d(theta: np.ndarray, k: np.ndarray) -> np.ndarray:
    t2 = theta * theta
    return theta * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))


def _opencv_theta_d_slope(theta: np.ndarray, k: np.ndarray) -> np.ndarray:
    t2 = theta * theta
    return 1.0 + t2 * (3.0 * k[0] + t2 * (5.0 * k[1] + t2 * (7.0 * k[2] + t2 * 9.0 * k[3])))


@dataclass(frozen=True, eq=False)
class ProbeMapping:
    """How pixels of one probe image map to world directions (see the module docstring)."""

    model: str
    width: int
    height: int
    center_px: tuple[float, float]  # radial: circle centre; opencv: (cx, cy) of K; latlong: image centre
    radius_90_px: float  # radial: R90; opencv: fx * theta_d(90 deg) (informative); latlong: nan
    camera_to_world: np.ndarray  # 3x3, columns = local axes in world
    rotate_deg: float
    mirror: bool
    camera_matrix: np.ndarray | None = None  # opencv K
    fisheye_distortion: np.ndarray | None = None  # opencv D = (k1, k2, k3, k4)
    max_theta_rad: float = math.pi / 2.0  # edge of the image circle (latlong: pi)

    @property
    def is_latlong(self) -> bool:
        return self.model == "latlong"

    @property
    def local_to_world(self) -> np.ndarray:
        """3x3 taking local directions into the world (a rotation, times a mirror if set)."""
        mirror = np.diag([-1.0 if self.mirror else 1.0, 1.0, 1.0])
        return rotation_about_up(self.rotate_deg) @ self.camera_to_world @ mirror

    # -- local frame -------------------------------------------------------------------

    def pixel_to_local(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates -> (unit local direction (..., 3), inside the image circle).

        Points outside the circle get the direction of the circle's edge at their azimuth.
        """
        u = np.asarray(u, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        if self.is_latlong:
            phi = 2.0 * math.pi * (u + 0.5) / self.width
            theta = np.clip(math.pi * v / (self.height - 1), 0.0, math.pi)
            st = np.sin(theta)
            d = np.stack([st * np.sin(phi), np.cos(theta), -st * np.cos(phi)], axis=-1)
            return d, np.ones(np.broadcast(u, v).shape, dtype=bool)
        if self.model == "opencv":
            k = self.camera_matrix
            yn = (v - k[1, 2]) / k[1, 1]
            xn = (u - k[0, 2] - k[0, 1] * yn) / k[0, 0]
            theta, inside = self._opencv_theta(np.hypot(xn, yn))
            phi = np.arctan2(yn, xn)
        else:
            dx = u - self.center_px[0]
            dy = v - self.center_px[1]
            rho = np.hypot(dx, dy) / self.radius_90_px
            inside = rho <= 1.0
            theta = _theta_of_rho(self.model, np.minimum(rho, 1.0))
            phi = np.arctan2(dy, dx)
        st = np.sin(theta)
        d = np.stack([st * np.cos(phi), st * np.sin(phi), np.cos(theta)], axis=-1)
        return d, inside

    def local_to_pixel(self, d_local: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit local directions -> (u, v, seen): seen is False behind the image circle."""
        d = np.asarray(d_local, dtype=np.float64)
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        if self.is_latlong:
            phi = np.mod(np.arctan2(x, -z), 2.0 * math.pi)
            theta = np.arccos(np.clip(y, -1.0, 1.0))
            u = phi / (2.0 * math.pi) * self.width - 0.5
            v = theta / math.pi * (self.height - 1)
            return u, v, np.ones(u.shape, dtype=bool)
        theta = np.arccos(np.clip(z, -1.0, 1.0))
        phi = np.arctan2(y, x)
        seen = theta <= self.max_theta_rad + 1e-12
        if self.model == "opencv":
            k = self.camera_matrix
            td = _opencv_theta_d(np.minimum(theta, self.max_theta_rad), self.fisheye_distortion)
            xn, yn = td * np.cos(phi), td * np.sin(phi)
            return k[0, 0] * xn + k[0, 1] * yn + k[0, 2], k[1, 1] * yn + k[1, 2], seen
        r = self.radius_90_px * _rho_of_theta(self.model, np.minimum(theta, math.pi / 2.0))
        return self.center_px[0] + r * np.cos(phi), self.center_px[1] + r * np.sin(phi), seen

    def _opencv_theta(self, theta_d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Invert theta_d(theta) on [0, max_theta]: a table lookup polished by Newton steps."""
        k = self.fisheye_distortion
        table_theta = np.linspace(0.0, self.max_theta_rad, 4097)
        table_td = _opencv_theta_d(table_theta, k)
        inside = theta_d <= table_td[-1]
        theta = np.interp(theta_d, table_td, table_theta)
        for _ in range(3):
            theta = theta - (_opencv_theta_d(theta, k) - theta_d) / _opencv_theta_d_slope(theta, k)
            theta = np.clip(theta, 0.0, self.max_theta_rad)
        return np.where(inside, theta, self.max_theta_rad), inside

    # -- world frame -------------------------------------------------------------------

    def pixel_to_world(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates -> (unit world direction the pixel sees light from, inside)."""
        d_local, inside = self.pixel_to_local(u, v)
        return d_local @ self.local_to_world.T, inside

    def world_to_pixel(self, dir_world: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit world directions (towards the light) -> (u, v, seen by the probe)."""
        # local_to_world is orthogonal (rotation times mirror): its inverse is its transpose.
        d_local = np.asarray(dir_world, dtype=np.float64) @ self.local_to_world
        return self.local_to_pixel(d_local)

    def describe(self) -> dict:
        """JSON-ready parameters, enough to rebuild the mapping."""
        out: dict = {
            "model": self.model,
            "image_size": [self.width, self.height],
            "camera_to_world": self.camera_to_world.tolist(),
            "rotate_deg": self.rotate_deg,
            "rotate_convention": "Ry(a) about world +y, right-handed: positive turns +z towards +x",
            "mirror": self.mirror,
        }
        if self.model in RADIAL_MODELS:
            out["center_px"] = list(self.center_px)
            out["radius_90_px"] = self.radius_90_px
        elif self.model == "opencv":
            out["K"] = self.camera_matrix.tolist()
            out["D"] = self.fisheye_distortion.tolist()
            out["max_theta_deg"] = math.degrees(self.max_theta_rad)
        return out


def make_mapping(
    model: str,
    width: int,
    height: int,
    *,
    center: tuple[float, float] | None = None,
    radius: float | None = None,
    camera_matrix: np.ndarray | None = None,
    fisheye_distortion: np.ndarray | None = None,
    camera_to_world: np.ndarray | None = None,
    rotate_deg: float = 0.0,
    mirror: bool = False,
    source: str = "<probe>",
) -> ProbeMapping:
    """Validate the probe parameters and build its mapping.

    Every problem raises InputError naming ``source`` and the field at fault.
    """
    if model not in PROBE_MODELS:
        raise InputError(f"{source}: model: unknown probe model {model!r} (expected one of {', '.join(PROBE_MODELS)})")
    if width < 2 or height < 2:
        raise InputError(f"{source}: image: probe must be at least 2x2 pixels, got {width}x{height}")
    rotate_deg = float(rotate_deg)
    if not math.isfinite(rotate_deg):
        raise InputError(f"{source}: rotate_deg: must be a finite number of degrees, got {rotate_deg}")
    c2w = _check_rotation(camera_to_world, model, source)

    if model == "latlong" or model == "opencv":
        if center is not None or radius is not None:
            what = "K of the calibration gives them" if model == "opencv" else "a latlong probe has no image circle"
            raise InputError(f"{source}: center/radius: not used by the {model} model ({what})")
    if model != "opencv" and (camera_matrix is not None or fisheye_distortion is not None):
        raise InputError(f"{source}: calibration: only used by the opencv model, not {model}")

    common = dict(model=model, width=int(width), height=int(height), camera_to_world=c2w,
                  rotate_deg=rotate_deg, mirror=bool(mirror))
    if model == "latlong":
        return ProbeMapping(center_px=((width - 1) / 2.0, (height - 1) / 2.0), radius_90_px=math.nan,
                            max_theta_rad=math.pi, **common)
    if model == "opencv":
        return _make_opencv(camera_matrix, fisheye_distortion, common, source)

    if center is None and radius is None and abs(width - 2 * height) <= 1:
        # The default circle of a 2:1 image is its middle square: a lat-long panorama
        # read that way gives lights that are all wrong, so refuse rather than guess.
        raise InputError(
            f"{source}: model: a {width}x{height} image (2:1, a lat-long panorama's shape) read with the {model} "
            "fisheye model; for a panorama use model latlong (probe --model latlong), for a fisheye photo of "
            "this shape give its image circle (center and radius)"
        )
    cx, cy = ((width - 1) / 2.0, (height - 1) / 2.0) if center is None else _pair(center, "center", source)
    r90 = min(width, height) / 2.0 if radius is None else float(radius)
    if not math.isfinite(r90) or r90 <= 0.0:
        raise InputError(f"{source}: radius: the 90-degree radius must be a positive number of pixels, got {radius}")
    # The circle may touch the image edges (SCHEMA.md's 512 px probe spans -0.5..511.5
    # exactly); half a pixel of slack forgives a rounded radius. Beyond that, part of the
    # hemisphere was never photographed and its light would silently go missing.
    slack = 0.5
    if cx - r90 < -0.5 - slack or cx + r90 > width - 0.5 + slack or cy - r90 < -0.5 - slack or cy + r90 > height - 0.5 + slack:
        raise InputError(
            f"{source}: center/radius: image circle (centre ({cx:g}, {cy:g}), radius {r90:g} px) "
            f"extends outside the {width}x{height} image"
        )
    return ProbeMapping(center_px=(cx, cy), radius_90_px=r90, **common)


def _pair(value, field: str, source: str) -> tuple[float, float]:
    try:
        x, y = (float(t) for t in value)
    except (TypeError, ValueError):
        raise InputError(f"{source}: {field}: expected two numbers (x y), got {value!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise InputError(f"{source}: {field}: must be finite, got ({x}, {y})")
    return x, y


def _check_rotation(camera_to_world, model: str, source: str) -> np.ndarray:
    if camera_to_world is None:
        return np.eye(3) if model == "latlong" else UPWARD_CAMERA_TO_WORLD.copy()
    try:
        r = np.asarray(camera_to_world, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{source}: camera_to_world: expected a 3x3 matrix of numbers") from None
    if r.shape == (9,):
        r = r.reshape(3, 3)
    if r.shape != (3, 3) or not np.all(np.isfinite(r)):
        raise InputError(f"{source}: camera_to_world: expected a finite 3x3 matrix, got shape {r.shape}")
    if np.max(np.abs(r.T @ r - np.eye(3))) > 1e-6:
        raise InputError(f"{source}: camera_to_world: not a rotation (columns must be orthonormal)")
    if np.linalg.det(r) < 0.0:
        raise InputError(f"{source}: camera_to_world: determinant is -1 (a reflection); use mirror instead")
    return r


def _make_opencv(k, d, common: dict, source: str) -> ProbeMapping:
    if k is None or d is None:
        raise InputError(f"{source}: calibration: the opencv model needs a calibration with K and D (cv2.fisheye)")
    k = np.asarray(k, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64).ravel()
    if k.shape != (3, 3) or not np.all(np.isfinite(k)) or k[0, 0] <= 0.0 or k[1, 1] <= 0.0:
        raise InputError(f"{source}: calibration: K must be a finite 3x3 matrix with positive fx, fy")
    if d.size > 4 and not np.any(d):
        d = d[:4]  # a file with no distortion node reads as five zeros
    # Five coefficients with the fifth zero are a pinhole calibration's (k1, k2, p1, p2, k3), not k1..k4.
    if d.size != 4 or not np.all(np.isfinite(d)):
        raise InputError(f"{source}: calibration: the OpenCV fisheye model takes 4 coefficients k1..k4, got {d.size}")
    # theta_d(theta) must increase, or two directions would share a pixel. Real
    # calibrations are fitted over the lens's field of view and may fold beyond it: the
    # image circle then ends where the fold starts.
    grid = np.linspace(0.0, math.pi / 2.0, 9001)
    falling = np.nonzero(_opencv_theta_d_slope(grid, d) <= 0.0)[0]
    max_theta = math.pi / 2.0 if falling.size == 0 else float(grid[max(falling[0] - 1, 0)])
    if max_theta < math.radians(10.0):
        raise InputError(f"{source}: calibration: D folds the projection over at {math.degrees(max_theta):.1f} degrees")
    r90 = float(k[0, 0] * _opencv_theta_d(np.array(max_theta), d))
    center = (float(k[0, 2]), float(k[1, 2]))
    w, h = common["width"], common["height"]
    if not (-0.5 <= center[0] <= w - 0.5 and -0.5 <= center[1] <= h - 0.5):
        raise InputError(f"{source}: calibration: principal point ({center[0]:g}, {center[1]:g}) lies outside the {w}x{h} image")
    mapping = ProbeMapping(center_px=center, radius_90_px=r90, camera_matrix=k, fisheye_distortion=d,
                           max_theta_rad=max_theta, **common)
    # A lens narrower than 180 degrees (or a cropped sensor) leaves part of the hemisphere
    # unphotographed: allowed, but its light is missing from the probe.
    phi = np.linspace(0.0, 2.0 * math.pi, 721)
    st, ct = math.sin(max_theta), math.cos(max_theta)
    rim = np.stack([st * np.cos(phi), st * np.sin(phi), np.full_like(phi, ct)], axis=-1)
    u, v, _ = mapping.local_to_pixel(rim)
    if u.min() < -1.0 or u.max() > w or v.min() < -1.0 or v.max() > h:
        warnings.warn(
            f"{source}: calibration: the {math.degrees(max_theta):.0f}-degree circle of K, D extends outside the "
            f"{w}x{h} image; light from the unphotographed directions is missing",
            stacklevel=3,
        )
    return mapping
