"""Image files in and out: sRGB <-> linear, EXR, HDR, atomic writes.

Inside the pipeline every image is float32 linear RGB, row 0 = top.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

from .errors import InputError


def srgb_to_linear(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float32)
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4).astype(np.float32)


def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    x = np.clip(np.asarray(x, dtype=np.float32), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055).astype(np.float32)


@contextlib.contextmanager
def decoder_messages(path):
    """Run a C decoder (libpng, libjpeg, OpenCV, OpenEXR) with what it prints to
    the process's stderr and stdout (OpenEXR writes its warnings there) caught
    instead of shown: a failed decode then gives our one line only, and a decode
    that succeeded with complaints (a truncated JPEG is filled in grey) gives one
    warning that names the file."""
    streams = (sys.stdout, sys.stderr)
    for stream in streams:
        stream.flush()
    saved = [os.dup(fd) for fd in (1, 2)]
    with tempfile.TemporaryFile() as caught:
        for fd in (1, 2):
            os.dup2(caught.fileno(), fd)
        failed = True
        try:
            yield
            failed = False
        finally:
            for stream in streams:  # what Python code printed meanwhile goes with the rest
                stream.flush()
            for fd, copy in zip((1, 2), saved):
                os.dup2(copy, fd)
                os.close(copy)
            caught.seek(0)
            text = " ".join(caught.read().decode("utf-8", "replace").split())
            if text and not failed:
                warnings.warn(f"{path}: the decoder reported: {text[:300]} (the image may be incomplete)",
                              stacklevel=3)


def check_input_file(path: Path, what: str = "image") -> None:
    """InputError unless ``path`` is a regular file: a folder is named as one, and
    a FIFO or device (which a decoder would block on or read without end) is refused."""
    if path.is_dir():
        raise InputError(f"{path}: {what} file is a folder")
    if not path.exists():
        raise InputError(f"{path}: {what} file not found")
    if not path.is_file():
        raise InputError(f"{path}: {what} file is not a regular file")


def decode_image(path: str | Path, flags: int, what: str = "image", label: str = "") -> np.ndarray:
    """``cv2.imread(path, flags)``, or one InputError naming the file (``what``
    it should be; ``label`` before the reason, ``"marker pattern: "``): not a
    file, not decodable, or declaring more pixels than OpenCV will allocate
    (CV_IO_MAX_IMAGE_PIXELS, for which imread raises instead of returning None).
    The C decoders' own output is caught (:func:`decoder_messages`)."""
    import cv2

    path = Path(path)
    check_input_file(path, what)
    try:
        with decoder_messages(path):
            raw = cv2.imread(str(path), flags)
            if raw is None:  # raised inside: a failed decode's complaints are not also a warning
                raise InputError(f"{path}: {label}not a readable image")
    except cv2.error as exc:
        raise InputError(f"{path}: {label}not a readable image (OpenCV: {exc.err})") from None
    return raw


def read_image_linear(path: str | Path) -> np.ndarray:
    """Read a photo or HDR image as float32 linear RGB (H, W, 3).

    8/16-bit PNG/JPEG are taken as sRGB and linearised; EXR and Radiance HDR are
    linear already.
    """
    import cv2

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".exr":
        check_input_file(path)
        img = read_exr(path)
    else:
        raw = decode_image(path, cv2.IMREAD_UNCHANGED | cv2.IMREAD_ANYDEPTH | cv2.IMREAD_ANYCOLOR)
        if raw.ndim == 2:
            raw = np.repeat(raw[:, :, None], 3, axis=2)
        if raw.shape[2] == 4:
            raw = raw[:, :, :3]
        rgb = raw[:, :, ::-1]
        # What the file holds decides, not its name: float pixels are radiance, integers sRGB.
        if raw.dtype == np.float32:
            img = np.ascontiguousarray(rgb, dtype=np.float32)
        elif raw.dtype == np.uint8:
            img = srgb_to_linear(rgb.astype(np.float32) / 255.0)
        elif raw.dtype == np.uint16:
            img = srgb_to_linear(rgb.astype(np.float32) / 65535.0)
        else:
            raise InputError(f"{path}: unsupported pixel type {raw.dtype}")
    if not np.all(np.isfinite(img)):
        raise InputError(f"{path}: image holds NaN or Inf values")
    return np.ascontiguousarray(img, dtype=np.float32)


