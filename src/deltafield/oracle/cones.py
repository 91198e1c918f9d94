"""NumPy oracle of delta cone tracing (``methods/dvct``, ``cone_gather.frag.glsl``).

Volumes on the LPV grid (N^3 cells of edge s), each with a mip chain of 2x2x2 box
averages (level L+1 cell (i, j, k) averages level L's cells 2i..2i+1, clamped to the
level's edge): the extinction sigma = -ln(1 - alpha) / s of a cell's opacity alpha, and
the emission, SH coefficients (RGB x 4) of the intensity a cell's surfaces send out, read
as one clamped-cosine lobe (:func:`lobe_intensity`). A cone of solid angle Omega has the
footprint D = t sqrt(Omega) at distance t; it reads the whole mip level nearest D
(:func:`cone_level`), advances by that level's cell, from ``start_cells`` off the receiver
(or where it enters the volume: :func:`box_entry`) until T_real < T_MIN or the volume's
edge, and is marched once for rho and mu together: the delta is their difference. A
receiver gathers E = sum_k w_k L_k, a uniform sky giving E = pi L exactly (the cone set,
extinction and coverage are the renderer's, ``gpu/cones.py``). The march, why it is so and
what was measured: docs/radiometry.md, "Delta cone tracing (`dvct`)".
"""

from __future__ import annotations

import numpy as np

# The cone set and what the volumes hold of an opacity, as the renderer makes them (gpu/cones.py).
from ..gpu.cones import CONE_COUNTS, OBJECT_CELL_OPTICAL_DEPTH, cone_set, coverage, extinction  # noqa: F401
from . import sh

# Cones stop when this little light gets through.
T_MIN = 0.01
# A cone from a receiver outside the volume starts this far (cells) past where it
# enters, so that its first sample is inside.
ENTRY_CELLS = 1e-3


def environment_lookup(texture: np.ndarray | None, d: np.ndarray) -> np.ndarray:
    """GL's bilinear lookup of the prefiltered environment (scene/environment.py's
    world lat-long grid; columns repeat, rows clamp) along the unit direction d."""
    if texture is None:
        return np.zeros(3)
    h, w = texture.shape[:2]
    phi = np.mod(np.arctan2(d[0], -d[2]), 2.0 * np.pi)
    theta = np.arccos(np.clip(d[1], -1.0, 1.0))
    x = phi / (2.0 * np.pi) * w - 0.5
    y = np.clip(theta / np.pi * h - 0.5, 0.0, h - 1)
    x0, y0 = int(np.floor(x)), int(np.floor(y))
    fx, fy = x - x0, y - y0
    c0, c1 = x0 % w, (x0 + 1) % w
    r0, r1 = min(max(y0, 0), h - 1), min(y0 + 1, h - 1)
    return ((1 - fy) * ((1 - fx) * texture[r0, c0] + fx * texture[r0, c1])
            + fy * ((1 - fx) * texture[r1, c0] + fx * texture[r1, c1]))


