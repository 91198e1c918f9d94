"""Real light from a light probe: median-cut importance sampling into directional lights.

A probe image (fisheye photo or latlong panorama; :mod:`.fisheye` maps each pixel to a
world direction and a solid angle) is cut into K regions of roughly equal energy
(luminance x solid angle) with Debevec's median cut (Debevec 2005, "A median cut
algorithm for light probe sampling"); each region becomes one directional light, a
direction and an irradiance (:class:`ProbeLights`; the scene's lights are made of them on
the scene's side, :mod:`deltafield.scene.environment`). The region with the largest energy
is split next, so the result for K refines that for any smaller K. A light's irradiance is
its region's sum of L_rgb x dOmega (they add up to the probe's total), its direction minus
the region's energy centroid; lights are listed by mean radiance, highest first (light 0
is the dominant source). One light stands for a whole region, a bias of median cut that
raising K reduces. The rules of the cut, the order and the bias measured: docs/probe.md,
"Median cut".
"""

from __future__ import annotations

import heapq
import itertools
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..imageio import read_image_linear
from .fisheye import PROBE_MODELS, PixelGeometry, ProbeMapping, make_mapping, pixel_geometry

LUMINANCE_RGB = np.array([0.2126, 0.7152, 0.0722])
MAX_LIGHTS = 4096
DEFAULT_LIGHTS = 16
# File types that hold radiance; anything else is a display-referred photo.
RADIOMETRIC_SUFFIXES = (".hdr", ".pic", ".exr")


@dataclass(frozen=True, eq=False)
class ProbeLights:
    """K directional lights sampled from a probe, with what is needed to explain them;
    the lights are listed by mean radiance (luminance), highest first: light 0 is the
    dominant source."""

    direction_world: np.ndarray  # (K, 3) unit vectors along which each light travels (into the scene)
    irradiance_w_m2: np.ndarray  # (K, 3) RGB, on a surface perpendicular to the light
    mapping: ProbeMapping
    min_elevation_deg: float
    labels: np.ndarray  # (H, W) int32: index of the light whose region holds the pixel, -1 = ignored
    solid_angle_sr: np.ndarray  # (K,) solid angle of each light's region
    pixel_count: np.ndarray  # (K,) used pixels in each region
    mean_radiance_w_m2_sr: np.ndarray  # (K,) luminance radiance averaged over each region (its energy / solid angle)
    energy_share: np.ndarray  # (K,) each region's fraction of the probe's energy (luminance x solid angle)
    total_w_m2: np.ndarray  # (3,) sum of L_rgb dOmega over every used pixel
    geometry: PixelGeometry
    source: str

    @property
    def solid_angle_total_sr(self) -> float:
        return float(self.geometry.omega_sr.sum())

    def irradiance_on_plane(self, normal_world=(0.0, 1.0, 0.0)) -> np.ndarray:
        """(3,) W/m^2 the lights give a plane facing ``normal_world``: sum E max(0, -d . n)."""
        n = np.asarray(normal_world, dtype=np.float64)
        n = n / np.linalg.norm(n)
        return sum((e * max(0.0, -float(d @ n)) for d, e in zip(self.direction_world, self.irradiance_w_m2)),
                   np.zeros(3))


# -- inputs --------------------------------------------------------------------------------


def read_probe_image(path: str | Path) -> np.ndarray:
    """Linear RGB radiance (H, W, 3) float32 of a probe file, validated.

    Radiance .hdr and OpenEXR are radiometric. Other images (PNG, JPEG, ...) are read as
    sRGB and linearised, with a warning: clipped highlights and an unknown exposure make
    their light too weak and of arbitrary scale.
    """
    path = Path(path)
    image = read_image_linear(path)
    if path.suffix.lower() not in RADIOMETRIC_SUFFIXES:
        warnings.warn(
            f"{path}: not a radiometric image (read as sRGB display values: clipped highlights, "
            "arbitrary scale); use a Radiance .hdr or OpenEXR probe for real light",
            stacklevel=2,
        )
    check_probe_values(image, str(path))
    return image


