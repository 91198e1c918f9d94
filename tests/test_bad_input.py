"""Bad input through the command line: one error line, exit 2, nothing written.

Every case runs ``deltafield render`` in-process (``deltafield.cli.main``) on a scene
written into ``tmp_path`` from a small valid base scene (64x48 camera, 8^3 volume, 64^2
RSM), and checks the contract of docs/scene-format.md: return code 2, exactly one line on
stderr, starting ``deltafield: error:`` and naming the file and/or field at fault (for
an unknown key: the key and its line), no traceback, and an ``--out`` folder that was not
created or holds no files. One positive case renders the base scene and checks the nine
output files.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from deltafield.imageio import encode_exr, encode_png
from helpers import OUTPUT_FILES, to_toml, write_toml

W, H = 64, 48

# The tabletop example's camera (a rigid OpenCV world-to-camera), scaled to 64x48.
WORLD_TO_CAMERA = [
    [0.9938837346736189, 0.0, -0.11043152607484656, 0.0],
    [0.053379092898775904, -0.8754171235399247, 0.4804118360889831, 0.04377085617699626],
    [-0.09667364890456637, -0.4833682445228318, -0.8700628401410972, 1.0585764555050017],
    [0.0, 0.0, 0.0, 1.0],
]

BASE: dict = {
    "camera": {
        "width": W,
        "height": H,
        "intrinsics": {"fx": 56.0, "fy": 56.0, "cx": 31.5, "cy": 23.5},
        "world_to_camera": WORLD_TO_CAMERA,
    },
    "background": {"render_real_scene": True},
    "real": [
        {"name": "table", "shape": "quad", "size": [1.6, 1.2], "albedo": [0.7, 0.7, 0.7]},
        {
            "name": "card",
            "shape": "quad",
            "size": [0.5, 0.8],
            "object_to_world": [[0.0, -1.0, 0.0, 0.25], [1.0, 0.0, 0.0, 0.25],
                                [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]],
            "albedo": [0.05, 0.15, 0.8],
        },
    ],
    "synthetic": [
        {
            "name": "box",
            "shape": "box",
            "size": [0.14, 0.14, 0.14],
            "object_to_world": [[1.0, 0.0, 0.0, 0.1], [0.0, 1.0, 0.0, 0.07],
                                [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]],
            "albedo": [0.9, 0.4, 0.05],
        }
    ],
    "lights": [
        {"type": "directional", "direction": [0.3, -1.0, -0.2], "irradiance": [3.0, 3.0, 3.0]},
        {"type": "spot", "position": [-0.5, 0.8, 0.5], "direction": [0.55, -0.7, -0.45],
         "intensity": [2.0, 2.0, 2.0], "inner_deg": 30.0, "outer_deg": 45.0},
    ],
    "settings": {"lpv_resolution": 8, "rsm_resolution": 64},
}

def base() -> dict:
    return copy.deepcopy(BASE)


def line_of(path: Path, needle: str) -> int:
    """1-based number of the only line of ``path`` that contains ``needle``."""
    hits = [n for n, line in enumerate(path.read_text().splitlines(), start=1) if needle in line]
    assert len(hits) == 1, f"{needle!r} is on lines {hits}"
    return hits[0]


# -- running the command ------------------------------------------------------------------------

def run_bad(cli, tmp_path: Path, scene: Path | str, *extra: str) -> str:
    """Run ``deltafield render`` on a bad scene; check the error contract; return the line."""
    out = tmp_path / "out"
    captured = cli("render", scene, "--out", out, *extra)
    rc = captured.rc
    assert rc == 2, f"return code {rc}; stderr: {captured.err!r}"
    assert "Traceback" not in captured.err and "Traceback" not in captured.out
    lines = captured.err.splitlines()
    assert len(lines) == 1, f"want exactly one stderr line, got {lines!r}"
    assert lines[0].startswith("deltafield: error: "), lines[0]
    assert not out.exists() or not any(out.iterdir()), f"{out} holds {sorted(p.name for p in out.iterdir())}"
    return lines[0]


def run_bad_doc(cli, tmp_path: Path, doc: dict | str, *extra: str) -> tuple[str, Path]:
    path = write_toml(tmp_path, doc)
    return run_bad(cli, tmp_path, path, *extra), path


# -- the scene file itself ------------------------------------------------------------------------

def test_scene_file_missing(cli, tmp_path):
    missing = tmp_path / "nope.toml"
    line = run_bad(cli, tmp_path, missing)
    assert str(missing) in line and "not found" in line


def test_scene_path_is_a_folder(cli, tmp_path):
    folder = tmp_path / "a_folder.toml"
    folder.mkdir()
    line = run_bad(cli, tmp_path, folder)
    assert str(folder) in line


@pytest.mark.parametrize("text", [
    "[camera\nwidth = 64\n",  # unclosed table header
    "[camera]\nwidth = = 64\n",  # bad value
    "[camera]\nwidth = 64\nwidth = 65\n",  # duplicate key
    "not toml at all\n",
])
def test_invalid_toml(cli, tmp_path, text):
    line, path = run_bad_doc(cli, tmp_path, text)
    assert str(path) in line and "not valid TOML" in line


def test_scene_file_not_utf8(cli, tmp_path):
    path = tmp_path / "scene.toml"
    path.write_bytes(to_toml(base()).encode() + b"# \xff\xfe\n")
    line = run_bad(cli, tmp_path, path)
    assert str(path) in line and "cannot read" in line


def test_scene_file_unreadable(cli, tmp_path):
    import os

    path = write_toml(tmp_path, base())
    path.chmod(0)
    try:
        if os.access(path, os.R_OK):
            pytest.skip("running as a user who can read a mode-000 file (root)")
        line = run_bad(cli, tmp_path, path)
        assert str(path) in line
    finally:
        path.chmod(0o644)


def test_empty_scene(cli, tmp_path):
    line, path = run_bad_doc(cli, tmp_path, "")
    assert str(path) in line and "camera" in line


# -- meshes ---------------------------------------------------------------------------------

def test_missing_mesh_file(cli, tmp_path):
    doc = base()
    doc["synthetic"][0] = {"name": "bunny", "mesh": "models/missing.obj"}
    line, _ = run_bad_doc(cli, tmp_path, doc)
    assert "missing.obj" in line and "synthetic[0].mesh" in line and "not found" in line


def test_empty_mesh(cli, tmp_path):
    (tmp_path / "empty.obj").write_text("# vertices, no faces\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n")
    doc = base()
    doc["real"][1] = {"name": "empty", "mesh": "empty.obj"}
    line, _ = run_bad_doc(cli, tmp_path, doc)
    assert "empty.obj" in line and "real[1].mesh" in line


def test_unreadable_mesh(cli, tmp_path):
    (tmp_path / "junk.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 9\nend_header\n\x00")
    doc = base()
    doc["synthetic"][0] = {"name": "junk", "mesh": "junk.ply"}
    line, _ = run_bad_doc(cli, tmp_path, doc)
    assert "junk.ply" in line and "synthetic[0].mesh" in line


# -- background -------------------------------------------------------------------------------

def test_background_image_missing(cli, tmp_path):
    doc = base()
    doc["background"] = {"image": "photo.png"}
    line, _ = run_bad_doc(cli, tmp_path, doc)
    assert str(tmp_path / "photo.png") in line and "not found" in line


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_background_exr_not_finite(cli, tmp_path, bad):
    img = np.full((H, W, 3), 0.25, np.float32)
    img[5, 7, 1] = bad
    (tmp_path / "photo.exr").write_bytes(encode_exr(img))
    doc = base()
    doc["background"] = {"image": "photo.exr"}
    line, _ = run_bad_doc(cli, tmp_path, doc)
    assert "photo.exr" in line and ("NaN" in line or "Inf" in line)


def test_background_not_an_image(cli, tmp_path):
    (tmp_path / "photo.png").write_bytes(b"this is not a PNG")
    doc = base()
    doc["background"] = {"image": "photo.png"}
    line, _ = run_bad_doc(cli, tmp_path, doc)
    assert "photo.png" in line


def test_background_size_differs_from_camera(cli, tmp_path):
    (tmp_path / "photo.png").write_bytes(encode_png(np.zeros((H + 2, W, 3), np.uint8)))
    doc = base()
    doc["background"] = {"image": "photo.png"}
    line, _ = run_bad_doc(cli, tmp_path, doc)
    assert "photo.png" in line and f"{W}x{H + 2}" in line and f"{W}x{H}" in line


def test_background_needs_exactly_one_source(cli, tmp_path):
    doc = base()
    doc["background"] = {"image": "photo.png", "render_real_scene": True}
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert str(path) in line and "background" in line


# -- lights ---------------------------------------------------------------------------------

@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_light_irradiance_not_finite(cli, tmp_path, bad):
    doc = base()
    doc["lights"][0]["irradiance"] = [3.0, bad, 3.0]
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert f"{path}:{line_of(path, 'irradiance =')}:" in line
    assert "lights[0].irradiance[1]" in line and "finite" in line


def test_light_intensity_negative(cli, tmp_path):
    doc = base()
    doc["lights"][1]["intensity"] = [2.0, 2.0, -1.0]
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert str(path) in line and "lights[1].intensity[2]" in line


@pytest.mark.parametrize("light", [0, 1])
def test_zero_direction(cli, tmp_path, light):
    doc = base()
    doc["lights"][light]["direction"] = [0.0, 0.0, 0.0]
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert str(path) in line and f"lights[{light}].direction" in line and "non-zero" in line


def test_unknown_light_type(cli, tmp_path):
    doc = base()
    doc["lights"][0]["type"] = "point"
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert str(path) in line and "lights[0]" in line


def test_spot_inner_exceeds_outer(cli, tmp_path):
    doc = base()
    doc["lights"][1].update(inner_deg=50.0, outer_deg=40.0)
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert str(path) in line and "lights[1].inner_deg" in line


@pytest.mark.parametrize("value", [-1.0, 35.0, float("nan"), "5", True])
def test_directional_angular_radius_out_of_range(cli, tmp_path, value):
    doc = base()
    doc["lights"][0]["angular_radius_deg"] = value
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert str(path) in line and "lights[0].angular_radius_deg" in line


def test_spot_lights_have_no_angular_radius(cli, tmp_path):
    doc = base()
    doc["lights"][1]["angular_radius_deg"] = 2.0
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert str(path) in line and "angular_radius_deg" in line


# -- camera -----------------------------------------------------------------------------------

@pytest.mark.parametrize("key,value", [("fx", 0.0), ("fx", -56.0), ("fy", 0.0), ("fy", -1.0)])
def test_non_positive_focal_length(cli, tmp_path, key, value):
    doc = base()
    doc["camera"]["intrinsics"][key] = value
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert f"{path}:{line_of(path, 'intrinsics =')}:" in line
    assert f"camera.intrinsics.{key}" in line and "greater than 0" in line


def _calibrated() -> dict:
    """The base scene with its intrinsics from calib.xml."""
    doc = base()
    del doc["camera"]["intrinsics"]
    doc["camera"]["calibration"] = "calib.xml"
    return doc


def _with_calibration(tmp_path: Path, node: str, data: str) -> tuple[Path, dict]:
    """An OpenCV calibration file holding one 3x3 matrix ``node``, and the base scene reading it."""
    calib = tmp_path / "calib.xml"
    calib.write_text('<?xml version="1.0"?>\n<opencv_storage>\n'
                     f'<{node} type_id="opencv-matrix"><rows>3</rows><cols>3</cols><dt>d</dt>\n'
                     f'<data>{data}</data></{node}>\n</opencv_storage>\n')
    return calib, _calibrated()


def test_calibration_file_without_its_nodes(cli, tmp_path):
    calib, doc = _with_calibration(tmp_path, "something_else", "1. 0. 0. 0. 1. 0. 0. 0. 1.")
    line, _ = run_bad_doc(cli, tmp_path, doc)
    assert str(calib) in line and "camera_matrix" in line


def test_calibration_file_missing(cli, tmp_path):
    line, _ = run_bad_doc(cli, tmp_path, _calibrated())
    assert str(tmp_path / "calib.xml") in line and "not found" in line


def test_calibration_with_non_positive_focal_length(cli, tmp_path):
    calib, doc = _with_calibration(tmp_path, "camera_matrix", "0. 0. 31.5 0. 56. 23.5 0. 0. 1.")
    line, _ = run_bad_doc(cli, tmp_path, doc)
    assert str(calib) in line and "focal length" in line


def test_camera_needs_exactly_one_intrinsics_source(cli, tmp_path):
    doc = base()
    doc["camera"]["calibration"] = "calib.xml"
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert str(path) in line and "camera" in line and "intrinsics" in line


def test_world_to_camera_not_rigid(cli, tmp_path):
    doc = base()
    doc["camera"]["world_to_camera"] = [[2.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0],
                                        [0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 0.0, 1.0]]
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert str(path) in line and "camera.world_to_camera" in line


def test_bad_distortion_count(cli, tmp_path):
    doc = base()
    doc["camera"]["intrinsics"]["distortion"] = [0.1, 0.0, 0.0]
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert str(path) in line and "distortion" in line


# -- unknown and misspelled keys --------------------------------------------------------------

def _add_key(doc: dict, where: str, key: str, value) -> None:
    if where == "top":
        doc[key] = value
    elif where == "real[1]":
        doc["real"][1][key] = value
    elif where == "lights[1]":
        doc["lights"][1][key] = value
    else:
        doc[where][key] = value


@pytest.mark.parametrize("where,key,field", [
    ("top", "exposure", "exposure"),  # a setting put at the top level
    ("camera", "fov_deg", "camera.fov_deg"),
    ("real[1]", "albdeo", "real[1].albdeo"),
    ("settings", "lpv_resolutoin", "settings.lpv_resolutoin"),
    ("settings", "lpv_res", "settings.lpv_res"),
    ("background", "imgae", "background.imgae"),
    ("lights[1]", "intensty", "lights[1].intensty"),
])
def test_unknown_key(cli, tmp_path, where, key, field):
    doc = base()
    _add_key(doc, where, key, 1.0)
    line, path = run_bad_doc(cli, tmp_path, doc)
    number = line_of(path, f"{key} =")
    assert line == f"deltafield: error: {path}:{number}: unknown key '{field}'"


def test_unknown_key_in_second_array_entry_not_first(cli, tmp_path):
    """The line must be the one in the entry at fault, not the same key name elsewhere."""
    doc = base()
    doc["real"][1]["colour"] = [1.0, 0.0, 0.0]
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert line == f"deltafield: error: {path}:{line_of(path, 'colour =')}: unknown key 'real[1].colour'"


def test_unknown_key_in_inline_table(cli, tmp_path):
    doc = base()
    doc["camera"]["intrinsics"]["skew"] = 0.0
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert line == (f"deltafield: error: {path}:{line_of(path, 'intrinsics =')}: "
                    "unknown key 'camera.intrinsics.skew'")


def test_unknown_table(cli, tmp_path):
    doc = base()
    doc["setings"] = doc.pop("settings")
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert line == f"deltafield: error: {path}:{line_of(path, '[setings]')}: unknown key 'setings'"


@pytest.mark.parametrize("where,good,bad", [
    ("camera", "width", "widht"),
    ("real[1]", "shape", "shap"),
    ("settings", "rsm_resolution", "rsm_resoluton"),
])
def test_misspelled_required_key(cli, tmp_path, where, good, bad):
    """A misspelled required key: the message names the misspelling and its line."""
    doc = base()
    table = doc["real"][1] if where == "real[1]" else doc[where]
    table[bad] = table.pop(good)
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert f"{path}:{line_of(path, f'{bad} =')}:" in line and f"'{where}.{bad}'" in line


def test_misspelled_light_type_key(cli, tmp_path):
    """Without 'type' the light's kind is unknown, so the message names the light and 'type'."""
    doc = base()
    doc["lights"][1]["typ"] = doc["lights"][1].pop("type")
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert str(path) in line and "lights[1]" in line and "'type'" in line


