"""The clip: a folder of images or a video file (through PyAV), its frame rate, its frames.

:func:`open_clip` gives an :class:`ImageFolder` or a :class:`VideoFile`, each with ``path``,
``fps`` (an exact Fraction from MIN_FPS to MAX_FPS, as the MP4 and ``time_s`` use it),
``frame_name(i)`` (for messages) and ``frames()``: (H, W, 3) uint8 RGB, decoded anew on every
call. The clip is decoded three times (cheap beside tracking and rendering, and memory stays
flat); :func:`scan_clip` is the first pass: every frame decodable, one size, the scene camera's
(:func:`checked_frames`), so bad input is found before anything is printed or written.
"""

from __future__ import annotations

import math
from fractions import Fraction
from pathlib import Path
from typing import Iterator

import numpy as np

from ..errors import InputError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
DEFAULT_FPS = 30.0  # an image folder has no rate of its own
# The output rates allowed (--fps, or a video's own): one frame per 100 s to 1000 a second.
# Every rate in the range survives the rational rounding below (denominators up to
# 1001) as a non-zero rate within 0.5 % of itself; a rate below it would round to none.
MIN_FPS, MAX_FPS = 0.01, 1000.0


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

        from ..imageio import decode_image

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
