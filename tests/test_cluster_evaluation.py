"""The evaluation split into tasks (scene x method x setting,
``evaluation.experiment.sweep_runs``) and run on a local two-worker Ray
instance (``cluster_sweeps``): the same images as the runs made here; the
script's cluster options' errors. The full evaluation is not run."""

from __future__ import annotations

import runpy

import numpy as np
import pytest

from helpers import ROOT, tiny_demo
from test_cluster import cluster, needs_ray  # noqa: F401  (the module's local Ray instance)


def tiny_plan():
    from deltafield.evaluation.experiment import Plan

    return Plan(dir_vpls=(64,), lpv_resolutions=(8,), propagation_steps=(4,), blocked_steps=(4,), lpv=8, steps=4,
                rsm_resolution=64, frames=1, warmup=0, shown_vpls=64, dvct=(("dvct", ()),))


def test_the_sweep_is_every_row_before_the_duel_dr_first():
    from deltafield.evaluation.experiment import Plan, sweep_runs

    runs = sweep_runs(tiny_plan())
    assert [r.label for r in runs] == [
        "dr", "dir 64 VPLs", "dlpv 8^3 4 steps", "dlpv_sm 8^3 4 steps", "dlpv paper 8^3 4 steps",
        "dlpv_sm paper 8^3 4 steps", "dvct", "dlpv +blocked 8^3 4 steps", "dlpv_sm +blocked 8^3 4 steps"]
    assert [r.keep for r in runs] == ["dr", "dir 64", "dlpv", "dlpv_sm", "dlpv paper", "dlpv paper_sm", "dvct",
                                      None, None]
    assert dict(runs[4].config) == {"lpv": 8, "steps": 4, "occlusion": False}
    assert dict(runs[7].extra) == {"lpv": 8, "steps": 4, "occlusion": True, "blocked": True}
    full = sweep_runs(Plan())
    assert len(full) == len({r.label for r in full}) == 1 + 4 + 2 * (9 + 1) + len(Plan().dvct) + 4


@needs_ray
def test_cluster_runs_are_the_runs_made_here(cluster):  # noqa: F811
    from deltafield.cluster import JobProgress
    from deltafield.evaluation.experiment import cluster_sweeps, sweep_runs, sweep_task

    plan = tiny_plan()
    scenes = {"a": tiny_demo(), "b": tiny_demo(exposure=0.5)}
    with JobProgress(2 * len(sweep_runs(plan)), "runs", label="evaluate", enabled=False) as progress:
        runs = cluster_sweeps(cluster, scenes, plan, progress)
    assert progress.done == progress.tasks_done == 18 and len(progress.workers) >= 1
    for name, scene in scenes.items():
        assert list(runs[name]) == [r.label for r in sweep_runs(plan)]
        for spec in sweep_runs(plan)[:3]:
            here = sweep_task(scene, plan, spec)
            there = runs[name][spec.label]
            assert there.ms > 0
            np.testing.assert_array_equal(there.composite, here.composite)
            np.testing.assert_array_equal(there.delta, here.delta)
    assert not np.array_equal(runs["a"]["dr"].composite, runs["b"]["dr"].composite)


@pytest.mark.parametrize("argv, message", [
    (["--ray-workers", "2"], "--ray-workers: only with --ray"),
    (["--ray", "--ray-workers", "0"], "--ray-workers: a positive count, for a local instance only (--ray "
                                      "without an address), got 0"),
    (["--ray=nowhere"], "--ray: 'nowhere' is no cluster address (auto, host:port or ray://host:port)"),
])
def test_the_scripts_bad_cluster_options_are_one_line(capsys, argv, message):
    main = runpy.run_path(str(ROOT / "scripts" / "evaluate.py"))["main"]
    assert main(argv) == 2
    assert capsys.readouterr().err.strip().splitlines() == [f"deltafield: error: {message}"]
