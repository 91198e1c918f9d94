"""OpenCV FileStorage camera calibrations (XML/YAML)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..scene.schema import MAX_COORDINATE, MAX_DISTORTION

# Node names real calibration files use, in the order they are tried.
_MATRIX_NODES = ("camera_matrix", "intrinsic", "K", "cameraMatrix")
_DISTORTION_NODES = ("distortion_coefficients", "distortion", "D", "distCoeffs", "dist_coeffs")


def read_calibration(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Return (K 3x3, distortion (n,)) from an OpenCV FileStorage file."""
    import cv2

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: calibration file not found")
    # OpenCV raises cv2.error, or (OpenCV 5, from its Python binding) a
    # SystemError, on an empty, garbled or non-mapping file.
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:
        raise InputError(f"{path}: not a readable OpenCV FileStorage file ({_first_line(exc)})") from None
    if not fs.isOpened():
        raise InputError(f"{path}: not a readable OpenCV FileStorage file")
    try:
        k = _first_matrix(fs, _MATRIX_NODES)
        d = _first_matrix(fs, _DISTORTION_NODES)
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
    if np.abs(k).max() > MAX_COORDINATE:
        raise InputError(f"{path}: camera matrix entries beyond {MAX_COORDINATE:g} px (the scene schema's range)")
    dist = np.zeros(5) if d is None else np.asarray(d, dtype=np.float64).ravel()
    if not np.all(np.isfinite(dist)):
        raise InputError(f"{path}: distortion coefficients hold NaN or Inf")
    if dist.size not in (4, 5, 8, 12, 14):
        raise InputError(f"{path}: distortion must have 4, 5, 8, 12 or 14 coefficients, got {dist.size}")
    if np.abs(dist).max(initial=0.0) > MAX_DISTORTION:
        raise InputError(f"{path}: distortion coefficients beyond {MAX_DISTORTION:g} (the scene schema's range)")
    return k, dist


def _first_line(exc: Exception) -> str:
    text = str(getattr(exc, "msg", "") or exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _first_matrix(fs, names):
    for name in names:
        node = fs.getNode(name)
        if node is not None and not node.empty():
            mat = node.mat()
            if mat is not None:
                return mat
    return None
