"""The photo with the recovered marker pose drawn on it (``deltafield track``'s overlay image)."""

from __future__ import annotations

import numpy as np

from .pose import PoseResult, project_points


_AXIS_COLOURS_RGB = {"x": (230, 40, 40), "y": (40, 200, 40), "z": (50, 90, 255)}


def draw_overlay(image_rgb: np.ndarray, result: PoseResult) -> np.ndarray:
    """The photo with the reprojected marker outline, its corners and the world axes.

    Outline and axes are drawn from the recovered pose (through the lens
    model, so they bend with the distortion), not from the detected corners,
    which are marked separately: where they disagree the pose is off.
    """
    import cv2

    out = np.ascontiguousarray(image_rgb, dtype=np.uint8).copy()
    K, dist, w2c, s = result.K, result.distortion, result.world_to_camera, result.marker_size_m
    thickness = max(1, round(max(out.shape[:2]) / 400))

    def polyline(points_world: np.ndarray, colour, closed: bool = False) -> None:
        px = project_points(points_world, w2c, K, dist)
        pts = np.round(px * 16).astype(np.int32).reshape(-1, 1, 2)  # 4 fractional bits
        cv2.polylines(out, [pts], closed, colour, thickness, cv2.LINE_AA, shift=4)

    corners = result.corners_world_m
    steps = np.linspace(0.0, 1.0, 16)[:, None]
    outline = np.concatenate([corners[i] + steps[:-1] * (corners[(i + 1) % 4] - corners[i]) for i in range(4)])
    polyline(outline, (255, 230, 0), closed=True)

    length = 0.75 * s
    for name, axis in zip("xyz", np.eye(3)):
        polyline(steps * length * axis, _AXIS_COLOURS_RGB[name])
        tip = project_points((1.12 * length * axis)[None], w2c, K, dist)[0]
        cv2.putText(out, name, (int(round(tip[0])) - 4, int(round(tip[1])) + 4), cv2.FONT_HERSHEY_SIMPLEX,
                    0.45 * thickness, _AXIS_COLOURS_RGB[name], thickness, cv2.LINE_AA)

    for i, (u, v) in enumerate(result.corners_px):
        centre = (int(round(u * 16)), int(round(v * 16)))
        radius = (4 if i == 0 else 2) * thickness  # the pattern's top-left corner stands out
        cv2.circle(out, centre, radius * 16, (255, 0, 255), thickness, cv2.LINE_AA, shift=4)

    caption = f"reprojection error {result.reprojection_error_px:.2f} px, camera {result.camera_height_m:.3f} m above the marker"
    (text_w, text_h), baseline = cv2.getTextSize(caption, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)
    cv2.rectangle(out, (4, 4), (12 + text_w, 12 + text_h + baseline), (0, 0, 0), cv2.FILLED)
    cv2.putText(out, caption, (8, 8 + text_h), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return out
