"""How well four marker corners fix a camera pose (:class:`PoseUncertainty`, made by
:func:`pose_uncertainty` for :func:`deltafield.capture.marker.pose.solve_marker_pose`):
one sigma of the camera's position, distance and rotation from the corners' noise,
and whether IPPE's other pose (the tilt mirrored) fits the corners as well (docs/marker.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .world import marker_corners_world, project_points

# Corner noise assumed at the least when the pose's uncertainty is estimated: four
# corners fix six pose parameters with only two degrees of freedom to spare, so
# the residual alone can come out near zero by chance. On synthetic photos the
# detector's corners are within 0.01-0.1 px of the truth (docs/marker.md).
MIN_CORNER_SIGMA_PX = 0.1
# The two IPPE poses are told apart when the worse one's squared residual exceeds
# the better one's by more than this many corner-noise variances (3 sigma).
AMBIGUITY_CHI2 = 9.0


@dataclass(frozen=True)
class PoseUncertainty:
    """How well four corners fix the pose: one sigma, world axes, from the corners' noise.

    ``corner_sigma_px`` is the corner noise assumed: the residual's (sqrt(2) x the RMS
    reprojection error, as 8 coordinates fit 6 parameters), at least
    :data:`MIN_CORNER_SIGMA_PX`; the pose's covariance is ``sigma^2 (J^T J)^-1`` with J the
    corners' Jacobian. ``alternative_*``: IPPE's other pose (the tilt mirrored about the
    line of sight) and how far it is from the chosen one; ``ambiguous`` when its corners fit
    within noise (:data:`AMBIGUITY_CHI2`), so that nothing in the photo tells the two apart,
    and it lies outside the chosen pose's 2-sigma region (inside, the sigmas cover it).
    """

    corner_sigma_px: float
    camera_position_sigma_m: np.ndarray  # (3,) along world x, y, z
    distance_sigma_m: float  # along the line from the marker centre to the camera
    rotation_sigma_deg: float  # RMS angle of the rotation error
    alternative_error_px: float  # RMS reprojection error of IPPE's other pose, refined (inf: none)
    alternative_camera_offset_m: float  # its camera centre's distance from the chosen one's
    alternative_rotation_deg: float  # the rotation between the two
    ambiguous: bool

    @property
    def camera_position_sigma_total_m(self) -> float:
        return float(np.linalg.norm(self.camera_position_sigma_m))

    def to_json(self) -> dict:
        return {
            "corner_sigma_px": self.corner_sigma_px,
            "camera_position_sigma_m": [json_number(x) for x in self.camera_position_sigma_m],
            "camera_position_sigma_total_m": json_number(self.camera_position_sigma_total_m),
            "distance_sigma_m": json_number(self.distance_sigma_m),
            "rotation_sigma_deg": json_number(self.rotation_sigma_deg),
            "ambiguous": self.ambiguous,
            "alternative_pose": {
                "reprojection_error_px": json_number(self.alternative_error_px),
                "camera_offset_m": json_number(self.alternative_camera_offset_m),
                "rotation_deg": json_number(self.alternative_rotation_deg),
            },
            "note": ("one sigma from the corners' noise (corner_sigma_px) through the pose's Jacobian; "
                     "ambiguous: IPPE's other pose (the tilt mirrored) fits the corners within noise and lies "
                     "outside two sigmas of this one"),
        }

    def ambiguity_message(self, chosen_error_px: float) -> str:
        return (
            f"marker: the tilt is ambiguous: the two planar poses fit the corners equally well within noise "
            f"({chosen_error_px:.3f} and {self.alternative_error_px:.3f} px RMS, corner noise {self.corner_sigma_px:.2f} px); "
            f"the other one puts the camera {1000 * self.alternative_camera_offset_m:.0f} mm and "
            f"{self.alternative_rotation_deg:.1f} deg away. View the marker more obliquely or from closer"
        )


def pose_uncertainty(
    world_to_camera: np.ndarray,
    corners_px: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    size_m: float,
    reprojection_error_px: float,
    *,
    alternative_world_to_camera: np.ndarray | None,
    alternative_error_px: float,
) -> PoseUncertainty:
    """The :class:`PoseUncertainty` of a marker pose fitted to ``corners_px``."""
    import cv2

    world = marker_corners_world(size_m)
    rotation, t = world_to_camera[:3, :3], world_to_camera[:3, 3]

    def perturbed(p: np.ndarray) -> np.ndarray:
        # A small rotation (camera frame, applied after the pose) and a translation.
        m = world_to_camera.copy()
        m[:3, :3] = cv2.Rodrigues(p[:3].reshape(3, 1))[0] @ rotation
        m[:3, 3] = t + p[3:]
        return m

    def centre(m: np.ndarray) -> np.ndarray:
        return -m[:3, :3].T @ m[:3, 3]

    steps = np.array([1e-6] * 3 + [1e-6 * max(float(np.linalg.norm(t)), 1e-3)] * 3)
    j_corners = np.empty((8, 6))
    j_centre = np.empty((3, 6))
    for i, h in enumerate(steps):
        e = np.zeros(6)
        e[i] = h
        plus, minus = perturbed(e), perturbed(-e)
        j_corners[:, i] = (project_points(world, plus, K, dist) - project_points(world, minus, K, dist)).ravel() / (2 * h)
        j_centre[:, i] = (centre(plus) - centre(minus)) / (2 * h)
    sigma = max(math.sqrt(2.0) * float(reprojection_error_px), MIN_CORNER_SIGMA_PX)
    normal = j_corners.T @ j_corners
    if np.linalg.cond(normal) > 1e15:  # the corners do not fix the pose at all
        covariance = np.full((6, 6), np.inf)
    else:
        covariance = sigma**2 * np.linalg.inv(normal)
    centre_cov = j_centre @ covariance @ j_centre.T
    c = centre(world_to_camera)
    towards = c / max(float(np.linalg.norm(c)), 1e-12)
    position_sigma = np.sqrt(np.clip(np.diag(centre_cov), 0.0, None))
    distance_sigma = math.sqrt(max(float(towards @ centre_cov @ towards), 0.0))
    rotation_sigma = math.degrees(math.sqrt(max(float(np.trace(covariance[:3, :3])), 0.0)))

    chosen, other = reprojection_error_px, alternative_error_px
    if alternative_world_to_camera is None or not math.isfinite(other):
        offset = angle = math.inf
        ambiguous = False
    else:
        offset = float(np.linalg.norm(centre(alternative_world_to_camera) - c))
        angle = rotation_angle_deg(alternative_world_to_camera[:3, :3] @ rotation.T)
        # Sum of squared corner residuals (4 corners) against the noise. An
        # alternative inside the 2-sigma region (a near-frontal view's mirrored
        # tilt) is no second answer: the sigmas already say how far off it may be.
        fits_as_well = 4.0 * (other**2 - chosen**2) / sigma**2 < AMBIGUITY_CHI2
        outside = angle > 2.0 * rotation_sigma or offset > 2.0 * float(np.linalg.norm(position_sigma))
        ambiguous = bool(fits_as_well and outside)
    return PoseUncertainty(
        corner_sigma_px=sigma,
        camera_position_sigma_m=position_sigma,
        distance_sigma_m=distance_sigma,
        rotation_sigma_deg=rotation_sigma,
        alternative_error_px=other,
        alternative_camera_offset_m=offset,
        alternative_rotation_deg=angle,
        ambiguous=ambiguous,
    )


def rotation_angle_deg(rotation: np.ndarray) -> float:
    """Angle of a rotation matrix, degrees."""
    return math.degrees(math.acos(float(np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0))))


def json_number(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None
