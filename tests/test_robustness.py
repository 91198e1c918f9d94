"""Nothing silent, nothing lost: numbers beyond float32's reach, degenerate or
float32-overflowing geometry and broken calibration files are each
a one-line error naming what is wrong; Ctrl-C and SIGTERM exit 130 with one line and
leave no temporaries; a killed run's temporaries go on the next run; an output
path that is a folder is an error, not a traceback."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from deltafield.errors import InputError
from deltafield.imageio import write_files_atomically
from test_bad_input import base, run_bad
from helpers import write_toml


def _with_synthetic(tmp_path, obj: dict):
    doc = base()
    doc["synthetic"] = [obj]
    return write_toml(tmp_path, doc)


@pytest.mark.parametrize("obj,what", [
    ({"name": "speck", "shape": "quad", "size": [1e-300, 1e-300]}, "has no area"),
    ({"name": "far", "shape": "sphere", "size": [0.1],
      "object_to_world": [[1e20, 0, 0, 0], [0, 1e20, 0, 0], [0, 0, 1e20, 0], [0, 0, 0, 1]]},
     "less than or equal to 1000000"),
])
def test_geometry_the_gpu_cannot_hold_is_named(cli, tmp_path, obj, what):
    line = run_bad(cli, tmp_path, _with_synthetic(tmp_path, obj))
    assert what in line and "synthetic[0]" in line


def test_a_mesh_file_beyond_float32_is_named(cli, tmp_path):
    (tmp_path / "huge.obj").write_text("v 0 0 0\nv 1e39 0 0\nv 0 1e39 0\nf 1 2 3\n")
    line = run_bad(cli, tmp_path, _with_synthetic(tmp_path, {"name": "huge", "mesh": "huge.obj"}))
    assert "mesh 'huge' reaches beyond" in line and "float32" in line


@pytest.mark.parametrize("key,value", [("intensity", [1e300, 1e300, 1e300]), ("direction", [1e300, -1e300, 1e300])])
def test_huge_light_values(cli, tmp_path, key, value):
    """Beyond the schema's ranges (radiometric 1e9, coordinates 1e6): one line."""
    doc = base()
    light = next(lt for lt in doc["lights"] if lt["type"] in ("spot", "directional"))
    field = key if key in light else {"intensity": "irradiance"}.get(key, key)
    light[field] = value
    path = write_toml(tmp_path, doc)
    bound = "1000000" if key == "direction" else "1000000000"
    assert f"less than or equal to {bound}" in run_bad(cli, tmp_path, path)


def test_a_huge_direction_normalises_without_overflow():
    from deltafield.scene.reading import unit_vector

    d = unit_vector([1e300, -1e300, 1e300], "direction")
    assert np.allclose(d, np.array([1.0, -1.0, 1.0]) / np.sqrt(3.0))
    with pytest.raises(InputError, match="non-zero"):
        unit_vector([0.0, 1e-320, 0.0], "direction")


