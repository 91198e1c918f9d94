"""How accurate is the marker pose? Synthetic photos at known poses, by distance and tilt.

Renders the desk's 12 x 12-cell pattern (10 cm) with deltafield.capture.marker.simulate
(640 x 480, the desk webcam's intrinsics, 2 x 2 supersampling, 0.6 px blur, noise of 2
grey levels) from cameras at each distance from the marker centre and each tilt (the angle
between the line of sight and the marker's normal: 0 = straight above), at several
azimuths and rolls, tracks it, and prints a Markdown table of the camera-centre and
rotation errors, the uncertainty the tracker reports (pose.json's ``uncertainty``) and how
often it calls the tilt ambiguous. docs/marker.md shows its output.

    python scripts/marker_accuracy.py [--trials 6] [--lens pinhole|desk] [--marker PATH]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from deltafield.capture.marker import pose_from_marker
from deltafield.capture.marker.pose import rotation_angle_deg
from deltafield.capture.marker.simulate import look_at, render_marker_photo
from deltafield.errors import InputError

DESK = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "desk"
DESK_K = np.array([[657.46697944293521, 0.0, 319.5], [0.0, 657.46697944293521, 239.5], [0.0, 0.0, 1.0]])
DESK_DIST = np.array([-0.41802327176423804, 0.50715244063187526, 0.0, 0.0, -0.57843597214487474])
DISTANCES_M = (0.3, 0.45, 0.7, 1.0, 1.5)
TILTS_DEG = (0.0, 15.0, 30.0, 45.0, 60.0)
SIZE_M = 0.1


def trial(marker_img, marker_path, distance_m, tilt_deg, index, K, dist):
    """(camera centre error m, rotation error deg, reported result) of one synthetic photo, or why it was not found."""
    rng = np.random.default_rng(1000 * index + int(10 * distance_m) + int(tilt_deg))
    azimuth = math.radians(360.0 * index / 7.0 + 11.0)
    tilt = math.radians(tilt_deg)
    centre = distance_m * np.array([math.sin(tilt) * math.sin(azimuth), math.cos(tilt), math.sin(tilt) * math.cos(azimuth)])
    target = np.array([rng.uniform(-0.3, 0.3), 0.0, rng.uniform(-0.3, 0.3)]) * SIZE_M  # not always centred
    truth = look_at(centre, target, roll_deg=float(rng.uniform(-180.0, 180.0)))
    photo = render_marker_photo(marker_img, SIZE_M, truth, K, dist, seed=index)
    try:
        result = pose_from_marker(photo, (K, dist), marker_path, SIZE_M, warn=False)
    except InputError as exc:
        return "too small to decode" if "too small to decode" in str(exc) else "not found"
    true_centre = -truth[:3, :3].T @ truth[:3, 3]
    centre_error = float(np.linalg.norm(result.camera_centre_world_m - true_centre))
    rotation_error = rotation_angle_deg(result.world_to_camera[:3, :3] @ truth[:3, :3].T)
    return centre_error, rotation_error, result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=6, help="photos per distance and tilt (default 6)")
    parser.add_argument("--lens", choices=("pinhole", "desk"), default="pinhole",
                        help="pinhole, or the desk webcam calibration's distortion (default pinhole)")
    parser.add_argument("--marker", type=Path, default=DESK / "marker.png", help="pattern image (default the desk's)")
    parser.add_argument("--distances", type=float, nargs="+", default=DISTANCES_M, metavar="M")
    parser.add_argument("--tilts", type=float, nargs="+", default=TILTS_DEG, metavar="DEG")
    args = parser.parse_args(argv)
    import cv2

    marker_img = cv2.imread(str(args.marker), cv2.IMREAD_GRAYSCALE)
    if marker_img is None:
        print(f"{args.marker}: not readable (needs ../shared/data beside the checkout, or --marker)", file=sys.stderr)
        return 2
    dist = DESK_DIST if args.lens == "desk" else np.zeros(5)
    started = time.perf_counter()
    print(f"{args.trials} photos per row; lens {args.lens}; {SIZE_M * 100:g} cm marker, 640x480, fx {DESK_K[0, 0]:.1f} px\n")
    print("| distance | tilt | marker side | camera centre error, median / max | rotation error, median / max "
          "| reported sigma (position / rotation), median | within 2 sigma | ambiguous |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for distance in args.distances:
        for tilt in args.tilts:
            rows = [trial(marker_img, args.marker, distance, tilt, i, DESK_K, dist) for i in range(args.trials)]
            found = [r for r in rows if not isinstance(r, str)]
            if not found:
                reasons = ", ".join(sorted(set(rows)))
                print(f"| {distance:g} m | {tilt:g} deg | | {reasons} (all {len(rows)}) | | | | |")
                continue
            centre_mm = np.array([1000 * r[0] for r in found])
            rot = np.array([r[1] for r in found])
            sigma_mm = np.array([1000 * r[2].uncertainty.camera_position_sigma_total_m for r in found])
            sigma_deg = np.array([r[2].uncertainty.rotation_sigma_deg for r in found])
            within = np.mean((centre_mm <= 2 * sigma_mm) & (rot <= 2 * sigma_deg))
            ambiguous = sum(r[2].uncertainty.ambiguous for r in found)
            corners = found[0][2].corners_px
            side_px = float(np.linalg.norm(corners - np.roll(corners, -1, axis=0), axis=1).mean())
            missing = "" if len(found) == len(rows) else f" ({len(rows) - len(found)} not found)"
            print(f"| {distance:g} m | {tilt:g} deg | {side_px:.0f} px | {np.median(centre_mm):.1f} / {centre_mm.max():.1f} mm"
                  f" | {np.median(rot):.2f} / {rot.max():.2f} deg | {np.median(sigma_mm):.1f} mm / {np.median(sigma_deg):.2f} deg"
                  f" | {100 * within:.0f} % | {ambiguous} of {len(found)}{missing} |")
    print(f"\n{time.perf_counter() - started:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