def check_probe_values(image: np.ndarray, source: str) -> None:
    """Raise InputError unless the image is (H, W, 3) of finite, non-negative radiance."""
    if image.ndim != 3 or image.shape[2] != 3:
        raise InputError(f"{source}: image: expected an RGB image, got shape {image.shape}")
    bad = ~np.isfinite(image)
    if bad.any():
        r, c, _ = np.argwhere(bad)[0]
        raise InputError(f"{source}: pixel values: {int(bad.any(axis=2).sum())} pixels hold NaN or Inf (first at row {r}, column {c})")
    neg = image < 0.0
    if neg.any():
        r, c, _ = np.argwhere(neg)[0]
        raise InputError(
            f"{source}: pixel values: {int(neg.any(axis=2).sum())} pixels are negative "
            f"(min {float(image.min()):g}, first at row {r}, column {c}); radiance must be >= 0"
        )
    if image.size and not np.any(image):
        warnings.warn(f"{source}: every pixel is 0: the probe gives no light (a wrong exposure or file?)",
                      stacklevel=2)


def _check_lights(lights, source: str) -> int:
    if isinstance(lights, bool) or not isinstance(lights, (int, np.integer)) or not 1 <= lights <= MAX_LIGHTS:
        raise InputError(f"{source}: lights: number of lights K must be an integer in 1..{MAX_LIGHTS}, got {lights!r}")
    return int(lights)


def _check_min_elevation(min_elevation_deg, model: str, source: str) -> float:
    if min_elevation_deg is None:
        # A fisheye looking up sees the ground near its rim (and its own tripod): ignore
        # it by default. A latlong panorama is usually a full sphere: keep all of it.
        return -90.0 if model == "latlong" else 0.0
    try:
        value = float(min_elevation_deg)
    except (TypeError, ValueError):
        raise InputError(f"{source}: min_elevation_deg: expected a number of degrees, got {min_elevation_deg!r}") from None
    if not (-90.0 <= value < 90.0):
        raise InputError(f"{source}: min_elevation_deg: must be in [-90, 90) degrees, got {value:g}")
    return value


def read_fisheye_calibration(calibration, source: str) -> tuple[np.ndarray, np.ndarray]:
    """(K, D) from an OpenCV FileStorage file or a (K, D) pair."""
    if isinstance(calibration, (str, Path)):
        from .calibration import read_calibration

        return read_calibration(calibration)
    try:
        k, d = calibration
    except (TypeError, ValueError):
        raise InputError(f"{source}: calibration: expected a FileStorage file or a (K, D) pair") from None
    return np.asarray(k, dtype=np.float64), np.asarray(d, dtype=np.float64)


# -- sampling ------------------------------------------------------------------------------


def sample_probe(
    image: np.ndarray,
    mapping: ProbeMapping,
    lights: int = DEFAULT_LIGHTS,
    min_elevation_deg: float | None = None,
    source: str = "<probe>",
) -> ProbeLights:
    """Median-cut ``image`` (linear radiance, W/(m^2 sr)) seen through ``mapping`` into lights."""
    n_lights = _check_lights(lights, source)
    min_elev = _check_min_elevation(min_elevation_deg, mapping.model, source)
    image = np.asarray(image)
    check_probe_values(image, source)
    if image.shape[:2] != (mapping.height, mapping.width):
        raise InputError(
            f"{source}: image: size {image.shape[1]}x{image.shape[0]} does not match the mapping's "
            f"{mapping.width}x{mapping.height}"
        )

    geom = pixel_geometry(mapping, min_elev)
    rgb = image.astype(np.float64)
    omega = geom.omega_sr
    flux_rgb = rgb * omega[..., None]  # L dOmega per pixel, W/m^2
    energy = flux_rgb @ LUMINANCE_RGB
    if not np.any(omega > 0.0):
        raise InputError(f"{source}: min_elevation_deg: no pixel of the probe is above {min_elev:g} degrees")

    regions = _median_cut(energy, omega, geom.step_x_rad, geom.step_y_rad, n_lights)
    # Every region holds about the same energy (that is what median cut does), so
    # listing by energy would be arbitrary: list by mean radiance, the sun's small
    # region before the sky's large ones, so that light 0 is the dominant source.
    regions.sort(key=lambda reg: (-(reg.energy / reg.omega if reg.omega > 0.0 else 0.0), -reg.energy, reg.order))
    if len(regions) < n_lights:
        warnings.warn(
            f"{source}: lights: only {len(regions)} regions could be made (asked for {n_lights}): "
            "the probe has too few used pixels",
            stacklevel=2,
        )

    labels = np.full(omega.shape, -1, dtype=np.int32)
    directions, irradiances, solid, count = [], [], [], []
    for index, reg in enumerate(regions):
        window = (slice(reg.r0, reg.r1), slice(reg.c0, reg.c1))
        used = omega[window] > 0.0
        labels[window][used] = index
        irradiance = flux_rgb[window].reshape(-1, 3).sum(axis=0)
        weight = energy[window] if reg.energy > 0.0 else omega[window]
        dirs = geom.dir_world[window]
        centroid = (weight[..., None] * dirs).reshape(-1, 3).sum(axis=0)
        norm = float(np.linalg.norm(centroid))
        if norm < 1e-12:
            # Opposite directions cancelled (a region all round the sphere): fall back
            # to its strongest pixel rather than an arbitrary direction.
            centroid = dirs.reshape(-1, 3)[int(np.argmax(weight))]
            norm = float(np.linalg.norm(centroid))
        towards_light = centroid / norm
        directions.append(-towards_light)
        irradiances.append(irradiance)
        solid.append(float(omega[window].sum()))
        count.append(int(used.sum()))
    total_energy = sum(reg.energy for reg in regions)
    return ProbeLights(
        direction_world=np.array(directions).reshape(-1, 3),
        irradiance_w_m2=np.array(irradiances).reshape(-1, 3),
        mapping=mapping,
        min_elevation_deg=min_elev,
        labels=labels,
        solid_angle_sr=np.array(solid),
        pixel_count=np.array(count),
        mean_radiance_w_m2_sr=np.array([reg.energy / reg.omega if reg.omega > 0.0 else 0.0 for reg in regions]),
        energy_share=np.array([reg.energy / total_energy if total_energy > 0.0 else 0.0 for reg in regions]),
        total_w_m2=flux_rgb.reshape(-1, 3).sum(axis=0),
        geometry=geom,
        source=source,
    )


