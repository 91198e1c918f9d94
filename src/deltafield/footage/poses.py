"""The marker's pose in each frame: tracked, smoothed, and each frame's plan (pure functions
but :func:`track_clip`, the second decode of the clip).

Tracking is ``camera.from_marker``'s (:func:`deltafield.capture.marker.pose_from_marker`).
Smoothing: frame i's pose is a Gaussian-weighted (sigma ``smoothing_frames``, window +-3 sigma)
local quadratic fit through the tracked poses around it, evaluated at i: centred, no lag;
quadratic, a steadily accelerating camera's path comes back exactly (why not a causal filter or
a local line: docs/footage.md). It is fitted to the marker's pose in the camera (translation, and
rotation vectors about frame i's own), so O's anchor keeps what the tracker measured best, its
image position. ``smoothing_frames = 0``: none. Jitter: the RMS third difference over runs of 4
consecutive tracked frames (zero for constant acceleration, sqrt(20) sigma for noise of sigma), in
px of points projected, mm and degrees. Lost marker: a frame without a pose is "held" (the last
tracked frame's smoothed pose) up to ``hold_frames`` frames after a tracked one, else "lost" (O
dropped, the clip's frame as it is); frames before the first tracked one are lost.
"""

from __future__ import annotations

import bisect
import math
import statistics
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import InputError
from .clip import checked_frames

MAX_SMOOTHING_FRAMES = 100.0  # a window of +-300 frames (10 s at 30 fps): far beyond smoothing jitter


# -- tracking ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Track:
    """The marker in one frame: its pose (None: not found, ``reason`` says why)."""

    world_to_camera: np.ndarray | None
    reprojection_error_px: float | None
    reason: str | None = None
    notes: tuple[str, ...] = ()  # the tracker's notes on this frame (pose_from_marker's)


def check_marker(marker, size_m: float):
    """(parsed marker spec, size in metres), as ``camera.from_marker`` takes them."""
    from ..capture.marker import check_marker_size, parse_marker_spec

    size_m = check_marker_size(size_m)
    return parse_marker_spec(marker), size_m


def track_clip(clip, camera, marker, size_m: float, on_frame: Callable[[], None] | None = None) -> list[Track]:
    """Track ``marker`` (see :func:`check_marker`) in every frame of ``clip`` (which must
    be ``camera``'s size, see :func:`scan_clip`) with the camera's intrinsics."""
    from ..capture.marker import pose_from_marker

    spec, size_m = check_marker(marker, size_m)
    tracks = []
    for index, frame in enumerate(checked_frames(clip, (camera.width, camera.height))):
        try:
            # warn=False: a note on one frame (a nearly face-on tilt, say) would be printed for
            # every frame like it; the notes go to poses.json instead.
            result = pose_from_marker(np.ascontiguousarray(frame[:, :, ::-1]), (camera.K, camera.distortion),
                                      spec, size_m, image_name=f"frame {index}",
                                      calibration_image_size=(camera.width, camera.height),
                                      calibration_name="the scene's camera", warn=False)
            tracks.append(Track(np.asarray(result.world_to_camera, dtype=np.float64), result.reprojection_error_px,
                                notes=tuple(result.notes)))
        except InputError as exc:  # not found, or corners that admit no pose: a frame without the marker
            tracks.append(Track(None, None, str(exc).removeprefix(f"frame {index}: ")))
        if on_frame is not None:
            on_frame()
    return tracks


# -- smoothing ----------------------------------------------------------------------------

