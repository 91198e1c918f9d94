"""Footage: O composited into every frame of a recorded clip (docs/footage.md).

The clip is decoded three times (cheap beside the rest). The first pass checks
every frame (decodable, one size, the scene camera's size): bad input is found
there, before anything is printed or written. The second tracks the marker in
each frame exactly as ``camera.from_marker`` does
(:func:`deltafield.capture.marker.pose_from_marker`). Then the poses are smoothed
and the lost-marker policy applied (pure functions on the poses). The last pass
renders each frame with one renderer (one GL context, the programs, the real
scene's volumes and the lights' maps made once; per frame only the camera and the
photo change, ``Renderer.set_camera``), streaming ``frames/frame_NNNNN.png`` (each
written whole) and the MP4 (under a temporary name, renamed when the clip is done);
``poses.json`` comes last.

Smoothing. The clip is recorded, so the frames after a frame are known: the pose of
frame i is a local quadratic fit, Gaussian-weighted (standard deviation
``smoothing_frames`` frames, window +-3 of them), through the tracked poses around
it, evaluated at i. A centred fit has no lag, and a quadratic one no bias for a
camera that accelerates steadily: it returns such a path exactly, where a causal
(exponential) filter trails the marker by about its time constant and a local mean
or line cuts the corners of a swaying path (docs/footage.md has the figures). It smooths the marker's pose in the camera (world_to_camera's
translation, and its rotation as rotation vectors about frame i's own), so the
anchor point O stands on keeps what the tracker measured best, its image position.
``smoothing_frames = 0``: no smoothing.

Jitter (reported for the tracked and the smoothed poses): the RMS third difference
over runs of 4 consecutive tracked frames. It is zero for any path of constant
acceleration, so a smooth camera path contributes next to nothing, while
frame-to-frame noise of sigma gives sqrt(20) sigma: of the corners of O's bounding
box projected (px: how much O shakes on screen; the marker's centre and corners
without an O), of the marker's position in the camera (mm) and of its rotation
(degrees).

Lost marker: a frame where the marker is not found is "held" (rendered with the
last tracked frame's smoothed pose) if it is at most ``hold_frames`` frames after
a tracked frame, else "lost": O is dropped and the frame is the clip's frame as it
is. Frames before the first tracked one are lost (there is nothing to hold).
"""

from __future__ import annotations

import bisect
import math
import os
import statistics
import tempfile
import time
from dataclasses import dataclass, replace
from fractions import Fraction
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from .errors import InputError
from .imageio import current_umask, encode_png, srgb8, srgb_to_linear, write_files_atomically

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
H264_ENCODERS = ("libx264", "libopenh264")  # what PyAV wheels carry, best first
FALLBACK_ENCODER = "mpeg4"  # MPEG-4 Part 2: in every FFmpeg build
DEFAULT_FPS = 30.0  # an image folder has no rate of its own
# The output rates allowed (--fps, or a video's own): one frame per 100 s to 1000 a second.
# Every rate in the range survives the rational rounding below (denominators up to
# 1001) as a non-zero rate within 0.5 % of itself; a rate below it would round to none.
MIN_FPS, MAX_FPS = 0.01, 1000.0
MAX_SMOOTHING_FRAMES = 100.0  # a window of +-300 frames (10 s at 30 fps): far beyond smoothing jitter
VIDEO_NAME, POSES_NAME, FRAMES_DIR = "video.mp4", "poses.json", "frames"


# -- the clip ---------------------------------------------------------------------------

class ImageFolder:
    """A folder of images, one frame each, in the order of their names."""

    def __init__(self, folder: Path, fps: float | None):
        self.path = folder
        self.files = sorted(p for p in folder.iterdir()
                            if p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith(".") and p.is_file())
        if not self.files:
            raise InputError(f"{folder}: no images in the folder (looked for {', '.join(IMAGE_SUFFIXES)})")
        self.fps = frame_rate(fps if fps is not None else DEFAULT_FPS, "--fps", 1001)

    def frame_name(self, index: int) -> str:
        return str(self.files[index])

    def frames(self) -> Iterator[np.ndarray]:
        import cv2

        from .imageio import decode_image

        for path in self.files:
            bgr = decode_image(path, cv2.IMREAD_COLOR, "frame")  # 16-bit files come back scaled to 8 bits
            yield np.ascontiguousarray(bgr[:, :, ::-1])


