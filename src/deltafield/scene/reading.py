"""The steps both scene readers take alike: the TOML reader (:mod:`.loader`) and the
gt-scene/1 JSON reader (:mod:`.gtjson`).

Reading the scene file's text, turning its checked values into the arrays of
:mod:`.model` (camera matrix, rigid pose, object transform, unit vector) and building
the meshes (analytic shapes, mesh files). Every bad value is an :class:`InputError`
whose message starts with ``where``, the caller's "file: field" prefix
(``scene.toml: lights[0].direction``).
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import InputError
from .mesh_checks import check_mesh_body, check_mesh_material
from .schema import MAX_COORDINATE
from .shapes import box_mesh, quad_mesh, sphere_mesh, sphere_normals


def read_scene_text(path: Path) -> str:
    """The scene file's text (UTF-8)."""
    if not path.is_file():
        raise InputError(f"{path}: scene file not found" if not path.exists() else
                         f"{path}: not a scene file ({'a folder' if path.is_dir() else 'not a regular file'})")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read scene file ({exc})") from None
    # A byte order mark (editors on Windows write one) is UTF-8 all the same; TOML
    # and JSON readers would take it for a stray character at line 1, column 1.
    return text.removeprefix("\ufeff")


def intrinsic_matrix(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """The 3x3 pinhole matrix K."""
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], dtype=np.float64)


def rigid_pose(rows, where: str, atol: float) -> np.ndarray:
    """A 4x4 ``[[R, t], [0, 0, 0, 1]]`` with R a rotation to within ``atol``."""
    pose = np.array(rows, dtype=np.float64)
    r = pose[:3, :3]
    if not np.allclose(r @ r.T, np.eye(3), atol=atol) or np.linalg.det(r) < 0 or \
            not np.allclose(pose[3], [0.0, 0.0, 0.0, 1.0]):
        raise InputError(f"{where}: must be a rigid motion [[R, t], [0, 0, 0, 1]]")
    return pose


def object_transform(rows, where: str) -> np.ndarray:
    """A 4x4 affine object-to-world matrix (last row [0, 0, 0, 1]) whose 3x3 part
    is invertible (scale and shear allowed). The meshes are placed by its first
    three rows alone, so any other last row would be silently dropped."""
    m = np.array(rows, dtype=np.float64)
    if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0]):
        raise InputError(f"{where}: last row must be [0, 0, 0, 1] (an affine transform), got {m[3].tolist()}")
    m[3] = [0.0, 0.0, 0.0, 1.0]
    if abs(np.linalg.det(m[:3, :3])) < 1e-12:
        raise InputError(f"{where}: matrix is singular")
    return m


def unit_vector(v, where: str) -> np.ndarray:
    """``v`` normalised; it must be finite and non-zero. Scaled by its largest
    component first, so that a huge vector's norm cannot overflow."""
    d = np.asarray(v, dtype=np.float64)
    peak = float(np.max(np.abs(d))) if d.size else 0.0
    if not math.isfinite(peak) or peak == 0.0:
        raise InputError(f"{where}: must be a non-zero vector")
    d = d / peak
    norm = float(np.linalg.norm(d))
    if norm * peak < 1e-12:
        raise InputError(f"{where}: must be a non-zero vector")
    return d / norm


def shape_mesh(shape: str, size: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) of an analytic shape; ``size`` already checked (its count, > 0).

    "quad": ``[sx, sz]``, "box": ``[sx, sy, sz]`` (see :mod:`.shapes`), "sphere":
    ``[radius]`` (an icosphere, 3 subdivisions).
    """
    if shape == "quad":
        return quad_mesh(*size)
    if shape == "box":
        return box_mesh(*size)
    if shape == "sphere":
        return sphere_mesh(size[0])
    raise ValueError(f"unknown shape {shape!r}")


def shape_normals(shape: str, vertices: np.ndarray) -> np.ndarray | None:
    """(V, 3) a shape's own smooth normals: the sphere's analytic ones; None for the
    quad and the box, whose crease-angle normals are their faces' (scene/normals.py)."""
    return sphere_normals(vertices) if shape == "sphere" else None


