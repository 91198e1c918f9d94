"""Hostile inputs found by a sweep of the commands, each once a traceback, a
silent acceptance or a message that did not name its file: image headers that
declare more pixels than OpenCV will allocate, FIFOs and folders where files
belong, mesh files whose arrays are malformed or index past their vertices,
projective object transforms, gt-scene/1 files nested too deeply, with duplicate
keys, no objects, loose types or a non-finite ``gt.npz``,
calibrations that are not a pinhole matrix, and the options of ``sequence``,
``bench``, ``track`` and ``compare`` at their edges. The contract of every bad
case: exit 2, one ``deltafield: error:`` line naming the file or field, no
traceback, nothing written (cases through ``render`` use test_bad_input's
``run_bad``, which checks the same)."""

from __future__ import annotations

import json
import os
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from deltafield.imageio import encode_exr, encode_png
from helpers import write_json_scene, write_toml
from test_bad_input import H, W, base, run_bad

CAMERA_MATRIX_XML = ('<?xml version="1.0"?>\n<opencv_storage>\n<camera_matrix type_id="opencv-matrix">'
                     "<rows>3</rows><cols>3</cols><dt>d</dt>\n<data>{}</data></camera_matrix>\n</opencv_storage>\n")
PINHOLE = "56. 0. 31.5 0. 56. 23.5 0. 0. 1."


def refused(cli, out: Path, *argv) -> str:
    """Run a command that must refuse its input; check the contract; return the line."""
    run = cli(*argv)
    assert run.rc == 2, f"return code {run.rc}; stderr: {run.err!r}"
    assert "Traceback" not in run.err and "Traceback" not in run.out
    lines = run.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("deltafield: error: "), lines
    assert not out.exists() or not any(out.iterdir()), sorted(p.name for p in out.iterdir())
    return lines[0]


def _with(doc_change) -> dict:
    doc = base()
    doc_change(doc)
    return doc


# -- images ------------------------------------------------------------------------------------

