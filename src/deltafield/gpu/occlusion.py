"""O's occlusion of the light field: a per-cell opacity for propagation.

The real scene's own occlusion is already in the photo; what inserting O
changes is that light crossing O's cells is blocked (Kaplanyan & Dachsbacher's
geometry volume, restricted to O). A cell's opacity is the share of its cross
section that O's surface covers, averaged over directions: a patch of area A
seen along w covers A |n.w|, and the mean of |n.w| is 1/2, so
alpha = min(1, area inside the cell / (2 s^2)). Two-band SH cannot hold the
direction of a two-sided surface's blocking (|cos| has no band-1 part), so the
opacity is isotropic. A sheet crossing a cell blocks about half of the light
there; light through O crosses at least two sheets. (An object much smaller
than a cell is counted front and back: twice its mean projected area.)
Triangles are sampled by area, deterministically, so large faces spread over
every cell they cross.
"""

from __future__ import annotations

import numpy as np

from .lpv import LPVGrid


def object_opacity(grid: LPVGrid, meshes) -> np.ndarray:
    """(z, y, x) float32 opacity in [0, 1] of the given meshes on the grid."""
    n, s = grid.resolution, grid.cell_size_m
    area_per_cell = np.zeros(n ** 3, dtype=np.float64)
    for mesh in meshes:
        tri = mesh.vertices_world[np.asarray(mesh.faces)]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        # Samples an eighth of a cell apart, so a face's area lands in the right
        # cells to a few percent.
        k = np.clip(np.ceil(np.sqrt(2.0 * area) / (0.125 * s)).astype(np.int64), 1, 256)
        for level in np.unique(k):
            sel = k == level
            u, v = _subtriangle_centroids(int(level))
            t = tri[sel]
            pts = t[:, None, 0] + u[None, :, None] * (t[:, None, 1] - t[:, None, 0]) \
                + v[None, :, None] * (t[:, None, 2] - t[:, None, 0])
            weights = np.repeat(area[sel] / len(u), len(u))
            cells = np.floor((pts.reshape(-1, 3) - grid.origin_world) / s).astype(np.int64)
            inside = np.all((cells >= 0) & (cells < n), axis=1)
            flat = (cells[inside, 2] * n + cells[inside, 1]) * n + cells[inside, 0]
            np.add.at(area_per_cell, flat, weights[inside])
    return np.minimum(1.0, area_per_cell / (2.0 * s * s)).astype(np.float32).reshape(n, n, n)


def _subtriangle_centroids(k: int) -> tuple[np.ndarray, np.ndarray]:
    """Barycentric (u, v) of the centroids of the k^2 equal sub-triangles of a
    regular subdivision: each stands for exactly 1/k^2 of the area."""
    i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    up = i + j < k
    down = i + j < k - 1
    u = np.concatenate([(i[up] + 1 / 3) / k, (i[down] + 2 / 3) / k])
    v = np.concatenate([(j[up] + 1 / 3) / k, (j[down] + 2 / 3) / k])
    return u, v


def fill_enclosed(alpha: np.ndarray, threshold: float = 1e-3) -> np.ndarray:
    """``alpha`` with the cells a closed surface encloses made opaque: the cells
    no path of empty cells (6-neighbour steps) joins to the grid's faces.
    A cone read at a coarse level averages the cells in its footprint: without
    the inside, a solid object's coarse cells would be mostly empty and let
    light through it; a surface with a hole (an open mesh) encloses nothing."""
    empty = alpha <= threshold
    outside = np.zeros_like(empty)
    for face in (np.s_[0], np.s_[-1]):
        for axis in range(3):
            index = [slice(None)] * 3
            index[axis] = face
            outside[tuple(index)] = empty[tuple(index)]
    while True:
        grown = outside.copy()
        grown[1:] |= outside[:-1]
        grown[:-1] |= outside[1:]
        grown[:, 1:] |= outside[:, :-1]
        grown[:, :-1] |= outside[:, 1:]
        grown[:, :, 1:] |= outside[:, :, :-1]
        grown[:, :, :-1] |= outside[:, :, 1:]
        grown &= empty
        if np.array_equal(grown, outside):
            break
        outside = grown
    return np.where(empty & ~outside, np.float32(1.0), alpha).astype(alpha.dtype)