class VideoFile:
    """A video file decoded by PyAV (FFmpeg): its first video stream."""

    def __init__(self, path: Path, fps: float | None):
        self.path = path
        with self._open() as container:
            if not container.streams.video:
                raise InputError(f"{path}: no video stream in the file")
            stream = container.streams.video[0]
            rate = stream.average_rate or stream.guessed_rate
        if fps is not None:
            self.fps = frame_rate(fps, "--fps", 1001 * 1000)
        else:
            self.fps = frame_rate(rate if rate else DEFAULT_FPS, f"{path}: the video's own frame rate", 1001 * 1000,
                                  hint=": give the output's rate with --fps")

    def _open(self):
        import av

        try:
            return av.open(str(self.path))
        except av.FFmpegError as exc:
            raise InputError(f"{self.path}: not a video that can be decoded ({_ffmpeg_message(exc)})") from None

    def frame_name(self, index: int) -> str:
        return f"{self.path}: frame {index}"

    def frames(self) -> Iterator[np.ndarray]:
        import av

        index = 0
        with self._open() as container:
            try:
                for frame in container.decode(video=0):
                    yield frame.to_ndarray(format="rgb24")
                    index += 1
            except av.FFmpegError as exc:
                raise InputError(f"{self.path}: frame {index} cannot be decoded ({_ffmpeg_message(exc)})") from None
        if index == 0:
            raise InputError(f"{self.path}: the video holds no frames")


def _ffmpeg_message(exc) -> str:
    return getattr(exc, "strerror", None) or str(exc)


def frame_rate(rate, what: str, max_denominator: int, hint: str = "") -> Fraction:
    """``rate`` (frames per second) as the exact fraction the MP4 and ``time_s`` use,
    its denominator at most ``max_denominator``; an InputError naming ``what`` unless
    it lies in [MIN_FPS, MAX_FPS] (a rate near zero would round to 0 frames a second)."""
    try:
        value = float(rate)
    except (TypeError, ValueError, OverflowError):
        value = math.nan
    if not (math.isfinite(value) and MIN_FPS <= value <= MAX_FPS):
        raise InputError(f"{what}: must be a frame rate from {MIN_FPS:g} to {MAX_FPS:g} frames per second, "
                         f"got {value:g}{hint}")
    fraction = Fraction(rate).limit_denominator(max_denominator)
    if fraction <= 0:  # not reached in the range above; a guard for the division by it
        raise InputError(f"{what}: {value:g} frames per second cannot be represented{hint}")
    return fraction


def open_clip(path: str | Path, fps: float | None = None) -> ImageFolder | VideoFile:
    """The clip at ``path``: a folder of images, or a video file. ``fps``: the
    frame rate to use (default: the video's own; 30 for a folder), from
    MIN_FPS to MAX_FPS."""
    path = Path(path)
    if fps is not None:
        frame_rate(fps, "--fps", 1001)  # before the clip is opened: the option is wrong whatever the clip
    if path.is_dir():
        return ImageFolder(path, fps)
    if not path.is_file():
        raise InputError(f"{path}: no such video file or image folder")
    return VideoFile(path, fps)


def checked_frames(clip, size: tuple[int, int]) -> Iterator[np.ndarray]:
    """The clip's frames, each (H, W, 3) uint8 RGB of ``size`` = (W, H) (the scene camera's)."""
    for index, frame in enumerate(clip.frames()):
        h, w = frame.shape[:2]
        if (w, h) != size:
            if index == 0:
                raise InputError(f"{clip.frame_name(0)}: the clip's frames are {w}x{h} but the scene's camera is "
                                 f"{size[0]}x{size[1]} (camera.width x camera.height): give the scene a camera of "
                                 "the clip's size, its intrinsics in that size's pixels")
            raise InputError(f"{clip.frame_name(index)}: {w}x{h}, but the clip's first frame is {size[0]}x{size[1]} "
                             "(frames of mixed sizes)")
        yield frame


def scan_clip(clip, size: tuple[int, int]) -> int:
    """Decode every frame once and check it (readable, ``size``); the number of frames.
    Cheap beside tracking and rendering, and it finds bad input before either prints
    a line or writes a file."""
    count = 0
    for _ in checked_frames(clip, size):
        count += 1
    return count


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
    from .capture.marker import check_marker_size, parse_marker_spec

    size_m = check_marker_size(size_m)
    return parse_marker_spec(marker), size_m


