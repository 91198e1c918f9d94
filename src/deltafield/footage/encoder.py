"""The MP4's encoder: :func:`choose_encoder` (H.264 where this PyAV has one, else MPEG-4
Part 2) and :class:`Mp4Writer`, which encodes on a thread of its own into a temporary file that
:meth:`Mp4Writer.commit` renames (the MP4 is whole or absent). The thread, and its
floating-point environment reset to the C default, are there so that x264 gives the same bytes
for the same frames (what was seen run to run: docs/footage.md).
"""

from __future__ import annotations

import math
import os
import tempfile
from fractions import Fraction
from pathlib import Path

import numpy as np

from ..imageio import current_umask

H264_ENCODERS = ("libx264", "libopenh264")  # what PyAV wheels carry, best first
FALLBACK_ENCODER = "mpeg4"  # MPEG-4 Part 2: in every FFmpeg build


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
