"""Camera pose from the marker: IPPE and refinement, the photo-to-pose pipeline.

The world frame is the marker's frame, as described in :mod:`deltafield.capture.marker`;
its corners in numbers and the projection of world points are :mod:`.world`.
:func:`solve_marker_pose` takes the four detected corners to a ``world_to_camera``
pose (both IPPE solutions, the better one refined, with its
:class:`~.uncertainty.PoseUncertainty`); :func:`pose_from_marker` runs the whole
chain for a photo, a calibration and a marker spec and returns a :class:`PoseResult`.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
import numpy as np

from ...errors import InputError
from ...imageio import decode_image
from ..calibration import fit_intrinsics_to_image, read_camera_calibration
from .detection import detect_marker
from .spec import MarkerSpec, parse_marker_spec
# Re-exported: imported from here (scripts/, deltafield.capture.marker).
from .uncertainty import (AMBIGUITY_CHI2, MIN_CORNER_SIGMA_PX, PoseUncertainty,  # noqa: F401
                          json_number, pose_uncertainty, rotation_angle_deg)
from .world import CORNER_NAMES, WORLD_TO_IPPE, marker_corners_world, project_points  # noqa: F401

_MAX_PLAUSIBLE_SIZE_M = 10.0
# Below a millimetre no printer makes a marker's cells nor a camera resolves them
# (and the pose's arithmetic loses its digits well before float's smallest numbers).
_MIN_PLAUSIBLE_SIZE_M = 1e-3


def _rms_px(predicted: np.ndarray, observed: np.ndarray) -> float:
    """Root mean square of the per-corner pixel distance."""
    d = np.asarray(predicted, dtype=np.float64).reshape(-1, 2) - np.asarray(observed, dtype=np.float64).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


@dataclass(frozen=True)
class MarkerPose:
    world_to_camera: np.ndarray
    reprojection_error_px: float
    ippe_errors_px: tuple[float, float]  # (chosen solution, the other one), before refinement
    uncertainty: PoseUncertainty | None = None  # None only where made by hand


def solve_marker_pose(corners_px: np.ndarray, K: np.ndarray, dist: np.ndarray, size_m: float) -> MarkerPose:
    """World-to-camera pose from the 4 marker corners (TL, TR, BR, BL; distorted pixels).

    IPPE gives both poses a planar square can have (the tilt ambiguity); both
    are refined by Levenberg-Marquardt and the one whose corners reproject
    closer wins. The result carries its :class:`PoseUncertainty`.
    """
    import cv2

    image_pts = np.ascontiguousarray(corners_px, dtype=np.float64).reshape(4, 1, 2)
    world = marker_corners_world(size_m)
    ippe_pts = (WORLD_TO_IPPE[:3, :3] @ world.T).T.reshape(4, 1, 3)
    count, rvecs, tvecs, _ = cv2.solvePnPGeneric(ippe_pts, image_pts, K, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    if count < 1:
        raise InputError("marker: the detected corners admit no pose (degenerate quadrilateral)")
    # Each IPPE pose refined by Levenberg-Marquardt (never made worse: LM only
    # ever stalls here); the better refined fit is the pose, the other the alternative.
    solutions = []
    for rvec, tvec in zip(rvecs, tvecs):
        rvec, tvec = rvec.reshape(3, 1), tvec.reshape(3, 1)
        projected, _ = cv2.projectPoints(ippe_pts, rvec, tvec, K, dist)
        ippe_error = _rms_px(projected, image_pts)
        rvec_lm, tvec_lm = cv2.solvePnPRefineLM(ippe_pts, image_pts, K, dist, rvec.copy(), tvec.copy())
        projected, _ = cv2.projectPoints(ippe_pts, rvec_lm, tvec_lm, K, dist)
        refined_error = _rms_px(projected, image_pts)
        if refined_error <= ippe_error:
            rvec, tvec = rvec_lm, tvec_lm
        solutions.append((min(refined_error, ippe_error), ippe_error, _ippe_pose_to_world(rvec, tvec)))
    solutions.sort(key=lambda sol: sol[0])
    error, chosen_ippe_error, world_to_camera = solutions[0]
    other_error, other_ippe_error, alternative = solutions[1] if len(solutions) > 1 else (math.inf, math.inf, None)
    uncertainty = pose_uncertainty(world_to_camera, corners_px, K, dist, size_m, error,
                                   alternative_world_to_camera=alternative, alternative_error_px=other_error)
    return MarkerPose(
        world_to_camera=world_to_camera,
        reprojection_error_px=error,
        ippe_errors_px=(chosen_ippe_error, other_ippe_error),
        uncertainty=uncertainty,
    )


def _ippe_pose_to_world(rvec, tvec) -> np.ndarray:
    import cv2

    ippe_to_camera = np.eye(4)
    ippe_to_camera[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))[0]
    ippe_to_camera[:3, 3] = np.asarray(tvec, dtype=np.float64).ravel()
    return ippe_to_camera @ WORLD_TO_IPPE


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
    uncertainty: PoseUncertainty | None = None
    calibration_image_size: tuple[int, int] | None = None  # what the calibration file records, if anything
    notes: tuple[str, ...] = ()  # the notes and warnings raised on the way (intrinsics scaled, tilt ambiguous)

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
            "ippe_reprojection_errors_px": {"chosen": self.ippe_errors_px[0], "rejected": json_number(self.ippe_errors_px[1])},
            "corner_order": list(CORNER_NAMES),
            "corners_px": self.corners_px.tolist(),
            "corners_world_m": self.corners_world_m.tolist(),
            "bit_errors": self.bit_errors,
            "image_size": list(self.image_size),
            "calibration_image_size": None if self.calibration_image_size is None else list(self.calibration_image_size),
            "camera_matrix": self.K.tolist(),
            "distortion": self.distortion.tolist(),
            "uncertainty": None if self.uncertainty is None else self.uncertainty.to_json(),
            "notes": list(self.notes),
        }


def check_marker_size(size_m: float) -> float:
    try:
        size = float(size_m)
    except (TypeError, ValueError):
        raise InputError(f"marker size: {size_m!r} is not a number of metres") from None
    if not math.isfinite(size) or size <= 0.0:
        raise InputError(f"marker size: side length must be a positive number of metres, got {size_m!r}")
    if not _MIN_PLAUSIBLE_SIZE_M <= size <= _MAX_PLAUSIBLE_SIZE_M:
        raise InputError(
            f"marker size: {size:g} m is not plausible for a printed marker; give the side length in metres (e.g. 0.1 for 10 cm)"
        )
    return size


_LENGTH_UNITS_M = {"m": 1.0, "cm": 0.01, "mm": 0.001}
_LENGTH = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(m|cm|mm)?\s*$")
# A camera farther than this from a marker it tracks: the marker's size was given
# in the wrong unit (at 20 m a 10 cm marker is 3 px across for a 640-px webcam).
MAX_PLAUSIBLE_CAMERA_DISTANCE_M = 20.0


def parse_length_m(text: str, field: str = "--size") -> tuple[float, bool]:
    """(metres, whether a unit was written) from ``0.1``, ``0.1m``, ``10cm`` or ``100mm``.

    A bare number is metres; the flag tells :func:`check_camera_distance` whether
    the user chose the unit or may have meant centimetres.
    """
    match = _LENGTH.match(str(text))
    if match is None:
        raise InputError(f"{field}: {text!r} is not a length (a number of metres, or with a unit: 0.1m, 10cm, 100mm)")
    unit = match.group(2)
    value = float(match.group(1)) * _LENGTH_UNITS_M[unit or "m"]
    return value, unit is not None


def check_camera_distance(result: "PoseResult", size_text: str, field: str = "--size") -> None:
    """InputError when a marker size given without a unit puts the camera implausibly far away.

    The distance follows from the marker's size in the photo: a size meant in
    centimetres but read as metres puts the camera 100 times too far.
    """
    distance = float(np.linalg.norm(result.camera_centre_world_m))
    if distance <= MAX_PLAUSIBLE_CAMERA_DISTANCE_M:
        return
    side_px = float(np.linalg.norm(result.corners_px - np.roll(result.corners_px, -1, axis=0), axis=1).mean())
    size_text = str(size_text).strip()
    raise InputError(
        f"{field}: a {result.marker_size_m:g} m marker, {side_px:.0f} px across in {result.image_name}, puts the camera "
        f"{distance:.0f} m away; a bare number is metres: write {size_text}cm or {size_text}mm if that is what it "
        f"is, or {size_text}m to keep it"
    )


def read_photo(image: "str | Path | np.ndarray") -> tuple[np.ndarray, str]:
    """(8-bit BGR image, name for messages) from a path or an array (grey, BGR or BGRA)."""
    import cv2

    if isinstance(image, np.ndarray):
        array, name = image, "image"
    else:
        path = Path(image)
        array = decode_image(path, cv2.IMREAD_COLOR)  # 16-bit files come back scaled to 8 bits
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
    calibration_image_size: tuple[int, int] | None = None,
    calibration_name: str | None = None,
    warn: bool = True,
) -> PoseResult:
    """Camera pose (world = marker frame) from a photo showing the marker.

    ``image``: path of the photo, or an 8-bit BGR/grey array (``image_name``
    then names it in messages). ``calibration``:
    an OpenCV FileStorage file or (K 3x3, distortion). ``marker``: a spec as
    for :func:`parse_marker_spec` or a parsed marker. ``size_m``: side length
    of the marker's black square in metres.

    The calibration is fitted to the photo's size
    (:func:`deltafield.capture.calibration.fit_intrinsics_to_image`): a file's recorded
    image size, or ``calibration_image_size`` for a (K, distortion) pair (named
    ``calibration_name`` in messages). Notes and warnings (intrinsics scaled, principal
    point off-centre, the tilt ambiguous) are raised with :func:`warnings.warn` unless
    ``warn`` is False (a caller tracking many frames); either way they are in the
    result's ``notes``.
    """
    import cv2

    size = check_marker_size(size_m)
    if isinstance(calibration, (str, Path)):
        read = read_camera_calibration(calibration)
        K, dist, calibrated_size = read.K, read.distortion, read.image_size
        calibration_name = str(calibration)
    else:
        K = np.asarray(calibration[0], dtype=np.float64).reshape(3, 3)
        dist = np.asarray(calibration[1], dtype=np.float64).ravel()
        calibrated_size = calibration_image_size
        calibration_name = calibration_name or "calibration"
    marker_spec = parse_marker_spec(marker)
    bgr, read_name = read_photo(image)
    image_name = image_name or read_name
    height, width = bgr.shape[:2]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        K = fit_intrinsics_to_image(K, calibrated_size, width, height, calibration_name=calibration_name,
                                    image_name=image_name)
    raised = [(w.category, str(w.message)) for w in caught]
    grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    detection = detect_marker(grey, K, dist, marker_spec, image_name=image_name)
    pose = solve_marker_pose(detection.corners_px, K, dist, size)
    if pose.uncertainty is not None and pose.uncertainty.ambiguous:
        raised.append((UserWarning, f"{image_name}: " + pose.uncertainty.ambiguity_message(pose.reprojection_error_px)))
    if warn:
        for category, message in raised:
            warnings.warn(category(message), stacklevel=2)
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
        uncertainty=pose.uncertainty,
        calibration_image_size=calibrated_size,
        notes=tuple(message for _, message in raised),
    )