def png_declaring(width: int, height: int) -> bytes:
    """A PNG whose header declares width x height pixels (its data is a few bytes)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(b"\x00" * 64))
            + chunk(b"IEND", b""))


HUGE_PNG = png_declaring(100_000, 100_000)  # 1e10 pixels: OpenCV raises rather than returning None


def test_a_background_declaring_too_many_pixels(cli, tmp_path):
    (tmp_path / "photo.png").write_bytes(HUGE_PNG)
    line = run_bad(cli, tmp_path, write_toml(tmp_path, _with(lambda d: d.update(background={"image": "photo.png"}))))
    assert "photo.png: not a readable image" in line and "CV_IO_MAX_IMAGE_PIXELS" in line


def test_a_probe_declaring_too_many_pixels(cli, tmp_path):
    (tmp_path / "probe.png").write_bytes(HUGE_PNG)
    line = refused(cli, tmp_path / "out", "probe", tmp_path / "probe.png", "--out", tmp_path / "out")
    assert "probe.png: not a readable image" in line


def _calibration(tmp_path: Path, data: str = "100. 0. 31.5 0. 100. 23.5 0. 0. 1.") -> Path:
    path = tmp_path / "calib.xml"
    path.write_text(CAMERA_MATRIX_XML.format(data))
    return path


@pytest.mark.parametrize("which", ["photo", "pattern"])
def test_track_images_declaring_too_many_pixels(cli, tmp_path, which):
    (tmp_path / "huge.png").write_bytes(HUGE_PNG)
    (tmp_path / "grey.png").write_bytes(encode_png(np.full((H, W, 3), 128, np.uint8)))
    photo, marker = ("huge.png", "DICT_4X4_50:7") if which == "photo" else ("grey.png", str(tmp_path / "huge.png"))
    line = refused(cli, tmp_path / "out", "track", tmp_path / photo, "--camera", _calibration(tmp_path),
                   "--marker", marker, "--size", "0.05", "--out", tmp_path / "out")
    assert "huge.png: " in line and "not a readable image" in line


def _result_folder(folder: Path, delta: float = 0.03) -> Path:
    folder.mkdir()
    img = np.full((24, 32, 3), 0.3, np.float32)
    for name in ("composite.exr", "mu.exr", "rho.exr"):
        (folder / name).write_bytes(encode_exr(img))
    (folder / "delta.exr").write_bytes(encode_exr(np.full((24, 32, 3), delta, np.float32)))
    (folder / "mask.png").write_bytes(encode_png(np.zeros((24, 32), np.uint8)))
    return folder


def test_compare_with_a_mask_declaring_too_many_pixels(cli, tmp_path):
    _result_folder(tmp_path / "ref")
    (_result_folder(tmp_path / "cand") / "mask.png").write_bytes(HUGE_PNG)
    line = refused(cli, tmp_path / "out", "compare", tmp_path / "ref", tmp_path / "cand",
                   "--out", tmp_path / "out" / "scores.json")
    assert "cand/mask.png: not a readable image" in line


def test_compare_near_float32s_limit_gives_scores_without_warnings(cli, tmp_path):
    """Deltas of +-3e38 are finite float32: their difference and means overflowed it."""
    _result_folder(tmp_path / "ref", delta=-3e38)
    _result_folder(tmp_path / "cand", delta=3e38)
    run = cli("compare", tmp_path / "ref", tmp_path / "cand")
    assert run.rc == 0 and run.err == "", run.err
    assert json.loads(run.out)["relative_delta_error"] == pytest.approx(2.0)


@pytest.mark.parametrize("kind", ["fifo", "folder"])
def test_a_background_that_is_not_a_regular_file(cli, tmp_path, kind):
    photo = tmp_path / "photo.png"
    os.mkfifo(photo) if kind == "fifo" else photo.mkdir()
    line = run_bad(cli, tmp_path, write_toml(tmp_path, _with(lambda d: d.update(background={"image": "photo.png"}))))
    assert str(photo) in line and ("not a regular file" if kind == "fifo" else "is a folder") in line


# -- mesh files ----------------------------------------------------------------------------------

TRIANGLE = [(0.0, 0.0, 0.0), (0.1, 0.0, 0.0), (0.0, 0.1, 0.0)]
PLY_HEADER = ("ply\nformat {} 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
              "element face 1\nproperty list uchar int vertex_indices\nend_header\n")


def _ascii_ply(face) -> bytes:
    rows = "".join(" ".join(map(str, v)) + "\n" for v in TRIANGLE)
    return (PLY_HEADER.format("ascii") + rows + "3 " + " ".join(map(str, face)) + "\n").encode()


def _binary_ply(face) -> bytes:
    return (PLY_HEADER.format("binary_little_endian").encode() + np.array(TRIANGLE, "<f4").tobytes() + b"\x03"
            + np.array(face, "<i4").tobytes())


def _gltf(folder: Path, face) -> bytes:
    (folder / "buffer.bin").write_bytes(np.array(TRIANGLE, "<f4").tobytes() + np.array(face, "<u2").tobytes())
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
           "buffers": [{"uri": "buffer.bin", "byteLength": 42}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36},
                           {"buffer": 0, "byteOffset": 36, "byteLength": 6}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                          "min": [0, 0, 0], "max": [0.1, 0.1, 0]},
                         {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"}]}
    return json.dumps(doc).encode()


@pytest.mark.parametrize("name,make,what", [
    ("flat.obj", lambda f: b"v 0 0\nv 1 0\nv 0 1\nf 1 2 3\n", "vertices need 3 coordinates"),
    ("past.ply", lambda f: _ascii_ply((0, 1, 7)), "face 0 refers to vertex 7"),
    ("negative.ply", lambda f: _ascii_ply((0, 1, -1)), "face 0 refers to vertex -1"),
    ("binary.ply", lambda f: _binary_ply((0, 1, 2_000_000_000)), "face 0 refers to vertex 2000000000"),
    ("past.gltf", lambda f: _gltf(f, (0, 1, 9)), "face 0 refers to vertex 9"),
])
def test_malformed_mesh_arrays(cli, tmp_path, name, make, what):
    (tmp_path / name).write_bytes(make(tmp_path))
    line = run_bad(cli, tmp_path, write_toml(tmp_path, _with(
        lambda d: d["synthetic"].__setitem__(0, {"name": "m", "mesh": name}))))
    assert f"synthetic[0].mesh: {tmp_path / name}: " in line and what in line


def test_a_mesh_material_overflowing_float_is_named(cli, tmp_path):
    """trimesh's parse of ``Kd 1e308`` overflows: once a stray warning line and a render."""
    (tmp_path / "m.mtl").write_text("newmtl m\nKd 1e308 0.5 0.5\n")
    (tmp_path / "m.obj").write_text("mtllib m.mtl\nusemtl m\nv 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 3\n")
    line = run_bad(cli, tmp_path, write_toml(tmp_path, _with(
        lambda d: d["synthetic"].__setitem__(0, {"name": "m", "mesh": "m.obj", "albedo": "mesh"}))))
    assert f"synthetic[0].mesh: cannot read mesh {tmp_path / 'm.obj'}" in line and "beyond float range" in line


