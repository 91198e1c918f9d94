"""Synthetic photos of a marker on a desk at a known pose: what the tracker is measured against.

:func:`render_marker_photo` traces every pixel back through the lens model (undistorted
exactly, by iteration) to the desk plane y = 0, at ``supersample``^2 points per pixel, so
edges are antialiased as a sensor integrates them; then blurs (the lens) and adds noise
(the sensor). The desk is grey with an uneven light and grain, the marker sits on a white
paper margin at the world origin, and a dark square without a pattern lies beside it (a
quad the detector must reject). :func:`look_at` places the camera.
"""

from __future__ import annotations

import math

import numpy as np


def look_at(camera_centre_m, target_m, roll_deg: float = 0.0) -> np.ndarray:
    """world_to_camera (OpenCV axes) of a camera at ``camera_centre_m`` looking at ``target_m``,
    world +y up, turned by ``roll_deg`` about its optical axis. Straight down is allowed (the
    image's up is then world -z)."""
    centre = np.asarray(camera_centre_m, dtype=np.float64)
    forward = np.asarray(target_m, dtype=np.float64) - centre
    forward /= np.linalg.norm(forward)
    down = np.array([0.0, -1.0, 0.0]) - forward * np.dot([0.0, -1.0, 0.0], forward)
    if np.linalg.norm(down) < 1e-9:  # looking straight down: image down = world +z
        down = np.array([0.0, 0.0, 1.0]) - forward * np.dot([0.0, 0.0, 1.0], forward)
    down /= np.linalg.norm(down)
    right = np.cross(down, forward)
    rotation = np.stack([right, down, forward])
    roll = math.radians(roll_deg)
    about_axis = np.array([[math.cos(roll), -math.sin(roll), 0], [math.sin(roll), math.cos(roll), 0], [0, 0, 1]])
    rotation = about_axis @ rotation
    w2c = np.eye(4)
    w2c[:3, :3] = rotation
    w2c[:3, 3] = -rotation @ centre
    return w2c


def desk_texture(marker_img: np.ndarray, marker_size_m: float, desk_size_m: float, px_per_m: float, rng) -> np.ndarray:
    """A grey desk top (8-bit levels, float32) with the printed marker at its centre and a dark distractor."""
    import cv2

    side = int(round(desk_size_m * px_per_m))
    yy, xx = np.mgrid[0:side, 0:side] / side
    desk = 150 + 40 * xx + 25 * yy + rng.normal(0, 3, (side, side))  # uneven light, a little grain
    marker_px = int(round(marker_size_m * px_per_m))
    paper_px = int(round(marker_px * 1.4))
    c = side // 2
    desk[c - paper_px // 2 : c - paper_px // 2 + paper_px, c - paper_px // 2 : c - paper_px // 2 + paper_px] = 235
    scaled = cv2.resize(marker_img, (marker_px, marker_px), interpolation=cv2.INTER_NEAREST).astype(np.float64)
    desk[c - marker_px // 2 : c - marker_px // 2 + marker_px, c - marker_px // 2 : c - marker_px // 2 + marker_px] = (
        20 + scaled * (225 / 255.0)
    )
    # A dark square with no pattern beside the paper: a quad the detector must reject.
    d0, d1 = c + int(1.0 * marker_px), c + int(1.7 * marker_px)
    desk[c - marker_px // 3 : c + marker_px // 3, d0:d1] = 30
    return np.clip(desk, 0, 255).astype(np.float32)


def render_marker_photo(
    marker_img: np.ndarray,
    marker_size_m: float,
    world_to_camera: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    *,
    image_size: tuple[int, int] = (640, 480),
    supersample: int = 2,
    blur_px: float = 0.6,
    noise_grey: float = 2.0,
    seed: int = 0,
) -> np.ndarray:
    """8-bit BGR photo (``image_size`` = (width, height)) of a desk (world y = 0) with the
    marker (its pattern image ``marker_img``, grey) centred at the origin, seen at
    ``world_to_camera`` through K and ``dist``. ``blur_px``: Gaussian sigma of the lens blur;
    ``noise_grey``: sensor noise sigma in 8-bit levels."""
    import cv2

    rng = np.random.default_rng(seed)
    desk_size_m = 8.0 * marker_size_m
    px_per_m = 2400.0 / desk_size_m
    texture = desk_texture(marker_img, marker_size_m, desk_size_m, px_per_m, rng)
    width, height = image_size
    s = supersample
    u, v = np.meshgrid((np.arange(width * s) + 0.5) / s - 0.5, (np.arange(height * s) + 0.5) / s - 0.5)
    pixels = np.stack([u.ravel(), v.ravel()], axis=1)
    if np.any(dist):
        from .detection import undistort_to_normalized

        norm = undistort_to_normalized(pixels, K, dist)
    else:
        norm = (pixels - K[:2, 2]) / [K[0, 0], K[1, 1]]
    # Ray through each pixel, in world coordinates, meets the plane y = 0.
    rotation, t = world_to_camera[:3, :3], world_to_camera[:3, 3]
    centre = -rotation.T @ t
    rays = np.concatenate([norm, np.ones((len(norm), 1))], axis=1) @ rotation  # R^T d, row-wise
    with np.errstate(divide="ignore", invalid="ignore"):
        reach = -centre[1] / rays[:, 1]
    hit = centre[None, :] + reach[:, None] * rays
    map_x = ((hit[:, 0] + desk_size_m / 2) * px_per_m - 0.5).astype(np.float32)
    map_y = ((hit[:, 2] + desk_size_m / 2) * px_per_m - 0.5).astype(np.float32)
    behind = ~(reach > 0)
    map_x[behind] = -1e6  # the wall above the horizon: border colour
    fine = cv2.remap(
        texture, map_x.reshape(height * s, width * s), map_y.reshape(height * s, width * s),
        cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=200.0,
    )
    image = cv2.resize(fine, (width, height), interpolation=cv2.INTER_AREA)
    if blur_px > 0:
        image = cv2.GaussianBlur(image, (0, 0), blur_px)
    image = image + rng.normal(0, noise_grey, image.shape)
    grey = np.clip(np.round(image), 0, 255).astype(np.uint8)
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
