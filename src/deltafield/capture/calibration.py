"""OpenCV FileStorage camera calibrations (XML/YAML), and fitting one to a photo's size.

A camera matrix is in pixels of the image size it was calibrated at. Where the file
records that size (``image_width``/``image_height`` as OpenCV's calibration sample
writes them, or an ``image_size``/``imageSize`` pair), :func:`fit_intrinsics_to_image`
refuses a photo of another aspect ratio and scales the intrinsics to a photo of the
same aspect (with a note); where it records none, the principal point must lie in the
photo and a warning says so when it is far from the photo's centre.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..imageio import decoder_messages
from ..scene.schema import MAX_COORDINATE, MAX_DISTORTION
from .notes import Note

# Node names real calibration files use, in the order they are tried.
_MATRIX_NODES = ("camera_matrix", "intrinsic", "K", "cameraMatrix")
_DISTORTION_NODES = ("distortion_coefficients", "distortion", "D", "distCoeffs", "dist_coeffs")
_SIZE_NODE_PAIRS = (("image_width", "image_height"), ("image_Width", "image_Height"),
                    ("imageWidth", "imageHeight"), ("width", "height"))
_SIZE_NODES = ("image_size", "imageSize", "image_Size")
# A calibration's principal point lies within a few per cent of the image centre; one
# farther off than this fraction of the image's width (height) was most likely made at
# another resolution.
PRINCIPAL_POINT_TOLERANCE = 0.1


@dataclass(frozen=True)
class Calibration:
    """A camera calibration read from a file."""

    K: np.ndarray  # 3x3, pixels of image_size
    distortion: np.ndarray  # (n,) OpenCV's coefficients (k1, k2, p1, p2[, k3, ...]), unitless
    image_size: tuple[int, int] | None  # (width, height) it was made at, where the file records it
    source: str


def read_calibration(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Return (K 3x3, distortion (n,)) from an OpenCV FileStorage file."""
    calibration = read_camera_calibration(path)
    return calibration.K, calibration.distortion


def read_camera_calibration(path: str | Path) -> Calibration:
    """K, distortion and (where recorded) the image size from an OpenCV FileStorage file."""
    import cv2

    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: a folder, not a calibration file")
    if not path.is_file():
        raise InputError(f"{path}: calibration file not found")
    # OpenCV raises cv2.error, or (OpenCV 5, from its Python binding) a
    # SystemError, on an empty, garbled or non-mapping file.
    try:
        with decoder_messages(path):
            fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:
        raise InputError(f"{path}: not a readable OpenCV FileStorage file ({_first_line(exc)})") from None
    if not fs.isOpened():
        raise InputError(f"{path}: not a readable OpenCV FileStorage file")
    try:
        k = _first_matrix(fs, _MATRIX_NODES)
        d = _first_matrix(fs, _DISTORTION_NODES)
        size = _image_size(fs, path)
    except (cv2.error, SystemError) as exc:
        raise InputError(f"{path}: not an OpenCV calibration ({_first_line(exc)})") from None
    finally:
        fs.release()
    if k is None:
        raise InputError(f"{path}: no camera matrix node (tried {', '.join(_MATRIX_NODES)})")
    k = np.asarray(k, dtype=np.float64)
    if k.shape != (3, 3):
        raise InputError(f"{path}: camera matrix must be 3x3, got {k.shape}")
    if not np.all(np.isfinite(k)):
        raise InputError(f"{path}: camera matrix holds NaN or Inf")
    if k[0, 0] <= 0 or k[1, 1] <= 0:
        raise InputError(f"{path}: focal length must be positive (fx={k[0, 0]}, fy={k[1, 1]})")
    if not (k[1, 0] == k[2, 0] == k[2, 1] == 0.0 and k[2, 2] == 1.0):
        raise InputError(f"{path}: camera matrix must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]], got {k.tolist()}")
    if np.abs(k).max() > MAX_COORDINATE:
        raise InputError(f"{path}: camera matrix entries beyond {MAX_COORDINATE:g} px (the scene schema's range)")
    dist = np.zeros(5) if d is None else np.asarray(d, dtype=np.float64).ravel()
    if not np.all(np.isfinite(dist)):
        raise InputError(f"{path}: distortion coefficients hold NaN or Inf")
    if dist.size not in (4, 5, 8, 12, 14):
        raise InputError(f"{path}: distortion must have 4, 5, 8, 12 or 14 coefficients, got {dist.size}")
    if np.abs(dist).max(initial=0.0) > MAX_DISTORTION:
        raise InputError(f"{path}: distortion coefficients beyond {MAX_DISTORTION:g} (the scene schema's range)")
    return Calibration(k, dist, size, str(path))