def test_unknown_key_line_with_hand_written_file(cli, tmp_path):
    """Comments, blank lines and a multi-line array before the bad key."""
    text = to_toml(base()).replace("[settings]\n", "[settings]\n# a comment: colour = 1\n\n"
                                                   "propagation_step = [\n  1,\n  2,\n]\n")
    line, path = run_bad_doc(cli, tmp_path, text)
    assert line == (f"deltafield: error: {path}:{line_of(path, 'propagation_step =')}: "
                    "unknown key 'settings.propagation_step'")


# -- settings ---------------------------------------------------------------------------------

@pytest.mark.parametrize("value,bound", [(3, "greater than or equal to 4"), (0, "greater than or equal to 4"),
                                         (257, "less than or equal to 256")])
def test_lpv_resolution_out_of_range_in_file(cli, tmp_path, value, bound):
    doc = base()
    doc["settings"]["lpv_resolution"] = value
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert line == (f"deltafield: error: {path}:{line_of(path, 'lpv_resolution =')}: "
                    f"settings.lpv_resolution: Input should be {bound}")


@pytest.mark.parametrize("value,bound", [("3", "greater than or equal to 4"), ("-8", "greater than or equal to 4"),
                                         ("257", "less than or equal to 256")])
def test_lpv_resolution_out_of_range_override(cli, tmp_path, value, bound):
    path = write_toml(tmp_path, base())
    line = run_bad(cli, tmp_path, path, "--lpv-resolution", value)
    assert line == f"deltafield: error: --lpv-resolution: Input should be {bound}"


