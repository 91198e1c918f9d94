"""``deltafield render SCENE [--out DIR] [overrides]``: one frame of a scene
file (TOML, or a validation scene.json) as the files of the command-line
contract (README), written all or nothing."""

from __future__ import annotations

import argparse

from .. import api
from ..imageio import write_files_atomically
from ..scene.loader import load_scene
from .common import add_setting_overrides, setting_overrides

HELP = "render a scene file"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scene", help="scene file (.toml, or a validation scene.json)")
    parser.add_argument("--out", default="out/render", help="output folder (default out/render)")
    add_setting_overrides(parser)


def run(args: argparse.Namespace) -> int:
    scene = api.apply_overrides(load_scene(args.scene), setting_overrides(args))
    write_files_atomically(args.out, api.render_files(scene))
    print(f"wrote {args.out}")
    return 0
