"""Shading normals (scene/normals.py, issue 22): the normal each triangle corner is drawn
with, in the triangle soup (gpu/geometry.py), the G-buffer and the Mitsuba reference.

"smooth" (the default for a scene file's meshes and shapes): a mesh file's own vertex
normals, the sphere's analytic ones, or normals computed with a crease angle; "flat":
the face normals, as every mesh was drawn before and as the validation scenes' schema
shades them.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from deltafield.gpu.geometry import triangle_soup
from deltafield.scene.demo import demo_scene
from deltafield.scene.loader import load_scene
from deltafield.scene.model import MeshInstance
from deltafield.scene.normals import CREASE_ANGLE_DEG, corner_normals, crease_normals
from deltafield.scene.shapes import box_mesh, quad_mesh, sphere_mesh
from helpers import EXAMPLES, SHARED, VALIDATION, needs_shared, write_toml
from test_bad_input import base


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def face_normal_soup(vertices, faces) -> np.ndarray:
    """The soup's normals as every mesh was drawn before shading normals: each face's
    ``cross(v1 - v0, v2 - v0)`` normalised, at its three corners, float32."""
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    keep = length[:, 0] > 0
    return np.repeat((n[keep] / length[keep])[:, None, :], 3, axis=1).reshape(-1, 3).astype(np.float32)


def mesh_of(vertices, faces, **kw) -> MeshInstance:
    return MeshInstance("m", np.asarray(vertices, dtype=np.float64), np.asarray(faces), np.eye(4), np.full(3, 0.5),
                        **kw)


def soup_normals(mesh: MeshInstance) -> np.ndarray:
    return triangle_soup(mesh)[:, 3:6].reshape(-1, 3, 3)


def corner_angle(p, a, b) -> float:
    e1, e2 = np.subtract(a, p), np.subtract(b, p)
    return math.acos(np.dot(e1, e2) / (np.linalg.norm(e1) * np.linalg.norm(e2)))


# -- the crease angle, in NumPy ------------------------------------------------------------------

# A hinge and a wall: faces a (in y = 0, normal +y) and b (20 degrees up from it) share the
# edge p0-p1, a smooth group; the wall w (normal (1, 0, 0.5), 90 degrees from a) shares the
# edge p0-p2 with a: a crease.
S, C = math.sin(math.radians(20.0)), math.cos(math.radians(20.0))
P = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 0.0, -1.0], [0.5, S, C], [0.0, -1.0, 0.0]])
A, B, W = [0, 1, 2], [0, 3, 1], [0, 4, 2]
N_A, N_B, N_W = np.array([0.0, 1.0, 0.0]), np.array([0.0, C, -S]), unit([1.0, 0.0, 0.5])


def test_a_smooth_group_is_averaged_by_angle_and_a_crease_stays_sharp():
    n = soup_normals(mesh_of(P, [A, B, W]))  # smooth by default, no normals of its own: the crease angle
    # p0: a and b smooth together (each weighted by its angle there), the wall is beyond the crease
    at_p0 = unit(corner_angle(P[0], P[1], P[2]) * N_A + corner_angle(P[0], P[3], P[1]) * N_B)
    at_p1 = unit(corner_angle(P[1], P[2], P[0]) * N_A + corner_angle(P[1], P[0], P[3]) * N_B)
    np.testing.assert_allclose(n[0, 0], at_p0, atol=1e-6)  # a's corner at p0
    np.testing.assert_allclose(n[1, 0], at_p0, atol=1e-6)  # b's corner at p0: the same normal, no seam
    np.testing.assert_allclose(n[0, 1], at_p1, atol=1e-6)
    np.testing.assert_allclose(n[1, 2], at_p1, atol=1e-6)
    # a's corner at p2 has only a and the wall around it: a's own normal, to the bit
    np.testing.assert_array_equal(n[0, 2], N_A.astype(np.float32))
    np.testing.assert_allclose(n[1, 1], N_B, atol=1e-7)  # p3: b alone
    # the wall: its own normal at every corner (p0 and p2 lie on the crease)
    np.testing.assert_allclose(n[2], np.tile(N_W, (3, 1)), atol=1e-7)
    # the same in float64, without the soup
    np.testing.assert_allclose(crease_normals(P, [A, B, W])[0, 0], at_p0, atol=1e-12)


def test_the_crease_angle_decides_a_group():
    # b is 20 degrees from a: smooth at 40 degrees, its own face at 10
    wide = crease_normals(P, [A, B, W], crease_deg=40.0)
    narrow = crease_normals(P, [A, B, W], crease_deg=10.0)
    assert np.degrees(np.arccos(wide[0, 0] @ N_A)) > 5.0
    np.testing.assert_array_equal(narrow[0, 0], N_A)
    assert 20.0 < CREASE_ANGLE_DEG < 45.0


def test_vertices_split_by_the_file_at_one_position_stay_smooth():
    # the hinge with p0 and p1 given twice (a texture seam): the same normals as shared vertices
    split = np.concatenate([P, P[:2]])
    shared = crease_normals(P, [A, B])
    np.testing.assert_allclose(crease_normals(split, [A, [5, 3, 6]]), shared, atol=1e-12)


def test_planar_shapes_are_flat_and_the_sphere_is_round():
    for vertices, faces in (quad_mesh(1.6, 1.2), box_mesh(0.2, 0.4, 0.6)):
        np.testing.assert_array_equal(soup_normals(mesh_of(vertices, faces)).reshape(-1, 3),
                                      face_normal_soup(vertices, faces))
    # the icosphere without its analytic normals: the crease angle's are within 0.5 degrees of them
    v, f = sphere_mesh(0.1)
    n = crease_normals(v, f)
    assert np.degrees(np.arccos(np.clip(np.einsum("fki,fki->fk", n, unit(v[f])), -1, 1))).max() < 0.5


def test_flat_reproduces_the_face_normals_exactly():
    scene = demo_scene(64, 48)
    for mesh in scene.real + scene.synthetic:
        flat = dataclasses.replace(mesh, normals="flat")
        np.testing.assert_array_equal(soup_normals(flat).reshape(-1, 3),
                                      face_normal_soup(mesh.vertices_obj, mesh.faces))
        # positions and uv are as they were too: only the normal columns change with the mode
        np.testing.assert_array_equal(triangle_soup(flat)[:, [0, 1, 2, 6, 7]], triangle_soup(mesh)[:, [0, 1, 2, 6, 7]])
    sphere = scene.synthetic[0]
    assert sphere.normals == "smooth" and not np.array_equal(soup_normals(sphere).reshape(-1, 3),
                                                              face_normal_soup(sphere.vertices_obj, sphere.faces))


def test_given_normals_are_used_and_a_zero_one_falls_back_to_the_face():
    given = np.array([unit([0.1, 1.0, 0.0]), unit([0.0, 1.0, 0.2]), [0.0, 0.0, 0.0], unit([0.0, 1.0, -0.1]),
                      [np.nan] * 3])
    n = corner_normals(mesh_of(P, [A, B, W], normals_obj=np.nan_to_num(given, nan=0.0)))
    np.testing.assert_allclose(n[0, 0], given[0])
    np.testing.assert_allclose(n[1, 1], given[3])
    np.testing.assert_array_equal(n[0, 2], N_A)  # p2's normal is zero: a's face normal
    np.testing.assert_allclose(n[2, 1], N_W)  # p4's too (given as zero): the wall's
    # a row of NaN: the file gave that mesh none; it takes the crease angle's
    n = corner_normals(mesh_of(P, [A, B, W], normals_obj=given))
    np.testing.assert_allclose(n[2, 1], crease_normals(P, [A, B, W])[2, 1])
    # a normal given against its face's side is turned to it (two-sided: the corners must agree)
    flipped = corner_normals(mesh_of(P, [A, B, W], normals_obj=-np.nan_to_num(given, nan=1.0)))
    np.testing.assert_allclose(flipped[0, 0], given[0])


# -- the scene file: the mode, a file's own normals ------------------------------------------------

def _obj_scene(tmp_path, obj_text: str, **object_keys):
    (tmp_path / "m.obj").write_text(obj_text)
    doc = base()
    doc["synthetic"][0] = {"name": "m", "mesh": "m.obj", "albedo": [0.5, 0.5, 0.5], **object_keys}
    return load_scene(write_toml(tmp_path, doc))


# vn lines far from the face normal (+z): the file's, not trimesh's recomputed ones, must arrive
OBJ = """v 0 0 0
v 1 0 0
v 0 1 0
v 1 1 0
vn 0.6 0 0.8
vn 0 0.6 0.8
vn -0.6 0 0.8
vn 0 -0.6 0.8
f 1//1 2//2 3//3
f 2//3 4//4 3//1
"""


def test_a_files_own_normals_arrive(tmp_path):
    scene = _obj_scene(tmp_path, OBJ)
    mesh = scene.synthetic[0]
    vn = np.array([[0.6, 0, 0.8], [0, 0.6, 0.8], [-0.6, 0, 0.8], [0, -0.6, 0.8]])
    # vertex 2 (index 1) has two normals in the file, vertex 3 (index 2) too: trimesh splits them
    corners = vn[[[0, 1, 2], [2, 3, 0]]]
    assert mesh.normals == "smooth" and mesh.normals_obj is not None
    np.testing.assert_allclose(mesh.normals_obj[mesh.faces], corners)
    np.testing.assert_allclose(soup_normals(mesh), corners, atol=1e-7)
    # "flat" leaves the file's normals aside
    flat = _obj_scene(tmp_path, OBJ, normals="flat").synthetic[0]
    assert flat.normals == "flat" and flat.normals_obj is None
    np.testing.assert_array_equal(soup_normals(flat), np.tile([0.0, 0.0, 1.0], (2, 3, 1)).astype(np.float32))


def test_a_file_without_normals_takes_the_crease_angle(tmp_path):
    text = "".join(line + "\n" for line in OBJ.splitlines() if not line.startswith("vn")).replace("//", "#")
    text = "\n".join(" ".join(p.split("#")[0] for p in line.split()) for line in text.splitlines()) + "\n"
    mesh = _obj_scene(tmp_path, text).synthetic[0]
    assert mesh.normals_obj is None
    np.testing.assert_array_equal(soup_normals(mesh), np.tile([0.0, 0.0, 1.0], (2, 3, 1)).astype(np.float32))


@pytest.mark.parametrize("suffix", ["ply", "glb"])
def test_ply_and_gltf_normals_arrive_turned_by_the_files_transform(tmp_path, suffix):
    import trimesh

    v, f = np.asarray(P[:4]), np.array([A, B])
    vn = unit([[0.0, 1.0, 0.3], [0.2, 1.0, 0.0], [0.0, 1.0, -0.2], [0.1, 1.0, 0.1]])
    geometry = trimesh.Trimesh(v, f, vertex_normals=vn, process=False)
    path = tmp_path / f"m.{suffix}"
    if suffix == "glb":  # a node that stretches x by 2: its normals by the inverse transpose
        scene = trimesh.Scene()
        scene.add_geometry(geometry, transform=np.diag([2.0, 1.0, 1.0, 1.0]))
        scene.export(str(path))
        vn = unit(vn * [0.5, 1.0, 1.0])
    else:
        geometry.export(str(path))
    doc = base()
    doc["synthetic"][0] = {"name": "m", "mesh": path.name, "albedo": [0.5, 0.5, 0.5]}
    mesh = load_scene(write_toml(tmp_path, doc)).synthetic[0]
    np.testing.assert_allclose(unit(mesh.normals_obj), vn, atol=1e-6)
    np.testing.assert_allclose(soup_normals(mesh), vn[f], atol=1e-6)


def test_shapes_default_to_smooth_the_sphere_with_its_analytic_normals(tmp_path):
    doc = base()
    doc["synthetic"][0] = {"name": "ball", "shape": "sphere", "size": [0.1], "albedo": [0.5, 0.5, 0.5]}
    doc["real"][0]["normals"] = "flat"
    scene = load_scene(write_toml(tmp_path, doc))
    ball = scene.synthetic[0]
    assert ball.normals == "smooth" and scene.real[0].normals == "flat" and scene.real[1].normals == "smooth"
    np.testing.assert_allclose(soup_normals(ball), unit(ball.vertices_obj[ball.faces]), atol=1e-6)


@needs_shared("validation")
def test_the_validation_scenes_and_their_examples_stay_flat():
    from deltafield.scene.gtjson import load_gt_scene

    paths = sorted(VALIDATION.glob("*/scene.json"))
    assert paths
    for path in paths:
        scene = load_gt_scene(path, background=None)
        assert {m.normals for m in scene.real + scene.synthetic} == {"flat"}, path
    for name in ("bunny_corner_synth", "teapot_desk_synth", "spot_probe_synth"):
        scene = load_scene(EXAMPLES / name / "scene.toml")
        assert {m.normals for m in scene.real + scene.synthetic} == {"flat"}, name


@needs_shared("data/models/teapot.obj")
def test_a_user_mesh_is_smooth_unless_asked_flat(tmp_path):
    doc = base()
    doc["synthetic"][0] = {"name": "teapot", "mesh": str(SHARED / "data/models/teapot.obj"), "albedo": [0.5] * 3}
    teapot = load_scene(write_toml(tmp_path, doc)).synthetic[0]
    n, flat = soup_normals(teapot).reshape(-1, 3), face_normal_soup(teapot.vertices_obj, teapot.faces)
    angle = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n, flat), -1.0, 1.0)))
    # no corner farther from its face than the crease angle, and most are moved
    assert angle.max() < CREASE_ANGLE_DEG and np.median(angle) > 0.5


# -- on the GPU: the G-buffer's normals ----------------------------------------------------------

def test_the_demo_spheres_gbuffer_normals_are_its_analytic_normals(ctx):
    from deltafield.methods import open_renderer
    from deltafield.scene.settings import Settings

    scene = demo_scene(160, 120, Settings(method="dr"))
    sphere = scene.synthetic[0]
    centre = sphere.object_to_world[:3, 3]
    radii = {}
    for mode in ("smooth", "flat"):
        scene.synthetic = [dataclasses.replace(sphere, normals=mode)]
        with open_renderer(scene, ctx) as renderer:
            renderer.render_frame()
            pos_id, normal = renderer.read("gbuffer.pos_id"), renderer.read("gbuffer.normal")[..., :3]
        on_o = np.rint(pos_id[..., 3]) == len(scene.real) + 1
        analytic = unit(pos_id[..., :3] - centre)
        to_camera = unit(scene.camera.centre_world - pos_id[..., :3])
        # O's pixels but the outermost sliver, where the polyhedron's faces show past the
        # sphere's silhouette (its own normal there faces away from the camera)
        facing = on_o & (np.einsum("hwc,hwc->hw", analytic, to_camera) > 0.1)
        assert facing.sum() > 0.9 * on_o.sum() > 500
        angle = np.degrees(np.arccos(np.clip(np.einsum("hwc,hwc->hw", normal, analytic), -1.0, 1.0)))[facing]
        radii[mode] = (np.median(angle), angle.max())
    assert radii["smooth"][1] < 0.5, radii  # within half a degree everywhere
    assert radii["flat"][0] > 1.5, radii  # the faces: degrees off (a polyhedron)


# -- the Mitsuba reference shades the same surface -----------------------------------------------

def test_the_reference_shades_a_smooth_sphere_with_its_smooth_normals(mi):
    from deltafield.reference.mitsuba_scene import mitsuba_mesh
    from deltafield.reference.render import render_radiance
    from deltafield.scene.demo import look_at_world_to_camera
    from deltafield.scene.model import Camera, DirectionalLight, Scene

    sphere = demo_scene(16, 12).synthetic[0]
    params = mi.traverse(mitsuba_mesh(sphere, "ball"))
    np.testing.assert_allclose(np.array(params["vertex_normals"]).reshape(-1, 3),
                               corner_normals(sphere).reshape(-1, 3), atol=1e-6)
    # The sphere filling a 32 x 32 view, lit from the camera's upper left; direct light alone.
    centre = sphere.object_to_world[:3, 3]
    eye = centre + [0.0, 0.0, 0.5]
    k = np.array([[70.0, 0.0, 15.5], [0.0, 70.0, 15.5], [0.0, 0.0, 1.0]])
    camera = Camera(32, 32, k, np.zeros(5), look_at_world_to_camera(eye, centre))
    towards_light = unit([-0.4, 0.5, 1.0])
    light = DirectionalLight(-towards_light, np.array([2.0, 2.0, 2.0]))
    # Each pixel centre's ray onto the sphere: its analytic normal there, its radiance albedo E cos / pi.
    u, v = np.meshgrid(np.arange(32.0), np.arange(32.0))
    r = camera.world_to_camera[:3, :3]
    rays = unit(np.stack([(u - 15.5) / 70.0, (v - 15.5) / 70.0, np.ones_like(u)], -1) @ r)
    b = np.einsum("hwc,c->hw", rays, eye - centre)
    disc = b * b - (np.dot(eye - centre, eye - centre) - 0.1 ** 2)
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    normal = unit(eye + t[..., None] * rays - centre)
    cos = np.einsum("hwc,c->hw", normal, towards_light)
    expected = sphere.albedo_rgb[1] * 2.0 * np.maximum(cos, 1e-6) / np.pi
    inner = (disc > 0.5 * 0.1 ** 2 * np.einsum("hwc,c->hw", rays, unit(eye - centre)) ** 2) & (cos > 0.2)
    assert inner.sum() > 200
    error = {}
    for mode in ("smooth", "flat"):
        mesh = dataclasses.replace(sphere, normals=mode)
        scene = Scene(camera, np.zeros((32, 32, 3), np.float32), [], [mesh], [light])
        img = render_radiance(scene, include_synthetic=True, spp=16, max_depth=2)[..., 1]
        error[mode] = np.abs(img / expected - 1.0)[inner]
    # smooth: the sphere's own shading, to within the pixel's spread of normals; flat: its faces'
    summary = {mode: (float(np.median(e)), float(e.max())) for mode, e in error.items()}
    assert summary["smooth"][0] < 0.005 and summary["smooth"][1] < 0.05, summary
    assert summary["flat"][0] > 3.0 * summary["smooth"][0] and summary["flat"][1] > 2.0 * summary["smooth"][1], summary
