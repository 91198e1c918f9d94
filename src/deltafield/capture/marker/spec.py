"""Which marker to look for: an OpenCV ArUco marker or a custom black-bordered pattern.

:func:`parse_marker_spec` turns a command-line argument (``DICT_4X4_50:7`` or the
path of a pattern image) into an :class:`ArucoMarker` or a :class:`PatternMarker`;
:func:`load_pattern_marker` reads the cell grid of a pattern image, and
:func:`aruco_dictionary` gives OpenCV's predefined dictionary of that name.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import numpy as np

from ...errors import InputError
from ...imageio import decode_image


@dataclass(frozen=True)
class ArucoMarker:
    """An OpenCV ArUco / AprilTag marker: dictionary name and id (None: any id)."""

    dictionary_name: str
    marker_id: int | None = None

    @property
    def description(self) -> str:
        return self.dictionary_name if self.marker_id is None else f"{self.dictionary_name}:{self.marker_id}"


@dataclass(frozen=True)
class PatternMarker:
    """A custom black-bordered pattern of n x n square cells.

    ``cells[row, col]`` is True for a white cell; row 0 is the pattern's top.
    The outermost ring of cells is black (that is what makes the dark quad).
    """

    cells: np.ndarray
    source: str

    @property
    def cells_per_side(self) -> int:
        return int(self.cells.shape[0])

    @property
    def description(self) -> str:
        return f"pattern {self.source}"

    @property
    def border_rings(self) -> int:
        """How many outer rings of cells are entirely black (at least 1)."""
        n = self.cells_per_side
        rings = 0
        while rings < n // 2:
            ring = self.cells[rings : n - rings, rings : n - rings]
            if ring[0].any() or ring[-1].any() or ring[:, 0].any() or ring[:, -1].any():
                break
            rings += 1
        return rings

    @property
    def max_bit_errors(self) -> int:
        """Cells a detection may get wrong and still count as this pattern.

        Below half the distance to the pattern's own rotations (so a rotation is
        never mistaken for another) and below half the number of white cells
        (so an all-black quad, like a dark box or phone, never matches).
        """
        n_cells = self.cells.size
        n_white = int(self.cells.sum())
        self_distance = min(int((np.rot90(self.cells, k) != self.cells).sum()) for k in (1, 2, 3))
        return max(0, min(max(1, n_cells // 24), (self_distance - 1) // 2, (n_white - 1) // 2))


MarkerSpec = ArucoMarker | PatternMarker


def parse_marker_spec(spec: "str | Path | MarkerSpec") -> MarkerSpec:
    """Turn a command-line marker argument into a marker description.

    * ``DICT_4X4_50:7`` (any name of ``cv2.aruco``'s predefined dictionaries,
      case-insensitive, optionally prefixed ``aruco:``): ArUco marker id 7;
      ``DICT_4X4_50`` alone accepts any single id of that dictionary.
    * anything else: the path of a pattern image (see :func:`load_pattern_marker`).
    """
    if isinstance(spec, (ArucoMarker, PatternMarker)):
        return spec
    text = str(spec).strip()
    body = text[len("aruco:") :] if text.lower().startswith("aruco:") else text
    if body.upper().startswith("DICT_"):
        return _parse_aruco_spec(text, body)
    path = Path(text)
    if not path.exists():
        raise InputError(
            f"{text}: marker: neither an ArUco dictionary name (e.g. DICT_4X4_50:7) "
            "nor an existing pattern image file"
        )
    return load_pattern_marker(path)


def _parse_aruco_spec(text: str, body: str) -> ArucoMarker:
    name_part, _, id_part = body.partition(":")
    dictionaries = _aruco_dictionary_names()
    name = dictionaries.get(name_part.strip().upper())
    if name is None:
        raise InputError(
            f"{text}: marker: unknown ArUco dictionary {name_part.strip()!r} "
            f"(known: {', '.join(sorted(set(dictionaries.values())))})"
        )
    if not id_part.strip():
        return ArucoMarker(name, None)
    try:
        marker_id = int(id_part.strip())
    except ValueError:
        raise InputError(f"{text}: marker: id {id_part.strip()!r} is not an integer") from None
    count = aruco_dictionary(name).bytesList.shape[0]
    if not 0 <= marker_id < count:
        raise InputError(f"{text}: marker: id {marker_id} is outside {name}, which has ids 0 to {count - 1}")
    return ArucoMarker(name, marker_id)


def load_pattern_marker(path: str | Path) -> PatternMarker:
    """Read a pattern image (black square with white cells, any resolution).

    The cell count is found from the image: the smallest n for which an n x n
    grid of flat cells reproduces it. A white margin around the black square is
    cropped off.
    """
    import cv2

    grey = decode_image(path, cv2.IMREAD_GRAYSCALE, what="marker pattern image", label="marker pattern: ")
    dark = grey < 128
    if not dark.any():
        raise InputError(f"{path}: marker pattern: the image has no black square")
    rows = np.flatnonzero(dark.any(axis=1))
    cols = np.flatnonzero(dark.any(axis=0))
    square = grey[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    height, width = square.shape
    if abs(height - width) > 0.02 * max(height, width) + 1:
        raise InputError(f"{path}: marker pattern: the black square is {width}x{height} pixels, not square")
    cells = _cells_from_pattern_image(square)
    if cells is None:
        raise InputError(f"{path}: marker pattern: no grid of square black/white cells (3 to 32 per side) fits the image")
    return pattern_from_cells(cells, source=str(path))


def pattern_from_cells(cells: np.ndarray, source: str = "pattern") -> PatternMarker:
    """Check a grid of cells (True = white) and wrap it as a :class:`PatternMarker`."""
    cells = np.asarray(cells, dtype=bool)
    if cells.ndim != 2 or cells.shape[0] != cells.shape[1] or cells.shape[0] < 3:
        raise InputError(f"{source}: marker pattern: cells must be a square grid of at least 3x3, got {cells.shape}")
    marker = PatternMarker(cells=cells, source=source)
    if marker.border_rings == 0:
        raise InputError(f"{source}: marker pattern: the outer ring of cells must be all black")
    if not cells.any():
        raise InputError(f"{source}: marker pattern: has no white cells, so its rotation cannot be told")
    if any(np.array_equal(np.rot90(cells, k), cells) for k in (1, 2, 3)):
        raise InputError(f"{source}: marker pattern: looks the same rotated, so its orientation cannot be told")
    return marker


def _cells_from_pattern_image(square: np.ndarray) -> np.ndarray | None:
    import cv2

    binary = np.where(square >= 128, 255, 0).astype(np.uint8)
    height, width = binary.shape
    for n in range(3, 33):
        means = cv2.resize(binary, (n, n), interpolation=cv2.INTER_AREA)
        cells = means >= 128
        rebuilt = cv2.resize(cells.astype(np.uint8) * 255, (width, height), interpolation=cv2.INTER_NEAREST)
        # Resampling leaves a pixel of disagreement along cell edges when the
        # side is not a multiple of n; a wrong n disagrees on whole cells.
        if np.mean(rebuilt != binary) < 0.01:
            return cells
    return None


def _aruco_dictionary_names() -> dict[str, str]:
    import cv2

    if not hasattr(cv2, "aruco"):
        raise InputError(
            "marker: this OpenCV build has no ArUco module (needs opencv >= 4.7, or opencv-contrib for older versions)"
        )
    return {name.upper(): name for name in dir(cv2.aruco) if name.startswith("DICT_")}


def aruco_dictionary(name: str):
    import cv2

    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
