"""``deltafield reference SCENE --spp N [--max-depth D] [--seed S] [--background-from-mu] --out DIR``

Path-traces (Mitsuba 3) the real scene alone (mu) and with the synthetic objects (rho)
with common random numbers, forms the differential composite exactly as the real-time
renderer does and writes, all or nothing, into DIR: ``composite.exr``, ``composite.png``,
``delta.exr``, ``mask.png``, ``mu.exr`` and ``rho.exr``. SCENE is a validation
``scene.json`` (background: the ``mu`` of its ``gt.npz``) or a TOML scene (its photo, or
the path-traced mu with ``render_real_scene = true``); ``--background-from-mu`` takes the
path-traced mu as the background. ``--tile PIXELS`` renders tiles, each with a seed of its
own (``reference.tiles.tile_seed``); ``--ray [ADDRESS]`` renders them as Ray tasks (64 px
unless ``--tile`` says otherwise): the same files as ``--tile`` in one process. Tiled, the
finished tiles are kept in ``DIR/.reference-tiles`` and ``--resume`` renders only the
others. Without either the image is rendered whole, as the evaluation's cached references
are. The files and options in full: docs/reference.md, docs/cluster.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..cluster import JobProgress, Task, flatten, run_tasks
from ..errors import InputError
from ..imageio import write_files_atomically
from ..reference.mitsuba_scene import DEFAULT_MAX_DEPTH
from .cluster_args import add_ray_arguments, check_ray_arguments, connect_args
from .common import check_max_depth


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
    parser.add_argument(
        "--tile", metavar="PIXELS", type=int,
        help=f"render in tiles of PIXELS x PIXELS, each with its own seed (default with --ray: "
             f"{DEFAULT_TILE_PX}; without either option the whole image at once: other random numbers)",
    )
    add_ray_arguments(parser, "tiles", 1)
    parser.add_argument("--resume", action="store_true",
                        help="with --tile or --ray: keep the tiles an interrupted run of the same render left in "
                             "DIR/.reference-tiles and render only the others")


DEFAULT_TILE_PX = 64  # with --ray: tasks of a few seconds at a few hundred spp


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


def _file_sha1(path) -> str:
    import hashlib

    return hashlib.sha1(Path(path).read_bytes()).hexdigest()


def run(args: argparse.Namespace) -> int:
    from ..progress import Progress
    from ..reference.render import image_tiles, iter_tiles, reference_files, render_reference, render_tiles
    from ..reference.tile_store import TileStore

    if args.spp is None or args.spp <= 0:
        raise InputError(f"--spp must be a positive number of samples per pixel, got {args.spp}")
    check_max_depth(args.max_depth, "--max-depth")
    if args.tile is not None and args.tile < 1:
        raise InputError(f"--tile: must be a positive number of pixels, got {args.tile}")
    resume, args.resume = args.resume, False  # --resume is this command's own (tiles), not the cluster's
    use_ray = check_ray_arguments(args)
    tile_px = args.tile if args.tile is not None else (DEFAULT_TILE_PX if use_ray else None)
    if resume and tile_px is None:
        raise InputError("--resume: only with --tile or --ray (a whole-image render keeps no tiles)")
    scene, photo_missing = load_any_scene(args.scene, want_photo=not args.background_from_mu)
    use_mu = args.background_from_mu or photo_missing
    cam = scene.camera
    if not use_mu and np.shape(scene.background_rgb) != (cam.height, cam.width, 3):
        # Checked before rendering: a mismatch would otherwise surface only minutes later.
        raise InputError(
            f"{args.scene}: background is {np.shape(scene.background_rgb)}, "
            f"the camera needs ({cam.height}, {cam.width}, 3)"
        )

    if tile_px is None:
        result = render_reference(scene, spp=args.spp, max_depth=args.max_depth, seed=args.seed)
        tiles = None
    else:
        tiles = image_tiles(cam.width, cam.height, tile_px)
        store = TileStore(args.out, {"scene": str(Path(args.scene).resolve()), "scene_sha1": _file_sha1(args.scene),
                                     "size": [cam.width, cam.height], "spp": args.spp, "max_depth": args.max_depth,
                                     "seed": args.seed, "tile_px": tile_px})
        parts = store.start(resume)
        todo = [tile for tile in tiles if tile.index not in parts]
        kept = len(parts)
        try:
            if use_ray:
                with connect_args(args) as ray, JobProgress(len(tiles), "tiles", label="reference") as progress:
                    progress.advance(kept)
                    tasks = [Task(f"tiles {group[0].index}..{group[-1].index}",
                                  (group, args.spp, args.max_depth, args.seed), len(group))
                             for group in (todo[i:i + args.ray_chunk] for i in range(0, len(todo), args.ray_chunk))]
                    for part in flatten(run_tasks(ray, render_tiles, tasks, (scene,), progress), progress):
                        store.save(part)
                        parts[part.tile.index] = part
            else:
                with Progress(len(tiles), "tiles", label="reference") as progress:
                    progress.advance(kept)
                    for part in iter_tiles(scene, todo, args.spp, args.max_depth, args.seed):
                        store.save(part)
                        parts[part.tile.index] = part
                        progress.advance(1)
        except (KeyboardInterrupt, InputError) as exc:
            if len(parts) == 0:
                store.remove()  # nothing to go on from: the folder as it was
                raise
            where = (f"{len(parts)} of {len(tiles)} tiles kept in {store.folder}; the same command with --resume "
                     "renders the rest")
            if isinstance(exc, InputError):
                raise InputError(f"{exc}; {where}") from None
            print(f"deltafield: interrupted; {where}", file=sys.stderr)
            return 130
        result = render_reference(scene, args.spp, args.max_depth, args.seed, tile_px,
                                  tile_renders=[parts[tile.index] for tile in tiles])
    background = result.mu if use_mu else scene.background_rgb
    write_files_atomically(args.out, reference_files(background, result, scene.settings.exposure))
    if tiles is not None:
        store.remove()
    seconds = sum(result.seconds.values())
    tiled = "" if tiles is None else f" in {len(tiles)} tiles of {tile_px} px"
    print(
        f"{args.scene}: {result.variant}, {result.spp} spp, max depth {result.max_depth}{tiled}, "
        f"{int(result.object_mask.sum())} object pixels, {seconds:.1f} s; wrote {args.out}/composite.exr, "
        "composite.png, delta.exr, mask.png, mu.exr, rho.exr"
    )
    return 0

