"""Loading scenes (scene/loader.py, scene/gtjson.py): the validation scenes'
gt-scene/1 JSON and the TOML scene format (probe lights, mesh textures).
Errors in TOML files through the command line are in test_bad_input.py."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from deltafield.errors import InputError
from deltafield.scene.gtjson import load_gt_scene
from deltafield.scene.model import DirectionalLight, SpotLight
from deltafield.scene.shapes import box_mesh, quad_mesh
from helpers import EXAMPLES, GRACE, IDENTITY, VALIDATION, needs_shared, write_json_scene, write_toml

TEAPOT = VALIDATION / "public_teapot_desk" / "scene.json"
BUNNY = VALIDATION / "public_bunny_corner" / "scene.json"
needs_teapot = needs_shared("validation/public_teapot_desk/scene.json")


def real_object(**fields) -> dict:
    return {"object_to_world": IDENTITY, "albedo": [1, 1, 1], **fields}


# -- gt-scene/1 JSON (the validation scenes) -----------------------------------------------


@needs_teapot
def test_teapot_scene_loads_camera_objects_light_and_background():
    scene = load_gt_scene(TEAPOT)
    raw = json.loads(TEAPOT.read_text())
    cam = raw["camera"]
    np.testing.assert_array_equal(scene.camera.K, [[cam["fx"], 0, cam["cx"]], [0, cam["fy"], cam["cy"]], [0, 0, 1]])
    np.testing.assert_array_equal(scene.camera.world_to_camera, cam["world_to_camera"])
    assert not scene.camera.has_distortion
    assert [m.name for m in scene.real] == ["desk", "back_wall"] and [m.name for m in scene.synthetic] == ["teapot"]
    desk = scene.real[0]
    np.testing.assert_array_equal(desk.vertices_obj[desk.faces], quad_mesh(1.4, 1.0)[0][quad_mesh(1.4, 1.0)[1]])
    np.testing.assert_array_equal(scene.real[1].object_to_world, raw["real"][1]["object_to_world"])
    teapot = scene.synthetic[0]
    assert len(teapot.faces) > 1000 and teapot.vertices_obj.shape[1] == 3
    np.testing.assert_array_equal(teapot.albedo_rgb, raw["synthetic"][0]["albedo"])
    (light,) = scene.lights
    assert isinstance(light, DirectionalLight)
    assert np.linalg.norm(light.direction_world) == pytest.approx(1.0)
    np.testing.assert_array_equal(light.irradiance_w_m2, [3.0, 3.0, 3.0])
    with np.load(TEAPOT.parent / "gt.npz") as gt:
        np.testing.assert_array_equal(scene.background_rgb, gt["mu"])
    assert scene.background_rgb.dtype == np.float32
    assert not load_gt_scene(TEAPOT, background=None).background_rgb.any()


@needs_teapot
def test_bunny_spot_maps_falloff_start_to_inner_and_cutoff_to_outer():
    scene = load_gt_scene(BUNNY, background=None)
    (spot,) = scene.lights
    assert isinstance(spot, SpotLight)
    assert (spot.inner_deg, spot.outer_deg) == (30.0, 40.0)
    np.testing.assert_array_equal(spot.position_world, [0.45, 0.9, 0.45])
    d = np.array([-0.55, -0.9, -0.55])
    np.testing.assert_allclose(spot.direction_world, d / np.linalg.norm(d))
    np.testing.assert_array_equal(spot.intensity_w_sr, [6.0, 6.0, 6.0])


def test_point_light_is_a_180_degree_spot(tmp_path):
    path = write_json_scene(tmp_path, lights=[{"type": "point", "position": [0, 1, 0], "intensity": [2, 2, 2]}])
    (light,) = load_gt_scene(path, background=None).lights
    assert isinstance(light, SpotLight) and light.inner_deg == light.outer_deg == 180.0


def test_box_and_relative_mesh_paths(tmp_path):
    v, f = box_mesh(1.0, 1.0, 1.0)
    (tmp_path / "meshes").mkdir()
    lines = [f"v {x} {y} {z}" for x, y, z in v] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
    (tmp_path / "meshes" / "cube.obj").write_text("\n".join(lines) + "\n")
    from_file = {"name": "cube_file", "type": "mesh", "file": "meshes/cube.obj", "object_to_world": IDENTITY,
                 "albedo": [0.5, 0.5, 0.5]}
    box = {"name": "cube", "type": "box", "size": [0.1, 0.2, 0.3], "object_to_world": IDENTITY,
           "albedo": [0.5, 0.5, 0.5]}
    path = write_json_scene(tmp_path, synthetic=[box, from_file])
    scene = load_gt_scene(path, background=None)
    box, from_file = scene.synthetic
    np.testing.assert_array_equal(box.vertices_obj, box_mesh(0.1, 0.2, 0.3)[0])
    assert len(from_file.faces) == 12


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"lights": [{"type": "environment", "file": "probe.hdr"}]}, "lights[0].file: "),
        ({"lights": [{"type": "area", "position": [0, 1, 0]}]}, "lights[0].type: unknown light type"),
        ({"lights": [{"type": "spot", "position": [0, 1, 0], "direction": [0, -1, 0], "intensity": [1, 1, 1],
                      "cutoff_angle_deg": 20.0, "falloff_start_deg": 30.0}]}, "falloff_start_deg"),
        ({"lights": [{"type": "directional", "direction": [0, 0, 0], "irradiance": [1, 1, 1]}]}, "lights[0].direction"),
        ({"lights": []}, "no lights"),
        ({"real": [real_object(type="quad", size=[1.0])]}, "real[0].size"),
        ({"real": [real_object(type="quad", size=[1, 1], albedo=[1.5, 1, 1])]}, "real[0].albedo"),
        ({"real": [real_object(type="mesh", file="nope.obj")]}, "nope.obj not found"),
        ({"real": [real_object(type="cone")]}, "real[0].type"),
        ({"camera": {"width": 8, "height": 8, "fx": 10, "fy": 10, "cx": 4, "cy": 4,
                     "world_to_camera": (2 * np.eye(4)).tolist()}}, "camera.world_to_camera"),
        ({"camera": {"width": 8, "height": 8, "fy": 10, "cx": 4, "cy": 4, "world_to_camera": IDENTITY}}, "camera.fx"),
    ],
)
def test_bad_scene_files_raise_input_error_naming_the_field(tmp_path, overrides, message):
    path = write_json_scene(tmp_path, **overrides)
    with pytest.raises(InputError, match=message.replace("[", r"\[").replace("]", r"\]")) as info:
        load_gt_scene(path, background=None)
    assert str(path) in str(info.value)


def test_missing_scene_and_missing_gt_npz(tmp_path):
    with pytest.raises(InputError, match="scene file not found"):
        load_gt_scene(tmp_path / "absent.json")
    with pytest.raises(InputError, match="gt.npz"):
        load_gt_scene(write_json_scene(tmp_path), background="mu")
    (tmp_path / "bad.json").write_text("{ nope")
    with pytest.raises(InputError, match="not valid JSON"):
        load_gt_scene(tmp_path / "bad.json")



# -- TOML ----------------------------------------------------------------------------------


@needs_shared("data/probes/grace.hdr")
def test_scene_lit_by_a_probe(tmp_path):
    from deltafield.scene.environment import lights_from_probe
    from deltafield.scene.loader import load_scene

    doc = tomllib.loads((EXAMPLES / "tabletop" / "scene.toml").read_text())
    doc["lights"] = [{"type": "probe", "path": str(GRACE), "model": "latlong", "lights": 8}]
    scene = load_scene(write_toml(tmp_path, doc))
    want = lights_from_probe(GRACE, model="latlong", lights=8)
    assert len(scene.lights) == 8
    got = np.sum([light.irradiance_w_m2 for light in scene.lights], axis=0)
    assert np.allclose(got, np.sum([light.irradiance_w_m2 for light in want], axis=0))


def test_mesh_texture_orientation(ctx, tmp_path):
    """A glTF quad whose image is red on top, green below: uv v = 1 is the image's top row."""
    import trimesh
    from PIL import Image

    from deltafield.imageio import srgb_to_linear
    from deltafield.methods import open_renderer
    from deltafield.scene.demo import look_at_world_to_camera
    from deltafield.scene.loader import load_scene

    img = np.zeros((4, 4, 3), np.uint8)
    img[:2] = (255, 0, 0)
    img[2:] = (0, 255, 0)
    verts = np.array([[-1, 0, -1], [-1, 0, 1], [1, 0, 1], [1, 0, -1]], float)
    uv = np.array([[0, 1], [0, 0], [1, 0], [1, 1]], float)  # z = -1 at v = 1
    quad = trimesh.Trimesh(verts, [[0, 1, 2], [0, 2, 3]], process=False,
                           visual=trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(img)))
    quad.export(tmp_path / "quad.glb")
    pose = look_at_world_to_camera((0.0, 3.0, 0.0), (0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0))
    scene = load_scene(write_toml(tmp_path, {
        "camera": {"width": 64, "height": 64, "intrinsics": {"fx": 60.0, "fy": 60.0, "cx": 31.5, "cy": 31.5},
                   "world_to_camera": pose.tolist()},
        "background": {"render_real_scene": True},
        "real": [{"mesh": "quad.glb", "albedo": "mesh"}],
        "lights": [{"type": "directional", "direction": [0.0, -1.0, 0.0], "irradiance": [1.0, 1.0, 1.0]}],
        "settings": {"rsm_resolution": 32, "lpv_resolution": 4},
    }))
    renderer = open_renderer(scene, ctx)
    renderer.render_frame()
    albedo = renderer.read("gbuffer.albedo")[..., :3]
    # The camera's "up" is world -z, so the image's top rows see z < 0: the texture's top.
    red, green = srgb_to_linear(np.array([1.0, 0.0, 0.0])), srgb_to_linear(np.array([0.0, 1.0, 0.0]))
    assert np.allclose(albedo[20, 32], red, atol=0.02) and np.allclose(albedo[44, 32], green, atol=0.02)
    renderer.release()
