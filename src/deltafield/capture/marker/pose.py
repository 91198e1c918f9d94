"""Camera pose from the marker: world corners, IPPE and refinement, the photo-to-pose pipeline.

The world frame is the marker's frame, as described in :mod:`deltafield.capture.marker`.
:func:`solve_marker_pose` takes the four detected corners to a ``world_to_camera``
pose (both IPPE solutions, the better one refined); :func:`pose_from_marker` runs
the whole chain for a photo, a calibration and a marker spec and returns a
:class:`PoseResult`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
import numpy as np

from ...errors import InputError
from ..calibration import read_calibration
from .detection import detect_marker
from .spec import MarkerSpec, parse_marker_spec

CORNER_NAMES = ("top-left", "top-right", "bottom-right", "bottom-left")

# World coordinates of a point given in the frame cv2.SOLVEPNP_IPPE_SQUARE
# insists on (marker in its z = 0 plane, +y towards the pattern's top, +z out
# of the printed side) are X_ippe = WORLD_TO_IPPE @ X_world:
# x_ippe = x, y_ippe = -z, z_ippe = y.
WORLD_TO_IPPE = np.array(
    [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, -1.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ]
)

_MAX_PLAUSIBLE_SIZE_M = 10.0


def marker_corners_world(size_m: float) -> np.ndarray:
    """(4, 3) world corners in pattern order top-left, top-right, bottom-right, bottom-left."""
    h = 0.5 * size_m
    return np.array([[-h, 0.0, -h], [h, 0.0, -h], [h, 0.0, h], [-h, 0.0, h]])


def project_points(points_world: np.ndarray, world_to_camera: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """(N, 3) world points -> (N, 2) distorted pixel positions (cv2.projectPoints)."""
    import cv2

    rvec, _ = cv2.Rodrigues(np.ascontiguousarray(world_to_camera[:3, :3], dtype=np.float64))
    tvec = np.ascontiguousarray(world_to_camera[:3, 3], dtype=np.float64)
    pts, _ = cv2.projectPoints(np.asarray(points_world, dtype=np.float64).reshape(-1, 1, 3), rvec, tvec, K, dist)
    return pts.reshape(-1, 2)


def _rms_px(predicted: np.ndarray, observed: np.ndarray) -> float:
    """Root mean square of the per-corner pixel distance."""
    d = np.asarray(predicted, dtype=np.float64).reshape(-1, 2) - np.asarray(observed, dtype=np.float64).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


@dataclass(frozen=True)
class MarkerPose:
    world_to_camera: np.ndarray
    reprojection_error_px: float
    ippe_errors_px: tuple[float, float]  # (chosen solution, the other one), before refinement


def solve_marker_pose(corners_px: np.ndarray, K: np.ndarray, dist: np.ndarray, size_m: float) -> MarkerPose:
    """World-to-camera pose from the 4 marker corners (TL, TR, BR, BL; distorted pixels).

    IPPE gives both poses a planar square can have (the tilt ambiguity); the
    one whose corners reproject closer wins and is refined by Levenberg-Marquardt.
    """
    import cv2

    image_pts = np.ascontiguousarray(corners_px, dtype=np.float64).reshape(4, 1, 2)
    world = marker_corners_world(size_m)
    ippe_pts = (WORLD_TO_IPPE[:3, :3] @ world.T).T.reshape(4, 1, 3)
    count, rvecs, tvecs, _ = cv2.solvePnPGeneric(ippe_pts, image_pts, K, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    if count < 1:
        raise InputError("marker: the detected corners admit no pose (degenerate quadrilateral)")
    solutions = []
    for rvec, tvec in zip(rvecs, tvecs):
        projected, _ = cv2.projectPoints(ippe_pts, rvec, tvec, K, dist)
        solutions.append((_rms_px(projected, image_pts), rvec.reshape(3, 1), tvec.reshape(3, 1)))
    solutions.sort(key=lambda s: s[0])
    chosen_error, rvec, tvec = solutions[0]
    other_error = solutions[1][0] if len(solutions) > 1 else float("inf")

    rvec_lm, tvec_lm = cv2.solvePnPRefineLM(ippe_pts, image_pts, K, dist, rvec.copy(), tvec.copy())
    projected, _ = cv2.projectPoints(ippe_pts, rvec_lm, tvec_lm, K, dist)
    refined_error = _rms_px(projected, image_pts)
    if refined_error <= chosen_error:
        rvec, tvec, error = rvec_lm, tvec_lm, refined_error
    else:  # LM only ever stalls here, but never let it make things worse
        error = chosen_error

    ippe_to_camera = np.eye(4)
    ippe_to_camera[:3, :3] = cv2.Rodrigues(rvec)[0]
    ippe_to_camera[:3, 3] = tvec.ravel()
    return MarkerPose(
        world_to_camera=ippe_to_camera @ WORLD_TO_IPPE,
        reprojection_error_px=error,
        ippe_errors_px=(chosen_error, other_error),
    )


@dataclass(frozen=True)
class PoseResult:
    """Camera pose recovered from a marker. See :mod:`deltafield.capture.marker` for the world frame."""

    world_to_camera: np.ndarray  # 4x4, world (marker) -> OpenCV camera
    reprojection_error_px: float  # RMS corner distance after refinement
    ippe_errors_px: tuple[float, float]  # RMS of the chosen and the rejected IPPE solution
    corners_px: np.ndarray  # (4, 2) detected corners, order CORNER_NAMES
    corners_world_m: np.ndarray  # (4, 3) the same corners in the world
    marker_size_m: float
    marker_description: str
    bit_errors: int | None
    K: np.ndarray
    distortion: np.ndarray
    image_size: tuple[int, int]  # (width, height)
    image_name: str

    @property
    def camera_to_world(self) -> np.ndarray:
        return np.linalg.inv(self.world_to_camera)

    @property
    def camera_centre_world_m(self) -> np.ndarray:
        r, t = self.world_to_camera[:3, :3], self.world_to_camera[:3, 3]
        return -r.T @ t

    @property
    def camera_height_m(self) -> float:
        """Height of the camera above the marker plane (world y)."""
        return float(self.camera_centre_world_m[1])

    @property
    def viewing_angle_deg(self) -> float:
        """Angle between the camera's optical axis and straight down onto the marker."""
        forward_world = self.world_to_camera[2, :3]  # camera +z in world coordinates
        return math.degrees(math.acos(float(np.clip(-forward_world[1], -1.0, 1.0))))

    def to_json(self) -> dict:
        centre = self.camera_centre_world_m
        return {
            "image": self.image_name,
            "marker": self.marker_description,
            "marker_size_m": self.marker_size_m,
            "world_frame": (
                "marker frame: origin at the marker centre, +x along the pattern's image x (right), "
                "+y up out of the printed side, +z along the pattern's image y (down); right-handed; marker in y = 0"
            ),
            "world_to_camera": self.world_to_camera.tolist(),
            "camera_position_world_m": centre.tolist(),
            "camera_height_m": self.camera_height_m,
            "distance_to_marker_m": float(np.linalg.norm(centre)),
            "viewing_angle_from_vertical_deg": self.viewing_angle_deg,
            "reprojection_error_px": self.reprojection_error_px,
            "ippe_reprojection_errors_px": {"chosen": self.ippe_errors_px[0], "rejected": _json_number(self.ippe_errors_px[1])},
            "corner_order": list(CORNER_NAMES),
            "corners_px": self.corners_px.tolist(),
            "corners_world_m": self.corners_world_m.tolist(),
            "bit_errors": self.bit_errors,
            "image_size": list(self.image_size),
            "camera_matrix": self.K.tolist(),
            "distortion": self.distortion.tolist(),
        }


