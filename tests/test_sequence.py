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

    scene = tiny_demo(method=method, **({"dir_vpls": 16} if method == "dir" else {}))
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
    "settings": {"method": "dlpv", "lpv_resolution": 8, "propagation_steps": 4, "rsm_resolution": 64},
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


# -- streaming: flicker from running statistics, frames on disk as they are made, flat memory ------------------

def test_streamed_flicker_is_flicker_on_the_full_list():
    """FlickerStats fed one frame at a time gives exactly (tolerance 0: the same
    float64 operations in the same order) what metrics.flicker gives on the
    lists, with and without a reference."""
    from deltafield.evaluation.metrics import flicker
    from deltafield.sequence import FlickerStats

    rng = np.random.default_rng(7)
    deltas = [rng.normal(size=(9, 11, 3)).astype(np.float32) for _ in range(6)]
    refs = [rng.normal(size=(9, 11, 3)).astype(np.float32) for _ in range(6)]
    real = rng.random((9, 11)) > 0.3
    for reference in (None, refs):
        stats = FlickerStats(real, against_reference=reference is not None)
        for i, d in enumerate(deltas):
            stats.add(d, None if reference is None else reference[i])
        assert stats.record() == flicker(deltas, real, reference)


def test_render_sequence_streams_frames_to_a_callback(ctx):
    """Each frame reaches on_frame as it is made, in order; keep_frames=False
    keeps none; the record is the one of the full lists."""
    from deltafield.evaluation.metrics import flicker
    from deltafield.sequence import render_sequence

    scene = tiny_demo(method="dlpv")
    seen = []
    streamed = render_sequence(scene, 12.0, 4, ctx, on_frame=lambda f: seen.append((f.index, f.delta.copy())),
                               keep_frames=False)
    assert [i for i, _ in seen] == [0, 1, 2, 3]
    assert "composites" not in streamed and "deltas" not in streamed
    kept = render_sequence(scene, 12.0, 4, ctx)
    for (_, d), k in zip(seen, kept["deltas"]):
        assert np.array_equal(d, k)
    full = flicker(kept["deltas"], ~kept["mask"])
    assert {k: streamed["record"][k] for k in full} == full
    assert streamed["record"] == kept["record"] | {"stages_ms": streamed["record"]["stages_ms"],
                                                   "total_ms": streamed["record"]["total_ms"]}


def test_frame_names_keep_three_digits_below_1000_frames_and_widen_beyond():
    from deltafield.sequence import frame_name

    assert frame_name(0, 2) == "frame_000.png" and frame_name(999, 1000) == "frame_999.png"
    assert frame_name(0, 1001) == "frame_0000.png" and frame_name(1000, 1001) == "frame_1000.png"
    assert frame_name(7, 10_000) == "frame_0007.png" and frame_name(7, 10_001) == "frame_00007.png"


