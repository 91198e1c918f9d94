"""``deltafield demo [--out DIR] [overrides]``: the built-in scene
(``deltafield.scene.demo``), rendered as ``render`` does."""

from __future__ import annotations

import argparse

from .. import api
from ..imageio import write_files_atomically
from ..scene.demo import demo_scene
from .common import add_setting_overrides, setting_overrides

HELP = "render the built-in scene"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    add_setting_overrides(parser)


def run(args: argparse.Namespace) -> int:
    scene = api.apply_overrides(demo_scene(), setting_overrides(args))
    write_files_atomically(args.out, api.render_files(scene))
    print(f"wrote {args.out}")
    return 0