def _json_number(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def check_marker_size(size_m: float) -> float:
    try:
        size = float(size_m)
    except (TypeError, ValueError):
        raise InputError(f"marker size: {size_m!r} is not a number of metres") from None
    if not math.isfinite(size) or size <= 0.0:
        raise InputError(f"marker size: side length must be a positive number of metres, got {size_m!r}")
    if size > _MAX_PLAUSIBLE_SIZE_M:
        raise InputError(
            f"marker size: {size} m is not plausible for a printed marker; give the side length in metres (e.g. 0.1 for 10 cm)"
        )
    return size


def read_photo(image: "str | Path | np.ndarray") -> tuple[np.ndarray, str]:
    """(8-bit BGR image, name for messages) from a path or an array (grey, BGR or BGRA)."""
    import cv2

    if isinstance(image, np.ndarray):
        array, name = image, "image"
    else:
        path = Path(image)
        if not path.is_file():
            raise InputError(f"{path}: image file not found")
        array = cv2.imread(str(path), cv2.IMREAD_COLOR)  # 16-bit files come back scaled to 8 bits
        if array is None:
            raise InputError(f"{path}: not a readable image")
        name = str(path)
    if array.dtype != np.uint8:
        raise InputError(f"{name}: marker tracking needs an 8-bit image, got {array.dtype}")
    if array.ndim == 2:
        array = cv2.cvtColor(array, cv2.COLOR_GRAY2BGR)
    elif array.shape[2] == 4:
        array = cv2.cvtColor(array, cv2.COLOR_BGRA2BGR)
    return np.ascontiguousarray(array), name


def pose_from_marker(
    image: "str | Path | np.ndarray",
    calibration: "str | Path | tuple[np.ndarray, np.ndarray]",
    marker: "str | Path | MarkerSpec",
    size_m: float,
    *,
    image_name: str | None = None,
) -> PoseResult:
    """Camera pose (world = marker frame) from a photo showing the marker.

    ``image``: path of the photo, or an 8-bit BGR/grey array (``image_name``
    then names it in messages). ``calibration``:
    an OpenCV FileStorage file or (K 3x3, distortion). ``marker``: a spec as
    for :func:`parse_marker_spec` or a parsed marker. ``size_m``: side length
    of the marker's black square in metres.
    """
    import cv2

    size = check_marker_size(size_m)
    if isinstance(calibration, (str, Path)):
        K, dist = read_calibration(calibration)
        calibration_name = str(calibration)
    else:
        K = np.asarray(calibration[0], dtype=np.float64).reshape(3, 3)
        dist = np.asarray(calibration[1], dtype=np.float64).ravel()
        calibration_name = "calibration"
    marker_spec = parse_marker_spec(marker)
    bgr, read_name = read_photo(image)
    image_name = image_name or read_name
    height, width = bgr.shape[:2]
    cx, cy = K[0, 2], K[1, 2]
    if not (0.0 <= cx <= width and 0.0 <= cy <= height):
        raise InputError(
            f"{calibration_name}: camera matrix: principal point ({cx:g}, {cy:g}) lies outside the "
            f"{width}x{height} image {image_name}; the calibration is for another resolution"
        )
    grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    detection = detect_marker(grey, K, dist, marker_spec, image_name=image_name)
    pose = solve_marker_pose(detection.corners_px, K, dist, size)
    return PoseResult(
        world_to_camera=pose.world_to_camera,
        reprojection_error_px=pose.reprojection_error_px,
        ippe_errors_px=pose.ippe_errors_px,
        corners_px=detection.corners_px,
        corners_world_m=marker_corners_world(size),
        marker_size_m=size,
        marker_description=marker_spec.description,
        bit_errors=detection.bit_errors,
        K=K,
        distortion=dist,
        image_size=(width, height),
        image_name=image_name,
    )
