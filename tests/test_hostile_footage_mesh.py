"""Hostile inputs to ``deltafield video`` and to the mesh reader, each once a crash or a
silent acceptance: a frame rate that rounds to none (a ZeroDivisionError after the
first frame was written), an ``--out`` that cannot be a folder (refused only after
tracking had printed its progress), mesh files whose body holds less than their header
declares (a PLY, an OFF, a binary STL, a glTF buffer, a GLB), and, with
``albedo = "mesh"``, material colours and textures trimesh would replace by a default
(NaN, words, out of [0, 1], a missing or undecodable image, texture coordinates the
file does not have). The contract of every bad case: exit 2, one ``deltafield: error:``
line naming the file or option, no traceback, nothing written."""

from __future__ import annotations

import base64
import json
import struct
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np
import pytest

from deltafield import footage
from deltafield.errors import InputError
from deltafield.scene.loader import load_scene
from helpers import needs_shared, write_toml
from test_bad_input import base, run_bad
from test_footage import _plain_scene, _run

# -- deltafield video: --fps and --out ---------------------------------------------------------


def _video_case(tmp_path: Path, frames: int = 2) -> tuple[Path, Path]:
    """(clip folder, scene) of a 320x240 grey clip without a marker (nothing is tracked)."""
    frame = np.full((240, 320, 3), 128, np.uint8)
    cv2.imwrite(str(tmp_path / "photo.png"), frame)
    (tmp_path / "clip").mkdir()
    for i in range(frames):
        cv2.imwrite(str(tmp_path / "clip" / f"{i}.png"), frame)
    return tmp_path / "clip", write_toml(tmp_path, _plain_scene(tmp_path / "photo.png"))


def _refused_video(clip: Path, scene: Path, out: Path, *args) -> str:
    rc, stdout, err = _run("video", clip, "--scene", scene, "--out", out, "--marker", "DICT_4X4_50:0",
                           "--size", 0.1, *args)
    assert rc == 2 and stdout == "", (rc, err)
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("deltafield: error: "), lines  # no progress lines first
    return lines[0]


@pytest.mark.parametrize("fps", ["0.0001", "0.005", "1e-300", "1000.5"])
def test_a_frame_rate_out_of_range_is_refused_before_anything_is_written(tmp_path, fps):
    clip, scene = _video_case(tmp_path)
    line = _refused_video(clip, scene, tmp_path / "out", "--fps", fps)
    assert "--fps: must be a frame rate from 0.01 to 1000 frames per second" in line
    assert not (tmp_path / "out").exists()


def test_the_lowest_frame_rate_is_exact_and_a_rate_below_it_an_input_error(tmp_path):
    clip, _ = _video_case(tmp_path, frames=1)
    assert footage.open_clip(clip, 0.01).fps == Fraction(1, 100)
    with pytest.raises(InputError, match="--fps"):
        footage.ImageFolder(clip, 0.0001)  # the class itself, not only open_clip


def test_a_video_whose_own_rate_rounds_to_none_is_named(tmp_path):
    import av

    path = tmp_path / "slow.mp4"
    with av.open(str(path), "w") as container:
        stream = container.add_stream("mpeg4", rate=Fraction(1, 1000))
        stream.width, stream.height, stream.pix_fmt = 64, 48, "yuv420p"
        for _ in range(2):
            container.mux(stream.encode(av.VideoFrame.from_ndarray(np.zeros((48, 64, 3), np.uint8), format="rgb24")))
        container.mux(stream.encode())
    with pytest.raises(InputError, match=r"slow\.mp4: the video's own frame rate: must be .* give the output's "
                                         r"rate with --fps"):
        footage.open_clip(path)
    assert footage.open_clip(path, 30.0).fps == 30  # --fps overrides it
    with pytest.raises(InputError, match="--fps"):
        footage.VideoFile(path, 0.0001)


