"""Scores of a differential render against a reference (``deltafield compare``)
and the flicker of a sequence (``deltafield sequence``).

All images are linear float (H, W, 3); masks bool (H, W), True on O's pixels. "Real"
pixels are those outside the **reference's** mask. ``relative_delta_error``: sum |cand
delta - ref delta| / sum |ref delta| over the real pixels and channels (0 is perfect, 1 no
better than leaving the photo untouched); ``shadow_agreement`` / ``bleeding_agreement``:
of the real pixels the reference darkens / brightens by more than 5% of the background,
the share the candidate does too; ``psnr_all_db`` / ``psnr_object_db``: PSNR of the
composites on displayed values; ``flicker``: the mean frame-to-frame change of the delta
on real pixels over its mean size, with a reference sequence only the change the
reference does not have. The definitions in full: docs/evaluation.md, "The protocol".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError

THRESHOLD = 0.05  # "darkens / brightens by more than 5% of the background"


@dataclass
class Result:
    """One folder of outputs (``deltafield render`` or ``deltafield reference``)."""

    composite: np.ndarray
    delta: np.ndarray
    mask: np.ndarray

    @property
    def background(self) -> np.ndarray:
        """composite - delta, in float64 (float32 pixels near 3e38 would overflow)."""
        return self.composite.astype(np.float64) - self.delta


def relative_delta_error(ref_delta: np.ndarray, cand_delta: np.ndarray, real: np.ndarray) -> float:
    denom = float(np.abs(ref_delta[real]).astype(np.float64).sum())
    num = float(np.abs(cand_delta[real].astype(np.float64) - ref_delta[real]).sum())
    if denom == 0.0:
        return 0.0 if num == 0.0 else math.inf
    return num / denom


def _agreement(ref_d, cand_d, bg, real, sign: float) -> tuple[float | None, int]:
    limit = THRESHOLD * bg
    ref_hit = real & (sign * ref_d > limit)
    count = int(ref_hit.sum())
    if count == 0:
        return None, 0
    cand_hit = ref_hit & (sign * cand_d > limit)
    return float(cand_hit.sum()) / count, count


def psnr_db(a: np.ndarray, b: np.ndarray, where: np.ndarray | None = None) -> float | None:
    """PSNR (dB) of the displayed (sRGB, clipped) images; None for no pixels, inf if equal."""
    from ..imageio import linear_to_srgb

    x = linear_to_srgb(a).astype(np.float64)
    y = linear_to_srgb(b).astype(np.float64)
    if where is not None:
        x, y = x[where], y[where]
    if x.size == 0:
        return None
    mse = float(np.mean((x - y) ** 2))
    return math.inf if mse == 0.0 else 10.0 * math.log10(1.0 / mse)


def compare(reference: Result, candidate: Result) -> dict:
    """The scores of ``candidate`` against ``reference`` (see the module doc)."""
    shapes = {"reference composite": reference.composite.shape, "reference delta": reference.delta.shape,
              "candidate composite": candidate.composite.shape, "candidate delta": candidate.delta.shape}
    if len(set(shapes.values())) != 1:
        raise InputError("image sizes differ: " + ", ".join(f"{k} {_size(v)}" for k, v in shapes.items()))
    h, w = reference.composite.shape[:2]
    for who, mask in (("reference", reference.mask), ("candidate", candidate.mask)):
        if mask.shape != (h, w):
            raise InputError(f"{who} mask is {_size(mask.shape)}, the images are {w}x{h}")
    real = ~reference.mask
    bg = reference.background.mean(axis=2)  # float64, as the means below: float32 pixels near 3e38 overflow
    ref_d, cand_d = reference.delta.mean(axis=2, dtype=np.float64), candidate.delta.mean(axis=2, dtype=np.float64)
    shadow, shadow_n = _agreement(ref_d, cand_d, bg, real, -1.0)
    bleed, bleed_n = _agreement(ref_d, cand_d, bg, real, +1.0)
    union = int((reference.mask | candidate.mask).sum())
    inter = int((reference.mask & candidate.mask).sum())
    return {
        "relative_delta_error": relative_delta_error(reference.delta, candidate.delta, real),
        "shadow_agreement": shadow,
        "bleeding_agreement": bleed,
        "psnr_all_db": psnr_db(candidate.composite, reference.composite),
        "psnr_object_db": psnr_db(candidate.composite, reference.composite, reference.mask),
        "pixels": {"real": int(real.sum()), "object": int(reference.mask.sum()),
                   "reference_shadow": shadow_n, "reference_bleeding": bleed_n},
        "delta_sum_real": {"reference": float(reference.delta[real].astype(np.float64).sum()),
                           "candidate": float(candidate.delta[real].astype(np.float64).sum())},
        "mask_iou": 1.0 if union == 0 else inter / union,
    }


def flicker(deltas: list[np.ndarray], real: np.ndarray, reference: list[np.ndarray] | None = None) -> dict:
    """Frame-to-frame change of the delta on real pixels, relative to its mean
    size; with ``reference`` (one delta per frame), the change beyond the
    reference's own (module docstring)."""
    if len(deltas) < 2:
        raise InputError(f"flicker needs at least 2 frames, got {len(deltas)}")
    if reference is not None and (len(reference) != len(deltas)
                                  or any(r.shape != d.shape for r, d in zip(reference, deltas))):
        raise InputError(f"flicker: {len(reference)} reference frames for {len(deltas)} frames, or sizes differ")
    frames = [d[real].astype(np.float64) for d in deltas]
    steps = [b - a for a, b in zip(frames, frames[1:])]
    record: dict = {}
    if reference is not None:
        ref = [r[real].astype(np.float64) for r in reference]
        ref_steps = [b - a for a, b in zip(ref, ref[1:])]
        record["reference_mean_abs_change"] = float(np.mean([np.abs(r).mean() for r in ref_steps]))
        steps = [c - r for c, r in zip(steps, ref_steps)]
        frames_for_size = ref
    else:
        frames_for_size = frames
    changes = [float(np.abs(step).mean()) for step in steps]
    mean_abs = float(np.mean([np.abs(f).mean() for f in frames_for_size]))
    value = float(np.mean(changes)) / mean_abs if mean_abs > 0 else (0.0 if max(changes) == 0 else math.inf)
    record.update({"flicker": value, "mean_abs_change": float(np.mean(changes)), "mean_abs_delta": mean_abs,
                   "per_step_change": changes, "against_reference": reference is not None})
    return record