def test_a_degenerate_mesh_file_is_named(cli, tmp_path):
    (tmp_path / "speck.obj").write_text("v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n")
    line = run_bad(cli, tmp_path, write_toml(tmp_path, _with(
        lambda d: d["real"].__setitem__(1, {"name": "speck", "mesh": "speck.obj"}))))
    assert str(tmp_path / "speck.obj") in line and "mesh 'speck' has no area" in line


def test_a_gt_scene_mesh_out_of_range_is_named(cli, tmp_path):
    (tmp_path / "past.ply").write_bytes(_ascii_ply((0, 1, 5)))
    real = [{"name": "floor", "type": "quad", "size": [1.0, 1.0], "object_to_world": np.eye(4).tolist(),
             "albedo": [0.5, 0.5, 0.5]},
            {"type": "mesh", "file": "past.ply", "object_to_world": np.eye(4).tolist(), "albedo": [0.5, 0.5, 0.5]}]
    line = refused(cli, tmp_path / "out", "render", write_json_scene(tmp_path, real=real), "--out", tmp_path / "out")
    assert "real[1].file: " in line and "past.ply: face 0 refers to vertex 5" in line


@pytest.mark.parametrize("last_row", [[1.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 2.0]])
def test_object_to_world_must_be_affine(cli, tmp_path, last_row):
    doc = base()
    doc["synthetic"][0]["object_to_world"][3] = last_row
    line = run_bad(cli, tmp_path, write_toml(tmp_path, doc))
    assert "synthetic[0].object_to_world: last row must be [0, 0, 0, 1]" in line


# -- scene files ---------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["scene.toml", "scene.json"])
def test_a_byte_order_mark_is_read_as_utf8(tmp_path, name):
    """Editors on Windows write one; the file is UTF-8 all the same."""
    from deltafield.scene.loader import load_scene

    path = write_json_scene(tmp_path) if name.endswith(".json") else write_toml(tmp_path, base())
    plain = load_scene(path, background=None)
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    marked = load_scene(path, background=None)
    assert np.array_equal(marked.camera.world_to_camera, plain.camera.world_to_camera)
    assert [m.name for m in marked.real + marked.synthetic] == [m.name for m in plain.real + plain.synthetic]


def test_a_scene_file_that_is_a_fifo(cli, tmp_path):
    path = tmp_path / "scene.toml"
    os.mkfifo(path)
    line = run_bad(cli, tmp_path, path)  # opening it to read would wait for a writer
    assert str(path) in line and "not a regular file" in line


def test_a_gt_scene_nested_too_deeply(cli, tmp_path):
    path = tmp_path / "scene.json"
    path.write_text('{"camera": ' + "[" * 100_000 + "]" * 100_000 + "}")
    line = run_bad(cli, tmp_path, path)
    assert str(path) in line and "nested too deeply" in line


@pytest.mark.parametrize("edit,key", [
    (lambda text: text[:-1] + ', "lights": []}', "lights"),
    (lambda text: text.replace('"fx": 30.0', '"fx": 30.0, "fx": 31.0'), "fx"),
])
def test_a_gt_scene_key_given_twice(cli, tmp_path, edit, key):
    path = write_json_scene(tmp_path)
    path.write_text(edit(path.read_text()))
    line = run_bad(cli, tmp_path, path)
    assert str(path) in line and f"key '{key}' appears twice" in line


def test_a_gt_scene_without_objects(cli, tmp_path):
    path = write_json_scene(tmp_path, real=[], synthetic=[])
    line = run_bad(cli, tmp_path, path)
    assert str(path) in line and "no objects" in line


