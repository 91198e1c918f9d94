"""NumPy reference injection and propagation on a volume shaped (z, y, x, rgb, 4).

The (z, y, x) order is the order a 3D texture reads back in.
"""

from __future__ import annotations

import numpy as np

from . import sh


def empty_volume(resolution: int) -> np.ndarray:
    return np.zeros((resolution, resolution, resolution, 3, 4), dtype=np.float64)


def cell_of(pos_world: np.ndarray, origin_world: np.ndarray, cell_size_m: float) -> np.ndarray:
    """Integer (x, y, z) cell index containing each position."""
    return np.floor((np.asarray(pos_world) - origin_world) / cell_size_m).astype(np.int64)


def inject(volume: np.ndarray, pos_world, coeffs, origin_world, cell_size_m, sign=1.0) -> None:
    """Add ``sign * coeffs`` (n, 3, 4) into the cells containing ``pos_world`` (n, 3).

    Points outside the volume are dropped, as on the GPU.
    """
    res = volume.shape[0]
    cells = cell_of(pos_world, origin_world, cell_size_m)
    inside = np.all((cells >= 0) & (cells < res), axis=1)
    for (x, y, z), c in zip(cells[inside], np.asarray(coeffs)[inside]):
        volume[z, y, x] += sign * c


def propagate_step(src: np.ndarray, mats: np.ndarray | None = None, opacity: np.ndarray | None = None) -> np.ndarray:
    """One gather step: every cell receives from its 6 neighbours; light entering
    a cell loses the share ``opacity[z, y, x]`` of it."""
    if mats is None:
        mats = sh.propagation_matrices()
    dst = np.zeros_like(src)
    for d, direction in enumerate(sh.AXES.astype(int)):
        # The source of the light arriving along +direction sits at cell - direction.
        shifted = np.zeros_like(src)
        dx, dy, dz = direction
        res = src.shape[0]
        zs = slice(max(dz, 0), res + min(dz, 0))
        ys = slice(max(dy, 0), res + min(dy, 0))
        xs = slice(max(dx, 0), res + min(dx, 0))
        zs_src = slice(max(-dz, 0), res + min(-dz, 0))
        ys_src = slice(max(-dy, 0), res + min(-dy, 0))
        xs_src = slice(max(-dx, 0), res + min(-dx, 0))
        shifted[zs, ys, xs] = src[zs_src, ys_src, xs_src]
        dst += np.einsum("ij,...j->...i", mats[d], shifted)
    if opacity is not None:
        dst *= (1.0 - opacity)[..., None, None]
    return dst


def propagate(injected: np.ndarray, steps: int, opacity: np.ndarray | None = None) -> np.ndarray:
    """Accumulated field: injected + sum of ``steps`` successive propagations."""
    mats = sh.propagation_matrices()
    accum = injected.copy()
    current = injected
    for _ in range(steps):
        current = propagate_step(current, mats, opacity)
        accum += current
    return accum


def inject_rsm_pair(res, origin_world, cell_size_m, rho: dict, mu: dict, settings, delta_mode: bool = True):
    """Mirror of inject.vert.glsl for one light, returning (all, indirect) volumes.

    ``rho``/``mu``: dicts of (n, .) arrays: pos (n,3), id (n,), normal (n,3),
    flux (n,3), flux_in (n,3); normals face the light. In regular mode only
    ``rho`` is injected, positive.
    """
    all_ = empty_volume(res)
    ind = empty_volume(res)
    s = cell_size_m
    sources = [(rho, +1.0)] + ([(mu, -1.0)] if delta_mode else [])
    for rsm, sign in sources:
        other = mu if rsm is rho else rho
        valid = rsm["id"] != 0
        if delta_mode:
            valid &= rsm["id"] != other["id"]
        idx = np.nonzero(valid)[0]
        n = rsm["normal"][idx]
        vpl_pos = rsm["pos"][idx] + n * settings.vpl_offset_cells * s
        vpl = sh.vpl_coeffs(rsm["flux"][idx], n)
        inject(all_, vpl_pos, vpl, origin_world, s, sign)
        inject(ind, vpl_pos, vpl, origin_world, s, sign)
        if not delta_mode or sign < 0 or settings.direct_rho_term:
            direct_pos = rsm["pos"][idx] + n * settings.lookup_offset_cells * s
            inject(all_, direct_pos, sh.arriving_coeffs(rsm["flux_in"][idx], n), origin_world, s, sign)
    return all_, ind
