"""The output folder: ``frames/frame_NNNNN.png`` (each written whole), ``video.mp4`` (under a
temporary name, renamed when the clip is done), ``poses.json`` last.

:func:`check_output_folder` refuses a bad ``--out`` before a frame is tracked or a line printed;
:func:`composite_clip` is the last pass: the frames rendered here (or a cluster's, or those
``--resume`` finds complete on disk) written in frame order to ``frames/`` and the MP4, and the
run's record returned; :func:`summary` and :func:`write_poses` complete ``poses.json``.
:class:`ClipCursor` decodes a ``--ray`` job's frames once, as its tasks are submitted.
:func:`marker_of_scene_file`: the marker of a scene file's ``camera.from_marker``.
"""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from ..errors import InputError
from ..imageio import write_files_atomically
from .clip import checked_frames
from .encoder import H264_ENCODERS, Mp4Writer, choose_encoder
from .poses import FramePlan, Track, jitter, jitter_points, lost_runs
from .rendering import RenderedFrame, composite_frames, decode_png

VIDEO_NAME, POSES_NAME, FRAMES_DIR = "video.mp4", "poses.json", "frames"


def frame_file(index: int, frames: int) -> str:
    return f"frame_{index:0{max(5, len(str(frames - 1)))}d}.png"


def _matrix(m: np.ndarray | None):
    return None if m is None else [[round(float(x), 9) for x in row] for row in m]


def composite_clip(scene, clip, tracks: list[Track], plans: list[FramePlan], out_dir: str | Path, *,
                   ctx=None, on_frame: Callable[[int], None] | None = None, encoder: str | None = None,
                   source: Iterator[RenderedFrame] | None = None, on_disk: frozenset[int] = frozenset()) -> dict:
    """The second pass: every frame rendered (or passed through where O is dropped)
    and written to ``out_dir`` (``frames/`` and the MP4; ``poses.json`` is
    :func:`write_poses`'s). Returns the run's record; ``on_frame(index)`` after each
    frame is written. ``encoder``: the MP4's (default :func:`choose_encoder`'s).
    ``source``: the frames rendered elsewhere (a cluster's, in frame order)
    instead of here; ``on_disk``: frames complete in ``frames/`` already
    (``--resume``), not rendered again: the MP4 takes them from there."""
    from ..methods import open_renderer

    out_dir = Path(out_dir)
    check_output_folder(out_dir)
    encoder = encoder or choose_encoder()[0]
    if source is not None:
        return _write_clip(scene, clip, tracks, plans, out_dir, encoder, source, on_disk, on_frame)
    with open_renderer(scene, ctx) as renderer:
        items = ((index, frame, plans[index]) for index, frame in enumerate(_planned_frames(clip, scene, plans)))
        return _write_clip(scene, clip, tracks, plans, out_dir, encoder,
                           composite_frames(renderer, scene.camera, items), on_disk, on_frame)


def check_output_folder(out_dir: str | Path) -> None:
    """An InputError unless ``out_dir`` can take the output: ``frames/`` there or
    creatable (what :func:`_write_clip` does, checked without creating anything,
    so that the command can refuse before it tracks a frame or prints a line),
    and neither the MP4's name nor poses.json's a folder."""
    out_dir = Path(out_dir)
    frames_dir = out_dir / FRAMES_DIR
    problem = _folder_problem(frames_dir)
    if problem is not None:
        raise InputError(f"{frames_dir}: cannot create output folder ({problem})")
    for path in (out_dir / VIDEO_NAME, out_dir / POSES_NAME):
        if path.is_dir():
            raise InputError(f"{path}: is a folder, not a file the output can replace")


def _folder_problem(folder: Path) -> str | None:
    """Why ``folder.mkdir(parents=True, exist_ok=True)`` would fail (as its error
    would say it), or None; nothing is created. The nearest part of the path that
    is there must be a folder (the folder itself, or one we may create folders in)."""
    import errno

    missing = 0
    part = folder
    while not os.path.lexists(part):  # False below a regular file too (ENOTDIR)
        if part.parent == part:
            break
        part, missing = part.parent, missing + 1
    if not part.is_dir():
        if os.path.islink(part) and not part.exists():  # a dangling link where a folder goes
            return f"{os.strerror(errno.EEXIST)}: {part} is a link to nothing"
        if missing == 0:
            return f"{os.strerror(errno.EEXIST)}: {part} is a file, not a folder"
        return f"{os.strerror(errno.ENOTDIR)}: {part} is a file, not a folder"
    if missing and not os.access(part, os.W_OK | os.X_OK):
        return f"{os.strerror(errno.EACCES)}: no new folder can be made in {part}"
    return None


def _planned_frames(clip, scene, plans: list[FramePlan]) -> Iterator[np.ndarray]:
    """The clip's frames, as many as it had when checked (else an InputError)."""
    count = 0
    for index, frame in enumerate(checked_frames(clip, (scene.camera.width, scene.camera.height))):
        if index >= len(plans):
            raise InputError(f"{clip.path}: decoded more frames when rendering ({index + 1}) than when "
                             f"checking ({len(plans)})")
        count += 1
        yield frame
    if count != len(plans):
        raise InputError(f"{clip.path}: decoded fewer frames when rendering ({count}) than when "
                         f"checking ({len(plans)})")


