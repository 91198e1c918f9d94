"""Environment light: an HDR probe as one infinitely far light (docs/probe.md).

A probe image (latlong panorama or fisheye photo; :mod:`deltafield.capture.fisheye` says
which world direction each pixel sees) times ``scale`` is the radiance arriving from every
direction, W/(m^2 sr); directions the probe did not see (behind a fisheye's image circle,
below ``min_elevation_deg``) send nothing. ``dvct`` reads it directly, its cones ending on
it prefiltered to their aperture (:func:`prefiltered_latlong`); the methods that need
point lights get its median cut into K directional lights, each with its own shadow maps
(:func:`point_lights`, the ``environment_lights`` setting; a scene's ``type = "probe"``
lights are that median cut of a probe file: :func:`lights_from_probe`).

World lat-long grids here have column c centred at phi = 2 pi (c + 0.5) / W and row r at
theta = pi (r + 0.5) / H, with d = (sin theta sin phi, cos theta, -sin theta cos phi) (the
axes of Mitsuba's envmap; half-row centres, so that a lookup is u = phi / 2 pi, v = theta / pi).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from ..capture.probe import (DEFAULT_LIGHTS, ProbeLights, probe_mapping_for, read_probe_image, sample_probe,
                             sample_probe_file)
from ..errors import InputError
from .lights import DirectionalLight

# The prefiltered map the cones read: its texels are narrower than the widest cone
# aperture used (64 cones: 10 degrees half-angle) so bilinear lookup adds little blur.
PREFILTER_SIZE = (128, 64)
# Bins the probe's pixels are gathered into before prefiltering (energy-conserving).
BIN_SIZE = (256, 128)
# A bin this many times brighter than the cone-averaged radiance about it is
# detail the cones cannot resolve (a lamp, a window, the sun): dvct takes such
# sources out as shadow-mapped lights (compact_sources). On the Grace probe the
# bins so marked hold 0.90 / 0.88 / 0.85 of a floor's irradiance at 2 / 4 / 8
# (docs/radiometry.md): the choice barely matters.
COMPACT_CONTRAST = 4.0
# A source's disc (from its patch's solid angle) at most this wide: the scene
# format's limit of a soft light.
MAX_SOURCE_RADIUS_DEG = 30.0
# A bin COMPACT_CONTRAST times brighter than the radiance averaged over a cone
# of this half-angle (twice the widest source's radius) is a source too. A
# window or doorway a few cones across that holds most of the light (Ennis: 81 %
# of it in 0.43 sr) is no detail against its cone-sized neighbourhood, yet the
# cones shadow it coarsely: a cone that O covers on its dark side loses its
# bright side's light as well. On a corner lit through Ennis's doorway the
# delta's error fell from 2.00 to 0.73 with it (docs/evaluation.md, "Held-out
# scenes"; Wells 0.45 -> 0.32; Grace, whose sources are small, unchanged).
CONTEXT_HALF_ANGLE_DEG = 2.0 * MAX_SOURCE_RADIUS_DEG
# A patch is a source only if it is disc-like: the mean of its bins' directions
# (weighted by their light) at least as long as a uniform disc's of
# MAX_SOURCE_RADIUS_DEG, (1 + cos a) / 2. A sky brighter towards its horizon over
# a dark ground (a fisheye's view) stands out against the light within 60 degrees
# of it all round: as one light, that ring would shine from the zenith.
DISC_RESULTANT = 0.5 * (1.0 + math.cos(math.radians(MAX_SOURCE_RADIUS_DEG)))


class _Prefiltering:
    """What the cones read of a light given by :meth:`world_latlong`."""

    def prefiltered_latlong(self, half_angle_rad: float, size=PREFILTER_SIZE) -> np.ndarray:
        """(H, W, 3) mean radiance over the cone of ``half_angle_rad`` about each
        texel's direction: what a cone of that aperture sees of the environment
        (kept per aperture: a renderer set up again when O moves asks again)."""
        key = (float(half_angle_rad), tuple(size))
        if key not in self._prefiltered:
            self._prefiltered[key] = prefilter(*self.world_latlong(), half_angle_rad, size)
        return self._prefiltered[key]

    @cached_property
    def _prefiltered(self) -> dict:
        return {}


@dataclass(frozen=True, eq=False)
class EnvironmentLight(_Prefiltering):
    """``image_rgb`` (H, W, 3) linear radiance as stored in the file, seen through
    ``mapping`` (a ProbeMapping); the light is ``scale`` times it."""

    image_rgb: np.ndarray
    mapping: object
    scale: float = 1.0
    min_elevation_deg: float = -90.0
    source: str = "<environment>"

    @cached_property
    def _geometry(self):
        from ..capture.fisheye import pixel_geometry

        return pixel_geometry(self.mapping, self.min_elevation_deg)

    def radiance(self, dir_world: np.ndarray) -> np.ndarray:
        """(..., 3) radiance arriving from unit world directions (towards the light)."""
        d = np.asarray(dir_world, dtype=np.float64)
        u, v, seen = self.mapping.world_to_pixel(d)
        if self.min_elevation_deg > -90.0:
            seen = seen & (d[..., 1] >= math.sin(math.radians(self.min_elevation_deg)) - 1e-12)
        value = _bilinear(self.image_rgb, u, v, wrap_columns=self.mapping.is_latlong)
        return np.where(seen[..., None], self.scale * value, 0.0)

    def total_irradiance_w_m2(self, normal_world=(0.0, 1.0, 0.0)) -> np.ndarray:
        """Unoccluded irradiance on a plane with this normal (for checks and notes)."""
        g = self._geometry
        cos = np.maximum(g.dir_world @ np.asarray(normal_world, dtype=np.float64), 0.0)
        return self.scale * np.einsum("hw,hwc->c", g.omega_sr * cos, self.image_rgb.astype(np.float64))

    def world_latlong(self, size=BIN_SIZE) -> tuple[np.ndarray, np.ndarray]:
        """(radiance (H, W, 3), solid angle (H, W)) on a world lat-long grid: every
        probe pixel's L dOmega added into the bin of its direction, so that where
        every bin holds pixels (a probe finer than the bins) no light is lost or
        made; bins no pixel falls in (a coarser probe) are sampled instead."""
        w, h = size
        g = self._geometry
        used = g.omega_sr > 0.0
        d = g.dir_world[used]
        col, row = _latlong_index(d, w, h)
        flat = row * w + col
        energy = np.zeros((h * w, 3))
        omega = np.zeros(h * w)
        np.add.at(energy, flat, g.omega_sr[used][:, None] * self.image_rgb[used].astype(np.float64))
        np.add.at(omega, flat, g.omega_sr[used])
        dirs = latlong_directions(w, h)
        bin_omega = latlong_solid_angles(w, h)
        radiance = np.where(omega[:, None] > 0.0, self.scale * energy / np.maximum(omega, 1e-300)[:, None], 0.0)
        empty = omega <= 0.0
        if empty.any():
            radiance[empty] = self.radiance(dirs.reshape(-1, 3)[empty])
        return radiance.reshape(h, w, 3), bin_omega

    def rotated(self, degrees: float) -> "EnvironmentLight":
        """The same light turned by ``degrees`` about world +y (the probe's
        ``rotate_deg`` convention: positive turns +z towards +x)."""
        import dataclasses

        mapping = dataclasses.replace(self.mapping, rotate_deg=self.mapping.rotate_deg + float(degrees))
        return EnvironmentLight(self.image_rgb, mapping, self.scale, self.min_elevation_deg, self.source)

    def point_lights(self, count: int) -> list[DirectionalLight]:
        """Median cut into ``count`` directional lights (capture.probe, brightest first)."""
        result = sample_probe(self.scale * np.asarray(self.image_rgb, dtype=np.float64), self.mapping, count,
                              self.min_elevation_deg, self.source)
        return directional_lights(result)

    def compact_sources(self, count: int, half_angle_rad: float) -> tuple[list[DirectionalLight], "BinnedEnvironment"]:
        """(directional lights, the rest): the ``count`` strongest light sources
        too small for cones of ``half_angle_rad`` to resolve, taken out as
        directional lights, and the environment without them.

        A source is a connected patch (columns wrap) of bins brighter than
        COMPACT_CONTRAST times the cone-averaged radiance about them, or than
        that times the radiance averaged over CONTEXT_HALF_ANGLE_DEG, and
        disc-like (DISC_RESULTANT). Each bin
        of it gives its radiance above the patch's background (the mean of the
        bins just around the patch; times its solid angle) to the light, whose
        direction is the energy-weighted mean of its bins', and keeps the
        background: the two add up to the environment exactly. The
        strongest patch first; equal ones in bin order (deterministic)."""
        key = (int(count), float(half_angle_rad))
        if key not in self._split:
            self._split[key] = _split_compact(*self.world_latlong(), count, half_angle_rad, self.source)
        return self._split[key]

    @cached_property
    def _split(self) -> dict:
        return {}


@dataclass(frozen=True, eq=False)
class BinnedEnvironment(_Prefiltering):
    """An environment given as radiance on the world lat-long bins (what is left
    of an EnvironmentLight once its compact sources are taken out)."""

    radiance_w_m2_sr: np.ndarray  # (H, W, 3)
    omega_sr: np.ndarray  # (H, W)
    source: str = "<environment>"

    def world_latlong(self, size=BIN_SIZE) -> tuple[np.ndarray, np.ndarray]:
        if tuple(size) != self.radiance_w_m2_sr.shape[1::-1]:
            raise ValueError(f"BinnedEnvironment: bins are {self.radiance_w_m2_sr.shape[1::-1]}, asked for {size}")
        return self.radiance_w_m2_sr, self.omega_sr


def _split_compact(radiance, omega, count: int, half_angle_rad: float, source: str):
    h, w = omega.shape
    if count <= 0:
        return [], BinnedEnvironment(radiance, omega, source)
    luminance = radiance.mean(axis=2)
    around = prefilter(radiance, omega, half_angle_rad, size=(w, h))
    context = prefilter(radiance, omega, math.radians(CONTEXT_HALF_ANGLE_DEG), size=(w, h))
    core = (luminance > COMPACT_CONTRAST * around.mean(axis=2)) | (luminance > COMPACT_CONTRAST * context.mean(axis=2))
    # Grown by one bin: a source's edge, spread by the binning, goes with it.
    wide = core | np.roll(core, 1, axis=1) | np.roll(core, -1, axis=1)  # columns wrap
    compact = wide.copy()
    compact[1:] |= wide[:-1]
    compact[:-1] |= wide[1:]
    dirs = latlong_directions(w, h)
    patches = []
    seen = np.zeros_like(compact)
    for r0, c0 in zip(*np.nonzero(compact)):
        if seen[r0, c0]:
            continue
        seen[r0, c0] = True
        stack, members, ring = [(r0, c0)], [], set()
        while stack:
            r, c = stack.pop()
            members.append((r, c))
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    rr, cc = r + dr, (c + dc) % w
                    if not 0 <= rr < h:
                        continue
                    if not compact[rr, cc]:
                        ring.add((rr, cc))
                    elif not seen[rr, cc]:
                        seen[rr, cc] = True
                        stack.append((rr, cc))
        rows, cols = np.array(members).T
        ring_rows, ring_cols = np.array(sorted(ring)).T
        # The patch's background: the mean radiance of the bins just around it.
        background = (radiance[ring_rows, ring_cols] * omega[ring_rows, ring_cols, None]).sum(axis=0) \
            / omega[ring_rows, ring_cols].sum()
        excess = np.maximum(radiance[rows, cols] - background, 0.0) * omega[rows, cols, None]  # W/m^2 per bin
        weight = excess.mean(axis=1)
        if weight.sum() <= 0.0 or np.linalg.norm(weight @ dirs[rows, cols]) < DISC_RESULTANT * weight.sum():
            continue  # no light above its background, or no disc: a band or a ring stays with the cones
        patches.append((float(weight.sum()), len(patches), rows, cols, background, excess))
    patches.sort(key=lambda p: (-p[0], p[1]))
    lights, rest = [], radiance.copy()
    for _, _, rows, cols, background, excess in patches[:count]:
        towards = (excess.mean(axis=1)[:, None] * dirs[rows, cols]).sum(axis=0)
        towards /= np.linalg.norm(towards)
        # A disc of the solid angle of the patch's bright core (before it was grown):
        # its shadows get the source's penumbra.
        core_sr = float((omega[rows, cols] * core[rows, cols]).sum())
        radius_deg = math.degrees(math.acos(max(1.0 - core_sr / (2.0 * math.pi), -1.0)))
        lights.append(DirectionalLight(direction_world=-towards, irradiance_w_m2=excess.sum(axis=0),
                                       angular_radius_deg=min(radius_deg, MAX_SOURCE_RADIUS_DEG)))
        rest[rows, cols] = np.minimum(radiance[rows, cols], background)
    return lights, BinnedEnvironment(rest, omega, source)


def load_environment(path, model: str = "latlong", scale: float = 1.0, rotate_deg: float = 0.0,
                     camera_to_world=None, mirror: bool = False, min_elevation_deg: float | None = None,
                     center=None, radius=None, calibration=None) -> EnvironmentLight:
    """Read a probe file as an environment light; InputError names the file and field."""
    source = str(path)
    if not math.isfinite(scale) or scale < 0.0:
        raise InputError(f"{source}: scale: must be a finite number >= 0, got {scale}")
    image = read_probe_image(path)
    h, w = image.shape[:2]
    mapping = probe_mapping_for(w, h, model, center, radius, camera_to_world, rotate_deg, mirror, calibration, source)
    # As the probe's median cut: a fisheye looking up sees the ground near its rim, a
    # latlong panorama is a whole sphere.
    min_elevation = (-90.0 if model == "latlong" else 0.0) if min_elevation_deg is None else float(min_elevation_deg)
    light = EnvironmentLight(image, mapping, float(scale), min_elevation, source)
    _check_irradiance(light, image, source)
    return light


def lights_from_probe(
    path: str | Path,
    model: str = "equidistant",
    lights: int = DEFAULT_LIGHTS,
    center: tuple[float, float] | None = None,
    radius: float | None = None,
    camera_to_world=None,
    rotate_deg: float = 0.0,
    mirror: bool = False,
    min_elevation_deg: float | None = None,
    calibration=None,
) -> list[DirectionalLight]:
    """Directional lights (highest mean radiance first) importance-sampled from a probe file
    (``capture.probe``'s median cut; a scene's ``type = "probe"`` lights).

    ``model``: equidistant | equisolid | stereographic | orthographic | opencv | latlong.
    ``center`` (x, y) and ``radius`` (the 90-degree radius, px) of the image circle
    default to the image centre and half the shorter side (radial models only).
    ``camera_to_world``: 3x3 rotation, columns = image x, image y (down), optical axis in
    the world; default looking straight up (latlong: identity). ``rotate_deg`` turns the
    probe about world +y (positive: +z towards +x). ``mirror`` reads the image flipped
    left-right. ``min_elevation_deg``: pixels seeing below it are ignored (default 0 for
    fisheye models, -90, i.e. keep everything, for latlong). ``calibration``: an OpenCV
    FileStorage file or a (K, D) pair for the opencv fisheye model.
    Raises InputError naming the file and field for any bad input.
    """
    result, _ = sample_probe_file(
        path, model, lights, center, radius, camera_to_world, rotate_deg, mirror, min_elevation_deg, calibration
    )
    return directional_lights(result)


def directional_lights(result: ProbeLights) -> list[DirectionalLight]:
    """The scene's lights of a probe's median cut, in its order."""
    return [DirectionalLight(direction_world=np.array(d), irradiance_w_m2=np.array(e))
            for d, e in zip(result.direction_world, result.irradiance_w_m2)]


def _check_irradiance(light: EnvironmentLight, image: np.ndarray, source: str) -> None:
    """The scene format's rule for every light (docs/scene-format.md, "Numbers"):
    the irradiance it can give a surface within MAX_RADIOMETRIC, here the whole
    sphere's (no plane gets more), so that float32 carries it through."""
    from .schema import MAX_RADIOMETRIC

    peak = float(np.max(image)) * light.scale if image.size else 0.0
    g = light._geometry
    with np.errstate(over="ignore", invalid="ignore"):
        whole_sphere = light.scale * np.einsum("hw,hwc->c", g.omega_sr, image.astype(np.float64))
    if not (math.isfinite(peak) and np.all(np.isfinite(whole_sphere))) or float(whole_sphere.max()) > MAX_RADIOMETRIC:
        worst = float(whole_sphere.max()) if np.all(np.isfinite(whole_sphere)) else math.inf
        raise InputError(f"{source}: scale: the probe's light times scale ({light.scale:g}) sums to {worst:.3g} W/m^2 "
                         f"over the sphere, beyond the {MAX_RADIOMETRIC:g} any light may give "
                         "(docs/scene-format.md); lower scale")


