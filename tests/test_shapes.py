"""The analytic shapes (scene/shapes.py): the schema's quad and a closed box."""

from __future__ import annotations

import numpy as np
import pytest

from deltafield.scene.shapes import box_mesh, quad_mesh


def test_quad_triangles_are_the_schema_ones():
    v, f = quad_mesh(1.6, 0.8)
    a, b = 0.8, 0.4
    tris = v[f]
    np.testing.assert_array_equal(tris[0], [[-a, 0, -b], [-a, 0, b], [a, 0, b]])
    np.testing.assert_array_equal(tris[1], [[-a, 0, -b], [a, 0, b], [a, 0, -b]])
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    assert np.all(normals[:, 1] > 0) and np.allclose(normals[:, [0, 2]], 0.0)  # front normal +y


def test_box_is_closed_centred_and_wound_outwards():
    v, f = box_mesh(0.2, 0.4, 0.6)
    assert f.shape == (12, 3)
    np.testing.assert_allclose(v.min(axis=0), [-0.1, -0.2, -0.3])
    np.testing.assert_allclose(v.max(axis=0), [0.1, 0.2, 0.3])
    tris = v[f]
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    assert np.all(np.einsum("ij,ij->i", normals, tris.mean(axis=1)) > 0)  # outward
    # Closed and consistently wound: every directed edge appears once, its reverse once.
    edges = {(int(a), int(b)) for tri in f for a, b in zip(tri, np.roll(tri, -1), strict=True)}
    assert len(edges) == 36 and all((b, a) in edges for a, b in edges)
    # Divergence theorem: the signed volume is the box's.
    volume = np.einsum("ij,ij->i", tris[:, 0], np.cross(tris[:, 1], tris[:, 2])).sum() / 6.0
    assert volume == pytest.approx(0.2 * 0.4 * 0.6)
