"""``deltafield sequence ... --ray`` (deltafield.cluster) on a local two-worker
Ray instance: the same files as a single-process run whatever order the
chunks finish in, --resume, a worker killed mid-task, and the errors (Ray not
installed among them, which needs no Ray)."""

from __future__ import annotations

import functools
import json
import logging
import os
import sys
import time

import pytest

from helpers import write_toml
from test_sequence import TINY_SCENE

try:
    import ray
except ImportError:
    ray = None
needs_ray = pytest.mark.skipif(ray is None, reason="Ray is not installed (pip install 'deltafield[cluster]')")

FRAMES = 8
# TINY_SCENE at 48x36: the focal length and centre scaled with it.
SCENE = TINY_SCENE | {"camera": TINY_SCENE["camera"] | {
    "width": 48, "height": 36, "intrinsics": {"fx": 45.0, "fy": 45.0, "cx": 23.5, "cy": 17.5}}}
ORBIT = ("--orbit-light", "40", "--frames", str(FRAMES), "--method", "dr")
MILLISECONDS = ("stages_ms", "total_ms")  # measured, so different in every run, single-process ones too


@pytest.fixture(scope="module")
def cluster(request):
    """One local Ray instance of 2 workers for the test module (it takes seconds
    to start; the other test_cluster_* modules import this fixture); the
    command uses it as it finds it, and leaves it running."""
    if ray is None:
        pytest.skip("Ray is not installed")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR)
    # The test tasks are the module's functions: workers get them by value.
    ray.cloudpickle.register_pickle_by_value(request.module)
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    """The folder of a single-process run: what every --ray run must match."""
    from helpers import run_command

    root = tmp_path_factory.mktemp("single")
    scene = write_toml(root, SCENE)
    assert run_command("sequence", scene, *ORBIT, "--out", root / "out") == 0
    return scene, root / "out"


def _tree(folder) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def assert_same_as_single(out, single_out):
    """Every frame file byte for byte; flicker.json field for field but the milliseconds (its
    flicker figures, per-step changes and settings are exact: the same floats in the same JSON)."""
    got, want = _tree(out), _tree(single_out)
    assert sorted(got) == sorted(want) == ["flicker.json"] + [f"frame_{i:03d}.png" for i in range(FRAMES)]
    for name in want:
        if name != "flicker.json":
            assert got[name] == want[name], name
    records = [json.loads(t[name]) for t in (got, want) for name in ["flicker.json"]]
    for record in records:
        assert all(record.pop(key) for key in MILLISECONDS)
    assert records[0] == records[1] and records[0]["flicker"] > 0


def late_early_chunks(*args):
    """render_chunk, the earlier chunks slower: they finish after later ones."""
    from deltafield.cluster import render_chunk

    start = args[3]
    time.sleep(0.4 * (FRAMES - start) / FRAMES)
    return render_chunk(*args)


def dies_once(marker: str):
    """render_chunk, but the first attempt at frames 2.. kills its worker process
    mid-task (after rendering, before returning), as a crash would."""
    def task(*args):
        from deltafield.cluster import render_chunk

        frames = render_chunk(*args)
        if args[3] == 2 and not os.path.exists(marker):
            open(marker, "w").close()
            os._exit(1)
        return frames
    return task


def recording(folder: str):
    """render_chunk, leaving a file named after its frame range in ``folder``."""
    def task(*args):
        from deltafield.cluster import render_chunk

        open(os.path.join(folder, f"{args[3]}-{args[4] - 1}"), "w").close()
        return render_chunk(*args)
    return task


def _with_task(monkeypatch, task):
    from deltafield import cluster as cluster_module
    from deltafield.commands import sequence_cmd

    monkeypatch.setattr(sequence_cmd, "cluster_frames", functools.partial(cluster_module.cluster_frames, task=task))


@needs_ray
def test_a_ray_run_writes_the_files_of_a_single_process_run(cluster, single, tmp_path, cli, monkeypatch):
    scene, single_out = single
    _with_task(monkeypatch, late_early_chunks)
    run = cli("sequence", scene, *ORBIT, "--out", tmp_path / "out", "--ray", "--ray-chunk", "2")
    assert run.rc == 0, run.err
    assert run.out.startswith(f"{FRAMES} frames, flicker ")
    assert any(line.startswith(f"sequence: {FRAMES}/{FRAMES} frames") for line in run.err_lines)
    assert_same_as_single(tmp_path / "out", single_out)


@needs_ray
def test_a_worker_killed_mid_task_is_retried_and_nothing_is_lost(cluster, single, tmp_path, cli, monkeypatch):
    scene, single_out = single
    marker = tmp_path / "died"
    _with_task(monkeypatch, dies_once(str(marker)))
    run = cli("sequence", scene, *ORBIT, "--out", tmp_path / "out", "--ray", "--ray-chunk", "2")
    assert run.rc == 0, run.err
    assert marker.exists()  # a worker did die
    failed = [line for line in run.err_lines if line.startswith("sequence: failed: ")]
    assert len(failed) == 1 and failed[0].startswith("sequence: failed: frames 2..3 (attempt 1 of 4): "
                                                     "WorkerCrashedError: ") and failed[0].endswith("; retried")
    assert_same_as_single(tmp_path / "out", single_out)