def track_clip(clip, camera, marker, size_m: float, on_frame: Callable[[], None] | None = None) -> list[Track]:
    """Track ``marker`` (see :func:`check_marker`) in every frame of ``clip`` (which must
    be ``camera``'s size, see :func:`scan_clip`) with the camera's intrinsics."""
    from .capture.marker import pose_from_marker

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
    from .capture.marker import project_points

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
    from .capture.marker import marker_corners_world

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


# -- writing --------------------------------------------------------------------------------

def choose_encoder(candidates: tuple[str, ...] = H264_ENCODERS) -> tuple[str, bool]:
    """(encoder name, whether it is H.264): the first of ``candidates`` this PyAV has,
    else MPEG-4 Part 2."""
    import av

    for name in candidates:
        try:
            av.codec.Codec(name, "w")
            return name, True
        except (av.FFmpegError, ValueError):
            continue
    return FALLBACK_ENCODER, False


def _default_floating_point_environment() -> None:
    """This thread's floating-point environment set to the C default. A thread
    inherits its creator's, and llvmpipe sets flush-to-zero and denormals-are-zero
    on the threads that call it; x264's rate control, in floating point, then gives
    other bytes. The likely cause of the run-to-run difference below; where the C
    library has no ``fesetenv`` (not glibc) nothing is done."""
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("m")
    try:
        libm = ctypes.CDLL(name) if name else None
        if libm is not None:
            libm.fesetenv(ctypes.c_void_p(-1))  # glibc's FE_DFL_ENV is ((const fenv_t *) -1)
    except (OSError, AttributeError):
        pass


