"""NumPy oracle of DIR's gather (``methods/dir/renderer.py``): the irradiance a
VPL set gives receivers (``dir_gather.frag.glsl``) and O's transmittance along a
VPL's segment (``dir_visibility.glsl``).

A VPL of flux Phi, normal n_v and area A lights a receiver at distance r with
normal n by Phi cos_v cos_r / (pi r^2 + A) (the on-axis irradiance of a
Lambertian disk of area A: the renderer's module doc, docs/design.md section 3;
measured against path tracing with and without visibility: docs/evaluation.md);
with visibility it is weighted by T (the blocked set by T - 1), T the product of
(1 - alpha)^(dt / s) over steps of at most a cell through O's coverage, trilinear, inside
the box of O's cells (grown by half a cell), from skip_a past a to skip_b short
of b. The shader's constants are mirrored below.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .cones import sample as sample_volume

if TYPE_CHECKING:
    from ..methods.dir.renderer import ObjectOcclusion, VPLSet

# As dir_visibility.glsl: the march stops below this transmittance, and takes at most this many steps.
MARCH_T_MIN = 0.01
MAX_MARCH_STEPS = 1024


def gather_numpy(vpls: VPLSet, position: np.ndarray, normal: np.ndarray, occlusion: ObjectOcclusion | None = None,
                 receiver_on_object: bool = False, blocked: bool = False) -> np.ndarray:
    """The oracle of dir_gather.frag.glsl: irradiance (..., 3) at receivers of
    one set; with ``occlusion`` each VPL's weighted by its transmittance T
    (``blocked``: by T - 1, the blocked set's weight)."""
    pos = np.asarray(position, dtype=np.float64).reshape(-1, 3)
    nrm = np.asarray(normal, dtype=np.float64).reshape(-1, 3)
    e = np.zeros_like(pos)
    for k in range(len(vpls)):
        d = pos - vpls.position[k]
        r2 = np.einsum("ij,ij->i", d, d)
        w = d / np.sqrt(np.maximum(r2, 1e-30))[:, None]
        geometry = np.maximum(w @ vpls.normal[k], 0.0) * np.maximum(-np.einsum("ij,ij->i", nrm, w), 0.0)
        weight = np.ones(len(pos))
        if occlusion is not None and vpls.tested[k]:
            skip = occlusion.skip_m if receiver_on_object else 0.0
            weight = np.array([transmittance_numpy(occlusion, vpls.position[k], p, skip_b=skip)
                               if g > 0 else 1.0 for p, g in zip(pos, geometry)])
        if blocked:
            weight = weight - 1.0
        e += vpls.flux[k] * (geometry * weight / (np.pi * r2 + vpls.area[k]))[:, None]
    return e.reshape(np.shape(position))


def transmittance_numpy(occlusion: ObjectOcclusion, a, b, skip_a: float = 0.0, skip_b: float = 0.0) -> float:
    """The oracle of dir_visibility.glsl's segment_transmittance: O's
    transmittance from a to b, O's cells within skip_a of a and skip_b of b left out."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    lo, hi = occlusion.lo_world, occlusion.hi_world
    if np.any(np.minimum(a, b) > hi) or np.any(np.maximum(a, b) < lo):
        return 1.0
    length = float(np.linalg.norm(b - a))
    if length <= 0.0:
        return 1.0
    direction = (b - a) / length
    t_lo, t_hi = skip_a, length - skip_b
    for i in range(3):
        if abs(direction[i]) < 1e-12:
            continue
        t0, t1 = (lo[i] - a[i]) / direction[i], (hi[i] - a[i]) / direction[i]
        t_lo, t_hi = max(t_lo, min(t0, t1)), min(t_hi, max(t0, t1))
    if t_hi <= t_lo:
        return 1.0
    grid = occlusion.grid
    s = grid.cell_size_m
    steps = min(max(int(np.ceil((t_hi - t_lo) / s)), 1), MAX_MARCH_STEPS)
    dt = (t_hi - t_lo) / steps
    levels = [occlusion.coverage.astype(np.float64)]
    t = 1.0
    for i in range(steps):
        cell = (a + (t_lo + (i + 0.5) * dt) * direction - grid.origin_world) / s
        alpha = float(sample_volume(levels, cell, 0.0))
        t *= (1.0 - alpha) ** (dt / s)
        if t < MARCH_T_MIN:
            break
    return t