@pytest.mark.parametrize("flag,value", [("--rsm-resolution", "8"), ("--volume-scale", "1.0"),
                                        ("--exposure", "0"), ("--exposure", "nan"), ("--propagation-steps", "-1"),
                                        ("--dir-vpls", "0"), ("--dir-vpls", "4097"), ("--method", "ir")])
def test_other_overrides_out_of_range(cli, tmp_path, flag, value):
    path = write_toml(tmp_path, base())
    line = run_bad(cli, tmp_path, path, flag, value)
    assert line.startswith(f"deltafield: error: {flag}: ")


@pytest.mark.parametrize("key,value", [("exposure", 0.0), ("exposure", float("inf")), ("volume_scale", 1.0),
                                       ("direct_injection", "both"), ("rsm_resolution", 8), ("dir_vpls", 0),
                                       ("dir_vpls", 5000), ("method", "instant_radiosity")])
def test_other_settings_out_of_range(cli, tmp_path, key, value):
    doc = base()
    doc["settings"][key] = value
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert line.startswith(f"deltafield: error: {path}:{line_of(path, f'{key} =')}: settings.{key}: ")


@pytest.mark.parametrize("key,value", [("dvct_environment_sources", -1), ("dvct_environment_sources", 17),
                                       ("dvct_environment_sources", 2.5), ("dvct_environment_sources", "four"),
                                       ("dvct_object_opacity", "solid"), ("dvct_cones", 7),
                                       ("dvct_real_radiance", "camera"), ("dvct_real_bounces", 3),
                                       ("dvct_real_bounces", 0), ("dvct_real_bounces", "two"),
                                       ("dvct_real_bounces", 1.5)])
