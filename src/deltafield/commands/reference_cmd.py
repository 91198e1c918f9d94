"""``deltafield reference SCENE --spp N [--max-depth D] [--seed S] [--background-from-mu] --out DIR``

Path-traces (Mitsuba 3) the real scene alone (mu) and with the synthetic objects
(rho) with common random numbers, and forms the differential composite exactly as
the real-time renderer does (see docs/reference.md). Writes, all or nothing, into DIR:

* ``composite.exr`` (linear float RGB) and ``composite.png`` (sRGB 8-bit):
  ``background + (rho - mu)`` on non-object pixels, ``rho`` on object pixels;
* ``delta.exr``: composite minus background;
* ``mask.png``: 255 on pixels of the synthetic objects, else 0;
* ``mu.exr``, ``rho.exr``: the path-traced images.

SCENE is a validation ``scene.json`` (gt-scene/1; its background is the ``mu`` of the
``gt.npz`` beside it) or a TOML scene (its background is its photo; with
``render_real_scene = true``, the path-traced mu).
``--background-from-mu`` takes the path-traced mu itself as the background, so the
composite is the path-traced answer the real-time renderer should approach.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..imageio import write_files_atomically
from ..reference.mitsuba_scene import DEFAULT_MAX_DEPTH


HELP = "path-traced reference of a scene (Mitsuba 3)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scene", metavar="SCENE", help="scene.json (gt-scene/1) or a TOML scene file")
    parser.add_argument("--spp", metavar="N", type=int, required=True, help="samples per pixel (> 0)")
    parser.add_argument(
        "--max-depth", metavar="D", type=int, default=DEFAULT_MAX_DEPTH,
        help=f"Mitsuba path depth: 2 = direct light only, 3 = direct + one diffuse bounce "
             f"(default {DEFAULT_MAX_DEPTH}, as the validation scenes), -1 = full global illumination",
    )
    parser.add_argument(
        "--seed", metavar="S", type=int, default=0, help="sampler seed, shared by mu and rho (default 0)"
    )
    parser.add_argument(
        "--background-from-mu", action="store_true",
        help="use the path-traced mu as the background instead of the scene's photo / gt.npz mu",
    )
    parser.add_argument("--out", metavar="DIR", required=True, help="output folder")


def load_any_scene(path: str | Path, want_photo: bool):
    """(Scene, photo_missing) from a gt-scene JSON or a TOML scene file.

    ``photo_missing`` is True when a background was wanted but the scene has none (a
    scene.json without gt.npz beside it, a TOML scene whose photo is a render of its real
    scene): the caller then uses the path-traced mu.
    """
    from ..scene.loader import load_scene

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: scene file not found")
    suffix = path.suffix.lower()
    if suffix == ".json":
        photo_missing = want_photo and not (path.parent / "gt.npz").is_file()
        if photo_missing:
            print(
                f"deltafield: notice: no gt.npz beside {path}; the background is the path-traced mu",
                file=sys.stderr,
            )
        scene = load_scene(path, background="mu" if want_photo and not photo_missing else None)
        return scene, photo_missing
    if suffix == ".toml":
        scene = load_scene(path)
        # ``[background] render_real_scene = true``: the photo is a render of the real scene
        # alone, which for the reference is its own path-traced mu.
        return scene, want_photo and bool(getattr(scene, "render_background", False))
    raise InputError(f"{path}: unknown scene format {suffix or '(no suffix)'} (expected .json or .toml)")


def run(args: argparse.Namespace) -> int:
    from ..reference.render import reference_files, render_reference

    if args.spp is None or args.spp <= 0:
        raise InputError(f"--spp must be a positive number of samples per pixel, got {args.spp}")
    if args.max_depth == 0 or args.max_depth < -1:
        raise InputError(f"--max-depth must be -1 (unlimited) or >= 1, got {args.max_depth}")
    scene, photo_missing = load_any_scene(args.scene, want_photo=not args.background_from_mu)
    use_mu = args.background_from_mu or photo_missing
    cam = scene.camera
    if not use_mu and np.shape(scene.background_rgb) != (cam.height, cam.width, 3):
        # Checked before rendering: a mismatch would otherwise surface only minutes later.
        raise InputError(
            f"{args.scene}: background is {np.shape(scene.background_rgb)}, "
            f"the camera needs ({cam.height}, {cam.width}, 3)"
        )

    result = render_reference(scene, spp=args.spp, max_depth=args.max_depth, seed=args.seed)
    background = result.mu if use_mu else scene.background_rgb
    write_files_atomically(args.out, reference_files(background, result))
    seconds = sum(result.seconds.values())
    print(
        f"{args.scene}: {result.variant}, {result.spp} spp, max depth {result.max_depth}, "
        f"{int(result.object_mask.sum())} object pixels, {seconds:.1f} s; wrote {args.out}/composite.exr, "
        "composite.png, delta.exr, mask.png, mu.exr, rho.exr"
    )
    return 0