@pytest.mark.parametrize("cutoff", ["40", True])
def test_a_gt_scene_spot_cone_is_a_finite_number(cli, tmp_path, cutoff):
    spot = {"type": "spot", "position": [0.0, 1.0, 0.0], "direction": [0.0, -1.0, 0.0], "intensity": [1.0, 1.0, 1.0],
            "cutoff_angle_deg": cutoff, "falloff_start_deg": 0.0}
    line = run_bad(cli, tmp_path, write_json_scene(tmp_path, lights=[spot]))
    assert "lights[0].cutoff_angle_deg" in line


@pytest.mark.parametrize("mu,what", [
    (np.full((24, 32, 3), np.nan, np.float32), "NaN or Inf"),
    (np.full((24, 32, 3), np.inf, np.float32), "NaN or Inf"),
    (np.full((24, 32, 3), 1e39), "beyond float32"),  # finite float64, Inf as float32
    (np.zeros((24, 32, 3), np.complex64), "complex64"),
    (np.full((24, 32, 3), "a"), "<U1"),
])
def test_a_gt_npz_background_is_finite_real_numbers(cli, tmp_path, mu, what):
    np.savez(tmp_path / "gt.npz", mu=mu)
    line = run_bad(cli, tmp_path, write_json_scene(tmp_path))
    assert str(tmp_path / "gt.npz") in line and what in line


def test_a_probe_light_whose_image_is_a_folder(cli, tmp_path):
    (tmp_path / "sky.hdr").mkdir()
    line = run_bad(cli, tmp_path, write_toml(tmp_path, _with(
        lambda d: d.update(lights=[{"type": "probe", "path": "sky.hdr", "model": "latlong"}]))))
    assert "lights[0].path" in line and "sky.hdr is not a file" in line


# -- calibrations --------------------------------------------------------------------------------

def _calibrated_scene(tmp_path: Path, data: str) -> Path:
    doc = base()
    del doc["camera"]["intrinsics"]
    doc["camera"]["calibration"] = "calib.xml"
    (tmp_path / "calib.xml").write_text(CAMERA_MATRIX_XML.format(data))
    return write_toml(tmp_path, doc)


@pytest.mark.parametrize("data", ["56. 0. 31.5 0. 56. 23.5 1. 1. 5.", "56. 0. 31.5 3. 56. 23.5 0. 0. 1."])
def test_a_camera_matrix_that_is_not_a_pinhole(cli, tmp_path, data):
    line = run_bad(cli, tmp_path, _calibrated_scene(tmp_path, data))
    assert "calib.xml: camera matrix must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]]" in line


def test_a_camera_matrix_with_skew_is_refused_for_a_render(cli, tmp_path):
    line = run_bad(cli, tmp_path, _calibrated_scene(tmp_path, PINHOLE.replace("56. 0.", "56. 5.", 1)))
    assert "calib.xml: camera matrix has a skew" in line and "camera.calibration" in line


# -- command options -----------------------------------------------------------------------------

def test_sequence_names_its_reference_depth_option(cli, tmp_path):
    line = refused(cli, tmp_path / "out", "sequence", write_toml(tmp_path, base()), "--orbit-light", "30",
                   "--frames", "2", "--reference-spp", "1", "--reference-max-depth", "0", "--out", tmp_path / "out")
    assert line.startswith("deltafield: error: --reference-max-depth: ")


def test_bench_refuses_a_frame_count_that_would_run_for_hours(cli, tmp_path):
    line = refused(cli, tmp_path / "out", "bench", write_toml(tmp_path, base()), "--frames", "1000000000")
    assert line.startswith("deltafield: error: --frames: at most ")


def test_track_refuses_a_marker_below_a_millimetre(cli, tmp_path):
    (tmp_path / "photo.png").write_bytes(encode_png(np.full((H, W, 3), 128, np.uint8)))
    line = refused(cli, tmp_path / "out", "track", tmp_path / "photo.png", "--camera", _calibration(tmp_path),
                   "--marker", "DICT_4X4_50:7", "--size", "1e-300", "--out", tmp_path / "out")
    assert "marker size" in line and "not plausible" in line