def test_a_collinear_mesh_file_has_no_area(cli, tmp_path):
    (tmp_path / "line.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    line = run_bad(cli, tmp_path, _with_synthetic(tmp_path, {"name": "line", "mesh": "line.obj"}))
    assert "mesh 'line' has no area" in line


def test_interrupted_writes_leave_no_temporaries(tmp_path, monkeypatch):
    written = []
    real_fdopen = os.fdopen

    def fdopen(fd, mode):
        written.append(fd)
        if len(written) == 2:
            os.close(fd)
            raise KeyboardInterrupt
        return real_fdopen(fd, mode)

    monkeypatch.setattr(os, "fdopen", fdopen)
    with pytest.raises(KeyboardInterrupt):
        write_files_atomically(tmp_path, {"a.txt": b"a", "b.txt": b"b"})
    assert list(tmp_path.iterdir()) == []


def test_a_killed_runs_temporaries_are_removed_by_the_next(tmp_path):
    (tmp_path / ".a.txt.k3j2.part").write_bytes(b"half")
    (tmp_path / ".other.part").write_bytes(b"not ours")
    write_files_atomically(tmp_path, {"a.txt": b"whole"})
    assert sorted(p.name for p in tmp_path.iterdir()) == [".other.part", "a.txt"]
    assert (tmp_path / "a.txt").read_bytes() == b"whole"


def test_an_output_that_is_a_folder_is_an_error(tmp_path):
    (tmp_path / "a.txt").mkdir()
    with pytest.raises(InputError, match="is a folder"):
        write_files_atomically(tmp_path, {"a.txt": b"a"})
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_a_render_is_one_line_and_exit_130(tmp_path, sig):
    out = tmp_path / "out"
    # A child started in the background of a non-interactive shell inherits SIGINT
    # ignored (and Python then leaves it so): give it the default, as a terminal would.
    proc = subprocess.Popen([sys.executable, "-m", "deltafield.cli", "demo", "--out", str(out),
                             "--method", "dlpv", "--lpv-resolution", "64", "--propagation-steps", "256"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(3.0)  # well into the set-up or the frame (the whole run takes far longer)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["deltafield: interrupted; nothing was written"]
    assert not out.exists() or not any(out.iterdir())


def test_a_very_long_lens_renders_without_drawing_off_image_dots(cli, tmp_path):
    doc = base()
    doc["camera"]["intrinsics"].update(fx=1e6, fy=1e6)
    run = cli("render", write_toml(tmp_path, doc), "--out", tmp_path / "out")
    assert run.rc == 0, run.err
    assert (tmp_path / "out" / "volume.png").stat().st_size > 0


@pytest.mark.parametrize("content", ["", "garbage \x01\x02 not yaml", "[1, 2, 3]\n",
                                     "%YAML:1.0\n---\ncamera_matrix: !!opencv-matrix\n  rows: 1\n"])
def test_a_broken_calibration_file_is_one_line(tmp_path, content):
    from deltafield.capture.calibration import read_calibration

    path = tmp_path / "calib.yml"
    path.write_text(content)
    with pytest.raises(InputError) as err:
        read_calibration(path)
    assert str(err.value).startswith(f"{path}: ") and "\n" not in str(err.value)


@pytest.mark.parametrize("value", ["640", True, 64.0])
def test_a_camera_size_must_be_an_integer(cli, tmp_path, value):
    doc = base()
    doc["camera"]["width"] = value
    line = run_bad(cli, tmp_path, write_toml(tmp_path, doc))
    assert "camera.width" in line and "integer" in line


@pytest.mark.parametrize("key,value,what", [("size_m", "abc", "number"), ("size_m", [0.1], "number"),
                                            ("size_m", True, "number"), ("size_m", -0.1, "greater than 0"),
                                            ("image", 5, "string"), ("extra", 1, "unknown key")])
def test_from_marker_is_checked_by_the_schema(cli, tmp_path, key, value, what):
    doc = base()
    doc["camera"].pop("world_to_camera")
    doc["camera"]["from_marker"] = {"image": "photo.png", "marker": "DICT_4X4_50:7", "size_m": 0.05, key: value}
    line = run_bad(cli, tmp_path, write_toml(tmp_path, doc))
    assert f"camera.from_marker.{key}" in line and what in line


def test_outputs_get_the_umasks_mode(tmp_path):
    previous = os.umask(0o022)
    try:
        write_files_atomically(tmp_path, {"a.txt": b"a"})
    finally:
        os.umask(previous)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o644


def test_a_deeply_nested_file_is_one_line(cli, tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("a = " + "[" * 20000 + "]" * 20000 + "\n")
    line = run_bad(cli, tmp_path, path)
    assert str(path) in line


def _truncated_images(folder):
    import cv2
    import OpenEXR

    img = np.random.default_rng(0).uniform(0, 255, (36, 48, 3)).astype(np.uint8)
    out = {}
    for suffix in (".png", ".jpg"):
        data = cv2.imencode(suffix, img)[1].tobytes()
        out[suffix] = folder / f"photo{suffix}"
        out[suffix].write_bytes(data[:len(data) // 2])
    cv2.imwrite(str(folder / "full.hdr"), img.astype(np.float32) / 255)
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                      {"RGB": img.astype(np.float32)}) as f:
        f.write(str(folder / "full.exr"))
    for suffix in (".hdr", ".exr"):
        data = (folder / f"full{suffix}").read_bytes()
        out[suffix] = folder / f"photo{suffix}"
        out[suffix].write_bytes(data[:len(data) // 2])
    return out


@pytest.mark.parametrize("suffix, outcome", [(".png", "error"), (".hdr", "error"), (".exr", "error"),
                                             (".jpg", "warning")])
def test_a_truncated_photo_gives_our_line_only(cli, tmp_path, suffix, outcome):
    """libpng, OpenCV and OpenEXR print their own lines (OpenEXR on stdout) when a
    file is cut short: a child process sees every byte they write. A truncated
    JPEG decodes, filled in grey: one warning that names it."""
    photo = _truncated_images(tmp_path)[suffix]
    doc = base()
    doc["camera"]["width"], doc["camera"]["height"] = 48, 36
    doc["background"] = {"image": photo.name}
    scene = write_toml(tmp_path, doc)
    run = cli.in_fresh_process("render", scene, "--out", tmp_path / "out")
    lines = run.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"deltafield: {outcome}: ") and photo.name in lines[0], run.err
    if outcome == "error":
        assert run.rc == 2 and run.out == "" and not (tmp_path / "out").exists()
    else:
        assert run.rc == 0 and run.out.startswith("wrote")


def test_control_characters_in_a_message_are_escaped(cli, tmp_path):
    path = tmp_path / "scene\n\x1b[31mforged.toml"
    run = cli("render", path, "--out", tmp_path / "out")
    assert run.rc == 2 and len(run.err.strip().splitlines()) == 1
    assert "\\n\\x1b[31mforged.toml" in run.err and "\x1b" not in run.err


def test_a_python_warning_is_one_line_of_ours(cli, tmp_path):
    """A probe read from a PNG warns (display values, not radiance): one
    `deltafield: warning:` line, no Python source line."""
    import cv2

    cv2.imwrite(str(tmp_path / "probe.png"), np.full((32, 64, 3), 200, np.uint8))
    doc = base()
    doc["lights"] = [{"type": "probe", "path": "probe.png", "lights": 2}]
    scene = write_toml(tmp_path, doc)
    run = cli.in_fresh_process("render", scene, "--out", tmp_path / "out", "--method", "dr")
    lines = run.err.strip().splitlines()
    assert run.rc == 0, run.err
    assert len(lines) == 1 and lines[0].startswith("deltafield: warning: ") and "probe.png" in lines[0]
