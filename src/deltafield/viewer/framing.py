"""The photo's camera as the browser's camera.

viser stretches its background image over the whole canvas and draws the scene
(O's gizmo) with a symmetric perspective camera of a vertical field of view.
So that the composite keeps the photo's aspect and the gizmo lands where O is in
it, the image sent is the photo padded to the canvas's aspect with the
principal point in the middle, and the browser's camera gets the field of view
that padded image spans through the photo's focal lengths, and the photo's pose.
(Lens distortion is in the composite but not in the gizmo's projection.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PAD_RGB = (40, 40, 40)
MAX_ASPECT = 16.0


@dataclass(frozen=True)
class Framing:
    """The photo's place in the padded image (pixels) and the vertical field of view."""

    width: int
    height: int
    left: int
    top: int
    fov_y_rad: float


def framing(camera, image_width: int, image_height: int, canvas_width: int, canvas_height: int) -> Framing:
    """How an ``image_width`` x ``image_height`` render through ``camera`` (its K
    scaled to that size) fills a canvas of the given size."""
    sx, sy = image_width / camera.width, image_height / camera.height
    fx, fy = camera.fx * sx, camera.fy * sy
    cx, cy = (camera.cx + 0.5) * sx, (camera.cy + 0.5) * sy  # from the image's corner, pixel edges
    # A browser's canvas, as its message says; an aspect past 16:1 either way is no
    # window (a padded image 100000 pixels wide took gigabytes), so it is held there.
    aspect = min(max(max(canvas_width, 1) / max(canvas_height, 1), 1.0 / MAX_ASPECT), MAX_ASPECT)
    # Half extents about the principal point, as tangents of the view angle.
    tan_x = max(cx, image_width - cx) / fx
    tan_y = max(max(cy, image_height - cy) / fy, tan_x / aspect)
    half_w, half_h = aspect * tan_y * fx, tan_y * fy
    return Framing(round(2 * half_w), round(2 * half_h), round(half_w - cx), round(half_h - cy),
                   2.0 * math.atan(tan_y))


def padded(image: np.ndarray, f: Framing) -> np.ndarray:
    """``image`` (H, W, 3) uint8 placed in the padded canvas image."""
    out = np.empty((f.height, f.width, 3), np.uint8)
    out[:] = PAD_RGB
    h, w = image.shape[:2]
    # Clip where rounding puts the photo a pixel past the canvas's edge.
    y0, x0 = max(f.top, 0), max(f.left, 0)
    y1, x1 = min(f.top + h, f.height), min(f.left + w, f.width)
    out[y0:y1, x0:x1] = image[y0 - f.top:y1 - f.top, x0 - f.left:x1 - f.left]
    return out


def camera_pose(camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(position, look-at point 1 m ahead, up) in the world of the photo's camera
    (OpenCV axes: x right, y down, z forward)."""
    r_world_camera = camera.world_to_camera[:3, :3].T
    position = camera.centre_world
    return position, position + r_world_camera[:, 2], -r_world_camera[:, 1]