def test_an_image_is_read_as_what_it_holds_not_as_its_name_says(tmp_path):
    """A PNG named .hdr holds 8-bit sRGB: 255 is a radiance of 1, not 255."""
    from deltafield.imageio import read_image_linear

    (tmp_path / "photo.hdr").write_bytes(encode_png(np.full((4, 4, 3), 255, np.uint8)))
    np.testing.assert_allclose(read_image_linear(tmp_path / "photo.hdr"), 1.0)


def test_a_bad_colour_names_its_key_not_pydantics_union_member(cli, tmp_path):
    """An albedo is a list or "photo": pydantic tags the list member with its type
    ("tuple[constrained-float, ...]"), which is no key of the file."""
    doc = base()
    doc["real"][0]["albedo"] = [-1e308, 0.5, 0.5]
    line = run_bad(cli, tmp_path, write_toml(tmp_path, doc))
    assert "real[0].albedo[0]: Input should be greater than or equal to 0" in line and "tuple" not in line


# -- a second sweep: settings, keys, lights, photos, sizes ------------------------------------

@pytest.mark.parametrize("name, value", [("dvct_gather_scale", True), ("dvct_gather_scale", 2.0),
                                         ("dvct_real_bounces", True), ("dvct_cones", 32.0)])
def test_a_choice_setting_takes_its_own_type_only(cli, tmp_path, name, value):
    """true == 1 and 2.0 == 2 in Python: a choice of integers still refuses them."""
    line = run_bad(cli, tmp_path, write_toml(tmp_path, _with(lambda d: d["settings"].update({name: value}))))
    assert f"settings.{name}: must be one of" in line and f"got {value!r}" in line


@pytest.mark.parametrize("key, shown", [('"has space"', '"has space"'), ('"a.b"', '"a.b"'),
                                        ('"w\\u001b[31mred"', '"w\\x1b[31mred"'), ("'lit'", "lit")])
def test_an_unknown_quoted_key_is_named_with_its_line(cli, tmp_path, key, shown):
    text = write_toml(tmp_path, base()).read_text().replace("[camera]\n", f"[camera]\n{key} = 1\n", 1)
    scene = tmp_path / "quoted.toml"
    scene.write_text(text)
    line = run_bad(cli, tmp_path, scene)
    number = text.splitlines().index(f"{key} = 1") + 1
    assert line.endswith(f"quoted.toml:{number}: unknown key 'camera.{shown}'"), line
    assert "\x1b" not in line


def test_an_environment_beyond_the_radiometric_limit_is_refused(cli, tmp_path):
    """1e30 W/(m^2 sr) times 1e9 overflows float32: refused by name, not rendered darker."""
    (tmp_path / "sky.exr").write_bytes(encode_exr(np.full((16, 32, 3), 1e30, np.float32)))
    doc = _with(lambda d: d.update(lights=[{"type": "environment", "path": "sky.exr", "scale": 1e9}]))
    line = run_bad(cli, tmp_path, write_toml(tmp_path, doc))
    assert "sky.exr: scale:" in line and "beyond the 1e+09" in line


def test_light_registration_to_a_black_photo_is_refused(cli, tmp_path):
    (tmp_path / "black.exr").write_bytes(encode_exr(np.zeros((H, W, 3), np.float32)))
    doc = _with(lambda d: (d.update(background={"image": "black.exr"}),
                           d["settings"].update(light_registration="scale_and_white_balance")))
    line = run_bad(cli, tmp_path, write_toml(tmp_path, doc))
    assert "settings.light_registration: the photo is black" in line


def test_a_warning_on_the_way_to_an_error_is_not_printed(cli, tmp_path):
    """An 8-bit probe is read with a warning; the zero light direction after it is the one line."""
    import cv2

    ok, png = cv2.imencode(".png", np.full((32, 64, 3), 200, np.uint8))
    (tmp_path / "probe.png").write_bytes(png.tobytes())
    doc = _with(lambda d: d.update(lights=[{"type": "probe", "path": "probe.png", "lights": 4, "model": "latlong"},
                                          {"type": "directional", "direction": [0.0, 0.0, 0.0],
                                           "irradiance": [1.0, 1.0, 1.0]}]))
    line = run_bad(cli, tmp_path, write_toml(tmp_path, doc))
    assert "lights[1].direction" in line