def test_dvct_settings_out_of_range(cli, tmp_path, key, value):
    doc = base()
    doc["settings"]["method"] = "dvct"
    doc["settings"][key] = value
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert line.startswith(f"deltafield: error: {path}:{line_of(path, f'{key} =')}: settings.{key}: ")


def test_a_paper_setting_under_the_default_method_says_how_to_keep_the_paper(cli, tmp_path):
    doc = base()
    doc["settings"]["propagation_steps"] = 16  # read by dlpv, not by the default (dvct)
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert line == (f"deltafield: error: {path}:{line_of(path, 'propagation_steps =')}: settings.propagation_steps: "
                    'the dvct method (the default; set method = "dlpv" to use it) does not read it '
                    "(a setting of dlpv, dlpv_sm)")
    doc["settings"]["method"] = "dlpv"
    assert cli("render", write_toml(tmp_path, doc), "--out", tmp_path / "out").rc == 0


def test_blocked_bounce_without_object_occlusion(cli, tmp_path):
    doc = base()
    doc["settings"]["method"] = "dlpv"  # the DLPV's rule (the default method reads neither)
    doc["settings"]["blocked_bounce"] = True
    doc["settings"]["object_occlusion"] = False
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert str(path) in line and "blocked_bounce" in line and "object_occlusion" in line
    path = write_toml(tmp_path, base())
    line = run_bad(cli, tmp_path, path, "--method", "dlpv", "--blocked-bounce", "true", "--object-occlusion", "false")
    assert line.startswith("deltafield: error: ") and "blocked_bounce = true needs object_occlusion = true" in line


