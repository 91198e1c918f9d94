"""NumPy reference of what the passes do with two-band SH: evaluation, a VPL's
and arriving light's coefficients, a receiver's irradiance.

The basis, its sign convention, the clamped-cosine lobes and the propagation's
transfer matrices are defined once, in ``gpu/sh.py`` (the renderer's), and
imported here: a function is ``f(w) = sum_i c_i Y_i(w)``; an LPV cell holds, per
RGB channel, the SH coefficients of the *intensity* (W/sr) of the light passing
through it, as a function of the direction ``w`` in which that light travels.

`common/sh.glsl` mirrors them; `tests/test_oracle.py` and `tests/test_gpu.py`
check both agree.
"""

from __future__ import annotations

import numpy as np

# The convention and the transfer matrices the renderer uses, shared (gpu/sh.py).
from ..gpu.sh import (AXES, CLAMPED_COS_1, basis, clamped_cos, propagation_faces,  # noqa: F401
                      propagation_matrices)


def evaluate(coeffs: np.ndarray, w: np.ndarray) -> np.ndarray:
    return np.sum(np.asarray(coeffs) * basis(w), axis=-1)


def vpl_coeffs(flux: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """A diffuse emitter of flux Phi: I(w) = Phi / pi * max(0, n . w). -> (..., 3 rgb, 4)."""
    return (np.asarray(flux)[..., :, None] / np.pi) * clamped_cos(normal)[..., None, :]


def arriving_coeffs(flux: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Light of flux Phi arriving at a surface with ``normal``, projected so that
    the surface's own lookup <c, clamped_cos(-n)> returns exactly Phi. -> (..., 3, 4)."""
    lobe = clamped_cos(-np.asarray(normal, dtype=np.float64))
    norm2 = np.sum(lobe * lobe, axis=-1, keepdims=True)
    return np.asarray(flux)[..., :, None] * (lobe / norm2)[..., None, :]


def irradiance(coeffs: np.ndarray, normal: np.ndarray, cell_size_m: float) -> np.ndarray:
    """Irradiance (W/m^2) on a receiver with ``normal`` from cell intensity ``coeffs``.

    Radiance ~ I / s^2; irradiance gathers the light travelling towards the
    receiver, i.e. along -n. No correction factor: the propagation's error is a
    diffusion, not a constant bias (docs/radiometry.md).
    """
    lobe = clamped_cos(-np.asarray(normal, dtype=np.float64))
    return np.sum(coeffs * lobe[..., None, :], axis=-1) / cell_size_m**2
