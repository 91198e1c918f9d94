"""Camera pose from a square marker in a photo.

The world frame is the marker's frame. Seen from the front (the printed side),
with the pattern upright as in its image file (row 0 at the top):

* origin: the centre of the marker's black square;
* +x: along the pattern's image x, i.e. to the right, parallel to its top edge;
* +y: up, out of the printed side of the marker, towards the camera that sees it;
* +z: along the pattern's image y, i.e. down the pattern (x cross y = z, so the
  frame is right-handed).

The marker lies in the world plane y = 0, so a mesh modelled with +y up (the
validation scenes, the reconstructed desk ``plane.obj``) stands on it. World
position (x, 0, z) is the pattern's image position (u, v) scaled to metres and
centred. With s the marker side length (the outer edge of the black square):

=============================  =======================
pattern corner (image)         world corner (metres)
=============================  =======================
0 top-left     (u=0, v=0)      (-s/2, 0, -s/2)
1 top-right    (u=W, v=0)      (+s/2, 0, -s/2)
2 bottom-right (u=W, v=H)      (+s/2, 0, +s/2)
3 bottom-left  (u=0, v=H)      (-s/2, 0, +s/2)
=============================  =======================

ArUco markers follow the same rule with their canonical image (the one
``cv2.aruco.generateImageMarker`` draws); their corner order is the same.


The pose is ``world_to_camera``: a 4x4 matrix taking world points to the OpenCV
camera frame (x right, y down, z forward), exactly the [R | t] that
``cv2.solvePnP`` returns for the world corners above.

The package is split where a reader looks for the parts:

* :mod:`.spec`: which marker to look for (ArUco dictionary and id, or a custom
  pattern image) and how a command-line argument names it;
* :mod:`.detection`: finding the marker's four corners in a photo (ArUco
  detector, dark quads read cell by cell for a pattern, edge-line refinement);
* :mod:`.pose`: the marker corners in the world, the IPPE pose and its
  refinement, and :func:`pose_from_marker` (photo + calibration -> pose);
* :mod:`.overlay`: the photo with the recovered pose drawn on it.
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
