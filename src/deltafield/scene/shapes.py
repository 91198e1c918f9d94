"""Analytic shapes of the validation scene format (``gt-scene/1``, see SCHEMA.md) and
the scene file's sphere.

Each returns ``(vertices, faces)``: vertices (V, 3) float64 in object space,
metres; faces (F, 3) int64, counter-clockwise seen from the front, so that
``cross(v1 - v0, v2 - v0)`` is the outward (front) normal. The sphere's smooth
normals are its analytic ones (:func:`sphere_normals`); the quad's and the box's
come out flat from the crease angle (``scene/normals.py``).
"""

from __future__ import annotations

import numpy as np


def quad_mesh(size_x_m: float, size_z_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Rectangle in the object-space plane y = 0, centred at the origin, front normal +y.

    The triangle order is the one SCHEMA.md fixes, ``(-a,0,-b),(-a,0,b),(a,0,b)`` and
    ``(-a,0,-b),(a,0,b),(a,0,-b)`` with a = size_x/2, b = size_z/2, so that
    primitive indices mean the same thing in every renderer.
    """
    a = 0.5 * float(size_x_m)
    b = 0.5 * float(size_z_m)
    vertices = np.array(
        [
            [-a, 0.0, -b],
            [-a, 0.0, b],
            [a, 0.0, b],
            [a, 0.0, -b],
        ],
        dtype=np.float64,
    )
    faces = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)
    return vertices, faces


def box_mesh(size_x_m: float, size_y_m: float, size_z_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box centred at the origin: 8 corners, 12 triangles, outward winding."""
    hx, hy, hz = 0.5 * float(size_x_m), 0.5 * float(size_y_m), 0.5 * float(size_z_m)
    # Corner k has x = +hx if bit 0 is set, y = +hy if bit 1, z = +hz if bit 2.
    vertices = np.array(
        [[hx if k & 1 else -hx, hy if k & 2 else -hy, hz if k & 4 else -hz] for k in range(8)],
        dtype=np.float64,
    )
    # Two triangles per face, each listed counter-clockwise seen from outside.
    faces = np.array(
        [
            [0, 4, 6], [0, 6, 2],  # -x
            [1, 3, 7], [1, 7, 5],  # +x
            [0, 1, 5], [0, 5, 4],  # -y
            [2, 6, 7], [2, 7, 3],  # +y
            [0, 2, 3], [0, 3, 1],  # -z
            [4, 5, 7], [4, 7, 6],  # +z
        ],
        dtype=np.int64,
    )
    return vertices, faces


def sphere_mesh(radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Sphere of ``radius_m`` centred at the origin: trimesh's icosphere, 3 subdivisions
    (642 vertices, 1280 triangles, wound outwards)."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=3, radius=float(radius_m))
    return np.asarray(sphere.vertices, dtype=np.float64), np.asarray(sphere.faces, dtype=np.int64)


def sphere_normals(vertices: np.ndarray) -> np.ndarray:
    """(V, 3) the analytic normals of a sphere centred at the origin: its vertices' directions."""
    v = np.asarray(vertices, dtype=np.float64)
    return v / np.linalg.norm(v, axis=1, keepdims=True)
