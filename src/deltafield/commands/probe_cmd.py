"""``deltafield probe PROBE [--model M] [--lights K] [...] --out DIR``

Importance-samples a light probe (fisheye photo or latlong panorama, HDR) into K
directional lights with median cut (see :mod:`deltafield.capture.probe` and
docs/probe.md) and writes, all or nothing, into DIR:

* ``lights.json``: the lights (``type``, ``direction`` = the unit vector the light
  travels along, ``irradiance`` = W/m^2 per RGB channel, as SCHEMA.md's directional
  lights, plus informative solid angle, pixel count, elevation and azimuth), the
  model and parameters used, the probe's total (sum of L dOmega, which the lights'
  irradiances add up to) and any warnings;
* ``probe_regions.png``: the probe tonemapped with the region borders and a dot where
  each light comes from (ignored pixels dimmed).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings

import numpy as np

from ..capture.fisheye import PROBE_MODELS
from ..capture.probe import DEFAULT_LIGHTS, LUMINANCE_RGB, MAX_LIGHTS, ProbeLights, draw_regions, sample_probe_file
from ..imageio import encode_png, write_files_atomically

FORMAT = "deltafield-probe-lights/1"


HELP = "fisheye or lat-long HDR probe -> directional lights"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("probe", metavar="PROBE", help="probe image: Radiance .hdr or OpenEXR (8-bit images are accepted with a warning)")
    parser.add_argument(
        "--model", default="equidistant", metavar="MODEL",
        help=f"projection of the probe image: {', '.join(PROBE_MODELS)} (default equidistant)",
    )
    parser.add_argument(
        "--lights", type=int, default=DEFAULT_LIGHTS, metavar="K",
        help=f"number of lights, 1..{MAX_LIGHTS} (default {DEFAULT_LIGHTS})",
    )
    parser.add_argument("--center", type=float, nargs=2, metavar=("X", "Y"), help="image circle centre in pixels (default: image centre)")
    parser.add_argument("--radius", type=float, metavar="R", help="image circle radius at 90 degrees from the axis, pixels (default: half the shorter side)")
    parser.add_argument(
        "--rotate-deg", type=float, default=0.0, metavar="D",
        help="turn the probe about world +y by D degrees (right-handed: positive turns +z towards +x)",
    )
    parser.add_argument("--mirror", action="store_true", help="read the image flipped left-right")
    parser.add_argument(
        "--camera-to-world", type=float, nargs=9, metavar="R",
        help="fisheye orientation, 3x3 rotation row by row; its columns are image x, image y (down) and the "
             "optical axis in the world (default looking straight up: 1 0 0 0 0 1 0 -1 0)",
    )
    parser.add_argument(
        "--min-elevation-deg", type=float, metavar="DEG",
        help="ignore pixels seeing below this elevation (default 0 for fisheye models, -90 = keep all for latlong)",
    )
    parser.add_argument("--calibration", metavar="FILE", help="OpenCV FileStorage file with K and D (cv2.fisheye) for --model opencv")
    parser.add_argument("--out", metavar="DIR", required=True, help="folder for lights.json and probe_regions.png")


def run(args: argparse.Namespace) -> int:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result, image = sample_probe_file(
            args.probe,
            model=args.model,
            lights=args.lights,
            center=None if args.center is None else tuple(args.center),
            radius=args.radius,
            camera_to_world=None if args.camera_to_world is None else np.reshape(args.camera_to_world, (3, 3)),
            rotate_deg=args.rotate_deg,
            mirror=args.mirror,
            min_elevation_deg=args.min_elevation_deg,
            calibration=args.calibration,
        )
        picture = draw_regions(image, result)
    notes = [str(w.message) for w in caught]
    for note in notes:
        print(f"deltafield: warning: {note}", file=sys.stderr)

    record = lights_record(result, args.lights)
    record["probe"] = str(args.probe)
    if args.calibration is not None:
        record["calibration"] = str(args.calibration)
    record["warnings"] = notes
    write_files_atomically(
        args.out,
        {
            "lights.json": (json.dumps(record, indent=2) + "\n").encode("utf-8"),
            "probe_regions.png": encode_png(picture),
        },
    )
    total = result.total_w_m2
    print(
        f"{args.probe}: {len(result.lights)} lights, total {total[0]:.4g} {total[1]:.4g} {total[2]:.4g} W/m^2 "
        f"over {result.solid_angle_total_sr:.4f} sr; wrote {args.out}/lights.json, probe_regions.png"
    )
    return 0


def lights_record(result: ProbeLights, lights_requested: int) -> dict:
    """The JSON of lights.json (less the file names)."""
    entries = []
    for light, omega, count in zip(result.lights, result.solid_angle_sr, result.pixel_count):
        towards = -light.direction_world
        entries.append(
            {
                "type": "directional",
                "direction": [float(x) for x in light.direction_world],
                "irradiance": [float(x) for x in light.irradiance_w_m2],
                # Informative, as in SCHEMA.md: where the light comes from.
                "elevation_deg": math.degrees(math.asin(max(-1.0, min(1.0, float(towards[1]))))),
                "azimuth_deg_from_+z_toward_+x": math.degrees(math.atan2(float(towards[0]), float(towards[2]))) % 360.0,
                "solid_angle_sr": float(omega),
                "pixels": int(count),
            }
        )
    return {
        "format": FORMAT,
        "mapping": result.mapping.describe(),
        "min_elevation_deg": result.min_elevation_deg,
        "lights_requested": int(lights_requested),
        "lights_made": len(result.lights),
        "method": "median cut (Debevec 2005) on luminance x solid angle; the largest-energy region is split next",
        "luminance_rgb_weights": LUMINANCE_RGB.tolist(),
        "total_w_m2": [float(x) for x in result.total_w_m2],
        "total_note": "sum over used pixels of L_rgb dOmega; equals the sum of the lights' irradiance",
        "solid_angle_sr": result.solid_angle_total_sr,
        "irradiance_up_w_m2": [float(x) for x in result.irradiance_on_plane((0.0, 1.0, 0.0))],
        "lights": entries,
    }