def test_volume_min_not_below_max(cli, tmp_path):
    doc = base()
    doc["volume"] = {"min": [-1.0, 0.0, -1.0], "max": [1.0, 0.0, 1.0]}
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert str(path) in line and "volume" in line


def test_albedo_above_one(cli, tmp_path):
    doc = base()
    doc["real"][0]["albedo"] = [1.5, 0.5, 0.5]
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert str(path) in line and "real[0]" in line and "albedo" in line


@pytest.mark.parametrize("kind,value", [("synthetic", "smoth"), ("real", "Flat"), ("synthetic", True),
                                        ("real", 1)])
def test_normals_neither_smooth_nor_flat(cli, tmp_path, kind, value):
    doc = base()
    doc[kind][0]["normals"] = value
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert f"{path}:{line_of(path, 'normals')}: {kind}[0].normals:" in line
    assert "'smooth' or 'flat'" in line


def test_shape_with_wrong_size_count(cli, tmp_path):
    doc = base()
    doc["synthetic"][0]["size"] = [0.1, 0.1]
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert str(path) in line and "synthetic[0]" in line and "size" in line


def test_no_real_objects(cli, tmp_path):
    doc = base()
    doc["real"] = []
    line, path = run_bad_doc(cli, tmp_path, doc)
    assert str(path) in line and "real" in line


