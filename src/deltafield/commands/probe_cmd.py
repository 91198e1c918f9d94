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

import numpy as np

from ..capture import notes
from ..capture.fisheye import PROBE_MODELS
from ..capture.probe import DEFAULT_LIGHTS, LUMINANCE_RGB, MAX_LIGHTS, ProbeLights, draw_regions, sample_probe_file
from ..imageio import encode_png, write_files_atomically

FORMAT = "deltafield-probe-lights/1"


HELP = "fisheye or lat-long HDR probe -> directional lights"

DESCRIPTION = """\
Cut an HDR light probe (a fisheye photo or a lat-long panorama) into K directional
lights of about equal power (median cut), for a scene's [[lights]].

World frame: the scene's (with a marker, the marker's: metres, right-handed, +y up out
of the marker, see deltafield track --help). A fisheye probe looks straight up by
default (image right = world +x, image down = world -z; --camera-to-world turns it); a
lat-long panorama's left edge looks along -z, its centre column along +z, a quarter of
its width along +x, its top row straight up.
Light direction: each light's `direction` is the way its light travels, from the probe
region into the scene (a sun at 30 degrees elevation in the +x sky: about
(-0.87, -0.5, 0)); `elevation_deg` and `azimuth_deg_from_+z_toward_+x` say where it
comes from. Lights are listed by mean radiance, highest first: light 0 is the dominant
source (a sun, a lamp); its share of the probe's power is `energy_share`.
"""

EPILOG = """\
examples:
  deltafield probe sky.hdr --model latlong --lights 16 --out out/probe
  deltafield probe fisheye.exr --model equisolid --center 511.5 511.5 --radius 500 --out out/probe

lights.json holds the lights (type, direction, irradiance in W/m^2 as a scene's
directional lights), the mapping used and the probe's total; probe_regions.png shows
the regions. A 2:1 image needs --model latlong. See docs/probe.md.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = DESCRIPTION
    parser.epilog = EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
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
    with notes.collected() as caught:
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
    messages = notes.print_collected(caught)

    record = lights_record(result, args.lights)
    record["probe"] = str(args.probe)
    if args.calibration is not None:
        record["calibration"] = str(args.calibration)
    record["warnings"] = messages
    write_files_atomically(
        args.out,
        {
            "lights.json": (json.dumps(record, indent=2) + "\n").encode("utf-8"),
            "probe_regions.png": encode_png(picture),
        },
    )
    total = result.total_w_m2
    print(
        f"{args.probe}: {len(result.direction_world)} lights, total {total[0]:.4g} {total[1]:.4g} {total[2]:.4g} W/m^2 "
        f"over {result.solid_angle_total_sr:.4f} sr; wrote {args.out}/lights.json, probe_regions.png"
    )
    return 0


def lights_record(result: ProbeLights, lights_requested: int) -> dict:
    """The JSON of lights.json (less the file names)."""
    entries = []
    for direction, irradiance, omega, count, radiance, share in zip(
            result.direction_world, result.irradiance_w_m2, result.solid_angle_sr, result.pixel_count,
            result.mean_radiance_w_m2_sr, result.energy_share):
        towards = -direction
        entries.append(
            {
                "type": "directional",
                "direction": [float(x) for x in direction],
                "irradiance": [float(x) for x in irradiance],
                # Informative, as in SCHEMA.md: where the light comes from.
                "elevation_deg": math.degrees(math.asin(max(-1.0, min(1.0, float(towards[1]))))),
                "azimuth_deg_from_+z_toward_+x": math.degrees(math.atan2(float(towards[0]), float(towards[2]))) % 360.0,
                "solid_angle_sr": float(omega),
                "pixels": int(count),
                "mean_radiance_w_m2_sr": float(radiance),
                "energy_share": float(share),
            }
        )
    return {
        "format": FORMAT,
        "mapping": result.mapping.describe(),
        "min_elevation_deg": result.min_elevation_deg,
        "lights_requested": int(lights_requested),
        "lights_made": len(result.direction_world),
        "method": "median cut (Debevec 2005) on luminance x solid angle; the largest-energy region is split next",
        "order": "by mean_radiance_w_m2_sr (luminance), highest first: light 0 is the dominant source",
        "luminance_rgb_weights": LUMINANCE_RGB.tolist(),
        "total_w_m2": [float(x) for x in result.total_w_m2],
        "total_note": "sum over used pixels of L_rgb dOmega; equals the sum of the lights' irradiance",
        "solid_angle_sr": result.solid_angle_total_sr,
        "irradiance_up_w_m2": [float(x) for x in result.irradiance_on_plane((0.0, 1.0, 0.0))],
        "lights": entries,
    }
