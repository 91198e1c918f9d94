"""The evaluation library behind scripts/evaluate.py (deltafield.evaluation:
references, timing, runs, experiment, report, figures), on an 80 x 60 demo
with tiny path-traced references (4 spp)."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import sys

import cv2
import numpy as np
import pytest

from deltafield.errors import InputError
from deltafield.evaluation import figures, report
from deltafield.evaluation.experiment import Plan, evaluate_scene
from deltafield.evaluation.references import (cached_reference, eval_scene, reference_orbit, scene_key,
                                              with_black_object)
from deltafield.evaluation.runs import configured, dir_at_equal_time, equal_time_vpls, run_config
from deltafield.evaluation.timing import time_frames, time_in_turns
from deltafield.methods import STAGES, open_renderer
from deltafield.scene.demo import demo_scene

SPP = 4
TINY = {"lpv": 8, "rsm": 64}  # configured()'s volume and RSM size for the tiny scene
TINY_PLAN = Plan(dir_vpls=(16,), lpv_resolutions=(8,), propagation_steps=(4,), blocked_steps=(4,), lpv=8, steps=4,
                 rsm_resolution=64, frames=2, warmup=1, duel_vpls=(1, 16), duel_rounds=1, shown_vpls=16,
                 budget_vpls=16, flicker_frames=2, flicker_spp=SPP,
                 dvct=(("dvct", ()), ("dvct 9 cones", (("dvct_cones", 9),))))


def tiny_scene():
    return demo_scene(80, 60).with_settings(rsm_resolution=64, lpv_resolution=8)


@pytest.fixture(scope="module")
def evaluated(mi, tmp_path_factory):
    """The tiny demo with its references and TINY_PLAN's evaluation of it."""
    ev = eval_scene("demo", tiny_scene(), tmp_path_factory.mktemp("cache"), SPP, SPP, log=lambda _: None)
    res = evaluate_scene(ev, TINY_PLAN, log=lambda _: None)
    return ev, res


def _is_drawn_png(path) -> np.ndarray:
    assert path.is_file() and path.stat().st_size > 0
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert img is not None and img.ndim == 3
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 2, "the figure is one colour"
    return img


# -- references -----------------------------------------------------------------------

