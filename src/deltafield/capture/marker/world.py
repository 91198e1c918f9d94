"""The marker's world frame in numbers: its corners in the world (pattern order,
:data:`CORNER_NAMES`), the frame ``cv2.SOLVEPNP_IPPE_SQUARE`` wants them in
(:data:`WORLD_TO_IPPE`) and world points projected into a photo. The frame itself
is described in :mod:`deltafield.capture.marker`."""

from __future__ import annotations

import numpy as np

CORNER_NAMES = ("top-left", "top-right", "bottom-right", "bottom-left")

# World coordinates of a point given in the frame cv2.SOLVEPNP_IPPE_SQUARE
# insists on (marker in its z = 0 plane, +y towards the pattern's top, +z out
# of the printed side) are X_ippe = WORLD_TO_IPPE @ X_world:
# x_ippe = x, y_ippe = -z, z_ippe = y.
WORLD_TO_IPPE = np.array(
    [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, -1.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ]
)


def marker_corners_world(size_m: float) -> np.ndarray:
    """(4, 3) world corners in pattern order top-left, top-right, bottom-right, bottom-left."""
    h = 0.5 * size_m
    return np.array([[-h, 0.0, -h], [h, 0.0, -h], [h, 0.0, h], [-h, 0.0, h]])


def project_points(points_world: np.ndarray, world_to_camera: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """(N, 3) world points -> (N, 2) distorted pixel positions (cv2.projectPoints)."""
    import cv2

    rvec, _ = cv2.Rodrigues(np.ascontiguousarray(world_to_camera[:3, :3], dtype=np.float64))
    tvec = np.ascontiguousarray(world_to_camera[:3, 3], dtype=np.float64)
    pts, _ = cv2.projectPoints(np.asarray(points_world, dtype=np.float64).reshape(-1, 1, 3), rvec, tvec, K, dist)
    return pts.reshape(-1, 2)
