"""Footage: O composited into every frame of a recorded clip (``deltafield video``, docs/footage.md).

The clip is decoded three times: :mod:`.clip` checks every frame first (bad input is found
before anything is printed or written); :mod:`.poses` tracks the marker in each frame as
``camera.from_marker`` does, then smooths the poses and applies the lost-marker policy (pure
functions on the poses); :mod:`.rendering` renders each frame with one renderer, and
:mod:`.writing` streams ``frames/frame_NNNNN.png`` and the MP4 (:mod:`.encoder`), then
``poses.json``. Each module imports only those before it in that list (clip, poses, encoder,
rendering, writing).

Every public name is re-exported here, and callers use it from here (``footage.X``): a test
that patches ``deltafield.footage.render_frames_task`` reaches ``commands/video_cmd.py``.
"""

from .clip import (DEFAULT_FPS, IMAGE_SUFFIXES, MAX_FPS, MIN_FPS, ImageFolder, VideoFile, checked_frames,
                   frame_rate, open_clip, scan_clip)
from .encoder import FALLBACK_ENCODER, H264_ENCODERS, Mp4Writer, choose_encoder
from .poses import (MAX_SMOOTHING_FRAMES, FramePlan, Track, check_marker, check_policy, jitter, jitter_points,
                    lost_run_lines, lost_runs, plan_frames, smooth_poses, track_clip)
from .rendering import ObjectCentroid, RenderedFrame, composite_frames, decode_png, render_frames_task
from .writing import (FRAMES_DIR, POSES_NAME, VIDEO_NAME, ClipCursor, check_output_folder, composite_clip,
                      frame_file, marker_of_scene_file, summary, write_poses)

__all__ = [
    "DEFAULT_FPS", "FALLBACK_ENCODER", "FRAMES_DIR", "H264_ENCODERS", "IMAGE_SUFFIXES", "MAX_FPS",
    "MAX_SMOOTHING_FRAMES", "MIN_FPS", "POSES_NAME", "VIDEO_NAME",
    "ClipCursor", "FramePlan", "ImageFolder", "Mp4Writer", "ObjectCentroid", "RenderedFrame", "Track", "VideoFile",
    "check_marker", "check_output_folder", "check_policy", "checked_frames", "choose_encoder", "composite_clip",
    "composite_frames", "decode_png", "frame_file", "frame_rate", "jitter", "jitter_points", "lost_run_lines",
    "lost_runs", "marker_of_scene_file", "open_clip", "plan_frames", "render_frames_task", "scan_clip",
    "smooth_poses", "summary", "track_clip", "write_poses",
]