def test_the_cache_renders_a_reference_once_and_reads_it_back(mi, tmp_path, monkeypatch):
    from deltafield.evaluation import references

    calls = []
    real_render = references.render_reference

    def counting(*args, **kwargs):
        calls.append(kwargs)
        return real_render(*args, **kwargs)

    monkeypatch.setattr(references, "render_reference", counting)
    scene = tiny_scene()
    folder = tmp_path / "reference_4"
    first, mu = cached_reference(scene, SPP, 3, folder, log=lambda _: None)
    assert calls == [{"spp": SPP, "max_depth": 3, "seed": 0}]
    assert (folder / "delta.exr").is_file() and (folder / "mu.exr").is_file()
    again, mu_again = cached_reference(scene, SPP, 3, folder, log=lambda _: None)
    assert len(calls) == 1, "the cached reference was rendered again"
    for a, b in ((first.composite, again.composite), (first.delta, again.delta), (mu, mu_again)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(first.mask, again.mask)
    assert first.mask.any() and (~first.mask).any()
    # Without a background the composite is over the reference's own mu; with one, over it.
    np.testing.assert_allclose(first.background, mu, atol=1e-6)
    grey = np.full_like(mu, 0.25)
    over_grey, _ = cached_reference(scene, SPP, 3, tmp_path / "over_grey", background=grey, log=lambda _: None)
    assert len(calls) == 2
    np.testing.assert_allclose(over_grey.background, grey, atol=1e-6)
    real = ~first.mask  # off O the delta (rho - mu) does not depend on the background; on O it is rho - it
    np.testing.assert_allclose(over_grey.delta[real], first.delta[real], atol=1e-6)


def test_the_scene_key_follows_lights_and_albedos_only():
    scene = tiny_scene()
    key = scene_key(scene)
    assert len(key) == 12 and scene_key(tiny_scene()) == key and scene_key(copy.deepcopy(scene)) == key
    # What the path tracer does not see leaves it alone.
    assert scene_key(scene.with_settings(method="dr", lpv_resolution=16, rsm_resolution=128)) == key
    assert scene_key(dataclasses.replace(scene, background_rgb=np.zeros_like(scene.background_rgb),
                                         render_background=False, source="elsewhere")) == key
    # Lights and albedos change it.
    light = scene.lights[0]
    brighter = dataclasses.replace(light, irradiance_w_m2=light.irradiance_w_m2 * 1.01)
    turned = dataclasses.replace(light, direction_world=light.direction_world + np.array([0.0, 0.0, 0.01]))
    changed = [dataclasses.replace(scene, lights=[brighter]), dataclasses.replace(scene, lights=[turned]),
               dataclasses.replace(scene, lights=[light, light]), with_black_object(scene)]
    real = list(scene.real)
    real[0] = dataclasses.replace(real[0], albedo_rgb=real[0].albedo_rgb * 0.9)
    changed.append(dataclasses.replace(scene, real=real))
    keys = [scene_key(s) for s in changed]
    assert key not in keys and len(set(keys)) == len(keys)


def test_eval_scene_takes_its_photo_from_the_answer_and_separates_the_parts(evaluated):
    ev, _ = evaluated
    mu_path = next((ev.cache).glob("reference_*")) / "mu.exr"
    from deltafield.imageio import read_exr

    assert ev.cache.name == f"demo_{scene_key(ev.scene)}"
    assert not ev.scene.render_background
    np.testing.assert_array_equal(ev.scene.background_rgb, read_exr(mu_path))
    real = ev.real
    # Direct light only: no bounce, so O brightens nothing; O black: it reflects none.
    assert ev.direct.delta[real].mean(axis=1).max() <= ev.ref.delta[real].mean(axis=1).max()
    own_bounce = (ev.ref.delta - ev.black.delta)[real].mean(axis=1)
    assert own_bounce.sum() > 0
    np.testing.assert_array_equal(ev.direct.mask, ev.ref.mask)


def test_the_reference_orbit_is_cached(mi, tmp_path, monkeypatch):
    from deltafield.evaluation import references

    calls = []
    real_sequence = references.reference_sequence
    monkeypatch.setattr(references, "reference_sequence", lambda *a, **k: calls.append(a) or real_sequence(*a, **k))
    scene = tiny_scene()
    deltas, mask = reference_orbit(scene, tmp_path, 10.0, 2, SPP, log=lambda _: None)
    again, mask_again = reference_orbit(scene, tmp_path, 10.0, 2, SPP, log=lambda _: None)
    assert len(calls) == 1 and (tmp_path / "orbit_10deg_2f_4spp" / "mask.npy").is_file()
    assert len(deltas) == 2 and mask.shape == (60, 80) and mask.any()
    for a, b in zip(deltas, again):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(mask, mask_again)


# -- settings, timing, runs -------------------------------------------------------------

def test_configured_validates_and_fills_in_the_volume_defaults():
    scene = tiny_scene()
    s = configured(scene, "dlpv", steps=4, **TINY).settings
    own = s.method_settings
    assert (s.method, s.lpv_resolution, s.rsm_resolution, own.propagation_steps, own.object_occlusion,
            own.blocked_bounce) == ("dlpv", 8, 64, 4, True, False)
    assert configured(scene, "dlpv_sm", **TINY).settings.method_settings.propagation_steps == 32
    assert configured(scene, "dir", vpls=16, **TINY).settings.method_settings.vpls == 16
    with pytest.raises(InputError, match="propagation-steps"):
        configured(scene, "dr", steps=8)
    with pytest.raises(InputError, match="dir-vpls"):
        configured(scene, "dlpv", vpls=64)
    with pytest.raises(InputError, match="lpv-resolution"):
        configured(scene, "dr", lpv=2)
    with pytest.raises(InputError, match="blocked"):
        configured(scene, "dlpv", occlusion=False, blocked=True)


class FakeRenderer:
    def __init__(self, name, totals, calls):
        self.name, self.totals, self.calls, self.detail = name, list(totals), calls, {}

    def forget_light_side(self):
        self.calls.append("forget")

    def render_frame(self):
        self.calls.append(self.name)
        total = self.totals.pop(0)
        self.detail = {"readback_ms": 1.0, "sampling_ms": 0.5} if self.name == "dir" else {}
        return dict.fromkeys(STAGES, 0.0) | {"rsm": total - 1.0, "composite": 1.0}


def test_timing_takes_the_best_and_the_median_frame_in_turns():
    calls = []
    renderers = {"dlpv": FakeRenderer("dlpv", [99, 9, 5, 7, 30], calls),
                 "dir": FakeRenderer("dir", [99, 99, 20, 12, 11], calls)}
    timings = time_in_turns(renderers, frames=3, warmup=2)
    assert calls == ["forget", "dlpv", "forget", "dir"] * 5  # round after round, whole frames
    dlpv, dir_ = timings["dlpv"], timings["dir"]
    assert (dlpv.best_ms, dlpv.median_ms, dlpv.best) == (5, 7, 0)
    assert dlpv.best_stages_ms == dict.fromkeys(STAGES, 0.0) | {"rsm": 4.0, "composite": 1.0}
    assert dlpv.median_stages_ms["rsm"] == 6.0 and list(dlpv.median_stages_ms) == list(STAGES)
    assert (dir_.best_ms, dir_.median_ms, dir_.median_gpu_ms) == (11, 12, 10.5)
    assert dir_.best_detail == {"readback_ms": 1.0, "sampling_ms": 0.5} and dlpv.cpu_ms == [0.0] * 3
    one = time_frames(FakeRenderer("dr", [3, 2, 1], []), frames=2, warmup=1)
    assert (one.best_ms, one.median_ms) == (1, 1.5)


def test_camera_only_frames_time_the_camera_side_alone(ctx):
    with open_renderer(configured(tiny_scene(), "dvct", **TINY), ctx) as renderer:
        whole = time_frames(renderer, frames=3, warmup=1)
        camera = time_frames(renderer, frames=3, warmup=1, camera_only=True)
    assert all(f["rsm"] > 0 and f["inject"] > 0 for f in whole.frames)
    assert all(f["rsm"] == 0 and f["inject"] == 0 and f["composite"] > 0 for f in camera.frames)


@pytest.mark.parametrize("method, setting", [("dr", {}), ("dir", {"vpls": 16}), ("dlpv", {"steps": 4})])
def test_timing_a_real_renderer_gives_best_within_median_and_the_stages(ctx, method, setting):
    with open_renderer(configured(tiny_scene(), method, **TINY, **setting), ctx) as renderer:
        timing = time_frames(renderer, frames=3, warmup=1)
    assert len(timing.frames) == 3
    assert 0 < timing.best_ms <= timing.median_ms
    assert set(timing.best_stages_ms) == set(STAGES) == set(timing.median_stages_ms)
    assert math.isclose(sum(timing.best_stages_ms.values()), timing.best_ms)
    assert (min(timing.cpu_ms) > 0) == (method == "dir")


def test_run_config_gives_the_delta_and_the_cpu_part_of_dir(ctx):
    scene = configured(tiny_scene(), "dir", vpls=16, **TINY)
    run = run_config(scene, frames=2, warmup=0, ctx=ctx)
    assert run.ms <= run.median_ms and set(run.stages_ms) == set(STAGES)
    assert run.cpu_ms is not None and 0 < run.cpu_ms < run.ms
    assert run.delta.shape == run.composite.shape == (60, 80, 3) and run.mask.shape == (60, 80) and run.mask.any()
    assert run.delta[~run.mask].mean() < 0  # O's shadow
    assert run_config(configured(tiny_scene(), "dr", **TINY), frames=1, warmup=0, ctx=ctx).cpu_ms is None


def _linear_duel(frame_per_vpl, gpu_per_vpl, dlpv_ms, vpls=(1, 4, 16, 64, 256, 1024)):
    calls = []

    def measure(scene, vpls_list, rounds, **setting):
        calls.append((vpls_list, rounds, setting))
        return {"dlpv": {"frame_ms": dlpv_ms, "gpu_ms": dlpv_ms},
                **{n: {"frame_ms": 5.0 + frame_per_vpl * n, "gpu_ms": 5.0 + gpu_per_vpl * n} for n in vpls_list}}

    return measure, calls, vpls


def test_the_equal_time_search_picks_the_vpl_count_of_equal_time():
    measure, calls, vpls = _linear_duel(0.1, 0.05, 30.0)
    duel, equal = dir_at_equal_time("scene", vpls, 3, measure=measure, lpv=8)
    assert calls == [(vpls, 3, {"lpv": 8})] and duel["dlpv"]["frame_ms"] == 30.0
    assert equal == {"frame": 250, "gpu": 500}  # 5 + 0.1 * 250 = 30, 5 + 0.05 * 500 = 30
    # Measured times that are not linear: the count chosen is the one whose
    # (interpolated) time is closest to dlpv's.
    ns = [1, 4, 16, 64, 256]
    frame = [8.0, 9.0, 14.0, 40.0, 130.0]
    duel = {"dlpv": {"frame_ms": 27.0, "gpu_ms": 27.0}, **{n: {"frame_ms": f, "gpu_ms": f} for n, f in zip(ns, frame)}}
    n = equal_time_vpls(duel)["frame"]
    assert 16 < n < 64
    times = {m: np.interp(m, ns, frame) for m in range(1, 257)}
    assert abs(times[n] - 27.0) == min(abs(t - 27.0) for t in times.values())
    # A time that is not monotonic is made so; out of range, the end segments and 1..4096.
    assert equal_time_vpls({**duel, "dlpv": {"frame_ms": 1.0, "gpu_ms": 1.0}})["frame"] == 1
    assert equal_time_vpls({**duel, "dlpv": {"frame_ms": 1e6, "gpu_ms": 1e6}})["frame"] == 4096
    bumpy = {**duel, 4: {"frame_ms": 20.0, "gpu_ms": 20.0}}  # 4 VPLs slower than 16: a disturbed measurement
    assert equal_time_vpls(bumpy)["frame"] == equal_time_vpls(
        {**bumpy, 16: {"frame_ms": 20.0, "gpu_ms": 20.0}})["frame"]


# -- one scene's evaluation -------------------------------------------------------------

def test_evaluate_scene_scores_every_setting_of_the_plan(evaluated):
    ev, res = evaluated
    labels = [r["label"] for r in res["rows"]]
    eq = res["dir_equal_time_vpls"]
    assert labels[:9] == ["dr", "dir 16 VPLs", "dlpv 8^3 4 steps", "dlpv_sm 8^3 4 steps", "dlpv paper 8^3 4 steps",
                          "dlpv_sm paper 8^3 4 steps", "dvct", "dvct 9 cones", "dlpv +blocked 8^3 4 steps"]
    assert labels[9] == "dlpv_sm +blocked 8^3 4 steps"
    assert labels[10] == f"dir {eq['frame']} VPLs (= dlpv frame time)" and 1 <= eq["gpu"] <= 4096
    assert set(res["timing_duel"]) == {"dlpv", "1", "16"}
    for r in res["rows"]:
        assert 0 < r["ms"] <= r["median_ms"] and math.isfinite(r["relative_delta_error"])
        assert set(r["stages_ms"]) == set(STAGES) and ("cpu_ms" in r) == (r["method"] == "dir")
    # dr's own indirect part is none: its indirect error is exactly 1.
    assert res["rows"][0]["indirect_error"] == pytest.approx(1.0)
    assert set(res["flicker"]) == {"dr", "dir 16", f"dir {eq['frame']} (= dlpv frame time)",
                                   f"dir {eq['gpu']} (= dlpv GPU time)", "dlpv 8^3 4", "dlpv paper 8^3 4",
                                   "dlpv_sm 8^3 4", "dvct"}
    assert "indirect_flicker" not in res["flicker"]["dr"] and res["flicker"]["dlpv 8^3 4"]["indirect_flicker"] > 0
    parts = res["reference_parts"]
    total = sum(parts[k]["sum"] for k in ("direct (max_depth 2)", "blocked and removed bounce", "O's own bounce"))
    assert total == pytest.approx(parts["total"]["sum"], rel=1e-4)
    for v in res["budget"].values():
        assert v["direct"] + v["removed bounce"] + v["O's own bounce"] == pytest.approx(v["total"], rel=1e-4)
    assert set(res["_parts"]) == {"reference", "dir 16", "dlpv_sm", "dlpv_sm paper", "dvct"}
    record = report.results_record([res], "gl", "abc1234", True)
    assert not any(k.startswith("_") for k in record["scenes"][0])
    json.dumps(record, default=float)


# -- report and figures -------------------------------------------------------------------

def _scores(err, shadow=0.5):
    return {"relative_delta_error": err, "shadow_agreement": shadow, "bleeding_agreement": None,
            "psnr_all_db": 31.25, "psnr_object_db": 28.5, "indirect_error": 0.75}


def fake_result(seed=0, size=(40, 30)) -> dict:
    """A results dict as evaluate_scene returns it, with made-up numbers and images."""
    rng = np.random.default_rng(seed)
    w, h = size
    mask = np.zeros((h, w), bool)
    mask[10:20, 15:25] = True

    def delta():
        return (rng.standard_normal((h, w, 3)) * 0.1).astype(np.float32)

    rows = [{"label": "dr", "method": "dr", "setting": "", "ms": 12.0, "median_ms": 13.0, **_scores(0.9)},
            *({"label": f"dir {n} VPLs", "method": "dir", "setting": f"{n} VPLs", "ms": 10.0 + n / 8, "cpu_ms": 3.0,
               "vpls": n, "median_ms": 20.0 + n / 8, **_scores(0.8 - n / 2000)} for n in (64, 256, 1024)),
            {"label": "dir 300 VPLs (= dlpv frame time)", "method": "dir", "setting": "300 VPLs", "ms": 48.0,
             "median_ms": 50.0, "vpls": 300, "equal_time": "frame", **_scores(0.6)},
            *({"label": f"dlpv {lpv}^3 {steps} steps", "method": "dlpv", "setting": f"{lpv}^3/{steps}",
               "ms": lpv * steps / 10, "median_ms": lpv * steps / 9, "lpv": lpv, "steps": steps, "occlusion": True,
               **_scores(0.5 + 1 / steps)} for lpv in (16, 32) for steps in (8, 32)),
            {"label": "dlpv_sm paper 32^3 32 steps", "method": "dlpv_sm", "setting": "32^3/32", "ms": 111.0,
             "median_ms": 120.0, "lpv": 32, "steps": 32, "occlusion": False, **_scores(0.456)},
            {"label": "dlpv +blocked 32^3 8 steps", "method": "dlpv", "setting": "32^3/8", "ms": 70.0,
             "median_ms": 71.0, "lpv": 32, "steps": 8, "occlusion": True, "blocked": True, **_scores(0.55)}]
    keep = {k: delta() for k in ("dr", "dir equal frame time", "dir equal gpu time", "dlpv", "dlpv paper", "dlpv_sm")}
    return {"scene": f"scene{seed}", "size": [w, h], "rows": rows,
            "reference_parts": {"direct (max_depth 2)": {"sum": -123.4, "abs_sum": 130.0},
                                "blocked and removed bounce": {"sum": -5.5, "abs_sum": 6.5},
                                "O's own bounce": {"sum": 7.25, "abs_sum": 8.0}, "total": {"sum": -121.65,
                                                                                           "abs_sum": 140.0}},
            "perfect_dr": _scores(0.321, 0.987),
            "dir_equal_time_vpls": {"frame": 300, "gpu": 700},
            "flicker": {"dr": {"flicker": 0.0123, "flicker_vs_reference": 0.0045, "total_ms": 12.0},
                        "dlpv 32^3 32": {"flicker": 0.0567, "flicker_vs_reference": 0.0089, "indirect_flicker": 0.25,
                                         "total_ms": 345.0}},
            "budget": {"dir 1024": {"direct": -120.0, "removed bounce": -2.5, "O's own bounce": 9.75, "total": -112.75}},
            "_images": {"reference": delta(), "perfect dr": delta(), **keep, "mask": mask},
            "_parts": {k: (delta(), delta()) for k in ("reference", "dir 1024", "dlpv_sm", "dlpv_sm paper")}}


def test_the_tables_hold_the_numbers_passed_in():
    text = report.table([fake_result(0), fake_result(1)], 10.0, 11)
    assert "### scene0 (40x30)" in text and "### scene1 (40x30)" in text
    lines = text.splitlines()
    perfect = next(line for line in lines if line.startswith("| perfect shadows-only"))
    assert "| 0.321 |" in perfect and "| 0.987 |" in perfect and "31.25" in perfect and "28.50" in perfect
    dir_row = next(line for line in lines if line.startswith("| dir | dir 256 VPLs |"))
    assert dir_row == "| dir | dir 256 VPLs | 42 (3 CPU) | 0.672 | 0.750 | 0.500 | - | 31.25 | 28.50 |"
    assert "| dlpv | dlpv 16^3 8 steps | 13 | 0.625 |" in text
    assert "| dlpv_sm | dlpv_sm paper 32^3 32 steps | 111 | 0.456 |" in text
    assert "| dlpv +blocked | dlpv +blocked 32^3 8 steps | 70 | 0.550 |" in text
    assert "| flicker (10 deg orbit, 11 frames) |" in text
    assert "| dr | 0.0045 | 0.0123 | - | 12 |" in text and "| dlpv 32^3 32 | 0.0089 | 0.0567 | 0.2500 | 345 |" in text
    assert "| direct (max_depth 2) | -123.4 | 130.0 |" in text and "| O's own bounce | 7.2 | 8.0 |" in text
    assert "| reference | -123.4 | -5.5 | 7.2 | -121.7 |" in text
    assert "| dir 1024 | -120.0 | -2.5 | 9.8 | -112.8 |" in text
    assert "5 frames" in report.table([fake_result(0)], 2.5, 5) and "2.5 deg" in report.table([fake_result(0)], 2.5, 5)


def test_results_json_round_trips_without_the_images(tmp_path):
    record = report.results_record([fake_result(0)], "llvmpipe", "abc1234", False)
    assert set(record) == {"gl_renderer", "commit", "quick", "scenes"} and "_images" not in record["scenes"][0]
    record["scenes"][0]["rows"][0]["ms"] = np.float32(12.5)  # numpy numbers are written as floats
    report.write_results(tmp_path / "results.json", record)
    back = report.read_results(tmp_path / "results.json")
    assert back["scenes"][0]["rows"][0]["ms"] == 12.5 and back["commit"] == "abc1234"
    assert back["scenes"][0]["flicker"]["dlpv 32^3 32"]["flicker"] == 0.0567


def test_the_figures_are_drawn(tmp_path):
    results = [fake_result(0), fake_result(1)]
    plot = _is_drawn_png_path(figures.error_vs_ms, results, tmp_path / "error.png")
    assert plot.shape[1] > plot.shape[0]  # two panels side by side
    # The curves' colours are on the canvas (dir's blue, dlpv's orange; BGR).
    for rgb in ("#145ac8", "#e67814"):
        bgr = np.array([int(rgb[i:i + 2], 16) for i in (5, 3, 1)])
        assert (np.abs(plot.astype(int) - bgr).sum(axis=2) < 40).sum() > 20, rgb
    deltas = _is_drawn_png_path(figures.delta_figure, results, tmp_path / "deltas.png")
    parts = _is_drawn_png_path(figures.parts_figure, results, tmp_path / "parts.png")
    # Tiles in a grid: wider than tall; the deltas' red and green are shown.
    for img in (deltas, parts):
        assert img.shape[1] > img.shape[0]
        assert ((img[..., 2] > 150) & (img[..., 1] < 60)).sum() > 50  # red: darker
        assert ((img[..., 1] > 150) & (img[..., 2] < 60)).sum() > 50  # green: brighter


def _is_drawn_png_path(draw, results, path):
    draw(results, path)
    return _is_drawn_png(path)


def test_delta_tiles_are_red_where_darker_green_where_brighter_o_grey():
    delta = np.zeros((2, 3, 3), np.float32)
    delta[0, 0] = -0.25
    delta[0, 1] = 1.0
    mask = np.zeros((2, 3), bool)
    mask[1, 2] = True
    tile = figures.delta_tile(delta, mask, scale=1.0)
    np.testing.assert_allclose(tile[0, 0], [0.5, 0, 0])
    np.testing.assert_allclose(tile[0, 1], [0, 1, 0])
    np.testing.assert_allclose(tile[1, 2], [figures.GREY] * 3)
    np.testing.assert_allclose(tile[1, 0], [0, 0, 0])


def test_the_real_results_are_drawn(evaluated, tmp_path):
    _, res = evaluated
    for draw, name in ((figures.error_vs_ms, "e.png"), (figures.delta_figure, "d.png"),
                       (figures.parts_figure, "p.png")):
        _is_drawn_png_path(draw, [res], tmp_path / name)


def test_without_matplotlib_the_figures_name_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # makes `import matplotlib` fail
    with pytest.raises(InputError, match=r"deltafield\[plots\]"):
        figures.error_vs_ms([fake_result(0)], tmp_path / "e.png")
    assert not (tmp_path / "e.png").exists()


def test_the_evaluation_results_are_what_the_table_shows(evaluated):
    _, res = evaluated
    text = report.table([res], TINY_PLAN.flicker_degrees, TINY_PLAN.flicker_frames)
    dr = res["rows"][0]
    assert f"| dr | dr | {dr['ms']:.0f} | {dr['relative_delta_error']:.3f} |" in text
    assert "| flicker (10 deg orbit, 2 frames) |" in text
