"""Two-band real spherical harmonics and the propagation's transfer matrices:
the one place their convention is defined (``common/sh.glsl`` mirrors it).

Basis (the order of the vec4 every pass stores), no Condon-Shortley phase:
``Y0 = 1 / (2 sqrt(pi))``, ``(Yx, Yy, Yz) = sqrt(3 / (4 pi)) (x, y, z)``. A cell
holds, per RGB channel, the coefficients of the *intensity* (W/sr) of the light
passing through it, as a function of the direction it travels in.

:func:`propagation_matrices` folds Kaplanyan & Dachsbacher's five faces of a
neighbour cell into one 4x4 matrix per axis; ``passes/propagate.py`` feeds the
five numbers they are made of to its shader. Derivation and measurements:
docs/radiometry.md ("Spherical harmonics: one convention", "Propagation"). The tests' NumPy
reference (``oracle/sh.py``, ``oracle/lpv.py``) builds on these definitions.
"""

from __future__ import annotations

import numpy as np

Y0 = 0.5 / np.sqrt(np.pi)
Y1 = np.sqrt(3.0 / (4.0 * np.pi))

# Zonal coefficients of the clamped cosine max(0, n . w): band 0 and band 1.
CLAMPED_COS_0 = np.sqrt(np.pi) / 2.0
CLAMPED_COS_1 = np.sqrt(np.pi / 3.0)


def _two_bands(band_0: float, band_1: float, d: np.ndarray) -> np.ndarray:
    """(..., 4): ``band_0``, then ``band_1`` times the direction ``d`` (..., 3)."""
    d = np.asarray(d, dtype=np.float64)
    out = np.empty(d.shape[:-1] + (4,))
    out[..., 0] = band_0
    out[..., 1:] = band_1 * d
    return out


def basis(w: np.ndarray) -> np.ndarray:
    """SH basis evaluated at unit directions ``w`` (..., 3) -> (..., 4)."""
    return _two_bands(Y0, Y1, w)


def clamped_cos(n: np.ndarray) -> np.ndarray:
    """Coefficients of max(0, n . w) for unit ``n`` (..., 3) -> (..., 4)."""
    return _two_bands(CLAMPED_COS_0, CLAMPED_COS_1, n)


def rect_solid_angle(corner_vectors: np.ndarray) -> float:
    """Solid angle of a planar quad (4 corners, in order) seen from the origin.

    Sum of the two triangles' solid angles (Van Oosterom & Strackee).
    """
    total = 0.0
    for tri in ((0, 1, 2), (0, 2, 3)):
        a, b, c = (corner_vectors[i] for i in tri)
        la, lb, lc = (np.linalg.norm(v) for v in (a, b, c))
        num = abs(np.dot(a, np.cross(b, c)))
        den = la * lb * lc + np.dot(a, b) * lc + np.dot(a, c) * lb + np.dot(b, c) * la
        total += 2.0 * np.arctan2(num, den)
    return total


AXES = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float64
)


def _face_corners(normal: np.ndarray) -> np.ndarray:
    """Corners of the unit cell's face with outward ``normal``, cell centred at 0."""
    axis = int(np.argmax(np.abs(normal)))
    u_axis, v_axis = [a for a in range(3) if a != axis]
    corners = []
    for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        p = 0.5 * normal.copy()
        p[u_axis] = 0.5 * su
        p[v_axis] = 0.5 * sv
        corners.append(p)
    return np.array(corners)


def propagation_faces(direction: np.ndarray):
    """The 5 faces of the cell at ``direction`` that do not touch the source at 0.

    Yields (outward face normal, unit direction from the source centre to the
    face centre, solid angle of the face seen from the source centre), all in
    units of cells.
    """
    for normal in AXES:
        if np.dot(normal, direction) < -0.5:
            continue  # the face shared with the source
        centre = direction + 0.5 * normal
        corners = _face_corners(normal) + direction
        yield normal, centre / np.linalg.norm(centre), rect_solid_angle(corners)


def propagation_matrices() -> np.ndarray:
    """One 4x4 transfer matrix per axis direction (6, 4, 4).

    ``dest += M[d] @ src`` for the cell one step along ``AXES[d]`` from ``src``:
    the flux through each face is the source's intensity towards the face centre
    times the face's solid angle, re-emitted from the destination's centre as a
    clamped-cosine lobe facing out through the face (Kaplanyan & Dachsbacher
    2010). Without clamping the step is linear, so the faces fold into M.
    """
    mats = np.zeros((6, 4, 4))
    for d, direction in enumerate(AXES):
        for normal, w_face, solid_angle in propagation_faces(direction):
            mats[d] += (solid_angle / np.pi) * np.outer(clamped_cos(normal), basis(w_face))
    return mats
