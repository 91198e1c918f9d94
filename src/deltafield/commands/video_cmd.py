"""``deltafield video INPUT --scene SCENE --out DIR [--smoothing F] [--hold-frames N] [...]``

Composites the scene's O into every frame of a recorded clip (``deltafield.footage``):
INPUT is a video file (anything FFmpeg decodes, through PyAV) or a folder of images
(frames in the order of their names). Per frame the marker pose is tracked as
``camera.from_marker`` does, smoothed over time, held for a few frames when the marker is
lost, then O is dropped (one log line per run of lost frames). Writes into DIR
``frames/frame_00000.png`` ... (streamed, each whole), ``video.mp4`` (whole or absent) and,
last, ``poses.json``. Bad input is found by a first pass, before anything is written.
With ``--ray [ADDRESS]`` the tracking and smoothing stay here and Ray tasks render the
frames, written here in frame order: the same files; ``--resume`` renders only the frames
not complete in ``frames/``. In full: docs/footage.md (``--ray``: docs/cluster.md).
"""

from __future__ import annotations

import argparse
import sys
import time
from contextlib import ExitStack
from pathlib import Path

from .. import api, footage
from ..cluster import JobProgress, flatten, range_tasks, run_tasks
from ..errors import InputError
from ..progress import Progress
from ..scene.loader import load_scene
from .cluster_args import add_ray_arguments, check_ray_arguments, complete_png, connect_args
from .common import add_setting_overrides, setting_overrides

HELP = "O composited into every frame of a clip with the marker (video file or image folder)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = ("The clip is tracked first (bad input stops there, nothing written), then rendered: "
                     "frames/ streamed, video.mp4 and poses.json when all frames are done.")
    parser.add_argument("input", metavar="INPUT", help="video file, or folder of images (sorted by name)")
    parser.add_argument("--scene", metavar="SCENE", required=True,
                        help="scene file: its camera's intrinsics (the clip's resolution), real scene, lights and O")
    parser.add_argument("--out", metavar="DIR", required=True, help="output folder (frames/, video.mp4, poses.json)")
    parser.add_argument("--marker", metavar="SPEC",
                        help="marker to track (DICT_NAME:ID or a pattern image; default: the scene's "
                             "camera.from_marker)")
    parser.add_argument("--size", metavar="METRES", type=float,
                        help="side of the marker's black square in metres (default: the scene's from_marker size_m)")
    parser.add_argument("--smoothing", metavar="FRAMES", type=float, default=2.0,
                        help="pose smoothing: standard deviation, in frames, of the weights of a centred local "
                             "quadratic fit (0: none; default 2; at most 100)")
    parser.add_argument("--hold-frames", metavar="N", type=int, default=5,
                        help="frames the last pose is held when the marker is lost, before O is dropped (default 5)")
    parser.add_argument("--fps", metavar="RATE", type=float,
                        help="frame rate of the output video, 0.01 to 1000 (default: the video's own; 30 for an "
                             "image folder)")
    add_ray_arguments(parser, "frames", DEFAULT_CHUNK_FRAMES,
                      resume_help="with --ray: render only the frames not complete in DIR/frames (video.mp4 "
                                  "takes them from there)")
    add_setting_overrides(parser)


DEFAULT_CHUNK_FRAMES = 8


def _marker(args) -> tuple[str, float]:
    from_scene = footage.marker_of_scene_file(args.scene)
    marker = args.marker or (from_scene[0] if from_scene else None)
    size = args.size if args.size is not None else (from_scene[1] if from_scene else None)
    if marker is None or size is None:
        raise InputError(f"{args.scene}: camera has no from_marker: give the marker to track with --marker "
                         "and --size")
    return marker, size