class ClipCursor:
    """The frames of the clip's frame ranges, asked for in increasing order (a
    ``--ray`` job's tasks as they are submitted): decoded once, in one pass."""

    def __init__(self, clip, scene, plans: list[FramePlan]):
        self._frames = enumerate(_planned_frames(clip, scene, plans))

    def frames(self, start: int, stop: int) -> list[np.ndarray]:
        out = []
        for index, frame in self._frames:
            if index >= start:
                out.append(frame)
            if index == stop - 1:
                break
        return out


def _write_clip(scene, clip, tracks, plans, out_dir: Path, encoder: str, rendered: Iterator[RenderedFrame],
                on_disk: frozenset[int], on_frame) -> dict:
    camera = scene.camera
    size = (camera.width, camera.height)
    frames_dir = out_dir / FRAMES_DIR
    try:
        frames_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{frames_dir}: cannot create output folder ({exc.strerror})") from None
    # Outputs of an earlier run would describe other frames: gone before the first frame.
    for path in (out_dir / VIDEO_NAME, out_dir / POSES_NAME):
        path.unlink(missing_ok=True)
    video = Mp4Writer(out_dir / VIDEO_NAME, size, clip.fps, encoder)
    records, stage_ms, render_s = [], [], 0.0
    start = time.perf_counter()
    try:
        for index in range(len(plans)):
            name = frame_file(index, len(plans))
            if index in on_disk:
                done = RenderedFrame(index, b"", decode_png((frames_dir / name).read_bytes()), pixels=None)
            else:
                done = next(rendered, None)
                if done is None or done.index != index:
                    raise RuntimeError(f"frame {index} was due, got {None if done is None else done.index}")
                write_files_atomically(frames_dir, {name: done.png})
            if done.stage_ms is not None:
                stage_ms.append(done.stage_ms)
                render_s += done.render_s
            video.write(done.rgb8 if done.rgb8 is not None else decode_png(done.png))
            plan, track = plans[index], tracks[index]
            records.append({
                "frame": index, "time_s": round(float(index / clip.fps), 6), "state": plan.state,
                "pose_from_frame": plan.pose_from_frame,
                "reprojection_error_px": None if track.reprojection_error_px is None
                else round(track.reprojection_error_px, 6),
                "lost_reason": track.reason, "tracking_notes": list(track.notes),
                "world_to_camera_tracked": _matrix(track.world_to_camera),
                "world_to_camera_smoothed": _matrix(plan.world_to_camera),
                "object_centroid_px": done.centroid, "object_pixels": done.pixels,
            })
            if on_frame is not None and index not in on_disk:
                on_frame(index)
        if next(rendered, None) is not None:
            raise RuntimeError("more frames rendered than the clip has")
        video.commit()
    except BaseException:
        video.abort()
        raise
    finally:
        close = getattr(rendered, "close", None)
        if close is not None:
            close()
    wall_s = time.perf_counter() - start
    rendered = len(stage_ms)
    counts = {state: sum(p.state == state for p in plans) for state in ("tracked", "held", "lost")}
    record = {
        "input": str(clip.path), "frames": len(plans), "size": list(size), "fps": float(clip.fps),
        "counts": counts, "lost_runs": [list(r) for r in lost_runs(plans)],
        "method": scene.settings.method,
        "video": {"file": VIDEO_NAME, "encoder": encoder, "h264": encoder in H264_ENCODERS},
        "frame_files": [f"{FRAMES_DIR}/{frame_file(i, len(plans))}" for i in (0, len(plans) - 1)],
        "timing": {  # wall clock of this run: the one part of the file that changes run to run
            "frames_per_s": round(len(plans) / wall_s, 4) if wall_s > 0 else None,
            "rendered_frames_per_s": round(rendered / render_s, 4) if render_s > 0 else None,
            "stages_ms_median": {s: round(statistics.median(t[s] for t in stage_ms), 4) for s in stage_ms[0]}
            if stage_ms else {},
        },
        "per_frame": records,
    }
    if on_disk:  # --resume: their centroids are not known (null), the MP4 has their pixels from frames/
        record["frames_from_disk"] = len(on_disk)
    return record


def summary(tracks: list[Track], plans: list[FramePlan], scene, marker: str, size_m: float,
            smoothing_frames: float, hold_frames: int) -> dict:
    """What poses.json says about the tracking as a whole: the marker, the policy, the jitter."""
    camera = scene.camera
    points, what = jitter_points(scene, size_m)
    return {
        "marker": str(marker), "marker_size_m": size_m,
        "smoothing_frames": smoothing_frames, "hold_frames": hold_frames,
        "jitter": {
            "px_of": what,
            "tracked": jitter([t.world_to_camera for t in tracks], camera.K, camera.distortion, points),
            "smoothed": jitter([p.world_to_camera if p.state == "tracked" else None for p in plans], camera.K,
                               camera.distortion, points),
        },
    }


def write_poses(out_dir: str | Path, record: dict) -> None:
    import json

    write_files_atomically(out_dir, {POSES_NAME: (json.dumps(record, indent=1) + "\n").encode()})


def marker_of_scene_file(path: str | Path) -> tuple[str, float] | None:
    """(marker spec, size in metres) of a TOML scene's ``camera.from_marker`` (a
    pattern path resolved as the loader resolves it), or None where it has none.
    Call after :func:`load_scene` has checked the file."""
    import tomllib

    path = Path(path)
    if path.suffix.lower() == ".json":
        return None
    from_marker = tomllib.loads(path.read_text(encoding="utf-8"))["camera"].get("from_marker")
    if from_marker is None:
        return None
    marker = from_marker["marker"]
    if not marker.upper().startswith("DICT_") and not Path(marker).is_absolute():
        marker = str(path.parent / marker)
    return marker, float(from_marker["size_m"])