@dataclass
class _Region:
    r0: int
    r1: int
    c0: int
    c1: int
    energy: float
    omega: float
    order: int  # creation order: the deterministic last tie-break


def _median_cut(energy, omega, step_x, step_y, n_regions: int) -> list[_Region]:
    """Greedy median cut: split the region of largest energy until there are n_regions.

    Returns the regions largest energy first (ties: creation order).
    """
    used = omega > 0.0
    counter = itertools.count()

    def make(r0, r1, c0, c1):
        # Shrink to the bounding box of used pixels so that extents and cuts ignore the
        # black corners outside a fisheye circle or below the horizon.
        rows = np.nonzero(used[r0:r1, c0:c1].any(axis=1))[0]
        cols = np.nonzero(used[r0:r1, c0:c1].any(axis=0))[0]
        r0, r1, c0, c1 = r0 + rows[0], r0 + rows[-1] + 1, c0 + cols[0], c0 + cols[-1] + 1
        return _Region(r0, r1, c0, c1, float(energy[r0:r1, c0:c1].sum()), float(omega[r0:r1, c0:c1].sum()), next(counter))

    def key(reg):
        return (-reg.energy, -reg.omega, reg.order)

    root = make(0, energy.shape[0], 0, energy.shape[1])
    heap = [(key(root), root)]
    done: list[_Region] = []
    while heap and len(heap) + len(done) < n_regions:
        _, reg = heapq.heappop(heap)
        halves = _split(reg, energy, omega, step_x, step_y)
        if halves is None:
            done.append(reg)
            continue
        for bounds in halves:
            child = make(*bounds)
            heapq.heappush(heap, (key(child), child))
    regions = done + [reg for _, reg in heap]
    regions.sort(key=lambda reg: (-reg.energy, reg.order))
    return regions


def _split(reg: _Region, energy, omega, step_x, step_y):
    """The two halves of a region, or None for a single pixel."""
    nr, nc = reg.r1 - reg.r0, reg.c1 - reg.c0
    if nr == 1 and nc == 1:
        return None
    window = (slice(reg.r0, reg.r1), slice(reg.c0, reg.c1))
    extent_x = float(step_x[window].sum(axis=1).max())  # widest row, radians
    extent_y = float(step_y[window].sum(axis=0).max())  # tallest column, radians
    across_columns = nc > 1 and (extent_x >= extent_y or nr == 1)
    weight = energy[window] if reg.energy > 0.0 else omega[window]
    profile = weight.sum(axis=0 if across_columns else 1)
    left = np.cumsum(profile)[:-1]  # weight before cut k = 1 .. n-1
    k = int(np.argmin(np.abs(2.0 * left - profile.sum()))) + 1
    if across_columns:
        return (reg.r0, reg.r1, reg.c0, reg.c0 + k), (reg.r0, reg.r1, reg.c0 + k, reg.c1)
    return (reg.r0, reg.r0 + k, reg.c0, reg.c1), (reg.r0 + k, reg.r1, reg.c0, reg.c1)