def _unmakeable_out(tmp_path: Path, kind: str) -> Path:
    """An ``--out`` whose ``frames`` folder cannot be made."""
    if kind == "frames is a file":
        (tmp_path / "out").mkdir()
        (tmp_path / "out" / "frames").write_text("x")
        return tmp_path / "out"
    (tmp_path / "a_file").write_text("x")
    return tmp_path / "a_file" if kind == "out is a file" else tmp_path / "a_file" / "below"


@pytest.mark.parametrize("kind, why", [("out is a file", "Not a directory"), ("below a file", "Not a directory"),
                                       ("frames is a file", "File exists")])
def test_an_out_that_cannot_be_a_folder_is_one_line_before_tracking(tmp_path, kind, why):
    clip, scene = _video_case(tmp_path)
    out = _unmakeable_out(tmp_path, kind)
    before = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*"))
    line = _refused_video(clip, scene, out)
    assert f"{out / 'frames'}: cannot create output folder ({why}" in line
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")) == before  # nothing made or changed


def test_the_output_folder_check_creates_nothing(tmp_path):
    footage.check_output_folder(tmp_path / "new" / "deeper")  # creatable: no error
    assert not (tmp_path / "new").exists()
    (tmp_path / "new").symlink_to(tmp_path / "nowhere")
    with pytest.raises(InputError, match="link to nothing"):
        footage.check_output_folder(tmp_path / "new")


# -- mesh files whose body holds less than their header declares -------------------------------

TRIANGLE = [(0.0, 0.0, 0.0), (0.1, 0.0, 0.0), (0.0, 0.1, 0.0)]
O2W = [[1.0, 0.0, 0.0, 0.1], [0.0, 1.0, 0.0, 0.07], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
PLY_HEADER = ("ply\nformat {fmt} 1.0\nelement vertex {v}\nproperty float x\nproperty float y\nproperty float z\n"
              "element face {f}\nproperty list uchar int vertex_indices\n{extra}end_header\n")


def _ascii_ply(vertices: int = 3, faces: int = 1, body_faces: int = 1, extra: str = "") -> bytes:
    body = "".join(f"{x} {y} {z}\n" for x, y, z in TRIANGLE) + "3 0 1 2\n" * body_faces
    return (PLY_HEADER.format(fmt="ascii", v=vertices, f=faces, extra=extra) + body).encode()


def _binary_ply(faces: int = 1, cut: int = 0) -> bytes:
    body = b"".join(struct.pack("<3f", *p) for p in TRIANGLE) + struct.pack("<B3i", 3, 0, 1, 2)
    data = PLY_HEADER.format(fmt="binary_little_endian", v=3, f=faces, extra="").encode() + body
    return data[:len(data) - cut]


def _off(faces: int = 1) -> bytes:
    return (f"OFF\n# a comment\n3 {faces} 0\n" + "".join(f"{x} {y} {z}\n" for x, y, z in TRIANGLE)
            + "3 0 1 2\n").encode()


def _stl(triangles: int = 1) -> bytes:
    return b"\0" * 80 + struct.pack("<I", triangles) + struct.pack("<12fH", 0, 0, 1, *np.ravel(TRIANGLE), 0)


def _buffer() -> bytes:
    uv = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)]
    return (np.array(TRIANGLE, np.float32).tobytes() + np.array([0, 1, 2], np.uint32).tobytes()
            + np.array(uv, np.float32).tobytes())


def _gltf_doc(byte_length: int | None = None, material: dict | None = None, images: list | None = None,
              uri: bool = True) -> dict:
    data = _buffer()
    primitive = {"attributes": {"POSITION": 0, "TEXCOORD_0": 2}, "indices": 1}
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [primitive]}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                          "min": [0.0, 0.0, 0.0], "max": [0.1, 0.1, 0.0]},
                         {"bufferView": 1, "componentType": 5125, "count": 3, "type": "SCALAR"},
                         {"bufferView": 2, "componentType": 5126, "count": 3, "type": "VEC2"}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36},
                           {"buffer": 0, "byteOffset": 36, "byteLength": 12},
                           {"buffer": 0, "byteOffset": 48, "byteLength": 24}],
           "buffers": [{"byteLength": len(data) if byte_length is None else byte_length}]}
    if uri:
        doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(data).decode()
    if material is not None:
        primitive["material"] = 0
        doc["materials"] = [material]
    if images is not None:
        doc["images"], doc["textures"] = images, [{"source": 0}]
    return doc