def _tree(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def _stop_at_frame(monkeypatch, k: int, exc: BaseException):
    """The command's frame writer raises ``exc`` when it is handed frame ``k``."""
    from deltafield.commands import sequence_cmd

    original = sequence_cmd.FrameWriter.__call__

    def call(self, frame):
        if frame.index == k:
            raise exc
        original(self, frame)
    monkeypatch.setattr(sequence_cmd.FrameWriter, "__call__", call)


def test_an_interrupted_sequence_leaves_the_frames_done_and_no_flicker_json(tmp_path, cli, monkeypatch):
    scene = write_toml(tmp_path, TINY_SCENE)
    out = tmp_path / "out"
    out.mkdir()
    (out / "flicker.json").write_text("{}")  # an earlier run's, for other frames
    (out / "notes.txt").write_text("mine")
    _stop_at_frame(monkeypatch, 2, KeyboardInterrupt())
    run = cli("sequence", scene, "--orbit-light", "20", "--frames", "5", "--out", out, "--method", "dr")
    assert run.rc == 130
    assert any(line.startswith("sequence: 2/5 frames") for line in run.err_lines)  # the progress, on stderr
    assert run.err_lines[-1] == (f"deltafield: interrupted; frame_000.png..frame_001.png (2 of 5) are complete in "
                                 f"{out}, no flicker.json")
    assert sorted(p.name for p in out.iterdir()) == ["frame_000.png", "frame_001.png", "notes.txt"]
    monkeypatch.undo()
    assert cli("sequence", scene, "--orbit-light", "20", "--frames", "5", "--out", tmp_path / "whole",
               "--method", "dr").rc == 0
    for name in ("frame_000.png", "frame_001.png"):  # complete, and what an uninterrupted run writes
        assert (out / name).read_bytes() == (tmp_path / "whole" / name).read_bytes()


def test_an_error_in_a_later_frame_says_which_frames_are_there(tmp_path, cli, monkeypatch):
    scene = write_toml(tmp_path, TINY_SCENE)
    _stop_at_frame(monkeypatch, 3, InputError("frame 3: the composite holds NaN or Inf"))
    run = cli("sequence", scene, "--orbit-light", "20", "--frames", "5", "--out", tmp_path / "out", "--method", "dr")
    errors = [line for line in run.err_lines if line.startswith("deltafield:")]
    assert run.rc == 2 and errors == [f"deltafield: error: frame 3: the composite holds NaN or Inf; "
                                      f"frame_000.png..frame_002.png (3 of 5) are complete in {tmp_path / 'out'}, "
                                      "no flicker.json"]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["frame_000.png", "frame_001.png",
                                                                  "frame_002.png"]


@pytest.mark.parametrize("argv", [("--frames", "1"), ("--frames", "3", "--reference-spp", "0"),
                                  ("--frames", "3", "--lpv-resolution", "2")])
def test_bad_input_leaves_the_sequence_folder_as_it_was(tmp_path, cli, argv):
    scene = write_toml(tmp_path, TINY_SCENE)
    out = tmp_path / "out"
    out.mkdir()
    (out / "flicker.json").write_text("{}")
    (out / "frame_000.png").write_bytes(b"old")
    before = _tree(out)
    run = cli("sequence", scene, "--orbit-light", "20", "--out", out, *argv)
    assert run.rc == 2 and len(run.err_lines) == 1 and run.err_lines[0].startswith("deltafield: error: ")
    assert _tree(out) == before


def _rss_mib() -> float:
    from pathlib import Path

    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS")


# At 96x72 the old sequence kept ~170 KB a frame (composite and delta, float32,
# and the PNG): 250 frames would add ~40 MiB. What stays is allocator noise (a
# few MiB at most over such a run here).
MEMORY_FRAMES, MEMORY_BASELINE, MEMORY_BOUND_MIB = 300, 50, 12.0


def test_the_sequence_command_runs_in_flat_memory(tmp_path, monkeypatch):
    from deltafield.commands import sequence_cmd
    from deltafield.sequence import render_sequence

    doc = TINY_SCENE | {"camera": TINY_SCENE["camera"] | {
        "width": 96, "height": 72, "intrinsics": {"fx": 90.0, "fy": 90.0, "cx": 47.5, "cy": 35.5}}}
    scene = write_toml(tmp_path, doc)
    rss = {}
    original = sequence_cmd.FrameWriter.__call__

    def sampled(self, frame):
        original(self, frame)
        if frame.index + 1 in (MEMORY_BASELINE, MEMORY_FRAMES):
            rss[frame.index + 1] = _rss_mib()
    monkeypatch.setattr(sequence_cmd.FrameWriter, "__call__", sampled)
    assert run_command("sequence", scene, "--orbit-light", "90", "--frames", MEMORY_FRAMES, "--out",
                       tmp_path / "out", "--method", "dr") == 0
    assert len(list((tmp_path / "out").glob("frame_*.png"))) == MEMORY_FRAMES
    growth = rss[MEMORY_FRAMES] - rss[MEMORY_BASELINE]
    assert growth < MEMORY_BOUND_MIB, f"RSS grew {growth:.1f} MiB over {MEMORY_FRAMES - MEMORY_BASELINE} frames"

    # The bound catches the old behaviour: the same run keeping its frames holds more than
    # it. Counted by tracemalloc (numpy reports its arrays to it), since in a long test
    # session the allocator can hand back memory freed by earlier tests and RSS need not rise.
    import tracemalloc

    from deltafield.scene.loader import load_scene

    kept = {}

    def keep_sample(frame):
        if frame.index + 1 in (MEMORY_BASELINE, MEMORY_FRAMES):
            kept[frame.index + 1] = tracemalloc.get_traced_memory()[0] / 2 ** 20
    tracemalloc.start()
    try:
        render_sequence(load_scene(scene).with_settings(method="dr"), 90.0, MEMORY_FRAMES, on_frame=keep_sample)
    finally:
        tracemalloc.stop()
    assert kept[MEMORY_FRAMES] - kept[MEMORY_BASELINE] > MEMORY_BOUND_MIB