def run(args: argparse.Namespace) -> int:
    scene = api.apply_overrides(load_scene(args.scene), setting_overrides(args))
    marker, size_m = _marker(args)
    footage.check_marker(marker, size_m)
    footage.check_policy(args.smoothing, args.hold_frames)
    use_ray = check_ray_arguments(args)
    out = Path(args.out)
    footage.check_output_folder(out)  # before tracking prints its progress: a bad --out is one line
    clip = footage.open_clip(args.input, args.fps)
    frames = footage.scan_clip(clip, (scene.camera.width, scene.camera.height))
    start = time.perf_counter()
    with Progress(frames, "frames", label="track") as progress:
        tracks = footage.track_clip(clip, scene.camera, marker, size_m, on_frame=progress.advance)
    tracking_s = time.perf_counter() - start
    plans = footage.plan_frames(tracks, args.smoothing, args.hold_frames)
    for line in footage.lost_run_lines(plans, tracks, args.hold_frames):
        print(line, file=sys.stderr)
    encoder, h264 = footage.choose_encoder()
    if not h264:
        print(f"video: no H.264 encoder in this PyAV ({', '.join(footage.H264_ENCODERS)}): "
              f"{footage.VIDEO_NAME} is MPEG-4 Part 2 ({encoder}) instead", file=sys.stderr)
    on_disk = frozenset()
    if args.resume:
        on_disk = frozenset(i for i in range(len(plans))
                            if complete_png(out / footage.FRAMES_DIR / footage.frame_file(i, len(plans))))
    written = 0
    with ExitStack() as stack:
        if use_ray:
            ray = stack.enter_context(connect_args(args))
            progress = stack.enter_context(JobProgress(len(plans) - len(on_disk), "frames", label="video"))
        else:
            progress = stack.enter_context(Progress(len(plans), "frames", label="video"))

        def frame_written(index: int) -> None:
            nonlocal written
            written = index + 1
            progress.advance()

        try:
            source = None
            if use_ray:
                cursor = footage.ClipCursor(clip, scene, plans)
                tasks = range_tasks([i for i in range(len(plans)) if i not in on_disk], args.ray_chunk)
                source = flatten(run_tasks(ray, footage.render_frames_task, tasks, (scene,), progress,
                                           prepare=lambda t: (plans[t.args[0]:t.args[1]], cursor.frames(*t.args))))
            record = footage.composite_clip(scene, clip, tracks, plans, out, encoder=encoder, on_frame=frame_written,
                                            source=source, on_disk=on_disk)
        except KeyboardInterrupt:
            progress.close()
            print(f"deltafield: interrupted; {_done_so_far(written, len(plans), out)}", file=sys.stderr)
            return 130
        except InputError as exc:
            if written == 0:
                raise
            raise InputError(f"{exc}; {_done_so_far(written, len(plans), out)}") from None
    record.update(footage.summary(tracks, plans, scene, marker, size_m, args.smoothing, args.hold_frames))
    record["settings"] = scene.settings.flat()
    record["timing"]["tracking_frames_per_s"] = round(frames / tracking_s, 4) if tracking_s > 0 else None
    footage.write_poses(out, record)
    raw, smoothed = record["jitter"]["tracked"]["px"], record["jitter"]["smoothed"]["px"]
    jitter = f"jitter {raw:.3f} -> {smoothed:.3f} px" if raw is not None else "jitter n/a (too few tracked frames)"
    counts = record["counts"]
    print(f"{len(plans)} frames ({counts['tracked']} tracked, {counts['held']} held, {counts['lost']} lost), "
          f"{jitter}, {record['timing']['frames_per_s']} frames/s rendered and written; "
          f"wrote {out}/{footage.FRAMES_DIR}/, {footage.VIDEO_NAME} ({record['video']['encoder']}), "
          f"{footage.POSES_NAME}")
    return 0


def _done_so_far(done: int, frames: int, out: Path) -> str:
    if done == 0:
        return "no frame was written"
    return (f"{footage.frame_file(0, frames)}..{footage.frame_file(done - 1, frames)} ({done} of {frames}) are "
            f"complete in {out / footage.FRAMES_DIR}, no {footage.VIDEO_NAME} or {footage.POSES_NAME}")
