"""A path-traced reference's images (:class:`ReferenceRender`: mu, rho, the object
mask), their differential composite, formed exactly as the real-time renderer forms
it, and the files of a reference folder (:func:`reference_files`, docs/reference.md)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError


@dataclass
class ReferenceRender:
    """Float32 linear radiance images (H, W, 3), row 0 = top, and the object mask."""

    mu: np.ndarray
    rho: np.ndarray
    object_mask: np.ndarray  # (H, W) bool: first hit of some sub-pixel ray is synthetic
    coverage: np.ndarray  # (H, W) float32: fraction of the sub-pixel rays that hit O first
    variant: str
    spp: int
    max_depth: int
    seed: int
    seconds: dict[str, float] = field(default_factory=dict)


def differential_composite(
    background: np.ndarray, mu: np.ndarray, rho: np.ndarray, object_mask: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(composite, delta) exactly as the real-time renderer forms them.

    Real-surface and empty pixels: ``background + (rho - mu)`` (the photo plus the
    object's shadow and bounce light); object pixels: ``rho`` (the object itself).
    ``delta = composite - background``.
    """
    background = np.asarray(background, dtype=np.float32)
    mu = np.asarray(mu, dtype=np.float32)
    rho = np.asarray(rho, dtype=np.float32)
    mask = np.asarray(object_mask, dtype=bool)
    if not (background.shape == mu.shape == rho.shape) or mask.shape != mu.shape[:2]:
        raise InputError(
            f"background {background.shape}, mu {mu.shape}, rho {rho.shape} and mask {mask.shape} must "
            "have the same size (the background must match the camera's width and height)"
        )
    composite = np.where(mask[:, :, None], rho, background + (rho - mu)).astype(np.float32)
    delta = (composite - background).astype(np.float32)
    return composite, delta


REFERENCE_FILES = ("composite.exr", "composite.png", "delta.exr", "mask.png", "mu.exr", "rho.exr")


def reference_files(background: np.ndarray, result: ReferenceRender, exposure: float = 1.0) -> dict[str, bytes]:
    """The encoded files of a reference folder (REFERENCE_FILES): the composite
    over ``background``, its delta, O's mask and the path-traced mu and rho,
    as ``deltafield reference`` writes them and ``deltafield compare`` reads them.
    ``exposure`` (the scene's) scales the composite and its delta as ``render``
    scales its own; mu and rho stay radiance."""
    from ..imageio import encode_exr, encode_png, srgb8

    e = np.float32(exposure)
    composite, delta = differential_composite(np.asarray(background, dtype=np.float32) * e,
                                              np.asarray(result.mu, dtype=np.float32) * e,
                                              np.asarray(result.rho, dtype=np.float32) * e, result.object_mask)
    return {
        "composite.exr": encode_exr(composite),
        "composite.png": encode_png(srgb8(composite)),
        "delta.exr": encode_exr(delta),
        "mask.png": encode_png(np.where(result.object_mask, 255, 0).astype(np.uint8)),
        "mu.exr": encode_exr(result.mu),
        "rho.exr": encode_exr(result.rho),
    }