def _gltf(**kw) -> bytes:
    return json.dumps(_gltf_doc(**kw)).encode()


def _glb(declared_length: int | None = None, byte_length: int | None = None) -> bytes:
    text = json.dumps(_gltf_doc(byte_length, uri=False)).encode()
    text += b" " * (-len(text) % 4)
    data = _buffer()
    chunks = struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(data), b"BIN\0") + data
    length = 12 + len(chunks) if declared_length is None else declared_length
    return struct.pack("<4sII", b"glTF", 2, length) + chunks


def _mesh_scene(tmp_path: Path, name: str, albedo=None) -> Path:
    doc = base()
    doc["synthetic"][0] = {"name": "m", "mesh": name, "object_to_world": O2W}
    if albedo is not None:
        doc["synthetic"][0]["albedo"] = albedo
    return write_toml(tmp_path, doc)


SHORT_MESHES = {
    "faces.ply": (lambda: _ascii_ply(faces=5), "declares 5 face elements ('element face 5'), the file holds 1"),
    "vertices.ply": (lambda: _ascii_ply(vertices=9), "declares 9 vertex elements"),
    "binary.ply": (lambda: _binary_ply(faces=5), "declares 5 face elements ('element face 5'), the file holds 1"),
    "cut.ply": (lambda: _binary_ply(cut=30), "declares 3 vertex elements ('element vertex 3'), the file holds 1"),
    "faces.off": (lambda: _off(faces=4), "declares 4 faces, the file holds 1"),
    "short.stl": (lambda: _stl(triangles=7), "declares 7 triangles (434 bytes), the file has 134 bytes"),
    "buffer.gltf": (lambda: _gltf(byte_length=4000), "buffers[0].byteLength is 4000, but its data holds 72 bytes"),
    "buffer.glb": (lambda: _glb(byte_length=4000), "buffers[0].byteLength is 4000, but its data holds 72 bytes"),
    "length.glb": (lambda: _glb(declared_length=100_000), "its GLB header declares 100000 bytes, the file has"),
}


@pytest.mark.parametrize("name", SHORT_MESHES)
def test_a_mesh_body_shorter_than_its_header_is_refused(cli, tmp_path, name):
    make, what = SHORT_MESHES[name]
    (tmp_path / name).write_bytes(make())
    line = run_bad(cli, tmp_path, _mesh_scene(tmp_path, name))
    assert f"synthetic[0].mesh: {tmp_path / name}: truncated: " in line and what in line, line


WHOLE_MESHES = {"m.ply": _ascii_ply, "b.ply": _binary_ply, "m.off": _off, "m.stl": _stl, "m.gltf": _gltf,
                "m.glb": _glb,
                # a header with a comment and an extra element the body holds too
                "extra.ply": lambda: _ascii_ply(extra="comment made by hand\n")}


@pytest.mark.parametrize("name", WHOLE_MESHES)
def test_whole_meshes_of_each_format_still_load(tmp_path, name):
    (tmp_path / name).write_bytes(WHOLE_MESHES[name]())
    scene = load_scene(_mesh_scene(tmp_path, name))
    assert len(scene.synthetic[0].faces) == 1


# -- albedo = "mesh": the material's colour and texture -----------------------------------------

TRIANGLE_OBJ = "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\n"
TEXTURED_OBJ = "mtllib m.mtl\nusemtl a\nvt 0 0\nvt 1 0\nvt 0 1\n" + TRIANGLE_OBJ + "f 1/1 2/2 3/3\n"
COLOURED_OBJ = "mtllib m.mtl\nusemtl a\n" + TRIANGLE_OBJ + "f 1 2 3\n"


