"""``deltafield track IMAGE --camera CALIB --marker SPEC --size LENGTH --out DIR``

Finds the marker in the photo, recovers the camera pose in the marker's world
frame (see :mod:`deltafield.capture.marker` and docs/marker.md) and writes,
all or nothing, into DIR:

* ``pose.json``: world_to_camera (4x4, OpenCV camera axes, what cv2.solvePnP
  returns), camera position and height, reprojection error in pixels, the
  errors of both IPPE solutions, the pose's uncertainty, the detected corners,
  any notes;
* ``overlay.png``: the photo with the reprojected marker outline and the world
  axes (x red, y green, z blue).
"""

from __future__ import annotations

import argparse
import json
import re

import numpy as np

from ..capture import notes
from ..capture.calibration import read_camera_calibration
from ..capture.marker import draw_overlay, pose_from_marker, read_photo
from ..capture.marker.pose import check_camera_distance, parse_length_m
from ..errors import InputError
from ..imageio import encode_png, write_files_atomically


HELP = "camera pose from a marker in a photo"

DESCRIPTION = """\
Find a square marker (ArUco, or a custom black-bordered pattern) in a photo and
recover the camera's pose in the marker's frame, which becomes the scene's world frame.

World frame (metres, right-handed): origin at the centre of the marker's black square;
+x to the right along the pattern's top edge (as in its image file); +y up, out of the
printed side; +z down the pattern. The marker lies in y = 0, so meshes modelled +y up
stand on it. A directional light's `direction` in a scene is the way its light travels
in this frame: the sun straight overhead is (0, -1, 0); one 30 degrees up in the +x sky,
travelling towards -x, is about (-0.87, -0.5, 0).
"""

EPILOG = """\
example:
  deltafield track desk.png --camera webcam.xml --marker DICT_4X4_50:7 --size 10cm --out out/track

pose.json holds world_to_camera (OpenCV camera axes: x right, y down, z forward), the
camera position, the reprojection error, the pose's uncertainty (and whether the
marker's tilt is ambiguous) and any notes; overlay.png shows the reprojected outline.
See docs/marker.md.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = DESCRIPTION
    parser.epilog = EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("image", metavar="IMAGE", help="photo showing the marker (8-bit PNG/JPEG)")
    parser.add_argument(
        "--camera", metavar="CALIB", required=True,
        help="OpenCV FileStorage calibration (camera_matrix/distortion_coefficients or intrinsic/distortion; "
             "image_width/image_height, where recorded, are checked against the photo)",
    )
    parser.add_argument(
        "--marker", metavar="SPEC", required=True,
        help="ArUco marker as DICT_NAME:ID (e.g. DICT_4X4_50:7), or the image of a custom black-bordered pattern",
    )
    parser.add_argument(
        "--size", metavar="LENGTH", required=True,
        help="side length of the marker's black square: 0.1 (a bare number is metres), 0.1m, 10cm or 100mm",
    )
    parser.add_argument(
        "--calibration-size", metavar="WxH",
        help="the image size the calibration was made at, where CALIB does not record it (e.g. 640x480): "
             "a photo of another size of the same aspect gets scaled intrinsics",
    )
    parser.add_argument(
        "--undistorted", action="store_true",
        help="the photo is already undistorted: use CALIB's camera matrix and ignore its distortion coefficients",
    )
    parser.add_argument("--out", metavar="DIR", required=True, help="folder for pose.json and overlay.png")


def run(args: argparse.Namespace) -> int:
    size_m, unit_given = parse_length_m(args.size)
    # Decode the photo once: the same pixels are tracked and drawn on.
    bgr, image_name = read_photo(args.image)
    calibration = read_camera_calibration(args.camera)
    calibrated_size = calibration.image_size
    if args.calibration_size is not None:
        given = _parse_image_size(args.calibration_size)
        if calibrated_size is not None and calibrated_size != given:
            raise InputError(
                f"--calibration-size: {given[0]}x{given[1]}, but {args.camera} records "
                f"{calibrated_size[0]}x{calibrated_size[1]}"
            )
        calibrated_size = given
    with notes.collected() as caught:
        distortion = np.zeros_like(calibration.distortion) if args.undistorted else calibration.distortion
        result = pose_from_marker(bgr, (calibration.K, distortion), args.marker, size_m,
                                  image_name=image_name, calibration_image_size=calibrated_size,
                                  calibration_name=str(args.camera))
    # Refused before any note is printed: a refusal is the one line.
    if not unit_given:
        check_camera_distance(result, args.size)
    notes.print_collected(caught)
    record = result.to_json()
    record["calibration"] = str(args.camera)
    overlay = draw_overlay(np.ascontiguousarray(bgr[:, :, ::-1]), result)
    write_files_atomically(
        args.out,
        {
            "pose.json": _pose_json_text(record).encode("utf-8"),
            "overlay.png": encode_png(overlay),
        },
    )
    u = result.uncertainty
    print(
        f"{result.marker_description}: reprojection error {result.reprojection_error_px:.2f} px, "
        f"camera {result.camera_height_m:.3f} m above the marker "
        f"(+-{1000 * u.camera_position_sigma_total_m:.0f} mm, +-{u.rotation_sigma_deg:.1f} deg"
        f"{'; tilt ambiguous' if u.ambiguous else ''}); wrote {args.out}/pose.json, overlay.png"
    )
    return 0


def _parse_image_size(text: str) -> tuple[int, int]:
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if match is None or min(int(match.group(1)), int(match.group(2))) < 1:
        raise InputError(f"--calibration-size: {text!r} is not WIDTHxHEIGHT in pixels (e.g. 640x480)")
    return int(match.group(1)), int(match.group(2))


def _pose_json_text(record: dict) -> str:
    """Indented JSON with each innermost list of numbers (a matrix row, a point) on one line."""
    text = json.dumps(record, indent=2)
    def one_line(match: re.Match) -> str:
        return "[" + ", ".join(number.strip() for number in match.group(1).split(",")) + "]"

    return re.sub(r"\[\s+([-+0-9.eE,\s]+?)\s+\]", one_line, text) + "\n"