# -- the one-call entry points --------------------------------------------------------------


def probe_mapping_for(
    width: int,
    height: int,
    model: str = "equidistant",
    center=None,
    radius=None,
    camera_to_world=None,
    rotate_deg: float = 0.0,
    mirror: bool = False,
    calibration=None,
    source: str = "<probe>",
) -> ProbeMapping:
    """The mapping of a ``width`` x ``height`` probe from plain parameters."""
    k = d = None
    if calibration is not None:
        if model != "opencv":
            raise InputError(f"{source}: calibration: only used by the opencv model, not {model}")
        k, d = read_fisheye_calibration(calibration, source)
    return make_mapping(
        model, width, height, center=center, radius=radius, camera_matrix=k, fisheye_distortion=d,
        camera_to_world=camera_to_world, rotate_deg=rotate_deg, mirror=mirror, source=source,
    )


def sample_probe_file(
    path: str | Path,
    model: str = "equidistant",
    lights: int = DEFAULT_LIGHTS,
    center=None,
    radius=None,
    camera_to_world=None,
    rotate_deg: float = 0.0,
    mirror: bool = False,
    min_elevation_deg: float | None = None,
    calibration=None,
) -> tuple[ProbeLights, np.ndarray]:
    """Read and sample a probe file: (the lights and their regions, the linear image)."""
    source = str(path)
    # Parameters first: they are cheap to check and say more than a failed read would.
    if model not in PROBE_MODELS:
        raise InputError(f"{source}: model: unknown probe model {model!r} (expected one of {', '.join(PROBE_MODELS)})")
    _check_lights(lights, source)
    _check_min_elevation(min_elevation_deg, model, source)
    image = read_probe_image(path)
    h, w = image.shape[:2]
    mapping = probe_mapping_for(w, h, model, center, radius, camera_to_world, rotate_deg, mirror, calibration, source)
    return sample_probe(image, mapping, lights, min_elevation_deg, source), image


# -- pictures ------------------------------------------------------------------------------


def draw_regions(image: np.ndarray, result: ProbeLights, target_px: int = 1024) -> np.ndarray:
    """uint8 RGB picture: the probe tonemapped, region borders, and a dot per light.

    Ignored pixels are dimmed. Dots sit where each light comes from, their size growing
    with the light's share of the energy; the first 16 are numbered (0 = highest radiance).
    """
    import cv2

    from ..imageio import srgb8

    h, w = image.shape[:2]
    used = result.labels >= 0
    luminance = image.astype(np.float64) @ LUMINANCE_RGB
    # Exposure from the used pixels only: the median lands mid-grey and highlights
    # roll off (Reinhard on luminance), so both the sky and the lamps stay readable.
    key = float(np.median(luminance[used])) if used.any() else 1.0
    scaled = image * (0.25 / max(key, 1e-12))
    lum_scaled = scaled @ LUMINANCE_RGB
    tone = scaled / (1.0 + lum_scaled)[..., None]
    tone = np.where(used[..., None], tone, 0.25 * tone)
    scale = max(1, target_px // max(w, h))
    picture = np.repeat(np.repeat(srgb8(tone), scale, axis=0), scale, axis=1)
    labels = np.repeat(np.repeat(result.labels, scale, axis=0), scale, axis=1)

    border = np.zeros(labels.shape, dtype=bool)
    border[:, 1:] |= labels[:, 1:] != labels[:, :-1]
    border[1:, :] |= labels[1:, :] != labels[:-1, :]
    picture[border] = (0, 230, 255)

    energies = np.array([float(irradiance @ LUMINANCE_RGB) for irradiance in result.irradiance_w_m2])
    top = float(energies.max()) if energies.size and energies.max() > 0 else 1.0
    for index, (direction, e) in enumerate(zip(result.direction_world, energies)):
        u, v, _ = result.mapping.world_to_pixel(-direction)
        x = int(round((float(u) + 0.5) * scale - 0.5))
        y = int(round((float(v) + 0.5) * scale - 0.5))
        radius = int(round(2 + 5 * math.sqrt(max(e, 0.0) / top)))
        cv2.circle(picture, (x, y), radius + 1, (0, 0, 0), -1, cv2.LINE_AA)
        cv2.circle(picture, (x, y), radius, (255, 40, 40), -1, cv2.LINE_AA)
        if index < 16:
            cv2.putText(picture, str(index), (x + radius + 2, y - radius), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 3, cv2.LINE_AA)
            cv2.putText(picture, str(index), (x + radius + 2, y - radius), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return picture
