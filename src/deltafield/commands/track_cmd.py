"""``deltafield track IMAGE --camera CALIB --marker SPEC --size METRES --out DIR``

Finds the marker in the photo, recovers the camera pose in the marker's world
frame (see :mod:`deltafield.capture.marker` and docs/marker.md) and writes,
all or nothing, into DIR:

* ``pose.json``: world_to_camera (4x4, OpenCV camera axes, what cv2.solvePnP
  returns), camera position and height, reprojection error in pixels, the
  errors of both IPPE solutions, the detected corners;
* ``overlay.png``: the photo with the reprojected marker outline and the world
  axes (x red, y green, z blue).
"""

from __future__ import annotations

import argparse
import json
import re

import numpy as np

from ..capture.marker import draw_overlay, pose_from_marker, read_photo
from ..imageio import encode_png, write_files_atomically


HELP = "camera pose from a marker in a photo"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("image", metavar="IMAGE", help="photo showing the marker (8-bit PNG/JPEG)")
    parser.add_argument(
        "--camera", metavar="CALIB", required=True,
        help="OpenCV FileStorage calibration (camera_matrix/distortion_coefficients or intrinsic/distortion)",
    )
    parser.add_argument(
        "--marker", metavar="SPEC", required=True,
        help="ArUco marker as DICT_NAME:ID (e.g. DICT_4X4_50:7), or the image of a custom black-bordered pattern",
    )
    parser.add_argument(
        "--size", metavar="METRES", type=float, required=True,
        help="side length of the marker's black square, in metres",
    )
    parser.add_argument("--out", metavar="DIR", required=True, help="folder for pose.json and overlay.png")


def run(args: argparse.Namespace) -> int:
    # Decode the photo once: the same pixels are tracked and drawn on.
    bgr, image_name = read_photo(args.image)
    result = pose_from_marker(bgr, args.camera, args.marker, args.size, image_name=image_name)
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
    print(
        f"{result.marker_description}: reprojection error {result.reprojection_error_px:.2f} px, "
        f"camera {result.camera_height_m:.3f} m above the marker; wrote {args.out}/pose.json, overlay.png"
    )
    return 0


def _pose_json_text(record: dict) -> str:
    """Indented JSON with each innermost list of numbers (a matrix row, a point) on one line."""
    text = json.dumps(record, indent=2)
    def one_line(match: re.Match) -> str:
        return "[" + ", ".join(number.strip() for number in match.group(1).split(",")) + "]"

    return re.sub(r"\[\s+([-+0-9.eE,\s]+?)\s+\]", one_line, text) + "\n"
