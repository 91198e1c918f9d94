"""Finding the marker in the image: its four corners, to a fraction of a pixel.

ArUco markers are found by OpenCV's detector. A custom pattern is looked for
among the dark convex quadrilaterals of the image; each is read cell by cell
(through the lens model) in its four rotations and kept if it matches the
pattern closely enough. Either way the corners are then refined as the
intersections of straight lines fitted to the marker's four outer edges.
"""

from __future__ import annotations

from dataclasses import dataclass
import numpy as np

from ...errors import InputError
from .spec import ArucoMarker, MarkerSpec, PatternMarker, aruco_dictionary

# A marker needs this many pixels per cell for its cells to be read at all ...
_MIN_CELL_PX = 2.5
# ... and this many to be read reliably: a candidate with smaller cells that reads
# wrong is reported as too small, not as a different pattern.
_READABLE_CELL_PX = 4.0
# Dark quadrilaterals with a side shorter than this are not looked at.
_MIN_QUAD_SIDE_PX = 8.0
# Sub-samples per cell side when reading a cell's brightness; they sit in the
# middle of the cell so a slightly misplaced corner does not blur neighbours in.
_CELL_SAMPLE_OFFSETS = (-0.25, 0.0, 0.25)
# The dark class of a marker's cells must be this much darker (8-bit grey
# levels) than the bright class, or the quad is a smooth dark patch, not a marker.
_MIN_CELL_CONTRAST = 20.0


