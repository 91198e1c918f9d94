"""Is the desk photo already undistorted? Straight lines and the marker, with and without the lens model.

``../shared/data/desk/camera_parameters.xml`` gives the webcam a strong barrel distortion
(k1 = -0.418). If the photo were taken through that lens, straight edges far from the
centre would bow in it and come out straight once undistorted; if the photo was
undistorted before it was saved, the opposite. This measures, for the straight edges in
the photo (picked by hand below, end points in pixels):

* the edge's sub-pixel points (deltafield.capture.marker.detection.edge_offsets_px, the
  marker detector's own edge finder), fitted by a straight line as photographed and after
  undistorting them with the calibration: RMS and largest distance from the line, and the
  sagitta of a parabola fitted through them (signed, px);
* the plumb-line estimate: the factor a on the calibration's distortion coefficients
  (a = 0: none, a = 1: the file's) that makes the edges straightest;
* the same on the photo re-photographed through the calibration's lens (each pixel traced
  through the lens model into the photo): a check that the measurement finds the
  distortion where it is (a near 1 there);
* the marker: the reprojection error of its corners (how well a square fits them) and
  the pose, with the file's distortion and with none;
* the focal length: the marker's square fit and the vertical edges' vanishing point for
  focal lengths around the file's;
* what the camera model moves on the desk: the mug's shadow direction and rim width,
  back-projected through either model.

    python scripts/desk_distortion.py
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from deltafield.capture.calibration import read_calibration
from deltafield.capture.marker import pose_from_marker
from deltafield.capture.marker.detection import edge_offsets_px, normalized_to_pixels, undistort_to_normalized
from deltafield.capture.marker.pose import rotation_angle_deg

DESK = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "desk"
# Straight edges of the photo, end points (u, v) in pixels, inset from their ends.
EDGES = {
    "cork board, lower edge": ((285.0, 61.0), (632.0, 61.0)),
    "window sill, edge against the desk": ((4.0, 276.0), (62.0, 197.0)),
    "window frame, vertical edge": ((61.0, 4.0), (75.0, 68.0)),
    "marker paper, top edge": ((236.0, 311.0), (311.0, 311.0)),
    "marker paper, bottom edge": ((240.0, 374.0), (304.0, 374.0)),
}
SEARCH_PX = 3.0


def edge_points(smooth: np.ndarray, start, end) -> np.ndarray:
    start, end = np.asarray(start), np.asarray(end)
    along = end - start
    length = float(np.linalg.norm(along))
    normal = np.array([-along[1], along[0]]) / length
    base = start + np.linspace(0.0, 1.0, max(8, int(length / 2)))[:, None] * along
    offset, valid = edge_offsets_px(smooth, base, normal, SEARCH_PX, polarity=0)
    return base[valid] + offset[valid, None] * normal


def straightness(points: np.ndarray) -> tuple[float, float, float]:
    """(RMS, largest distance from the fitted line, sagitta of the fitted parabola), px."""
    centre = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centre)
    t, r = (points - centre) @ vt[0], (points - centre) @ vt[1]
    a, _, _ = np.polyfit(t, r, 2)
    half = 0.5 * (t.max() - t.min())
    return float(np.sqrt(np.mean(r * r))), float(np.abs(r).max()), float(a * half * half)


def undistorted(points: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    return undistort_to_normalized(points, K, dist) * [K[0, 0], K[1, 1]] + K[:2, 2]


def plumb_line_factor(lines: list[np.ndarray], K: np.ndarray, dist: np.ndarray) -> tuple[float, float, float]:
    """(best factor a, RMS at a, RMS at 1) over the lines, by golden-section search on [-1, 2]."""
    def rms(a: float) -> float:
        return float(np.sqrt(np.mean([straightness(undistorted(p, K, a * dist))[0] ** 2 for p in lines])))

    lo, hi = -1.0, 2.0
    g = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(40):
        m1, m2 = hi - g * (hi - lo), lo + g * (hi - lo)
        if rms(m1) < rms(m2):
            hi = m2
        else:
            lo = m1
    best = 0.5 * (lo + hi)
    return best, rms(best), rms(1.0)


def through_lens(image: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """The photo as the calibrated lens would have taken it (if the photo itself is distortion-free)."""
    import cv2

    h, w = image.shape[:2]
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    ideal = undistorted(np.stack([u.ravel(), v.ravel()], axis=1), K, dist)
    return cv2.remap(image, ideal[:, 0].reshape(h, w).astype(np.float32), ideal[:, 1].reshape(h, w).astype(np.float32),
                     cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)


def measure_lines(grey: np.ndarray, K: np.ndarray, dist: np.ndarray, edges: dict, title: str) -> None:
    import cv2

    smooth = cv2.GaussianBlur(grey.astype(np.float32), (0, 0), 1.0)
    print(f"\n{title}\n")
    print("| edge | length | points | as photographed: RMS / max / sagitta | undistorted: RMS / max / sagitta |")
    print("| --- | --- | --- | --- | --- |")
    lines = []
    for name, (start, end) in edges.items():
        points = edge_points(smooth, start, end)
        lines.append(points)
        raw, und = straightness(points), straightness(undistorted(points, K, dist))
        length = float(np.linalg.norm(np.subtract(end, start)))
        print(f"| {name} | {length:.0f} px | {len(points)} | {raw[0]:.2f} / {raw[1]:.2f} / {raw[2]:+.2f} px "
              f"| {und[0]:.2f} / {und[1]:.2f} / {und[2]:+.2f} px |")
    off_centre = [p for p, name in zip(lines, edges) if not name.startswith("marker")]
    best, rms_best, rms_file = plumb_line_factor(off_centre, K, dist)
    raw_rms = float(np.sqrt(np.mean([straightness(p)[0] ** 2 for p in off_centre])))
    print(f"\nplumb line (the first three edges): straightest at a = {best:.2f} x the file's distortion "
          f"(RMS {rms_best:.2f} px; a = 0: {raw_rms:.2f} px; a = 1: {rms_file:.2f} px)")


def main() -> int:
    import cv2

    photo_path = DESK / "real_static_scene.png"
    grey = cv2.imread(str(photo_path), cv2.IMREAD_GRAYSCALE)
    if grey is None:
        print(f"{photo_path}: not readable (needs ../shared/data beside the checkout)", file=sys.stderr)
        return 2
    K, dist = read_calibration(DESK / "camera_parameters.xml")
    measure_lines(grey, K, dist, EDGES, "The photo (real_static_scene.png):")

    # The same edges in the photo re-taken through the lens: their end points move with it.
    lensed = through_lens(grey, K, dist)
    moved = {name: tuple(normalized_to_pixels(((np.array(p, dtype=np.float64) - K[:2, 2]) / [K[0, 0], K[1, 1]])[None],
                                               K, dist)[0] for p in ends) for name, ends in EDGES.items()}
    measure_lines(lensed, K, dist, moved, "Check: the photo re-photographed through the calibration's lens:")

    print("\nThe marker (pattern marker.png, 0.1 m):\n")
    print("| distortion | reprojection error | camera height | camera centre (world, m) | viewing angle from vertical |")
    print("| --- | --- | --- | --- | --- |")
    results = {}
    for label, coefficients in (("the file's", dist), ("none", np.zeros(5))):
        result = pose_from_marker(photo_path, (K, coefficients), DESK / "marker.png", 0.1, warn=False)
        results[label] = result
        c = result.camera_centre_world_m
        print(f"| {label} | {result.reprojection_error_px:.2f} px | {result.camera_height_m:.4f} m "
              f"| ({c[0]:.4f}, {c[1]:.4f}, {c[2]:.4f}) | {result.viewing_angle_deg:.2f} deg |")
    a, b = results["the file's"], results["none"]
    shift = 1000 * float(np.linalg.norm(a.camera_centre_world_m - b.camera_centre_world_m))
    turn = rotation_angle_deg(a.world_to_camera[:3, :3] @ b.world_to_camera[:3, :3].T)
    print(f"\nbetween the two: camera centre {shift:.1f} mm, rotation {turn:.2f} deg")

    print("\nThe focal length (no distortion): the marker's square fit, and the vertical edges against the")
    print("vertical vanishing point the marker pose predicts (angle between edge and the line to it):\n")
    smooth = cv2.GaussianBlur(grey.astype(np.float32), (0, 0), 1.0)
    verticals = {"cork board, left edge": ((279.0, 3.0), (279.0, 56.0)), "window frame": EDGES["window frame, vertical edge"]}
    vertical_points = {name: edge_points(smooth, *ends) for name, ends in verticals.items()}
    print("| fx / file's | reprojection error | " + " | ".join(vertical_points) + " |")
    print("| --- | --- |" + " --- |" * len(vertical_points))
    for factor in (0.7, 0.8, 0.9, 1.0, 1.1, 1.25):
        k = K.copy()
        k[0, 0] *= factor
        k[1, 1] *= factor
        result = pose_from_marker(photo_path, (k, np.zeros(5)), DESK / "marker.png", 0.1, warn=False)
        up = k @ result.world_to_camera[:3, 1]  # world +y's vanishing point
        vanishing = up[:2] / up[2]
        angles = []
        for points in vertical_points.values():
            centre = points.mean(axis=0)
            along = np.linalg.svd(points - centre)[2][0]
            towards = (vanishing - centre) / np.linalg.norm(vanishing - centre)
            angles.append(math.degrees(math.acos(min(1.0, abs(float(along @ towards))))))
        print(f"| {factor:g} | {result.reprojection_error_px:.2f} px | " + " | ".join(f"{a:.2f} deg" for a in angles) + " |")

    print("\nWhat the camera model moves on the desk: the mug's shadow (darkest row per column, u 450-595,")
    print("back-projected onto y = 0, x from -0.34 to -0.22 m) and its rim (two pixels at 9 cm height):\n")
    blurred = cv2.GaussianBlur(grey.astype(np.float64), (0, 0), 2.0)
    shadow_px = np.array([(u, 235 + int(np.argmin(blurred[235:300, u]))) for u in range(450, 600, 5)], dtype=np.float64)
    rim_px = np.array([(379.0, 170.0), (444.0, 170.0)])
    for label, coefficients in (("the file's", dist), ("none", np.zeros(5))):
        pose = results[label].world_to_camera
        on_desk = back_project(shadow_px, pose, K, coefficients, 0.0)
        keep = (on_desk[:, 0] > -0.34) & (on_desk[:, 0] < -0.22)
        slope = np.polyfit(on_desk[keep, 0], on_desk[keep, 2], 1)[0]
        azimuth = math.degrees(math.atan2(-slope, -1.0)) % 360.0  # travel along -x, from +x towards +z
        rim = back_project(rim_px, pose, K, coefficients, 0.09)
        print(f"distortion {label}: shadow travels at {azimuth:.1f} deg ({int(keep.sum())} columns), "
              f"rim {100 * float(np.linalg.norm(rim[0] - rim[1])):.2f} cm across, camera {results[label].camera_height_m:.4f} m high")
    return 0


def back_project(pixels: np.ndarray, world_to_camera: np.ndarray, K: np.ndarray, dist: np.ndarray, height_m: float):
    """World points where the rays through ``pixels`` meet the plane y = height_m."""
    norm = undistort_to_normalized(pixels, K, dist)
    rotation, t = world_to_camera[:3, :3], world_to_camera[:3, 3]
    centre = -rotation.T @ t
    rays = np.concatenate([norm, np.ones((len(norm), 1))], axis=1) @ rotation
    return centre + ((height_m - centre[1]) / rays[:, 1])[:, None] * rays


if __name__ == "__main__":
    sys.exit(main())
