"""Radiometric registration: make the render of the real scene match the photo.

The composite adds ``albedo * E_delta / pi`` to the photo on real surfaces, so the
delta is only as right as the lights' absolute brightness (and the real surfaces'
albedos) in the photo's own units: a camera's linearised pixel values are radiance
times an unknown exposure and white balance. Two fits fix that from the photo itself:
:func:`fit_light_scale`, one scale for every light (``"scale"``) or one per channel
(``"scale_and_white_balance"``), least squares on the real surfaces' pixels, robust to
those the model cannot explain; :func:`albedo_from_photo`, ``a = pi L_photo / E`` per
pixel or one RGB albedo per real mesh. One photo fixes only their product: register the
lights against meshes of known albedo, then derive the others' albedo. Doing so for a
renderer's scene, in that order, is :mod:`deltafield.methods.registration`; this module is
the fits alone, on arrays. The pixels left out, the formulas and the figures on the desk:
docs/desk.md, "Radiometric registration".
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

MODES = ("off", "scale", "scale_and_white_balance")
# Rec. 709 luminance weights: the "global" scale reported beside the white balance.
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


@dataclass(frozen=True)
class LightRegistration:
    """Result of :func:`fit_light_scale`.

    ``rgb_scale`` multiplies every light's irradiance/intensity. In the white-balance
    mode it is split into ``scale`` (its luminance-weighted value) and
    ``white_balance = rgb_scale / scale``; in the scalar mode ``white_balance`` is 1.
    """

    mode: str
    scale: float
    white_balance: np.ndarray  # (3,)
    rgb_scale: np.ndarray  # (3,) = scale * white_balance
    pixels: int  # pixels the final fit used
    pixels_considered: int  # masked, unsaturated, lit pixels before outlier rejection
    rms_before: float  # RMS of photo - render over the pixels used (linear radiance)
    rms_after: float  # RMS of photo - rgb_scale * render over the same pixels

    def as_dict(self) -> dict:
        return {"mode": self.mode, "scale": round(self.scale, 6),
                "white_balance": [round(float(c), 6) for c in self.white_balance],
                "rgb_scale": [round(float(c), 6) for c in self.rgb_scale],
                "pixels": self.pixels, "pixels_considered": self.pixels_considered,
                "rms_before": round(self.rms_before, 6), "rms_after": round(self.rms_after, 6)}


def _check_images(photo, render, mask) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    photo = np.asarray(photo, dtype=np.float64)
    render = np.asarray(render, dtype=np.float64)
    mask = np.asarray(mask, dtype=bool)
    if photo.ndim != 3 or photo.shape[2] != 3:
        raise ValueError(f"photo must be (H, W, 3), got {photo.shape}")
    if render.shape != photo.shape:
        raise ValueError(f"render is {render.shape} but the photo is {photo.shape}")
    if mask.shape != photo.shape[:2]:
        raise ValueError(f"mask is {mask.shape} but the photo is {photo.shape[:2]}")
    return photo, render, mask


def usable_pixels(photo, render, mask, saturation: float = 0.98, min_fraction: float = 0.02) -> np.ndarray:
    """Mask pixels a Lambertian direct-light model can be fitted on: no photo channel
    at or above ``saturation`` (clipped), and every render channel above
    ``min_fraction`` of the render's median over the mask (not in the modelled shadow)."""
    photo, render, mask = _check_images(photo, render, mask)
    ok = mask & np.all(photo < saturation, axis=2) & np.all(np.isfinite(photo), axis=2)
    if not np.any(ok):
        return ok
    level = np.median(render[ok].max(axis=1))
    return ok & np.all(render > min_fraction * max(level, 1e-30), axis=2)