@pytest.mark.parametrize("exposure", [1.0, 2.0])
def test_delta_exr_is_the_composite_minus_the_photo_at_its_exposure(cli, tmp_path, exposure):
    from deltafield.imageio import read_exr

    photo = np.full((H, W, 3), 0.25, np.float32)
    (tmp_path / "photo.exr").write_bytes(encode_exr(photo))
    doc = _with(lambda d: (d.update(background={"image": "photo.exr"}), d["settings"].update(exposure=exposure)))
    out = tmp_path / "out"
    assert cli("render", write_toml(tmp_path, doc), "--out", out).rc == 0
    composite, delta = read_exr(out / "composite.exr"), read_exr(out / "delta.exr")
    np.testing.assert_array_equal(delta, composite - np.float32(exposure) * photo)
    corner = delta[:4, :4]  # far from the box: the photo as it was, exposed
    assert np.all(corner == 0.0) and np.any(delta < -0.01)  # and the box's shadow


@pytest.mark.parametrize("size", [3e4, 1e5])
def test_a_real_ground_kilometres_wide_keeps_the_table_in_view(ctx, tmp_path, size):
    """The camera's near plane follows the volume about O, not a ten-thousandth of a far
    ground: the table, O and O's shadow render as on a table 1.6 m wide."""
    from deltafield.scene.loader import load_scene
    from helpers import fresh_images

    images = {}
    for width in (1.6, size):
        doc = _with(lambda d: d["real"][0].update(size=[width, width]))
        scene = load_scene(write_toml(tmp_path, doc, f"ground_{width:g}.toml"))
        images[width] = fresh_images(scene, ctx)
    small, large = images[1.6], images[size]
    box = small.mask
    assert box.sum() > 20 and (large.mask != box).sum() <= 0.1 * box.sum()  # depth precision at the box's foot
    shadow_small = (small.composite - small.background).mean(axis=-1) < -0.05
    shadow_large = (large.composite - large.background).mean(axis=-1) < -0.05
    assert shadow_small.sum() > 20 and (shadow_small & shadow_large).sum() > 0.8 * shadow_small.sum()


def test_sequence_refuses_a_frame_count_beyond_its_names(cli, tmp_path):
    line = refused(cli, tmp_path / "out", "sequence", write_toml(tmp_path, base()), "--orbit-light", "30",
                   "--frames", "100000000", "--out", tmp_path / "out")
    assert line.startswith("deltafield: error: --frames: at most 10000 frames")


def test_sequence_reference_depth_needs_a_reference(cli, tmp_path):
    line = refused(cli, tmp_path / "out", "sequence", write_toml(tmp_path, base()), "--orbit-light", "30",
                   "--frames", "2", "--reference-max-depth", "5", "--out", tmp_path / "out")
    assert line.startswith("deltafield: error: --reference-max-depth: only with --reference-spp")


def test_compare_refuses_an_empty_out_path(cli, tmp_path):
    _result_folder(tmp_path / "ref")
    _result_folder(tmp_path / "cand")
    line = refused(cli, tmp_path / "out", "compare", tmp_path / "ref", tmp_path / "cand", "--out", "")
    assert line.startswith("deltafield: error: --out: an empty path")


def test_an_all_black_probe_says_it_gives_no_light_once(cli, tmp_path):
    (tmp_path / "black.exr").write_bytes(encode_exr(np.zeros((16, 32, 3), np.float32)))
    run = cli("probe", tmp_path / "black.exr", "--model", "latlong", "--lights", "4", "--out", tmp_path / "out")
    assert run.rc == 0
    assert run.err.splitlines() == [f"deltafield: warning: {tmp_path / 'black.exr'}: every pixel is 0: the probe "
                                    "gives no light (a wrong exposure or file?)"]


def test_a_calibration_that_is_a_folder_says_so(cli, tmp_path):
    (tmp_path / "calib").mkdir()
    doc = _with(lambda d: (d["camera"].pop("intrinsics"), d["camera"].update(calibration="calib")))
    line = run_bad(cli, tmp_path, write_toml(tmp_path, doc))
    assert "calib: a folder, not a calibration file" in line