def mip_chain(volume: np.ndarray) -> list[np.ndarray]:
    """Levels of a (z, y, x, ...) volume: 2x2x2 box averages down to one cell."""
    levels = [np.asarray(volume, dtype=np.float64)]
    while levels[-1].shape[0] > 1:
        v = levels[-1]
        n = v.shape[0]
        m = max(1, n // 2)
        idx = [np.minimum(2 * np.arange(m) + o, n - 1) for o in (0, 1)]
        acc = 0.0
        for oz in idx:
            for oy in idx:
                for ox in idx:
                    acc = acc + v[oz][:, oy][:, :, ox]
        levels.append(acc / 8.0)
    return levels


def cone_level(footprint_m: float, cell_size_m: float) -> float:
    """The whole mip level a cone of this footprint reads: the nearest to
    log2(footprint / cell), at least 0 (halves round up, as floor(x + 0.5))."""
    return float(np.floor(np.log2(max(footprint_m, cell_size_m) / cell_size_m) + 0.5))


def sample(levels: list[np.ndarray], cell_coord: np.ndarray, lod: float) -> np.ndarray:
    """GL's textureLod with trilinear filtering, clamp to edge and linear
    mip interpolation; ``cell_coord`` in level-0 cells (x, y, z)."""
    lod = float(np.clip(lod, 0.0, len(levels) - 1))
    lo = int(np.floor(lod))
    hi = min(lo + 1, len(levels) - 1)
    f = lod - lo
    a = _trilinear(levels[lo], cell_coord, levels[0].shape[0])
    if f == 0.0 or hi == lo:
        return a
    return (1.0 - f) * a + f * _trilinear(levels[hi], cell_coord, levels[0].shape[0])


def _trilinear(v: np.ndarray, cell_coord: np.ndarray, n0: int) -> np.ndarray:
    n = v.shape[0]
    c = np.asarray(cell_coord, dtype=np.float64) / n0 * n - 0.5
    i0 = np.floor(c).astype(int)
    f = c - i0
    out = 0.0
    for dz in (0, 1):
        for dy in (0, 1):
            for dx in (0, 1):
                w = (f[0] if dx else 1 - f[0]) * (f[1] if dy else 1 - f[1]) * (f[2] if dz else 1 - f[2])
                x, y, z = (np.clip(i0[0] + dx, 0, n - 1), np.clip(i0[1] + dy, 0, n - 1),
                           np.clip(i0[2] + dz, 0, n - 1))
                out = out + w * v[z, y, x]
    return out


def trace_pair(origin_world, direction, omega: float, volumes: dict, origin_grid, cell_size_m: float,
               start_cells: float, receiver_is_object: bool = False, object_opacity: str = "extinction",
               environment: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """RGB radiance arriving at ``origin_world`` along the cone ``direction``
    in rho and in mu, marched together (``volumes``: mip chains of
    "sigma_real", "sigma_object", "emission_real", "emission_delta" (the
    delta's VPLs but O's own), "emission_object" (O's own VPLs)).

    rho: emission real + delta (the real surfaces O shadows, -) through
    extinction real + O, and O's own emission through the real scene's
    extinction alone (it leaves O's surface outwards: O's cells must not
    block it, as trilinear filtering would have them do); mu: real alone. The
    real extinction ends the march (at the first real surface, where the real
    transmittance falls below T_MIN, or at the volume's edge) and dims the
    environment, but not the emission before it (module doc). On O's own receivers (``receiver_is_
    object``) rho's extinction leaves O out: a cone starting on O would
    otherwise be blocked by O's own cells at once."""
    n = volumes["sigma_real"][0].shape[0]
    top_lod = float(len(volumes["sigma_real"]) - 1)
    s = cell_size_m
    d = np.asarray(direction, dtype=np.float64)
    toward = -d  # the light travels from the cell towards the receiver
    rho, mu = np.zeros(3), np.zeros(3)
    t_real, t_object = 1.0, 1.0
    origin_cell = (np.asarray(origin_world, dtype=np.float64) - origin_grid) / s
    t_in, t_out = box_entry(origin_cell, d, n)
    # A receiver outside the volume starts where its cone enters it (or not at all).
    enters = t_in < t_out
    t = max(start_cells, t_in + ENTRY_CELLS) * s
    sqrt_omega = np.sqrt(omega)
    if not receiver_is_object and t_in < 0.0:
        # O's own light from nearer than the cones start, one cell a step (module doc).
        t_near = 1.0
        while t_near < start_cells - 0.5:
            cell = origin_cell + t_near * d
            if np.any(cell < 0.0) or np.any(cell >= n):
                break
            rho = rho + lobe_intensity(sample(volumes["emission_object"], cell, 0.0), toward) / s ** 2
            t_near += 1.0
    while enters and t_real >= T_MIN:
        cell = origin_cell + t / s * d
        if np.any(cell < 0.0) or np.any(cell >= n):
            break
        lod, share = cone_level(t * sqrt_omega, s), 1.0
        if lod > top_lod:
            # A footprint wider than the coarsest level's cell: that cell is a
            # share of it (what it emits spreads, what it closes shrinks, by it).
            lod, share = top_lod, 4.0 ** (top_lod - lod)
        dt = s * 2.0 ** lod
        real = sample(volumes["emission_real"], cell, lod)  # (3, 4)
        delta = sample(volumes["emission_delta"], cell, lod)
        own = sample(volumes["emission_object"], cell, lod)
        sigma_real = share * float(sample(volumes["sigma_real"], cell, lod))
        sigma_object = 0.0 if receiver_is_object else share * float(sample(volumes["sigma_object"], cell, lod))
        # The real emission is not dimmed by the real extinction (module doc).
        rho = rho + share * (t_object * lobe_intensity(real + delta, toward) + lobe_intensity(own, toward)) \
            / s ** 3 * dt
        mu = mu + share * lobe_intensity(real, toward) / s ** 3 * dt
        t_real *= np.exp(-sigma_real * dt)
        t_object *= (1.0 - sigma_object) if object_opacity == "coverage" else np.exp(-sigma_object * dt)
        t += dt
    sky = environment_lookup(environment, d)
    return rho + t_real * t_object * sky, mu + t_real * sky


def box_entry(origin_cell: np.ndarray, d: np.ndarray, n: int) -> tuple[float, float]:
    """(t_in, t_out) in cells where the ray origin_cell + t d crosses the volume's
    box [0, n)^3 (slabs; t_in > t_out: it misses). Components of d nearer zero
    than 1e-12 are taken as that small, as the shader does."""
    d_safe = np.where(np.abs(d) < 1e-12, np.where(d < 0.0, -1e-12, 1e-12), d)
    a = (0.0 - origin_cell) / d_safe
    b = (float(n) - origin_cell) / d_safe
    return float(np.max(np.minimum(a, b))), float(np.min(np.maximum(a, b)))


def lobe_intensity(coeffs: np.ndarray, toward: np.ndarray) -> np.ndarray:
    """Intensity (RGB) a cell sends along ``toward``: its emitters as one clamped-
    cosine lobe, I = max(0, m . w) / pi with m = sum(Phi n), read from the SH
    coefficients' band 1 (each VPL is Phi/pi (COS0, COS1 n)). The two-band
    evaluation <c, Y(w)> would send a third of the peak along the surface and
    some behind it, so that surfaces light themselves; this lobe sends nothing
    at grazing angles and keeps the flux of aligned emitters exactly."""
    return np.maximum(coeffs[..., 1:4] @ np.asarray(toward, dtype=np.float64) / sh.CLAMPED_COS_1, 0.0)


def tangent_frame(normal) -> np.ndarray:
    """Rows: tangent, bitangent, normal (the same construction as the shader's)."""
    n = np.asarray(normal, dtype=np.float64)
    helper = np.array([0.0, 1.0, 0.0]) if abs(n[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    t = np.cross(helper, n)
    t /= np.linalg.norm(t)
    return np.stack([t, np.cross(n, t), n])


def gather(position_world, normal, count: int, volumes: dict, origin_grid, cell_size_m: float,
           start_cells: float, receiver_is_object: bool = False, object_opacity: str = "extinction",
           environment: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(E_rho, E_mu): RGB irradiance at a receiver from the cone set about its normal."""
    dirs, weights, omega = cone_set(count)
    frame = tangent_frame(normal)
    e_rho, e_mu = np.zeros(3), np.zeros(3)
    for d_local, w in zip(dirs, weights):
        rho, mu = trace_pair(position_world, d_local @ frame, omega, volumes, origin_grid, cell_size_m,
                             start_cells, receiver_is_object, object_opacity, environment)
        e_rho += w * rho
        e_mu += w * mu
    return e_rho, e_mu
