"""Shading normals: the normal each triangle corner is drawn with (GL-free, NumPy).

A mesh's ``normals`` mode (``MeshInstance.normals``, the scene file's per-object
``normals``) picks them:

* ``"flat"``: every corner takes its face's normal (the validation scenes' shading,
  ``shared/validation/SCHEMA.md``);
* ``"smooth"``: the mesh's own vertex normals (``MeshInstance.normals_obj``: a file's
  ``vn`` / ``NORMAL`` / ``nx ny nz``, or a shape's analytic normal) where it has them,
  else normals computed with a crease angle (:func:`crease_normals`).

Both the real-time renderer's triangle soup (``gpu/geometry.py``) and the Mitsuba
reference (``reference/mitsuba_scene.py``) take their normals from
:func:`corner_normals`, so the two shade the same surface.
"""

from __future__ import annotations

import hashlib
import math
from collections import OrderedDict

import numpy as np

# Faces around a vertex whose normals lie within this angle of the drawn face's are
# averaged into its corner's normal; beyond it the edge is a crease. 40 degrees: above
# the angles between neighbouring faces of the meshes meant to be smooth (the schema's
# icosphere: 5.8; the bunny, teapot and spot of shared/data/models: 99.5 %, 98.9 % and
# 99.3 % of their edges below it, their medians 3 to 5: what is left are the teapot's
# lid knob and spout tip, where a corner still averages its neighbours within 40, and
# scanning noise), below a box's 90 and a 45 degree chamfer, which stay sharp.
CREASE_ANGLE_DEG = 40.0

# A vertex position shared by more corners than this (a fan's hub) keeps its faces'
# own normals: the crease test compares every pair of faces around a vertex, and a
# mesh of n faces costs at most this many times 3n comparisons.
MAX_SMOOTH_VALENCE = 128

# Pairs of corners compared per step (bounds the memory of the pair arrays).
_PAIRS_PER_CHUNK = 1 << 21

# A corner's normal this close to its face's (cosine) is the face's, to the bit: a
# planar group (a quad, a box's side) gives exactly the flat soup.
_SAME_AS_FACE_COS = 1.0 - 1e-12

# A given normal shorter than this is no direction: the face's normal is taken.
_MIN_NORMAL_LENGTH = 1e-12

# The smooth normals of the last few meshes, by their content: a renderer uploads its
# meshes again at every set-up (O moved, new albedos), the reference reads them too, and
# the crease angle takes a third of a second for the 70 000 faces of the bunny.
_RECENT: OrderedDict = OrderedDict()
_RECENT_COUNT = 8


def face_normals(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    """((F, 3) unit face normals, (F,) bool: the face has an area). The normal is
    ``cross(v1 - v0, v2 - v0)`` normalised (zero for a degenerate face), float64."""
    v = np.asarray(vertices, dtype=np.float64)
    tri = v[np.asarray(faces, dtype=np.int64)]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    valid = length[:, 0] > 0
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0), valid


def corner_angles(vertices, faces) -> np.ndarray:
    """(F, 3) the angle of each triangle at each of its corners, radians."""
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]
    e1 = np.roll(tri, -1, axis=1) - tri
    e2 = np.roll(tri, -2, axis=1) - tri
    return np.arctan2(np.linalg.norm(np.cross(e1, e2), axis=2), np.einsum("fki,fki->fk", e1, e2))