def _latlong_index(d: np.ndarray, w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    phi = np.mod(np.arctan2(d[..., 0], -d[..., 2]), 2.0 * math.pi)
    theta = np.arccos(np.clip(d[..., 1], -1.0, 1.0))
    col = np.minimum((phi / (2.0 * math.pi) * w).astype(np.int64), w - 1)
    row = np.minimum((theta / math.pi * h).astype(np.int64), h - 1)
    return col, row


def latlong_directions(w: int, h: int) -> np.ndarray:
    """(H, W, 3) unit directions of a world lat-long grid's texel centres."""
    phi = 2.0 * math.pi * (np.arange(w) + 0.5) / w
    theta = math.pi * (np.arange(h) + 0.5) / h
    st = np.sin(theta)[:, None]
    return np.stack([st * np.sin(phi)[None, :], np.broadcast_to(np.cos(theta)[:, None], (h, w)),
                     -st * np.cos(phi)[None, :]], axis=-1)


def latlong_solid_angles(w: int, h: int) -> np.ndarray:
    """(H, W) solid angle of each texel (they sum to 4 pi)."""
    edges = np.cos(math.pi * np.arange(h + 1) / h)
    return np.broadcast_to(((edges[:-1] - edges[1:]) * 2.0 * math.pi / w)[:, None], (h, w)).copy()


def prefilter(radiance: np.ndarray, omega: np.ndarray, half_angle_rad: float, size=PREFILTER_SIZE) -> np.ndarray:
    """Cone-averaged radiance of a world lat-long map onto a coarser one whose
    width divides the source's. Turning a direction about +y by one output
    column shifts the source by a whole number of columns, so each output row is
    one kernel (the source bins inside the cone about that row's first texel)
    correlated around the circle with the source: an FFT along the columns."""
    w, h = size
    hs, ws = radiance.shape[:2]
    if ws % w:
        raise ValueError(f"prefilter: output width {w} must divide the source's {ws}")
    step = ws // w
    src_dirs = latlong_directions(ws, hs)
    weighted = np.concatenate([radiance * omega[..., None], omega[..., None]], axis=-1)  # (hs, ws, 4)
    f_src = np.fft.rfft(weighted, axis=1)
    first = latlong_directions(w, h)[:, 0]  # (h, 3): each output row's first texel
    cos_half = math.cos(half_angle_rad)
    out = np.zeros((h, w, 3))
    for r in range(h):
        kernel = (src_dirs @ first[r] >= cos_half).astype(np.float64)  # (hs, ws)
        spectrum = (np.conj(np.fft.rfft(kernel, axis=1))[..., None] * f_src).sum(axis=0)  # (ws//2+1, 4)
        corr = np.fft.irfft(spectrum, n=ws, axis=0)[::step][:w]  # lag step * c for column c
        out[r] = corr[:, :3] / np.maximum(corr[:, 3:], 1e-300)
    return np.maximum(out, 0.0)  # FFT round-off can leave -1e-17 where the sky is black


def _bilinear(image: np.ndarray, u: np.ndarray, v: np.ndarray, wrap_columns: bool) -> np.ndarray:
    h, w = image.shape[:2]
    u = np.asarray(u, dtype=np.float64)
    v = np.clip(np.asarray(v, dtype=np.float64), 0.0, h - 1)
    if not wrap_columns:
        u = np.clip(u, 0.0, w - 1)
    u0, v0 = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    fu, fv = (u - u0)[..., None], (v - v0)[..., None]

    def col(c):
        return np.mod(c, w) if wrap_columns else np.clip(c, 0, w - 1)

    r0, r1 = np.clip(v0, 0, h - 1), np.clip(v0 + 1, 0, h - 1)
    c0, c1 = col(u0), col(u0 + 1)
    img = np.asarray(image, dtype=np.float64)
    return ((1 - fv) * ((1 - fu) * img[r0, c0] + fu * img[r0, c1])
            + fv * ((1 - fu) * img[r1, c0] + fu * img[r1, c1]))


def cone_half_angle_rad(cone_count: int) -> float:
    """Half-angle of a cone of solid angle 2 pi / K: 2 pi (1 - cos a) = 2 pi / K."""
    return math.acos(1.0 - 1.0 / cone_count)
