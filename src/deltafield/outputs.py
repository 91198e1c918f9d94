"""Turn a rendered frame into the files of the command-line contract."""

from __future__ import annotations

import json

import numpy as np

from .methods.base import FrameImages
from .imageio import encode_exr, encode_layered_exr, encode_png, srgb8
from .scene.model import Scene


def volume_overlay(scene: Scene, grid, image_linear: np.ndarray, volume_dc: np.ndarray) -> np.ndarray:
    """The DLPV's cells as dots over the image: red negative, green positive,
    radius by magnitude (DC coefficient, mean over RGB)."""
    import cv2

    base = (srgb8(image_linear).astype(np.float32) * 0.45).astype(np.uint8)
    canvas = np.ascontiguousarray(base[:, :, ::-1])
    value = volume_dc.mean(axis=-1)
    peak = float(np.abs(value).max())
    if peak <= 0.0:
        return canvas[:, :, ::-1]
    centres = grid.cell_centres_world()
    keep = np.abs(value) > 0.02 * peak
    pts, vals = centres[keep], value[keep]
    cam = scene.camera
    r = cam.world_to_camera[:3, :3]
    t = cam.world_to_camera[:3, 3]
    depth = pts @ r[2] + t[2]
    front = depth > 1e-6
    pts, vals, depth = pts[front], vals[front], depth[front]
    if len(pts):
        rvec, _ = cv2.Rodrigues(r)
        uv, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), rvec, t, cam.K, cam.distortion)
        uv = uv.reshape(-1, 2)
        h, w = canvas.shape[:2]
        # Dots far outside the image (a long lens, strong distortion) are not drawn:
        # cv2 takes int32 pixel coordinates.
        onscreen = np.all(np.isfinite(uv), axis=1) & (np.abs(uv[:, 0] - w / 2) < 2 * w) & \
            (np.abs(uv[:, 1] - h / 2) < 2 * h)
        uv, vals, depth = uv[onscreen], vals[onscreen], depth[onscreen]
        order = np.argsort(-depth)  # far first, near dots on top
        for (u, v), val in zip(uv[order], vals[order]):
            radius = int(round(1 + 4 * np.sqrt(abs(val) / peak)))
            colour = (0, 200, 0) if val > 0 else (0, 0, 230)
            cv2.circle(canvas, (int(round(u)), int(round(v))), radius, colour, -1, lineType=cv2.LINE_AA)
    return canvas[:, :, ::-1]


def frame_files(scene: Scene, grid, images: FrameImages, timings: dict) -> dict[str, bytes]:
    # What O changes in the image as written: the photo at the same exposure
    # (the composite's exposure applies to the photo's pixels too).
    plate = np.float32(scene.settings.exposure) * images.background
    delta = images.composite - plate
    return {
        "composite.png": encode_png(srgb8(images.composite)),
        "composite.exr": encode_exr(images.composite),
        "delta.exr": encode_exr(delta),
        # For a compositor: the composite, the plate and the delta apart, and O's coverage as a float alpha.
        "layers.exr": encode_layered_exr(images.composite, {"plate": plate, "delta": delta,
                                                            "O.A": np.clip(images.coverage, 0.0, 1.0)}),
        "mask.png": encode_png(np.rint(np.clip(images.coverage, 0.0, 1.0) * 255.0).astype(np.uint8)),
        "no_illumination.png": encode_png(srgb8(images.no_illumination)),
        "relit.png": encode_png(srgb8(images.composite)),
        "delta_only.png": encode_png(srgb8(images.delta_only)),
        "volume.png": encode_png(volume_overlay(scene, grid, images.composite, images.volume_dc)),
        "timings.json": (json.dumps(timings, indent=2) + "\n").encode(),
    }


def timings_record(renderer: str, settings, stages_ms: dict, extra: dict | None = None) -> dict:
    """``timings.json``: the GL renderer, every setting the method read (by flat key), GPU ms per stage."""
    record = {"renderer": renderer, "settings": settings.flat(),
              "stages_ms": {k: round(v, 4) for k, v in stages_ms.items()},
              "total_ms": round(sum(stages_ms.values()), 4)}
    if extra:
        record.update(extra)
    return record