def read_exr(path: str | Path) -> np.ndarray:
    import OpenEXR

    try:
        with decoder_messages(path), OpenEXR.File(str(path)) as f:
            channels = f.channels()
            if "RGB" in channels:
                img = np.asarray(channels["RGB"].pixels, dtype=np.float32)
            elif all(c in channels for c in "RGB"):
                img = np.stack([np.asarray(channels[c].pixels, dtype=np.float32) for c in "RGB"], axis=-1)
            elif "RGBA" in channels:
                img = np.asarray(channels["RGBA"].pixels, dtype=np.float32)[..., :3]
            elif "Y" in channels:
                y = np.asarray(channels["Y"].pixels, dtype=np.float32)
                img = np.repeat(y[..., None], 3, axis=2)
            else:
                raise InputError(f"{path}: EXR has no RGB or Y channels (has {', '.join(channels)})")
    except InputError:
        raise
    except Exception as exc:  # OpenEXR raises plain exceptions for unreadable files
        raise InputError(f"{path}: not a readable EXR file ({exc})") from None
    return img


def encode_png(img: np.ndarray) -> bytes:
    """uint8 (H, W), (H, W, 3) RGB image -> PNG bytes."""
    import cv2

    arr = np.asarray(img)
    if arr.ndim == 3:
        arr = arr[:, :, ::-1]
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(arr))
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def srgb8(img_linear: np.ndarray) -> np.ndarray:
    return np.round(linear_to_srgb(img_linear) * 255.0).astype(np.uint8)


def encode_exr(img: np.ndarray) -> bytes:
    """float32 (H, W, 3) linear RGB -> EXR bytes (ZIP compression)."""
    import OpenEXR

    arr = np.ascontiguousarray(img, dtype=np.float32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = os.path.join(tmp, "img.exr")
        with OpenEXR.File(header, {"RGB": arr}) as f:
            f.write(tmp_path)
        with open(tmp_path, "rb") as fh:
            return fh.read()


def encode_layered_exr(rgb: np.ndarray, layers: dict[str, np.ndarray]) -> bytes:
    """A multilayer EXR (one part, channels named ``layer.channel`` as Nuke and
    Blender read them): ``rgb`` (H, W, 3) as R, G, B, and each of ``layers``,
    ``{"plate": (H, W, 3), "O.A": (H, W)}``, a 3-channel one as ``name.R/G/B``,
    a 2D one under its own name. float32, ZIP compression."""
    import OpenEXR

    channels = {"RGB": np.ascontiguousarray(rgb, dtype=np.float32)}
    for name, image in layers.items():
        image = np.asarray(image, dtype=np.float32)
        if image.ndim == 3:
            for k, c in enumerate("RGB"):
                channels[f"{name}.{c}"] = np.ascontiguousarray(image[..., k])
        else:
            channels[name] = np.ascontiguousarray(image)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = os.path.join(tmp, "layers.exr")
        with OpenEXR.File(header, channels) as f:
            f.write(tmp_path)
        with open(tmp_path, "rb") as fh:
            return fh.read()


def current_umask() -> int:
    current = os.umask(0)
    os.umask(current)
    return current


def write_files_atomically(out_dir: str | Path, files: dict[str, bytes]) -> None:
    """Write every file whole: each lands under its final name by rename only
    after all of them have been written to temporary names in the same folder.
    Interrupted (an error, Ctrl-C, SIGTERM), the temporaries are removed; ones
    a killed run left behind (``.NAME.*.part``) are removed by the next run
    into the folder.
    """
    out_dir = Path(out_dir)
    for name in files:
        if (out_dir / name).is_dir():
            raise InputError(f"{out_dir / name}: is a folder, not a file the output can replace")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{out_dir}: cannot create output folder ({exc.strerror})") from None
    for name in files:
        for stale in out_dir.glob(f".{name}.*.part"):
            stale.unlink(missing_ok=True)
    staged: list[tuple[Path, Path]] = []
    mode = 0o666 & ~current_umask()  # mkstemp makes 0600; outputs get what the user's umask gives
    try:
        for name, data in files.items():
            fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".part", dir=out_dir)
            staged.append((Path(tmp), out_dir / name))
            os.fchmod(fd, mode)
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
    except BaseException as exc:
        for tmp, _ in staged:
            tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise InputError(f"{out_dir}: cannot write outputs ({exc.strerror})") from None
        raise
    for tmp, final in staged:
        os.replace(tmp, final)
