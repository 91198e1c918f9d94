"""Camera pose from a square marker in a photo.

The world frame is the marker's frame: origin at the centre of its black square, +x to
the right along the pattern's top edge (as in its image file), +y up out of the printed
side, +z down the pattern (right-handed). The marker lies in y = 0, so a mesh modelled
+y up stands on it. The pose is ``world_to_camera``, world to the OpenCV camera frame
(x right, y down, z forward): the [R | t] of ``cv2.solvePnP``. The corners' world
coordinates, ArUco's corner order and why this frame: docs/marker.md, "The world frame".

:mod:`.spec`: which marker to look for and how an argument names it; :mod:`.detection`:
its four corners in a photo; :mod:`.world`: those corners in the world, and world points
projected; :mod:`.pose`: the IPPE pose, its refinement and :func:`pose_from_marker` (photo
+ calibration -> pose), with :mod:`.uncertainty` (how well the corners fix it);
:mod:`.overlay`: the photo with the recovered pose drawn on it.
"""

from .detection import MarkerDetection, detect_marker
from .overlay import draw_overlay
from .pose import (
    CORNER_NAMES,
    WORLD_TO_IPPE,
    MarkerPose,
    PoseResult,
    check_marker_size,
    marker_corners_world,
    pose_from_marker,
    project_points,
    read_photo,
    solve_marker_pose,
)
from .spec import ArucoMarker, MarkerSpec, PatternMarker, load_pattern_marker, parse_marker_spec, pattern_from_cells

__all__ = [
    "CORNER_NAMES",
    "WORLD_TO_IPPE",
    "ArucoMarker",
    "MarkerDetection",
    "MarkerPose",
    "MarkerSpec",
    "PatternMarker",
    "PoseResult",
    "check_marker_size",
    "detect_marker",
    "draw_overlay",
    "load_pattern_marker",
    "marker_corners_world",
    "parse_marker_spec",
    "pattern_from_cells",
    "pose_from_marker",
    "project_points",
    "read_photo",
    "solve_marker_pose",
]
