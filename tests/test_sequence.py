"""Sequences (sequence.py, the sequence command): determinism, the flicker
figure, light orbits, and the path-traced reference sequence, on tiny scenes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from deltafield.errors import InputError
from deltafield.methods import open_renderer
from helpers import run_command, tiny_demo, write_toml

@pytest.mark.parametrize("method", ["dir", "dr", "dlpv"])
def test_sequence_is_deterministic_and_its_flicker_is_the_mean_change(ctx, method):
    from deltafield.evaluation.metrics import flicker
    from deltafield.sequence import render_sequence

    scene = tiny_demo(method=method, dir_vpls=16)
    a = render_sequence(scene, 6.0, 3, ctx)
    b = render_sequence(scene, 6.0, 3, ctx)
    for x, y in zip(a["composites"], b["composites"]):
        assert np.array_equal(x, y)
    assert not np.array_equal(a["composites"][0], a["composites"][2])  # the light moved
    real = ~a["mask"]
    deltas = [d.astype(np.float64) for d in a["deltas"]]
    expected = np.mean([np.abs(q[real] - p[real]).mean() for p, q in zip(deltas, deltas[1:])]) / \
        np.mean([np.abs(d[real]).mean() for d in deltas])
    assert a["record"]["flicker"] == pytest.approx(expected, rel=1e-9)
    assert flicker(a["deltas"], real)["flicker"] == a["record"]["flicker"]
    # The first frame is the scene as given: a plain render.
    with open_renderer(scene, ctx) as renderer:
        renderer.render_frame()
        assert np.array_equal(renderer.images().composite, a["composites"][0])
    # No orbit: every frame the same, flicker exactly 0.
    still = render_sequence(scene, 0.0, 2, ctx)
    assert still["record"]["flicker"] == 0.0


def test_sequence_bad_input(ctx):
    from deltafield.sequence import render_sequence

    with pytest.raises(InputError, match="--frames"):
        render_sequence(tiny_demo(method="dir"), 10.0, 1, ctx)


def test_orbit_turns_lights_about_the_vertical_axis():
    from deltafield.sequence import orbit_lights
    from deltafield.scene.model import DirectionalLight, SpotLight

    d = DirectionalLight(np.array([1.0, -1.0, 0.0]) / np.sqrt(2), np.ones(3))
    s = SpotLight(np.array([1.0, 2.0, 0.0]), np.array([-1.0, 0.0, 0.0]), np.ones(3), 20.0, 30.0)
    d2, s2 = orbit_lights([d, s], 90.0, np.array([0.0, 0.0, 0.0]))
    assert np.allclose(d2.direction_world, np.array([0.0, -1.0, -1.0]) / np.sqrt(2))
    assert np.allclose(s2.position_world, [0.0, 2.0, -1.0])
    assert np.allclose(s2.direction_world, [0.0, 0.0, 1.0])


# A quad floor, a box on it, a directional light: the sequence command's scene.
TINY_SCENE = {
    "camera": {
        "width": 64,
        "height": 48,
        "intrinsics": {"fx": 60.0, "fy": 60.0, "cx": 31.5, "cy": 23.5},
        "world_to_camera": [[1.0, 0.0, 0.0, 0.0], [0.0, -0.8, 0.6, 0.0], [0.0, -0.6, -0.8, 1.0], [0.0, 0.0, 0.0, 1.0]],
    },
    "background": {"render_real_scene": True},
    "real": [{"shape": "quad", "size": [1.2, 1.2]}],
    "synthetic": [{"shape": "box", "size": [0.15, 0.15, 0.15],
                   "object_to_world": [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.075], [0.0, 0.0, 1.0, 0.0],
                                       [0.0, 0.0, 0.0, 1.0]]}],
    "lights": [{"type": "directional", "direction": [-0.5, -0.7, -0.3], "irradiance": [3.0, 3.0, 3.0]}],
    "settings": {"lpv_resolution": 8, "propagation_steps": 4, "rsm_resolution": 64},
}


def test_sequence_command_writes_frames_and_flicker(tmp_path):
    scene = write_toml(tmp_path, TINY_SCENE)
    for run in ("a", "b"):
        assert run_command("sequence", scene, "--orbit-light", "20", "--frames", "3", "--out", tmp_path / run,
                           "--method", "dir", "--dir-vpls", "32") == 0
    names = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert names == ["flicker.json", "frame_000.png", "frame_001.png", "frame_002.png"]
    for name in names[1:]:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    record = json.loads((tmp_path / "a" / "flicker.json").read_text())
    assert record["frames"] == 3 and record["method"] == "dir" and record["vpls"] == 32
    assert record["settings"]["dir_vpls"] == 32 and record["settings"]["method"] == "dir"
    assert record["flicker"] > 0 and len(record["per_step_change"]) == 2
    with pytest.raises(InputError, match="only the dir method"):
        run_command("sequence", scene, "--orbit-light", "20", "--frames", "3", "--out", tmp_path / "c",
                    "--dir-vpls", "32")


def test_sequence_against_a_path_traced_reference(tmp_path):
    """--reference-spp path-traces the same orbit; a sequence scored against its
    own reference frames has flicker 0, and dr's flicker against the reference
    is finite and recorded beside the plain figure."""
    from deltafield.evaluation.metrics import flicker
    from deltafield.scene.loader import load_scene
    from deltafield.sequence import reference_sequence

    path = write_toml(tmp_path, TINY_SCENE)
    assert run_command("sequence", path, "--orbit-light", "30", "--frames", "3", "--out", tmp_path / "seq",
                       "--method", "dr", "--reference-spp", "16") == 0
    record = json.loads((tmp_path / "seq" / "flicker.json").read_text())
    assert record["against_reference"] and record["reference_spp"] == 16 and record["reference_max_depth"] == 3
    assert 0 < record["flicker"] < 10 and record["flicker_no_reference"] > 0
    assert record["reference_mean_abs_change"] > 0  # the path-traced shadow moves too
    scene = load_scene(path)
    deltas, mask = reference_sequence(scene, 30.0, 3, 16)
    assert flicker(deltas, ~mask, deltas)["flicker"] == 0.0
    with pytest.raises(InputError, match="--reference-spp"):
        run_command("sequence", path, "--orbit-light", "30", "--frames", "3", "--out", tmp_path / "bad",
                    "--reference-spp", "0")
    assert not (tmp_path / "bad").exists()