@needs_ray
def test_resume_renders_only_the_missing_frames_and_writes_no_flicker(cluster, single, tmp_path, cli,
                                                                      monkeypatch):
    scene, single_out = single
    out = tmp_path / "out"
    out.mkdir()
    for name, data in _tree(single_out).items():
        out.joinpath(name).write_bytes(data)
    out.joinpath("frame_003.png").unlink()
    out.joinpath("frame_004.png").unlink()
    out.joinpath("frame_006.png").write_bytes(_tree(single_out)["frame_006.png"][:-20])  # not whole
    out.joinpath("frame_001.png").write_bytes(b"\x89PNG\r\n\x1a\n whole-looking: kept" + b"IEND\xaeB`\x82")
    kept = out.joinpath("frame_001.png").read_bytes()
    tasks = tmp_path / "tasks"
    tasks.mkdir()
    _with_task(monkeypatch, recording(str(tasks)))
    run = cli("sequence", scene, *ORBIT, "--out", out, "--ray", "--ray-chunk", "4", "--resume")
    assert run.rc == 0, run.err
    assert run.out.strip() == (f"{FRAMES} frames: rendered 3, 5 complete already; no flicker.json (it needs every "
                               f"frame rendered in one run: run without --resume); wrote {out}")
    assert sorted(p.name for p in tasks.iterdir()) == ["3-4", "6-6"]  # the frames missing, and only those
    got = _tree(out)
    assert "flicker.json" not in got  # the earlier one described frames rendered before
    assert got.pop("frame_001.png") == kept
    assert got == {k: v for k, v in _tree(single_out).items() if k not in ("flicker.json", "frame_001.png")}
    again = cli("sequence", scene, *ORBIT, "--out", out, "--ray", "--resume")
    assert again.rc == 0 and again.out.strip() == f"{FRAMES} frames: all complete in {out} already; nothing rendered"


def _scene_and_earlier_folder(tmp_path):
    """The scene, and an output folder holding files of an earlier run (made up)."""
    out = tmp_path / "out"
    out.mkdir()
    for name, data in (("flicker.json", b"{}"), ("frame_000.png", b"old")):
        (out / name).write_bytes(data)
    return write_toml(tmp_path, SCENE), out


def test_without_ray_the_option_is_one_line_and_nothing_changes(tmp_path, cli, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    scene, out = _scene_and_earlier_folder(tmp_path)
    before = _tree(out)
    for extra in ((), ("--resume",), ("--ray-chunk", "2")):
        run = cli("sequence", scene, *ORBIT, "--out", out, "--ray", *extra)
        assert run.rc == 2 and run.err_lines == ["deltafield: error: --ray: Ray is not installed; "
                                                 "pip install 'deltafield[cluster]'"]
        assert run.out == "" and _tree(out) == before


@pytest.mark.parametrize("argv, message", [
    (("--resume",), "--resume: only with --ray"),
    (("--ray-chunk", "2"), "--ray-chunk: only with --ray"),
    (("--ray-workers", "2"), "--ray-workers: only with --ray"),
    (("--ray", "--ray-chunk", "0"), "--ray-chunk: must be at least 1 frame, got 0"),
    (("--ray=auto", "--ray-workers", "2"), "--ray-workers: a positive count, for a local instance only (--ray "
                                           "without an address), got 2 with --ray auto"),
    (("--ray", "--ray-workers", "0"), "--ray-workers: a positive count, for a local instance only (--ray "
                                      "without an address), got 0"),
])
def test_bad_cluster_options_are_one_line_and_leave_the_folder(tmp_path, cli, argv, message):
    scene, out = _scene_and_earlier_folder(tmp_path)
    before = _tree(out)
    run = cli("sequence", scene, *ORBIT, "--out", out, *argv)
    assert run.rc == 2 and run.err_lines == [f"deltafield: error: {message}"]
    assert _tree(out) == before


def test_chunks_cover_the_frames_without_spanning_a_gap():
    from deltafield.cluster import chunks

    assert chunks([0, 1, 2, 3, 4], 2) == [(0, 2), (2, 4), (4, 5)]
    assert chunks([0, 1, 4, 5, 6, 9], 4) == [(0, 2), (4, 7), (9, 10)]
    assert chunks([], 3) == []


def test_job_progress_shows_tasks_workers_and_lists_failures_at_the_end():
    """The job-wide line (no Ray needed): tasks done and in flight, each worker's
    items over its own task time, min-max and median beyond four workers; the
    failed attempts listed once when the job ends, one line each."""
    import io

    from deltafield.cluster import JobProgress

    clock, out = [0.0], io.StringIO()
    bar = JobProgress(8, "frames", label="sequence", stream=out, clock=lambda: clock[0], log_interval_s=1e9)
    bar.tasks_total, bar.in_flight = 4, 2
    bar.task_done("a:1", 2, 1.0)
    bar.failures.append("frames 2..3 (attempt 1 of 4): WorkerCrashedError: gone; retried")
    clock[0] = 2.0
    bar.advance(2)
    assert out.getvalue().splitlines()[-1] == ("sequence: 2/8 frames, 1.00 frames/s, 0:06 left; tasks 1/4, 2 in "
                                               "flight; 1 worker 2.00 frames/s")
    for i in range(2, 6):
        bar.task_done(f"w:{i}", 1, float(i))
    assert bar.line().endswith("; 5 workers 0.20-2.00 (median 0.33) frames/s")
    bar.close()
    bar.close()
    assert out.getvalue().splitlines()[-1] == ("sequence: failed: frames 2..3 (attempt 1 of 4): WorkerCrashedError: "
                                               "gone; retried")
    assert out.getvalue().count("failed:") == 1