def read_mesh(mesh_path: Path, where: str, material: bool = False):
    """``(mesh, vertices, faces, normals)`` of a triangle mesh file: the trimesh object
    (for its material), vertices (V, 3) float64, faces (F, 3) int64 and the file's own
    vertex normals (:func:`file_normals`: (V, 3) float64, or None where it has none).

    ``process=False`` keeps the file's triangles as they are (no merging or dropping),
    so that every renderer sees the very same faces. A file whose body holds less
    than its header declares is refused (:func:`check_mesh_body`); with ``material``
    (the scene takes the mesh's own colour, ``albedo = "mesh"``) so is a material
    colour or texture that trimesh would silently replace (:func:`check_mesh_material`).
    """
    import trimesh

    if not mesh_path.is_file():
        raise InputError(f"{where}: mesh file {mesh_path} not found")
    check_mesh_body(mesh_path, where)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            # What trimesh.load(force="mesh") does, the scene kept for the file's normals.
            loaded = trimesh.load_scene(str(mesh_path), process=False)
            mesh = loaded.to_mesh()
    except Exception as exc:  # trimesh raises many kinds for unreadable files
        raise InputError(f"{where}: cannot read mesh {mesh_path} ({exc})") from None
    for caught_warning in caught:
        # NumPy's overflow or invalid-value warnings while trimesh parses (a colour of 1e308)
        # are the file's numbers: an error naming it, not a stray warning line.
        if issubclass(caught_warning.category, RuntimeWarning):
            raise InputError(f"{where}: cannot read mesh {mesh_path} (a number beyond float range: "
                             f"{caught_warning.message})")
        warnings.warn(caught_warning.message, caught_warning.category, stacklevel=2)
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InputError(f"{where}: {mesh_path} holds no triangles")
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    # process=False leaves the file's arrays unchecked: a short vertex line, or a
    # face index past the vertices (or negative, which NumPy would wrap), is caught here.
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise InputError(f"{where}: {mesh_path}: vertices need 3 coordinates each, got an array of "
                         f"shape {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise InputError(f"{where}: {mesh_path}: faces need 3 vertex indices each, got an array of shape {faces.shape}")
    outside = (faces < 0) | (faces >= len(vertices))
    if outside.any():
        face = int(np.flatnonzero(outside.any(axis=1))[0])
        raise InputError(f"{where}: {mesh_path}: face {face} refers to vertex {int(faces[outside][0])}, but the mesh "
                         f"has vertices 0 to {len(vertices) - 1}")
    if not np.all(np.isfinite(vertices)):
        raise InputError(f"{where}: {mesh_path} has NaN or Inf vertices")
    if material:
        check_mesh_material(mesh_path, where)
    return mesh, vertices, faces, file_normals(loaded, len(vertices))


def file_normals(loaded, vertex_count: int) -> np.ndarray | None:
    """The vertex normals a mesh file gives (OBJ ``vn``, glTF ``NORMAL``, PLY ``nx ny
    nz``), (V, 3) in the order of ``loaded.to_mesh()``'s vertices, each of the file's
    meshes turned by its node's transform (the inverse transpose); rows of NaN for a mesh
    the file gives none; None where none of them has any.

    trimesh keeps a file's normals in its mesh's cache (what its own exporters read:
    ``"vertex_normals" in mesh._cache``) and computes them where absent; the copies
    ``to_mesh`` concatenates drop that cache, so that its ``vertex_normals`` are always
    trimesh's own, computed from the faces. They are read here from the loaded scene
    before, in the order ``to_mesh`` puts the meshes (``Scene.dump``: every geometry
    node's mesh, the meshes alone).
    """
    import trimesh

    rows, given = [], False
    for node in loaded.graph.nodes_geometry:
        transform, name = loaded.graph[node]
        geometry = loaded.geometry[name]
        if not isinstance(geometry, trimesh.Trimesh):
            continue
        linear = np.asarray(transform, dtype=np.float64)[:3, :3]
        own = geometry._cache["vertex_normals"] if "vertex_normals" in geometry._cache else None
        if own is None or np.shape(own) != (len(geometry.vertices), 3) or abs(np.linalg.det(linear)) < 1e-300:
            rows.append(np.full((len(geometry.vertices), 3), np.nan))
            continue
        with np.errstate(over="ignore", invalid="ignore"):
            rows.append(np.asarray(own, dtype=np.float64) @ np.linalg.inv(linear))
        given = True
    if not given or sum(len(r) for r in rows) != vertex_count:
        return None
    return np.concatenate(rows)


# The scene file's rule for every coordinate (schema.MAX_COORDINATE, 1000 km),
# a mesh's vertices as placed too: beyond it float32 keeps too few digits for the
# volume, the lights' maps and the camera's depth to hold a tabletop beside it
# (a triangle 1e9 m wide as O left a black frame).
MAX_COORDINATE_M = MAX_COORDINATE


def placed_mesh(name: str, vertices_obj, faces, object_to_world, where: str) -> None:
    """Check that a mesh, placed in the world, is something the renderer can
    draw: finite in float32 and with some triangle of non-zero area there."""
    v = np.asarray(vertices_obj, dtype=np.float64)
    m = np.asarray(object_to_world, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        world = v @ m[:3, :3].T + m[:3, 3]
        if not np.all(np.isfinite(world)) or np.abs(world).max(initial=0.0) > MAX_COORDINATE_M:
            raise InputError(f"{where}: mesh '{name}' reaches beyond {MAX_COORDINATE_M:g} m in the world, "
                             "more than the renderer's float32 can place (the scene format's limit on coordinates)")
        tri = world.astype(np.float32).astype(np.float64)[np.asarray(faces, dtype=np.int64)]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if not np.any(area > 0.0):
        raise InputError(f"{where}: mesh '{name}' has no area (every triangle is degenerate: collinear or "
                         "coincident corners, or too small for float32)")