def undistort_to_normalized(points_px: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Distorted pixels -> ideal normalized camera coordinates (x/z, y/z), iterated to convergence."""
    import cv2

    src = np.asarray(points_px, dtype=np.float64).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-12)
    if hasattr(cv2, "undistortPointsIter"):  # OpenCV 4.x spells the iterative form this way
        out = cv2.undistortPointsIter(src, K, dist, None, None, criteria)
    else:  # OpenCV 5 folded the criteria into undistortPoints
        out = cv2.undistortPoints(src, K, dist, criteria=criteria)
    return out.reshape(-1, 2)


def normalized_to_pixels(points_norm: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    import cv2

    pts = np.concatenate([points_norm, np.ones((len(points_norm), 1))], axis=1).reshape(-1, 1, 3)
    out, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, dist)
    return out.reshape(-1, 2)


@dataclass(frozen=True)
class MarkerDetection:
    """Where the marker is in the image.

    ``corners_px``: (4, 2) distorted pixel positions of the pattern's top-left,
    top-right, bottom-right and bottom-left corners (pixel centres at integers).
    ``bit_errors``: cells read differently from the pattern (None for ArUco).
    """

    corners_px: np.ndarray
    bit_errors: int | None


def detect_marker(
    grey: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    marker: MarkerSpec,
    *,
    image_name: str = "image",
) -> MarkerDetection:
    """Find ``marker`` in an 8-bit grey image; InputError naming image and marker if absent."""
    if isinstance(marker, ArucoMarker):
        return _detect_aruco(grey, K, dist, marker, image_name)
    return _detect_pattern(grey, K, dist, marker, image_name)


def _detect_aruco(grey: np.ndarray, K: np.ndarray, dist: np.ndarray, marker: ArucoMarker, image_name: str) -> MarkerDetection:
    import cv2

    dictionary = aruco_dictionary(marker.dictionary_name)
    if hasattr(cv2.aruco, "DetectorParameters_create"):  # OpenCV < 4.7
        params = cv2.aruco.DetectorParameters_create()
    else:
        params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    if hasattr(cv2.aruco, "ArucoDetector"):  # OpenCV >= 4.7, and 5.x
        corners, ids, _ = cv2.aruco.ArucoDetector(dictionary, params).detectMarkers(grey)
    else:
        corners, ids, _ = cv2.aruco.detectMarkers(grey, dictionary, parameters=params)
    found = [] if ids is None else [(int(i), np.asarray(c, dtype=np.float64).reshape(4, 2)) for i, c in zip(ids.ravel(), corners)]
    if marker.marker_id is not None:
        matching = [c for i, c in found if i == marker.marker_id]
    else:
        distinct = sorted({i for i, _ in found})
        if len(distinct) > 1:
            raise InputError(
                f"{image_name}: marker {marker.description}: several ids in view ({', '.join(map(str, distinct))}); "
                f"name one, e.g. {marker.dictionary_name}:{distinct[0]}"
            )
        matching = [c for _, c in found]
    if not matching:
        if found:
            detail = f" (ids in view: {', '.join(str(i) for i in sorted({i for i, _ in found}))})"
        else:
            # OpenCV's detector says nothing of what it saw: a marker of a few pixels
            # a cell is there but unreadable, which a dark quadrilateral shows.
            cells = dictionary.markerSize + 2  # the code and its one-cell border
            small = [q for q in _dark_quads(grey, min_side_px=max(_MIN_QUAD_SIDE_PX, cells))
                     if _shortest_side_px(q) < _READABLE_CELL_PX * cells]
            detail = f" ({_too_small(small, cells, 'ArUco marker')})" if small else ""
        raise InputError(f"{image_name}: marker {marker.description}: not found in the image{detail}")
    # The same id twice (a reflection, a second print): the largest is the
    # closest and gives the most precise pose.
    best = max(matching, key=lambda c: abs(_signed_area(c)))
    # ArUco's border is one cell wide, whatever the dictionary's bit count.
    cell_px = _shortest_side_px(best) / (dictionary.markerSize + 2)
    best = _refine_corners_along_edges(grey, best, K, dist, search_px=_edge_search_px(cell_px))
    return MarkerDetection(corners_px=best, bit_errors=None)


def _detect_pattern(grey: np.ndarray, K: np.ndarray, dist: np.ndarray, marker: PatternMarker, image_name: str) -> MarkerDetection:
    n = marker.cells_per_side
    quads = _dark_quads(grey, min_side_px=max(_MIN_QUAD_SIDE_PX, n))
    readable = [q for q in quads if _shortest_side_px(q) >= _MIN_CELL_PX * n]
    too_small = [q for q in quads if _shortest_side_px(q) < _MIN_CELL_PX * n]
    best: tuple[int, float, np.ndarray] | None = None  # (bit errors, -area, corners)
    closest: tuple[int, np.ndarray] | None = None  # (bit errors, corners) of the best that failed
    for quad in readable:
        corners = _refine_corners(grey, quad, marker)
        decoded = _decode_pattern(grey, corners, K, dist, marker)
        if decoded is None:
            continue
        errors, ordered = decoded
        if errors > marker.max_bit_errors:
            if closest is None or errors < closest[0]:
                closest = (errors, ordered)
            continue
        key = (errors, -abs(_signed_area(ordered)))
        if best is None or key < best[:2]:
            best = (*key, ordered)
    if best is None:
        raise InputError(f"{image_name}: marker {marker.description}: not found in the image "
                         f"({_why_not_found(len(readable), closest, too_small, marker)})")
    corners = best[2]
    cell_px = _shortest_side_px(corners) / n
    corners = _refine_corners_along_edges(grey, corners, K, dist, search_px=_edge_search_px(cell_px * marker.border_rings))
    return MarkerDetection(corners_px=corners, bit_errors=best[0])


def _why_not_found(examined: int, closest, too_small: list[np.ndarray], marker: PatternMarker) -> str:
    """What the search saw: a candidate that reads wrong, or only candidates too small to read."""
    n = marker.cells_per_side
    if closest is not None and _shortest_side_px(closest[1]) / n >= _READABLE_CELL_PX:
        return (f"{examined} dark quadrilaterals examined; the closest had {closest[0]} of {marker.cells.size} "
                f"cells wrong, at most {marker.max_bit_errors} allowed")
    # Cells of a few pixels blur into their neighbours: a wrong read there says
    # nothing about the pattern, only that it is too small in the photo.
    small = too_small + ([] if closest is None else [closest[1]])
    if not small:
        return f"{examined} dark quadrilaterals examined"
    return _too_small(small, n, "pattern")


def _too_small(quads: list[np.ndarray], cells_per_side: int, kind: str) -> str:
    """The message for a marker that may be in view but too small to decode."""
    largest = max(quads, key=_shortest_side_px)
    sides = np.linalg.norm(largest - np.roll(largest, -1, axis=0), axis=1)
    return (f"no dark quadrilateral large enough to decode: the largest is {sides.max():.0f} x {sides.min():.0f} px, "
            f"{sides.min() / cells_per_side:.1f} px per cell of this {cells_per_side}-cell {kind}; it needs at least "
            f"{_READABLE_CELL_PX:g} px per cell ({_READABLE_CELL_PX * cells_per_side:.0f} px a side): if that is the "
            "marker, it is too small to decode, move the camera closer or print it larger")


def _shortest_side_px(corners: np.ndarray) -> float:
    return float(np.linalg.norm(corners - np.roll(corners, -1, axis=0), axis=1).min())


def _edge_search_px(border_px: float) -> float:
    """How far across an edge to look for it: within the black border, and a few pixels at most."""
    return float(np.clip(0.4 * border_px, 1.0, 4.0))


def _signed_area(corners: np.ndarray) -> float:
    """Shoelace area; positive when the corners run clockwise on screen (y down)."""
    x, y = corners[:, 0], corners[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _dark_quads(grey: np.ndarray, min_side_px: float) -> list[np.ndarray]:
    """Convex 4-gons outlining dark regions, corners clockwise on screen (float, approximate)."""
    import cv2

    height, width = grey.shape
    longest = max(height, width)
    binaries = []
    # Local thresholds at a few scales: a small window finds a small or
    # unevenly lit marker, a large one a marker that fills the view. Otsu's
    # global threshold catches a big marker under even light.
    for fraction in (0.02, 0.06, 0.15):
        block = max(3, int(fraction * longest) | 1)
        binaries.append(cv2.adaptiveThreshold(grey, 255, cv2.ADAPTIVE_THRESH_MEAN_C, cv2.THRESH_BINARY_INV, block, 7))
    binaries.append(cv2.threshold(grey, 0, 255, cv2.THRESH_BINARY_INV | cv2.THRESH_OTSU)[1])

    quads: list[np.ndarray] = []
    for binary in binaries:
        contours = cv2.findContours(binary, cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)[-2]  # 3.x returned 3 values
        for contour in contours:
            perimeter = cv2.arcLength(contour, True)
            if perimeter < 4 * min_side_px:
                continue
            # 3 % of the perimeter tolerates the slight bow lens distortion
            # gives straight edges, yet keeps a pentagon a pentagon.
            poly = cv2.approxPolyDP(contour, 0.03 * perimeter, True).reshape(-1, 2)
            if len(poly) != 4 or not cv2.isContourConvex(poly.reshape(-1, 1, 2)):
                continue
            sides = np.linalg.norm(poly - np.roll(poly, -1, axis=0), axis=1)
            if sides.min() < min_side_px:
                continue
            # A quad cut by the image edge has a false corner there.
            if poly[:, 0].min() <= 1 or poly[:, 1].min() <= 1 or poly[:, 0].max() >= width - 2 or poly[:, 1].max() >= height - 2:
                continue
            quad = poly.astype(np.float64)
            if _signed_area(quad) < 0:
                quad = quad[::-1].copy()
            quads.append(quad)
    return quads


def _refine_corners(grey: np.ndarray, quad: np.ndarray, marker: PatternMarker) -> np.ndarray:
    """cornerSubPix on each corner, with a window that stays inside the black border.

    A window reaching past the border into the pattern's inner cells would
    pull the corner towards their edges, so it spans at most ~0.8 of the
    border's width.
    """
    import cv2

    cell_px = _shortest_side_px(quad) / marker.cells_per_side
    half_window = int(np.clip(0.4 * cell_px * marker.border_rings, 2, 10))
    pts = quad.astype(np.float32).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 0.001)
    cv2.cornerSubPix(grey, pts, (half_window, half_window), (-1, -1), criteria)
    refined = pts.reshape(4, 2).astype(np.float64)
    # A corner that wandered off (a neighbouring edge took over) keeps the
    # contour's estimate; it is still good enough to read the cells.
    moved = np.linalg.norm(refined - quad, axis=1)
    refined[moved > 2.0 * half_window] = quad[moved > 2.0 * half_window]
    return refined


# Edge points are found on profiles sampled this finely across the edge, ...
_EDGE_STEP_PX = 0.125
# ... and up to this far beyond the search range, so that an edge near its end is
# still seen whole (a blurred step spreads over +-3 sigma).
_EDGE_MARGIN_PX = 4.0
# Gradient samples below this fraction of an edge's peak are noise, not edge.
_EDGE_FLOOR = 0.2


def edge_offsets_px(
    smooth: np.ndarray, base_px: np.ndarray, normal: np.ndarray, search_px: float, polarity: int = -1
) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel position of a step edge along ``normal`` from each of ``base_px`` ((n, 2) pixels).

    The edge is the one with the steepest step within +-``search_px`` (``polarity`` -1:
    bright to dark along ``normal``, +1: dark to bright, 0: either); its position is
    the centroid of the gradient over the whole step (where the gradient exceeds
    :data:`_EDGE_FLOOR` of its peak). The steepest sample alone would do worse: the
    bilinear profile's gradient is constant between pixel centres, so its maximum
    snaps to the pixel grid, up to half a pixel off along an edge parallel to it.
    Returns (offsets (n,) in pixels along ``normal``, valid (n,) bool): invalid where
    the step is cut off by the sampled range or there is none.
    """
    import cv2

    offsets = np.arange(-search_px - _EDGE_MARGIN_PX, search_px + _EDGE_MARGIN_PX + 0.5 * _EDGE_STEP_PX, _EDGE_STEP_PX)
    probes = np.asarray(base_px, dtype=np.float64)[:, None, :] + offsets[None, :, None] * np.asarray(normal)[None, None, :]
    profile = cv2.remap(
        smooth, probes[..., 0].astype(np.float32), probes[..., 1].astype(np.float32), cv2.INTER_LINEAR
    ).astype(np.float64)
    slope = np.gradient(profile, _EDGE_STEP_PX, axis=1)
    strength = np.abs(slope) if polarity == 0 else slope * float(polarity)
    in_search = np.abs(offsets) <= search_px
    k = np.argmax(np.where(in_search[None, :], strength, -np.inf), axis=1)
    rows = np.arange(len(k))
    peak = strength[rows, k]
    if polarity == 0:  # follow the sign of the step found
        strength = slope * np.sign(slope[rows, k])[:, None]
    weight = strength - _EDGE_FLOOR * peak[:, None]
    above = weight > 0.0
    # The run of above-floor samples that holds the peak: bounded by the nearest
    # sample below the floor on each side (another edge, the flat paper).
    idx = np.broadcast_to(np.arange(len(offsets)), weight.shape)
    left = np.maximum.accumulate(np.where(above, -1, idx), axis=1)[rows, k]
    right = np.minimum.accumulate(np.where(above, len(offsets), idx)[:, ::-1], axis=1)[:, ::-1][rows, k]
    run = (idx > left[:, None]) & (idx < right[:, None])
    w = np.where(run, weight, 0.0)
    total = w.sum(axis=1)
    valid = (peak > 0.0) & (left >= 0) & (right < len(offsets)) & (total > 0.0)
    centroid = (w * offsets[None, :]).sum(axis=1) / np.where(total > 0.0, total, 1.0)
    return centroid, valid


def _refine_corners_along_edges(
    grey: np.ndarray, corners: np.ndarray, K: np.ndarray, dist: np.ndarray, search_px: float
) -> np.ndarray:
    """Corners as intersections of straight lines fitted to the four edges.

    A corner point alone is blurred by the lens and the sensor from both
    edges at once; an edge seen along its whole length is not, and fitting a
    line through it (in undistorted coordinates, where it is straight)
    averages the noise of dozens of edge points. Each edge point is the
    bright-to-dark step along the edge's inward normal, to a fraction of a
    pixel (:func:`edge_offsets_px`). Returns the input where an edge cannot
    be measured.
    """
    import cv2

    smooth = cv2.GaussianBlur(grey.astype(np.float32), (0, 0), 1.0)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    lines = []
    for i in range(4):
        start, end = corners[i], corners[(i + 1) % 4]
        along = end - start
        length = float(np.linalg.norm(along))
        direction = along / length
        inward = np.array([-direction[1], direction[0]])  # corners run clockwise on screen
        # Stay clear of the blurred corners themselves.
        base = start[None, :] + np.linspace(0.12, 0.88, max(8, int(length / 2)))[:, None] * along[None, :]
        offset, valid = edge_offsets_px(smooth, base, inward, search_px, polarity=-1)
        if np.count_nonzero(valid) < 5:
            return corners
        edge_px = base[valid] + offset[valid, None] * inward[None, :]
        ideal = undistort_to_normalized(edge_px, K, dist) * [fx, fy] + [cx, cy]
        vx, vy, x0, y0_ = cv2.fitLine(ideal.astype(np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
        normal = np.array([-vy, vx], dtype=np.float64)
        lines.append((normal, float(normal @ np.array([x0, y0_], dtype=np.float64))))
    ideal_corners = []
    for i in range(4):
        (n1, d1), (n2, d2) = lines[(i - 1) % 4], lines[i]
        system = np.array([n1, n2])
        if abs(np.linalg.det(system)) < 1e-6:
            return corners
        ideal_corners.append(np.linalg.solve(system, [d1, d2]))
    norm = (np.array(ideal_corners) - [cx, cy]) / [fx, fy]
    refined = normalized_to_pixels(norm, K, dist)
    if np.linalg.norm(refined - corners, axis=1).max() > search_px:
        return corners  # an edge locked onto something else; keep the corner detector's answer
    return refined


def _sample_cells(grey: np.ndarray, corners: np.ndarray, K: np.ndarray, dist: np.ndarray, n: int) -> np.ndarray | None:
    """Mean grey level of each of the n x n cells, corners taken as TL, TR, BR, BL.

    The homography is fitted in undistorted normalized coordinates and the
    sample points are distorted back, so the cells land right even where the
    lens bends the marker's edges.
    """
    import cv2

    corners_norm = undistort_to_normalized(corners, K, dist)
    square = np.array([[0.0, 0.0], [n, 0.0], [n, n], [0.0, n]])
    homography, _ = cv2.findHomography(square, corners_norm)
    if homography is None:
        return None
    k = len(_CELL_SAMPLE_OFFSETS)
    # Sample positions along one side, k per cell, grouped cell by cell.
    along = (np.arange(n)[:, None] + 0.5 + np.array(_CELL_SAMPLE_OFFSETS)[None, :]).ravel()
    u, v = np.meshgrid(along, along)  # row index runs down the pattern (v)
    canonical = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    norm = cv2.perspectiveTransform(canonical, homography).reshape(-1, 2)
    pixels = normalized_to_pixels(norm, K, dist).astype(np.float32)
    values = cv2.remap(
        grey, pixels[:, 0].reshape(-1, 1), pixels[:, 1].reshape(-1, 1), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    return values.astype(np.float64).reshape(n, k, n, k).mean(axis=(1, 3))


def _decode_pattern(grey, corners, K, dist, marker: PatternMarker) -> tuple[int, np.ndarray] | None:
    """(wrong cells, corners reordered TL, TR, BR, BL) for the best rotation, or None if not a marker."""
    import cv2

    n = marker.cells_per_side
    means = _sample_cells(grey, corners, K, dist, n)
    if means is None:
        return None
    levels = np.clip(np.round(means), 0, 255).astype(np.uint8)
    otsu, _ = cv2.threshold(levels.reshape(1, -1), 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    split = levels > otsu
    if not split.any() or split.all():
        return None
    dark_level, bright_level = means[~split].mean(), means[split].mean()
    if bright_level - dark_level < _MIN_CELL_CONTRAST:
        return None
    # Otsu's split of two tight clusters may sit at the very top of the dark
    # one; the midpoint between the two is the threshold that noise respects.
    threshold = 0.5 * (dark_level + bright_level)
    bright = means > threshold
    best: tuple[int, np.ndarray] | None = None
    for shift in range(4):
        # Starting the corner list at corner `shift` turns the sampled grid by
        # a quarter turn per step; re-reading is simpler than tracking how.
        ordered = np.roll(corners, -shift, axis=0)
        grid = bright if shift == 0 else _sample_cells(grey, ordered, K, dist, n) > threshold
        errors = int(np.count_nonzero(grid != marker.cells))
        if best is None or errors < best[0]:
            best = (errors, ordered)
    return best