def _robust_ratio(num: np.ndarray, den: np.ndarray, robust: bool, outlier_ratio: float,
                  iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-column least-squares ratio ``sum(num * den) / sum(den^2)`` over rows
    (pixels), with rows whose own ratio is further than ``outlier_ratio`` from the
    estimate dropped and the fit repeated. ``num`` and ``den`` are (N, C); the scale
    is per column. Returns (scale (C,), kept (N,) bool)."""
    keep = np.ones(len(num), dtype=bool)

    def fit(rows):
        d = den[rows]
        return (num[rows] * d).sum(axis=0) / np.maximum((d * d).sum(axis=0), 1e-300)

    if robust:
        # Start from the median ratio, which the outliers cannot drag.
        ratio = num / np.maximum(den, 1e-300)
        scale = np.median(ratio, axis=0)
        for _ in range(iterations):
            # Outliers by ratio need a positive estimate; a column without one keeps every row.
            positive = scale > 0
            log_dev = np.abs(np.log(np.maximum(ratio, 1e-300) / np.where(positive, scale, 1.0)))
            new_keep = np.all((log_dev <= np.log(outlier_ratio)) | ~positive, axis=1)
            if not np.any(new_keep):
                break
            keep = new_keep
            scale = fit(keep)
    else:
        scale = fit(keep)
    return scale, keep


def fit_light_scale(photo, render, mask, mode: str = "scale", *, robust: bool = True,
                    outlier_ratio: float = 1.5, iterations: int = 5, saturation: float = 0.98,
                    min_fraction: float = 0.02) -> LightRegistration:
    """Least-squares light scale (``mode="scale"``) or per-channel scales
    (``"scale_and_white_balance"``) so that ``rgb_scale * render ~ photo`` on ``mask``.

    ``photo``, ``render``: (H, W, 3) linear radiance in the same pixel grid;
    ``mask``: (H, W) bool, the real surfaces of known albedo. See the module notes
    for which pixels are left out. Raises InputError when no pixel is usable.
    """
    if mode not in MODES[1:]:
        raise ValueError(f"mode must be 'scale' or 'scale_and_white_balance', got {mode!r}")
    photo, render, mask = _check_images(photo, render, mask)
    ok = usable_pixels(photo, render, mask, saturation, min_fraction)
    considered = int(ok.sum())
    if considered == 0:
        raise InputError("light registration: no real-surface pixel is both lit in the render and unsaturated "
                         "in the photo")
    p, r = photo[ok], render[ok]
    if mode == "scale":
        # One scale for all three channels: pool them (each channel value a sample).
        scale, keep = _robust_ratio(p.reshape(-1, 1), r.reshape(-1, 1), robust, outlier_ratio, iterations)
        # Outlier rejection per sample, but report whole pixels: a pixel counts if all three were kept.
        keep = keep.reshape(-1, 3).all(axis=1)
        rgb = np.full(3, float(scale[0]))
        s, wb = float(scale[0]), np.ones(3)
    else:
        rgb, keep = _robust_ratio(p, r, robust, outlier_ratio, iterations)
        s = float(LUMINANCE @ rgb)
        wb = rgb / s if s > 0.0 else np.ones(3)
    if not (np.isfinite(s) and s > 0.0):
        # Every light scaled to nothing would leave a black frame with a report of NaN.
        raise InputError(f"settings.light_registration: the photo is black where the render lights the real surfaces "
                         f"({considered} pixels): no scale of the lights matches it (is it the right photo, "
                         "exposed, and linear?)")
    used = keep if np.any(keep) else np.ones(len(p), dtype=bool)
    rms_before = float(np.sqrt(np.mean((p[used] - r[used]) ** 2)))
    rms_after = float(np.sqrt(np.mean((p[used] - rgb * r[used]) ** 2)))
    return LightRegistration(mode, s, wb, rgb, int(used.sum()), considered, rms_before, rms_after)


def irradiance_from_render(render, albedo) -> np.ndarray:
    """Irradiance (H, W, 3) behind a direct-light render of Lambertian surfaces:
    ``E = pi * L / albedo``. ``albedo``: (3,) or (H, W, 3); where it is 0 the
    irradiance is unknown and returned as 0."""
    render = np.asarray(render, dtype=np.float64)
    a = np.broadcast_to(np.asarray(albedo, dtype=np.float64), render.shape)
    out = np.zeros_like(render)
    np.divide(np.pi * render, a, out=out, where=a > 0)
    return out


@dataclass(frozen=True)
class AlbedoEstimate:
    """Result of :func:`albedo_from_photo`.

    ``per_mesh``: {mesh id: RGB albedo in [0, 1]} (``per="mesh"``; ids as in ``ids``);
    ``pixels``: {mesh id: pixels used}; ``clamped``: {mesh id: True where a channel was
    clamped}; ``albedo_map``: (H, W, 3) per-pixel albedo in [0, 1], NaN where it could
    not be estimated (always filled).
    """

    per_mesh: dict = field(default_factory=dict)
    pixels: dict = field(default_factory=dict)
    clamped: dict = field(default_factory=dict)
    albedo_map: np.ndarray | None = None


def albedo_from_photo(photo, irradiance, mask, ids=None, per: str = "mesh", *, robust: bool = True,
                      outlier_ratio: float = 1.5, iterations: int = 5, saturation: float = 0.98,
                      min_fraction: float = 0.02) -> AlbedoEstimate:
    """Lambertian albedo ``pi * L_photo / E``, clamped to [0, 1].

    ``photo``: (H, W, 3) linear radiance; ``irradiance``: (H, W, 3) W/m^2 that the
    (registered) lights give each pixel's surface (:func:`irradiance_from_render`);
    ``mask``: (H, W) bool, pixels to estimate; ``ids``: (H, W) int, which real mesh each
    pixel shows (default: one mesh, id 1, on the whole mask). ``per="mesh"`` fits one
    RGB albedo per id over its usable pixels (unsaturated, lit; robust least squares
    as in :func:`fit_light_scale`); ``per="pixel"`` only fills the map. Ids with no
    usable pixel are left out of ``per_mesh``.
    """
    if per not in ("mesh", "pixel"):
        raise ValueError(f"per must be 'mesh' or 'pixel', got {per!r}")
    photo, irradiance, mask = _check_images(photo, irradiance, mask)
    ids = np.where(mask, 1, 0) if ids is None else np.asarray(ids)
    if ids.shape != mask.shape:
        raise ValueError(f"ids is {ids.shape} but the mask is {mask.shape}")
    ok = usable_pixels(photo, irradiance, mask, saturation, min_fraction)
    albedo_map = np.full(photo.shape, np.nan)
    raw = np.pi * photo[ok] / irradiance[ok]
    albedo_map[ok] = np.clip(raw, 0.0, 1.0)
    result = AlbedoEstimate(albedo_map=albedo_map)
    if per == "pixel":
        return result
    for mesh_id in np.unique(ids[ok]):
        rows = ids[ok] == mesh_id
        if not np.any(rows):
            continue
        a, keep = _robust_ratio(np.pi * photo[ok][rows], irradiance[ok][rows], robust, outlier_ratio, iterations)
        key = int(mesh_id)
        result.per_mesh[key] = np.clip(a, 0.0, 1.0)
        result.pixels[key] = int(keep.sum())
        result.clamped[key] = bool(np.any((a < 0.0) | (a > 1.0)))
    return result