def _png(value: int = 200) -> bytes:
    _, data = cv2.imencode(".png", np.full((4, 4, 3), value, np.uint8))
    return data.tobytes()


GARBAGE_PNG = b"\x89PNG\r\n\x1a\n but not really an image"


def _pbr(**values) -> dict:
    return {"pbrMetallicRoughness": values}


BAD_MATERIALS = {
    "Kd NaN": ({"m.obj": COLOURED_OBJ, "m.mtl": "newmtl a\nKd nan 0.5 0.5\n"},
               "m.mtl:2: material 'a': Kd must be 3 numbers in [0, 1] (r g b), got 'nan 0.5 0.5'"),
    "Kd words": ({"m.obj": COLOURED_OBJ, "m.mtl": "newmtl a\nKd red green blue\n"},
                 "Kd must be 3 numbers in [0, 1] (r g b), got 'red green blue'"),
    "Kd out of range": ({"m.obj": COLOURED_OBJ, "m.mtl": "newmtl a\nKd -3 30 0.5\n"}, "got '-3 30 0.5'"),
    "Kd above 1": ({"m.obj": COLOURED_OBJ, "m.mtl": "newmtl a\nKd 0.5 1.5 0.5\n"}, "got '0.5 1.5 0.5'"),
    "Ks of one value": ({"m.obj": COLOURED_OBJ, "m.mtl": "newmtl a\nKd 0.8 0.2 0.2\nKs 0.5\n"},
                        "m.mtl:3: material 'a': Ks must be 3 numbers (r g b) for the material to be read, got '0.5'"),
    "map_Kd missing": ({"m.obj": TEXTURED_OBJ, "m.mtl": "newmtl a\nmap_Kd nothere.png\n"},
                       "m.mtl:2: material 'a': map_Kd nothere.png: not found beside the mesh"),
    "map_Kd garbage": ({"m.obj": TEXTURED_OBJ, "m.mtl": "newmtl a\nmap_Kd bad.png\n", "bad.png": GARBAGE_PNG},
                       "map_Kd bad.png: not a readable image"),
    "map_Kd outside": ({"m.obj": TEXTURED_OBJ, "m.mtl": "newmtl a\nmap_Kd ../up.png\n", "../up.png": _png()},
                       "map_Kd ../up.png: outside the mesh's folder"),
    "map_Kd options": ({"m.obj": TEXTURED_OBJ, "m.mtl": "newmtl a\nmap_Kd -s 2 2 1 t.png\n", "t.png": _png()},
                       "map_Kd -s 2 2 1 t.png: trimesh reads no options"),
    "vt out of range": ({"m.obj": TEXTURED_OBJ.replace("f 1/1 2/2 3/3", "f 1/7 2/8 3/9"),
                         "m.mtl": "newmtl a\nKd 0.2 0.4 0.6\nmap_Kd t.png\n", "t.png": _png()},
                        "line 9: a face refers to texture coordinate (vt) 7, but the file has vt 1 to 3"),
    "mtllib missing": ({"m.obj": TEXTURED_OBJ}, "mtllib m.mtl: not found beside the mesh"),
    "usemtl unknown": ({"m.obj": TEXTURED_OBJ, "m.mtl": "newmtl b\nKd 0.2 0.4 0.6\n"},
                       "usemtl a (line 2): m.mtl has no material of that name"),
    "baseColorFactor NaN": ({"m.gltf": _gltf(material=_pbr(baseColorFactor=[float("nan"), 0.5, 0.5, 1]))},
                            "materials[0].pbrMetallicRoughness.baseColorFactor: must be 4 numbers in [0, 1], "
                            "got [NaN, 0.5, 0.5, 1]"),
    "baseColorFactor out of range": ({"m.gltf": _gltf(material=_pbr(baseColorFactor=[-3, 30, 0.5, 1]))},
                                     "got [-3, 30, 0.5, 1]"),
    "baseColorTexture missing": ({"m.gltf": _gltf(material=_pbr(baseColorFactor=[1, 1, 1, 1],
                                                                baseColorTexture={"index": 0}),
                                                  images=[{"uri": "nothere.png"}])},
                                 "baseColorTexture: textures[0]: images[0].uri: nothere.png: not found beside "
                                 "the mesh"),
    "PLY TextureFile garbage": ({"m.ply": _ascii_ply(extra="comment TextureFile bad.png\n"), "bad.png": GARBAGE_PNG},
                                "TextureFile bad.png: not a readable image"),
}