class Mp4Writer:
    """Frames into an MP4 under a temporary name in the output folder, renamed to
    ``path`` by :meth:`commit` (so the file is whole or absent); :meth:`abort`
    removes it.

    Encoding runs on a thread of its own, beside the rendering: with its calls
    interleaved with llvmpipe's on one thread, x264 gave different bytes for the same
    frames from run to run (already the first frame's; the cause was not pinned down),
    on a thread of its own the same bytes every run; and a frame's encoding overlaps
    the next render."""

    QUEUE_FRAMES = 4  # frames in flight to the encoder (memory: 4 frames)

    def __init__(self, path: Path, size: tuple[int, int], fps: Fraction, encoder: str):
        import queue
        import threading

        for stale in path.parent.glob(f".{path.name}.*.part"):  # a killed run's leftover
            stale.unlink(missing_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
        os.fchmod(fd, 0o666 & ~current_umask())
        os.close(fd)
        self.path, self.tmp = path, Path(tmp)
        self.size, self.fps, self.encoder = size, fps, encoder
        self.error: BaseException | None = None
        self._queue: "queue.Queue" = queue.Queue(self.QUEUE_FRAMES)
        self._thread = threading.Thread(target=self._encode, name="mp4-encoder", daemon=True)
        self._thread.start()

    def _encode(self) -> None:
        import av

        _default_floating_point_environment()
        w, h = self.size
        pad = (w % 2, h % 2)  # yuv420p needs even sizes: an odd last column/row is repeated in the video only
        container = None
        try:
            container = av.open(str(self.tmp), "w", format="mp4")
            stream = container.add_stream(self.encoder, rate=self.fps)
            stream.width, stream.height = w + pad[0], h + pad[1]
            stream.pix_fmt = "yuv420p"
            stream.codec_context.thread_count = 1  # one thread: the same bytes every run
            if self.encoder == "libx264":
                stream.options = {"crf": "18", "preset": "fast"}
            else:
                stream.bit_rate = int(math.ceil(w * h * self.fps))  # 1 bit a pixel: MPEG-4 Part 2 needs a rate
            index = 0
            while (rgb8 := self._queue.get()) is not None:
                if any(pad):
                    rgb8 = np.pad(rgb8, ((0, pad[1]), (0, pad[0]), (0, 0)), mode="edge")
                frame = av.VideoFrame.from_ndarray(rgb8, format="rgb24")
                frame.pts, frame.time_base = index, 1 / self.fps  # frame k at k / fps
                container.mux(stream.encode(frame))
                index += 1
            container.mux(stream.encode())
        except BaseException as exc:  # handed to the caller's thread by write/commit
            self.error = exc
            while self._queue.get() is not None:  # keep taking frames, so the caller never blocks
                pass
        finally:
            if container is not None:
                container.close()

    def _raise(self) -> None:
        if self.error is not None:
            raise RuntimeError(f"{self.path}: the {self.encoder} encoder failed ({self.error})") from self.error

    def write(self, rgb8: np.ndarray) -> None:
        self._raise()
        self._queue.put(np.ascontiguousarray(rgb8))

    def commit(self) -> None:
        self._queue.put(None)
        self._thread.join()
        self._raise()
        os.replace(self.tmp, self.path)

    def abort(self) -> None:
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        self.tmp.unlink(missing_ok=True)


def frame_file(index: int, frames: int) -> str:
    return f"frame_{index:0{max(5, len(str(frames - 1)))}d}.png"


def _matrix(m: np.ndarray | None):
    return None if m is None else [[round(float(x), 9) for x in row] for row in m]


class ObjectCentroid:
    """O's pixels in the photo's grid (as ``Renderer.images().mask``, through the lens
    model, the renderer's own remap): their centroid (u, v) and count."""

    def __call__(self, renderer) -> tuple[list[float] | None, int]:
        import cv2

        ids = renderer.read("gbuffer.pos_id")[..., 3]
        on_o = (ids > len(renderer.real) + 0.5).astype(np.uint8)
        mask = cv2.remap(on_o, renderer.photo_remap, None, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=0)  # a two-channel float map: (x, y) per photo pixel
        count = int(mask.sum())
        if count == 0:
            return None, 0
        v, u = np.nonzero(mask)
        return [round(float(u.mean()), 4), round(float(v.mean()), 4)], count


@dataclass
class RenderedFrame:
    """One output frame: its PNG (and its pixels, where at hand), O's centroid
    and pixel count (None for a frame not rendered in this run) and, for a
    rendered frame, the renderer's stage milliseconds and the seconds it took."""

    index: int
    png: bytes
    rgb8: np.ndarray | None = None
    centroid: list[float] | None = None
    pixels: int | None = 0
    stage_ms: dict | None = None
    render_s: float = 0.0


def composite_frames(renderer, camera, items) -> Iterator[RenderedFrame]:
    """Each (index, frame, plan) of ``items`` rendered with ``renderer`` (the
    camera moved to the plan's pose, the frame as its photo) or passed through
    where O is dropped: the code of a single-process run and of a ``--ray``
    task alike (a frame depends on nothing rendered before it)."""
    object_centroid = ObjectCentroid()
    for index, frame, plan in items:
        if plan.world_to_camera is None:
            yield RenderedFrame(index, encode_png(frame), frame)  # O dropped: the clip's frame as it is
            continue
        t0 = time.perf_counter()
        renderer.set_camera(replace(camera, world_to_camera=plan.world_to_camera),
                            srgb_to_linear(frame.astype(np.float32) / 255.0))
        stage_ms = renderer.render_frame()
        composite = renderer.read("composite")
        if not np.all(np.isfinite(composite)):
            raise InputError("the composite holds NaN or Inf: a light, exposure or size beyond what "
                             "float32 carries through the pipeline")
        out = srgb8(composite)
        centroid, pixels = object_centroid(renderer)
        render_s = time.perf_counter() - t0
        yield RenderedFrame(index, encode_png(out), out, centroid, pixels, stage_ms, render_s)


def render_frames_task(scene, plans: list[FramePlan], frames: list[np.ndarray]) -> list[RenderedFrame]:
    """A ``--ray`` task (``deltafield.cluster``): ``plans``' frames composited on
    the worker's GL context, sent back as PNGs (the driver decodes them for
    the MP4: fewer bytes to send than the pixels)."""
    from .cluster import worker_context
    from .methods import open_renderer

    with open_renderer(scene, worker_context()) as renderer:
        items = ((plan.index, frame, plan) for plan, frame in zip(plans, frames))
        return [replace(f, rgb8=None) for f in composite_frames(renderer, scene.camera, items)]


def decode_png(png: bytes) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a frame's PNG."""
    import cv2

    return np.ascontiguousarray(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1])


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
    from .methods import open_renderer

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