# -- the good case ----------------------------------------------------------------------------

def test_valid_scene_renders_all_files(cli, tmp_path):
    import cv2

    path = write_toml(tmp_path, base())
    out = tmp_path / "out"
    captured = cli("render", path, "--out", out)
    assert captured.rc == 0, captured.err
    assert "Traceback" not in captured.err
    assert {p.name for p in out.iterdir()} == OUTPUT_FILES
    for name in OUTPUT_FILES:
        assert (out / name).stat().st_size > 0, name
    composite = cv2.imread(str(out / "composite.png"), cv2.IMREAD_UNCHANGED)
    assert composite.shape == (H, W, 3)
    timings = json.loads((out / "timings.json").read_text())
    assert timings["settings"]["lpv_resolution"] == 8 and timings["settings"]["rsm_resolution"] == 64


def test_valid_scene_with_override_renders(cli, tmp_path):
    path = write_toml(tmp_path, base())
    out = tmp_path / "out"
    captured = cli("render", path, "--out", out, "--lpv-resolution", "4", "--exposure", "2")
    assert captured.rc == 0, captured.err
    timings = json.loads((out / "timings.json").read_text())
    assert timings["settings"]["lpv_resolution"] == 4 and timings["settings"]["exposure"] == 2.0


# -- overrides on a scene whose photo is a render of its real scene -----------------------------

def _render(cli, tmp_path: Path, name: str, *extra: str) -> np.ndarray:
    from deltafield.imageio import read_exr

    path = write_toml(tmp_path, base())
    out = tmp_path / name
    run = cli("render", path, "--out", out, *extra)
    assert run.rc == 0, run.err
    return read_exr(out / "composite.exr")


def test_override_equal_to_file_value_changes_nothing(cli, tmp_path):
    plain = _render(cli, tmp_path, "plain")
    overridden = _render(cli, tmp_path, "overridden", "--exposure", "1", "--lpv-resolution", "8")
    np.testing.assert_array_equal(overridden, plain)


def test_exposure_scales_the_whole_composite(cli, tmp_path):
    one = _render(cli, tmp_path, "one")
    two = _render(cli, tmp_path, "two", "--exposure", "2")
    assert one.max() > 0.0
    np.testing.assert_allclose(two, 2.0 * one, rtol=1e-5, atol=1e-6)