def _write(folder: Path, files: dict) -> str:
    """The files (text or bytes) into ``folder``; the name of the mesh among them."""
    for name, content in files.items():
        path = folder / name
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
    return next(n for n in files if Path(n).suffix in (".obj", ".gltf", ".glb", ".ply"))


@pytest.mark.parametrize("case", BAD_MATERIALS)
def test_a_mesh_colour_trimesh_would_replace_is_refused(cli, tmp_path, case):
    files, what = BAD_MATERIALS[case]
    folder = tmp_path / "scene"
    folder.mkdir()
    mesh = _write(folder, files)
    line = run_bad(cli, folder, _mesh_scene(folder, mesh, albedo="mesh"))
    assert f"synthetic[0].mesh: {folder / mesh}: albedo = \"mesh\": " in line and what in line, line


@pytest.mark.parametrize("case", BAD_MATERIALS)
def test_a_material_the_scene_does_not_use_is_not_checked(tmp_path, case):
    """With an albedo of its own the mesh's material is not read: the same files load."""
    files, _ = BAD_MATERIALS[case]
    folder = tmp_path / "scene"
    folder.mkdir()
    mesh = _write(folder, files)
    scene = load_scene(_mesh_scene(folder, mesh, albedo=[0.5, 0.5, 0.5]))
    assert np.allclose(scene.synthetic[0].albedo_rgb, 0.5)


@pytest.mark.parametrize("files, albedo, textured", [
    ({"m.obj": COLOURED_OBJ, "m.mtl": "newmtl a\nKd 0.2 0.4 0.6\n"}, (0.2, 0.4, 0.6), False),
    # 8 bits: Kd 0.003 is 1/255, not 1.0 (trimesh keeps colours as uint8)
    ({"m.obj": COLOURED_OBJ, "m.mtl": "newmtl a\nKd 0.003 0.003 0.003\n"}, (1 / 255,) * 3, False),
    ({"m.obj": TEXTURED_OBJ, "m.mtl": "newmtl a\nKd 1 1 1\nmap_Kd t.png\n", "t.png": _png()}, (1.0, 1.0, 1.0), True),
    # no material library: trimesh's defaults (grey, and a default texture for the vt), as before
    ({"m.obj": TEXTURED_OBJ.replace("mtllib m.mtl\nusemtl a\n", "")}, (0.4, 0.4, 0.4), True),
    ({"m.gltf": _gltf(material=_pbr(baseColorFactor=[0.2, 0.4, 0.6, 1.0]))}, (0.2, 0.4, 0.6), False),
    ({"m.gltf": _gltf(material=_pbr(baseColorTexture={"index": 0}), images=[{"uri": "t.png"}]), "t.png": _png()},
     None, True),
])
def test_good_mesh_materials_still_give_their_colour(tmp_path, files, albedo, textured):
    mesh = _write(tmp_path, files)
    obj = load_scene(_mesh_scene(tmp_path, mesh, albedo="mesh")).synthetic[0]
    if albedo is not None:
        assert np.allclose(obj.albedo_rgb, albedo, atol=0.5 / 255)
    assert (obj.texture_rgb is not None) == textured


@needs_shared("data/models/spot.obj")
def test_a_real_model_takes_the_meshs_own_colour(tmp_path):
    from helpers import SHARED

    scene = load_scene(_mesh_scene(tmp_path, str(SHARED / "data" / "models" / "spot.obj"), albedo="mesh"))
    assert len(scene.synthetic[0].faces) == 5856
