"""``deltafield sequence SCENE --orbit-light DEGREES --frames N --out DIR [--method M] [...]``

Renders N frames while every light orbits O (``deltafield.sequence``). Writes
into DIR, all or nothing:

* ``frame_000.png`` ... : the composites (sRGB);
* ``flicker.json``: the flicker figure, the per-step changes, the method,
  settings and the median per-stage milliseconds. With ``--reference-spp N``
  every frame is also path traced (Mitsuba 3, the same orbit,
  ``--reference-max-depth``, default 3) and ``flicker`` is the change beyond
  the reference's own; ``flicker_no_reference`` keeps the plain figure.

SCENE is a TOML scene or a validation ``scene.json`` (background: its gt.npz mu).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict

from .. import api
from ..imageio import encode_png, srgb8, write_files_atomically
from ..scene.loader import load_scene
from ..sequence import render_sequence
from .common import add_setting_overrides, setting_overrides

HELP = "frames with the light orbiting O, and their flicker"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scene", metavar="SCENE", help="scene file (.toml, or a validation scene.json)")
    parser.add_argument("--orbit-light", metavar="DEGREES", type=float, required=True,
                        help="total angle the lights turn about the vertical axis through O")
    parser.add_argument("--frames", metavar="N", type=int, required=True, help="number of frames (>= 2)")
    parser.add_argument("--out", metavar="DIR", required=True, help="output folder")
    parser.add_argument("--reference-spp", metavar="N", type=int,
                        help="also path-trace every frame with N samples per pixel and subtract its change")
    parser.add_argument("--reference-max-depth", metavar="D", type=int, default=3,
                        help="path length of the reference (default 3: direct light and one bounce)")
    add_setting_overrides(parser)


def run(args: argparse.Namespace) -> int:
    scene = api.apply_overrides(load_scene(args.scene), setting_overrides(args))
    result = render_sequence(scene, args.orbit_light, args.frames, reference_spp=args.reference_spp,
                             reference_max_depth=args.reference_max_depth)
    record = result["record"]
    record["settings"] = asdict(scene.settings)
    files = {f"frame_{i:03d}.png": encode_png(srgb8(c)) for i, c in enumerate(result["composites"])}
    files["flicker.json"] = (json.dumps(record, indent=2) + "\n").encode()
    write_files_atomically(args.out, files)
    against = " against the reference" if record["against_reference"] else ""
    print(f"{args.frames} frames, flicker{against} {record['flicker']:.4f}; wrote {args.out}")
    return 0