def _log_rotation(r: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.Rodrigues(np.ascontiguousarray(r, dtype=np.float64))[0].ravel()


def _exp_rotation(v: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.Rodrigues(np.asarray(v, dtype=np.float64).reshape(3, 1))[0]


def _local_quadratic(offsets: np.ndarray, weights: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Weighted least-squares parabola through (offset, value rows), evaluated at
    offset 0 (a line or a constant where the window holds 2 frames or 1)."""
    degree = min(2, len(offsets) - 1)
    root_w = np.sqrt(weights)[:, None]
    basis = np.vander(offsets, degree + 1, increasing=True)
    coefficients = np.linalg.lstsq(basis * root_w, values * root_w, rcond=None)[0]
    return coefficients[0]


def smooth_poses(poses: list[np.ndarray | None], smoothing_frames: float) -> list[np.ndarray | None]:
    """Each pose (None: not tracked, stays None) replaced by the Gaussian-weighted local
    quadratic fit through the tracked poses within +-3 sigma frames (module docstring)."""
    if smoothing_frames == 0.0:
        return [None if p is None else p.copy() for p in poses]
    radius = int(math.ceil(3.0 * smoothing_frames))
    tracked = [i for i, p in enumerate(poses) if p is not None]
    out: list[np.ndarray | None] = [None] * len(poses)
    for i in tracked:
        near = np.array(tracked[bisect.bisect_left(tracked, i - radius):bisect.bisect_right(tracked, i + radius)])
        offsets = (near - i).astype(np.float64)
        weights = np.exp(-0.5 * (offsets / smoothing_frames) ** 2)
        r_i = poses[i][:3, :3]
        translations = np.array([poses[j][:3, 3] for j in near])
        rotations = np.array([_log_rotation(r_i.T @ poses[j][:3, :3]) for j in near])
        smoothed = np.eye(4)
        smoothed[:3, :3] = r_i @ _exp_rotation(_local_quadratic(offsets, weights, rotations))
        smoothed[:3, 3] = _local_quadratic(offsets, weights, translations)
        out[i] = smoothed
    return out


def jitter(poses: list[np.ndarray | None], K: np.ndarray, distortion: np.ndarray, points_world: np.ndarray) -> dict:
    """RMS third differences over runs of 4 consecutive tracked frames (module
    docstring): ``px`` of ``points_world`` projected, ``mm`` of the marker's position
    in the camera, ``deg`` of its rotation (rotation vectors from the run's first
    frame); None where no 4 consecutive frames are tracked."""
    from ..capture.marker import project_points

    def third_difference(x):  # x[0..3]
        return x[3] - 3.0 * x[2] + 3.0 * x[1] - x[0]

    px, mm, deg = [], [], []
    for i in range(len(poses) - 3):
        run = poses[i:i + 4]
        if any(p is None for p in run):
            continue
        px.extend(np.sum(third_difference([project_points(points_world, p, K, distortion) for p in run]) ** 2, axis=1))
        mm.append(float(np.sum((1e3 * third_difference([p[:3, 3] for p in run])) ** 2)))
        turns = [_log_rotation(p[:3, :3] @ run[0][:3, :3].T) for p in run]
        deg.append(float(np.sum(np.degrees(third_difference(turns)) ** 2)))

    def rms(values):
        return round(math.sqrt(statistics.fmean(values)), 6) if values else None

    return {"px": rms(px), "mm": rms(mm), "deg": rms(deg), "runs_of_4": len(mm)}


def jitter_points(scene, size_m: float) -> tuple[np.ndarray, str]:
    """The points whose image jitter is reported: the corners of O's bounding box
    (how much O shakes on screen), or the marker's centre and corners without an O."""
    from ..capture.marker import marker_corners_world

    if scene.synthetic:
        los, his = zip(*(m.bounds_world() for m in scene.synthetic))
        lo, hi = np.min(los, axis=0), np.max(his, axis=0)
        return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]), \
            "the corners of O's bounding box"
    return np.vstack([np.zeros((1, 3)), marker_corners_world(size_m)]), "the marker's centre and corners"


# -- the lost-marker policy ---------------------------------------------------------------

@dataclass(frozen=True)
class FramePlan:
    """What frame ``index`` gets: ``state`` tracked / held / lost, the pose it is
    rendered with (None: lost, O dropped) and the tracked frame that pose is from."""

    index: int
    state: str
    world_to_camera: np.ndarray | None
    pose_from_frame: int | None


def check_policy(smoothing_frames: float, hold_frames: int) -> None:
    if not (math.isfinite(smoothing_frames) and 0.0 <= smoothing_frames <= MAX_SMOOTHING_FRAMES):
        raise InputError(f"--smoothing: must be a number of frames in [0, {MAX_SMOOTHING_FRAMES:g}], "
                         f"got {smoothing_frames}")
    if isinstance(hold_frames, bool) or not isinstance(hold_frames, int) or hold_frames < 0:
        raise InputError(f"--hold-frames: must be a whole number of frames >= 0, got {hold_frames}")


def plan_frames(tracks: list[Track], smoothing_frames: float, hold_frames: int) -> list[FramePlan]:
    """Per frame: tracked (its smoothed pose), held or lost (module docstring)."""
    check_policy(smoothing_frames, hold_frames)
    smoothed = smooth_poses([t.world_to_camera for t in tracks], smoothing_frames)
    plans, last = [], None
    for i, pose in enumerate(smoothed):
        if pose is not None:
            last = i
            plans.append(FramePlan(i, "tracked", pose, i))
        elif last is not None and i - last <= hold_frames:
            plans.append(FramePlan(i, "held", smoothed[last], last))
        else:
            plans.append(FramePlan(i, "lost", None, None))
    return plans


def lost_runs(plans: list[FramePlan]) -> list[tuple[int, int]]:
    """(first, last) frame of each run of consecutive lost frames."""
    runs: list[tuple[int, int]] = []
    for p in plans:
        if p.state != "lost":
            continue
        if runs and runs[-1][1] == p.index - 1:
            runs[-1] = (runs[-1][0], p.index)
        else:
            runs.append((p.index, p.index))
    return runs


def lost_run_lines(plans: list[FramePlan], tracks: list[Track], hold_frames: int) -> list[str]:
    """One log line per run of lost frames."""
    lines = []
    for first, last in lost_runs(plans):
        frames = f"frame {first}" if first == last else f"frames {first}-{last}"
        if all(p.state == "lost" for p in plans[:first]):
            why = "before the first tracked frame"
        else:  # a run of lost frames after a tracked one always follows hold_frames held ones
            why = f"after {hold_frames} held" if hold_frames else "no frames held"
        lines.append(f"video: marker lost in {frames} ({last - first + 1} frames, {why}): O dropped "
                     f"({tracks[first].reason})")
    return lines