def crease_normals(vertices, faces, crease_deg: float = CREASE_ANGLE_DEG) -> np.ndarray:
    """(F, 3, 3) unit normals per corner: the angle-weighted mean of the normals of
    the faces around the corner's vertex that lie within ``crease_deg`` of its own
    face's normal. Vertices are matched by position, so a seam the file splits (texture
    coordinates) stays smooth; a corner on a crease gets its own smooth group's normal.
    Degenerate faces take no part; a corner of a degenerate face gets its (zero) normal."""
    v = np.asarray(vertices, dtype=np.float64) + 0.0  # -0.0 and 0.0 are one position
    f = np.asarray(faces, dtype=np.int64)
    face_n, valid = face_normals(v, f)
    out = np.repeat(face_n[:, None, :], 3, axis=1).reshape(-1, 3)
    if len(f) == 0:
        return out.reshape(-1, 3, 3)
    _, position = np.unique(v, axis=0, return_inverse=True)
    group = position.reshape(-1)[f].reshape(-1)  # corner (3 face + k) -> its vertex position
    weight = np.where(valid[:, None], corner_angles(v, f), 0.0).reshape(-1)
    order = np.argsort(group, kind="stable")
    sorted_group = group[order]
    starts = np.flatnonzero(np.r_[True, sorted_group[1:] != sorted_group[:-1]])
    counts = np.diff(np.r_[starts, len(order)])
    start = np.repeat(starts, counts)  # per sorted corner: where its group starts, its size
    count = np.repeat(counts, counts)
    todo = np.flatnonzero((count <= MAX_SMOOTH_VALENCE) & valid[order // 3])
    cos_crease = math.cos(math.radians(crease_deg))
    begin = 0
    while begin < len(todo):
        # As many corners as fit _PAIRS_PER_CHUNK pairs (at least one): each is paired
        # with every corner at its position (itself included), partner by partner.
        cumulative = np.cumsum(count[todo[begin:begin + _PAIRS_PER_CHUNK]])
        end = begin + max(1, int(np.searchsorted(cumulative, _PAIRS_PER_CHUNK, side="right")))
        chunk = todo[begin:end]
        reps = count[chunk]
        local = np.repeat(np.arange(len(chunk)), reps)
        first = np.repeat(np.cumsum(reps) - reps, reps)
        partner = order[start[chunk][local] + np.arange(len(local)) - first]
        me = order[chunk]
        own_n, other_n = face_n[me // 3][local], face_n[partner // 3]
        w = weight[partner] * (np.einsum("ij,ij->i", own_n, other_n) >= cos_crease)
        sums = np.stack([np.bincount(local, w * other_n[:, k], minlength=len(chunk)) for k in range(3)], axis=1)
        length = np.linalg.norm(sums, axis=1, keepdims=True)
        mean = np.divide(sums, length, out=face_n[me // 3].copy(), where=length > 0)
        same = np.einsum("ij,ij->i", mean, face_n[me // 3]) >= _SAME_AS_FACE_COS
        out[me] = np.where(same[:, None], face_n[me // 3], mean)
        begin = end
    return out.reshape(-1, 3, 3)


def corner_normals(mesh) -> np.ndarray:
    """(F, 3, 3) unit object-space normals per corner of ``mesh`` (a MeshInstance),
    for its ``normals`` mode (module docstring), read-only. A given normal that is zero,
    not finite or shorter than a direction falls back to the face's normal; a row of NaN
    (a mesh of the file that gave none) to the crease angle's; each is turned to its
    face's side (surfaces are two-sided: only the three corners' agreement matters)."""
    v = np.asarray(mesh.vertices_obj, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    if mesh.normals == "flat":
        face_n, _ = face_normals(v, f)
        return np.repeat(face_n[:, None, :], 3, axis=1)
    if mesh.normals != "smooth":
        raise ValueError(f"normals must be 'smooth' or 'flat', got {mesh.normals!r}")
    given = None if mesh.normals_obj is None else np.asarray(mesh.normals_obj, dtype=np.float64)
    digest = hashlib.blake2b(digest_size=16)
    for array in (v, f) + (() if given is None else (given,)):
        digest.update(repr(array.shape).encode())
        digest.update(np.ascontiguousarray(array).tobytes())
    key = digest.digest()
    if key not in _RECENT:
        _RECENT[key] = _smooth_normals(v, f, given)
        _RECENT[key].setflags(write=False)
        while len(_RECENT) > _RECENT_COUNT:
            _RECENT.popitem(last=False)
    _RECENT.move_to_end(key)
    return _RECENT[key]


def _smooth_normals(v: np.ndarray, f: np.ndarray, given: np.ndarray | None) -> np.ndarray:
    """:func:`corner_normals` of a smooth mesh: ``given`` its vertex normals or None."""
    if given is None:
        return crease_normals(v, f)
    face_n, _ = face_normals(v, f)
    flat = np.repeat(face_n[:, None, :], 3, axis=1)
    if given.shape != v.shape:
        raise ValueError(f"normals_obj must be one normal per vertex, shape {v.shape}, got {given.shape}")
    corners = given[f]
    missing = np.all(np.isnan(corners), axis=2)
    with np.errstate(over="ignore", invalid="ignore"):
        length = np.linalg.norm(corners, axis=2, keepdims=True)
    usable = np.isfinite(length[..., 0]) & (length[..., 0] > _MIN_NORMAL_LENGTH)
    unit = np.divide(corners, length, out=flat.copy(), where=usable[..., None])
    unit = np.where((np.einsum("fki,fi->fk", unit, face_n) < 0)[..., None], -unit, unit)
    out = np.where(usable[..., None], unit, flat)
    if missing.any():
        out = np.where(missing[..., None], crease_normals(v, f), out)
    return out
