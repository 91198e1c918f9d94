"""``deltafield sequence SCENE --orbit-light DEGREES --frames N --out DIR [--method M] [...]``

Renders N frames while every light orbits O (``deltafield.sequence``) and streams them into
DIR as they are made, so memory stays flat: ``frame_000.png`` ... (sRGB, each written whole
under a temporary name, then renamed) and, only when every frame is done, ``flicker.json``
(the flicker figure; with ``--reference-spp N`` against a path-traced orbit). SCENE is a
TOML scene or a validation ``scene.json`` (background: its gt.npz mu). Bad input is found
before anything is written. Interrupted or stopped by an error in frame k, the run leaves
frames 0..k-1, each complete, and no ``flicker.json`` (an earlier one is removed before the
first frame), and says so in one line; frames are deterministic, so running it again writes
the same images. ``--ray [ADDRESS]`` renders the frames on a Ray cluster, written here in
frame order (the same folder); ``--resume`` renders only the frames missing. The folder in
full: docs/design.md, "Library and commands"; ``--ray`` and ``--resume``: docs/cluster.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from contextlib import closing
from pathlib import Path

from .. import api
from ..errors import InputError
from ..imageio import encode_png, srgb8, write_files_atomically
from ..progress import Progress
from ..scene.loader import load_scene
from ..sequence import check_sequence_args, frame_name, render_sequence
from ..cluster import JobProgress, cluster_frames
from .cluster_args import add_ray_arguments, check_ray_arguments, complete_png, connect_args
from .common import add_setting_overrides, check_max_depth, setting_overrides

HELP = "frames with the light orbiting O, and their flicker"

EPILOG = ("Frames are written to DIR one by one as they are rendered; flicker.json last, when all are done. "
          "An interrupted run leaves the frames done so far (each complete) and no flicker.json; "
          "run it again to finish.")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EPILOG
    parser.add_argument("scene", metavar="SCENE", help="scene file (.toml, or a validation scene.json)")
    parser.add_argument("--orbit-light", metavar="DEGREES", type=float, required=True,
                        help="total angle the lights turn about the vertical axis through O")
    parser.add_argument("--frames", metavar="N", type=int, required=True, help="number of frames (>= 2)")
    parser.add_argument("--out", metavar="DIR", required=True,
                        help="output folder: frame_NNN.png streamed as rendered, flicker.json when all are done")
    parser.add_argument("--reference-spp", metavar="N", type=int,
                        help="also path-trace every frame with N samples per pixel and subtract its change")
    parser.add_argument("--reference-max-depth", metavar="D", type=int,
                        help="with --reference-spp: path length of the reference (default 3: direct light and "
                             "one bounce)")
    add_ray_arguments(parser, "frames", DEFAULT_CHUNK_FRAMES,
                      resume_help="with --ray: render only the frames not complete in DIR (then no flicker.json "
                                  "unless every frame was rendered in this run)")
    add_setting_overrides(parser)


DEFAULT_CHUNK_FRAMES = 4


class FrameWriter:
    """``on_frame`` of :func:`render_sequence`: each composite to its PNG, at once."""

    def __init__(self, out_dir: str, frames: int, progress: Progress, already: int = 0):
        self.out_dir = Path(out_dir)
        self.frames = frames
        self.progress = progress
        self.written = 0
        self.already = already  # frames complete in out_dir before (--resume)

    def __call__(self, frame) -> None:
        if self.written == 0:  # a flicker.json of an earlier run would describe other frames
            if (self.out_dir / "flicker.json").is_file():
                (self.out_dir / "flicker.json").unlink()
        png = frame.png if frame.png is not None else encode_png(srgb8(frame.composite))
        write_files_atomically(self.out_dir, {frame_name(frame.index, self.frames): png})
        self.written += 1
        self.progress.advance()

    def done_so_far(self) -> str:
        if self.already:
            return f"{self.already + self.written} of {self.frames} frames are complete in {self.out_dir}"
        if self.written == 0:
            return "no frame was written"
        last = frame_name(self.written - 1, self.frames)
        return f"{frame_name(0, self.frames)}..{last} ({self.written} of {self.frames}) are complete in {self.out_dir}"


def run(args: argparse.Namespace) -> int:
    scene = api.apply_overrides(load_scene(args.scene), setting_overrides(args))
    check_sequence_args(args.orbit_light, args.frames, args.reference_spp)
    if args.reference_spp is None and args.reference_max_depth is not None:
        raise InputError("--reference-max-depth: only with --reference-spp (the path-traced orbit it sets the "
                         "depth of)")
    if args.reference_max_depth is None:
        args.reference_max_depth = 3
    if args.reference_spp is not None:
        check_max_depth(args.reference_max_depth, "--reference-max-depth")
    if (Path(args.out) / "flicker.json").is_dir():
        raise InputError(f"{Path(args.out) / 'flicker.json'}: is a folder, not a file the output can replace")
    if not check_ray_arguments(args):
        return _render(args, scene, list(range(args.frames)), None)
    indices = list(range(args.frames))
    if args.resume:
        indices = [i for i in indices if not complete_png(Path(args.out) / frame_name(i, args.frames))]
        if not indices:
            print(f"{args.frames} frames: all complete in {args.out} already; nothing rendered")
            return 0
    with connect_args(args) as ray, JobProgress(len(indices), "frames", label="sequence") as progress:
        source = cluster_frames(ray, scene, args.orbit_light, args.frames, indices, args.ray_chunk,
                                args.reference_spp, args.reference_max_depth, progress=progress)
        return _render(args, scene, indices, source, progress)


def _render(args: argparse.Namespace, scene, indices: list[int], source, progress: Progress | None = None) -> int:
    """Frames ``indices`` (from ``source``, a cluster's, or rendered here) into
    DIR, then flicker.json when they are all the frames."""
    every_frame = len(indices) == args.frames
    with progress or Progress(len(indices), "frames", label="sequence") as progress:
        writer = FrameWriter(args.out, args.frames, progress, already=args.frames - len(indices))
        try:
            if every_frame:
                result = render_sequence(scene, args.orbit_light, args.frames, reference_spp=args.reference_spp,
                                         reference_max_depth=args.reference_max_depth, on_frame=writer,
                                         keep_frames=False, source=source)
            else:
                with closing(source):
                    for frame in source:
                        writer(frame)
        except KeyboardInterrupt:
            progress.close()
            print(f"deltafield: interrupted; {writer.done_so_far()}, no flicker.json", file=sys.stderr)
            return 130
        except InputError as exc:
            if writer.written == 0:
                raise
            raise InputError(f"{exc}; {writer.done_so_far()}, no flicker.json") from None
    if not every_frame:
        print(f"{args.frames} frames: rendered {len(indices)}, {writer.already} complete already; no "
              f"flicker.json (it needs every frame rendered in one run: run without --resume); wrote {args.out}")
        return 0
    record = result["record"]
    record["settings"] = scene.settings.flat()
    record["frame_files"] = [frame_name(0, args.frames), frame_name(args.frames - 1, args.frames)]
    write_files_atomically(args.out, {"flicker.json": (json.dumps(record, indent=2) + "\n").encode()})
    against = " against the reference" if record["against_reference"] else ""
    print(f"{args.frames} frames, flicker{against} {record['flicker']:.4f}; wrote {args.out}")
    return 0