def _size(shape) -> str:
    return f"{shape[1]}x{shape[0]}" if len(shape) >= 2 else str(shape)


REQUIRED = ("composite.exr", "delta.exr", "mask.png")


def load_result(folder: str | Path, who: str, extra: tuple[str, ...] = ()) -> Result:
    """Read composite.exr, delta.exr and mask.png (and check ``extra`` exist)."""
    import cv2

    from ..imageio import decode_image, read_exr

    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: {who} folder not found")
    missing = [name for name in REQUIRED + extra if not (folder / name).is_file()]
    if missing:
        raise InputError(f"{folder}: {who} folder lacks {', '.join(missing)}")
    composite = read_exr(folder / "composite.exr")
    delta = read_exr(folder / "delta.exr")
    if composite.shape != delta.shape:
        raise InputError(f"{folder}: composite.exr is {_size(composite.shape)} but delta.exr is {_size(delta.shape)}")
    for name, img in (("composite.exr", composite), ("delta.exr", delta)):
        if not np.all(np.isfinite(img)):
            raise InputError(f"{folder / name}: holds NaN or Inf")
    raw = decode_image(folder / "mask.png", cv2.IMREAD_GRAYSCALE)
    if raw.shape != composite.shape[:2]:
        raise InputError(f"{folder}: mask.png is {_size(raw.shape)} but composite.exr is {_size(composite.shape)}")
    return Result(composite, delta, raw > 127)


def compare_folders(reference_dir: str | Path, candidate_dir: str | Path) -> dict:
    reference = load_result(reference_dir, "reference", ("mu.exr", "rho.exr"))
    candidate = load_result(candidate_dir, "candidate")
    return compare(reference, candidate)