def fit_intrinsics_to_image(
    K: np.ndarray,
    calibrated_size: tuple[int, int] | None,
    width: int,
    height: int,
    *,
    calibration_name: str = "calibration",
    image_name: str = "image",
) -> np.ndarray:
    """The camera matrix for a ``width`` x ``height`` image, from one calibrated at ``calibrated_size``.

    Same size: K itself. Another size of the same aspect ratio (a resized photo, a
    camera mode that bins pixels): K scaled about the pixel grid's edges, with a
    :class:`Note`. Another aspect ratio (a crop, another sensor mode): InputError. No
    recorded size: the principal point must lie in the image (else InputError), and a
    warning says when it is farther than :data:`PRINCIPAL_POINT_TOLERANCE` of the image
    from its centre. Distortion coefficients act on normalized coordinates: no size
    changes them.
    """
    K = np.asarray(K, dtype=np.float64)
    if calibrated_size is None:
        check_principal_point(K, width, height, calibration_name=calibration_name, image_name=image_name)
        return K
    cal_w, cal_h = calibrated_size
    if (cal_w, cal_h) == (width, height):
        return K
    sx, sy = width / cal_w, height / cal_h
    # Rounding a resized size to whole pixels changes the ratio by up to a pixel's worth.
    if abs(sx - sy) > 1.0 / min(width, height, cal_w, cal_h):
        raise InputError(
            f"{calibration_name}: calibrated for {cal_w}x{cal_h} images, but {image_name} is {width}x{height}, "
            f"another aspect ratio (a cropped photo or another camera mode?); calibrate the camera at {width}x{height}"
        )
    # Pixel (i, j) is centred at (i, j): the grid's edges, at -0.5 and size - 0.5, map onto each other.
    scaled = K.copy()
    scaled[0, :] *= sx
    scaled[1, :] *= sy
    scaled[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
    scaled[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
    warnings.warn(
        Note(f"{calibration_name}: calibrated for {cal_w}x{cal_h} images; intrinsics scaled by {sx:.6g} "
             f"for the {width}x{height} image {image_name} (fx {K[0, 0]:.6g} -> {scaled[0, 0]:.6g} px)"),
        stacklevel=2,
    )
    return scaled


def check_principal_point(K: np.ndarray, width: int, height: int, *, calibration_name: str = "calibration",
                          image_name: str = "image") -> None:
    """InputError if K's principal point is outside the image; a warning if it is far from its centre."""
    cx, cy = float(K[0, 2]), float(K[1, 2])
    if not (-0.5 <= cx <= width - 0.5 and -0.5 <= cy <= height - 0.5):
        raise InputError(
            f"{calibration_name}: camera matrix: principal point ({cx:g}, {cy:g}) lies outside the "
            f"{width}x{height} image {image_name}; the calibration is for another resolution"
        )
    off_x, off_y = cx - (width - 1) / 2, cy - (height - 1) / 2
    if abs(off_x) > PRINCIPAL_POINT_TOLERANCE * width or abs(off_y) > PRINCIPAL_POINT_TOLERANCE * height:
        centred_w, centred_h = round(2 * cx + 1), round(2 * cy + 1)
        warnings.warn(
            f"{calibration_name}: camera matrix: principal point ({cx:g}, {cy:g}) is {math.hypot(off_x, off_y):.0f} px "
            f"from the centre of the {width}x{height} image {image_name} (it is the centre of a "
            f"{centred_w}x{centred_h} image): if the calibration was made at another size, record that size in the file "
            "(image_width, image_height) or give it (track --calibration-size) so that the intrinsics are scaled",
            stacklevel=2,
        )


def _first_line(exc: Exception) -> str:
    text = str(getattr(exc, "msg", "") or exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _image_size(fs, path: Path) -> tuple[int, int] | None:
    """(width, height) the file says it was calibrated at, or None."""
    found = None
    for w_name, h_name in _SIZE_NODE_PAIRS:
        w, h = fs.getNode(w_name), fs.getNode(h_name)
        if not w.empty() and not h.empty():
            found = (f"{w_name}/{h_name}", [_node_number(w), _node_number(h)])
            break
    for name in () if found else _SIZE_NODES:
        node = fs.getNode(name)
        if node.empty():
            continue
        if node.isSeq():  # C++ cv::Size: [ w, h ]
            values = [_node_number(node.at(i)) for i in range(node.size())]
        elif node.isMap():  # written from Python: an opencv-matrix
            values = [float(v) for v in np.asarray(node.mat()).ravel()]
        else:
            values = [None]
        found = (name, values)
        break
    if found is None:
        return None
    name, values = found
    if len(values) != 2 or any(v is None or not math.isfinite(v) or v != round(v) or not 1 <= v <= 1e6 for v in values):
        raise InputError(f"{path}: {name}: expected the calibrated image's width and height, two whole numbers of pixels")
    return int(values[0]), int(values[1])


def _node_number(node) -> float | None:
    return float(node.real()) if node.isInt() or node.isReal() else None


def _first_matrix(fs, names):
    for name in names:
        node = fs.getNode(name)
        if node is not None and not node.empty():
            mat = node.mat()
            if mat is not None:
                return mat
    return None
