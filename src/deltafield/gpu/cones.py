"""What the cones of ``dvct`` (``common/cones.glsl``) and DIR's visibility march
read, defined once: the fixed cone set about a normal and how a cell's opacity
alpha (``gpu/occlusion.py``) becomes what a volume holds.

* extinction sigma = -ln(1 - alpha) / s (1/m, s the cell edge): the transmittance
  through a cell is 1 - alpha, and averaging sigma keeps a plane's optical depth
  at every mip level; one cell's optical depth is capped (``MAX_CELL_OPTICAL_DEPTH``,
  O's cells ``OBJECT_CELL_OPTICAL_DEPTH``);
* coverage: alpha itself, capped as the extinction is (``dvct_object_opacity =
  "coverage"``, and DIR's ``dir_visibility = "object"``).

Derivations and measurements: docs/radiometry.md, "Delta cone tracing" and
"O's cells: filled, and read by coverage". The tests' reference march
(``oracle/cones.py``) uses these same definitions.
"""

from __future__ import annotations

import numpy as np

# A cell fully covered (alpha 1) would have infinite extinction: cap the optical depth of one cell.
MAX_CELL_OPTICAL_DEPTH = 8.0
# O's cells (filled inside) read as extinction: a cone whose footprint O only partly
# covers averages O's extinction over it, so an opaque cell's full depth would
# close the whole footprint and fatten O's shadow by half a footprint. Measured on
# an opaque disc above a receiver under a uniform sky (tests/test_dvct.py), the
# blocked irradiance against pi L sin^2(a): depth 8 gives 1.3-2.2x, 3 gives
# 1.07-1.38x, 2 gives 1.02-1.29x, 1.5 gives 0.91-1.22x; a solid O crosses several
# cells, so 2 still leaves under 2 % through 2 cells.
OBJECT_CELL_OPTICAL_DEPTH = 2.0
CONE_COUNTS = (6, 9, 16, 32, 64)


def cone_set(count: int) -> tuple[np.ndarray, np.ndarray, float]:
    """(directions (K, 3) about +z, weights (K,), solid angle of each cone).

    Directions: a spherical Fibonacci set on the hemisphere, equal solid
    angles 2 pi / K (so the cones tile it), deterministic. The weights
    w_k = pi cos(theta_k) / sum_j cos(theta_j) make a uniform sky of radiance
    L give the irradiance pi L exactly.
    """
    if count not in CONE_COUNTS:
        raise ValueError(f"cone count must be one of {CONE_COUNTS}, got {count}")
    k = np.arange(count) + 0.5
    cos_theta = 1.0 - k / count  # uniform in cos: equal solid angle bands
    phi = k * np.pi * (3.0 - np.sqrt(5.0))
    sin_theta = np.sqrt(1.0 - cos_theta ** 2)
    dirs = np.stack([sin_theta * np.cos(phi), sin_theta * np.sin(phi), cos_theta], axis=1)
    weights = np.pi * cos_theta / cos_theta.sum()
    return dirs, weights, 2.0 * np.pi / count


def extinction(alpha: np.ndarray, cell_size_m: float, max_depth: float = MAX_CELL_OPTICAL_DEPTH) -> np.ndarray:
    """sigma (1/m) of cells of opacity ``alpha``, one cell's optical depth at most ``max_depth``."""
    depth = -np.log(np.maximum(1.0 - np.asarray(alpha, dtype=np.float64), np.exp(-max_depth)))
    return depth / cell_size_m


def coverage(alpha: np.ndarray) -> np.ndarray:
    """O's cells read by coverage (``dvct_object_opacity = "coverage"``): the
    share of a footprint O closes, capped as the extinction's optical depth is;
    a cone step at any level lets 1 - coverage (the level's mean) through."""
    return np.minimum(np.asarray(alpha, dtype=np.float64), 1.0 - np.exp(-MAX_CELL_OPTICAL_DEPTH))
