"""``deltafield bench [SCENE] [--frames N] [overrides]``: JSON of per-stage GPU
milliseconds, medians over N >= 20 frames after warm-up (default: the demo
scene at 640x480)."""

from __future__ import annotations

import argparse
import json

from .. import api
from ..errors import InputError
from ..scene.demo import demo_scene
from ..scene.loader import load_scene
from .common import add_setting_overrides, setting_overrides

HELP = "per-stage GPU timings, median over frames"

# A median over this many frames is as steady as it gets; more is a typo that would run for hours.
MAX_FRAMES = 10_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scene", nargs="?", help="scene file (default: the demo scene at 640x480)")
    parser.add_argument("--frames", type=int, default=30, help=f"frames timed, 20 to {MAX_FRAMES} (default 30)")
    add_setting_overrides(parser)


def run(args: argparse.Namespace) -> int:
    if args.frames > MAX_FRAMES:
        raise InputError(f"--frames: at most {MAX_FRAMES} frames, got {args.frames}")
    scene = load_scene(args.scene) if args.scene else demo_scene()
    scene = api.apply_overrides(scene, setting_overrides(args))
    print(json.dumps(api.benchmark(scene, frames=args.frames), indent=2))
    return 0
