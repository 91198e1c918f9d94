"""One scene's evaluation (docs/evaluation.md): every method at the settings
of a :class:`Plan` against the scene's path-traced references.

* methods: dr; dir at ``dir_vpls`` VPLs and at the VPL count whose frame time equals
  dlpv's (``lpv``^3 / ``steps``; once with dir's whole frame time, once its GPU part);
  dlpv at ``lpv_resolutions`` x ``propagation_steps``, with O's occlusion of the delta (the
  default) and without (the paper's); dlpv_sm at ``lpv``^3 / ``steps``, both ways; dlpv and
  dlpv_sm with ``blocked_bounce`` at ``blocked_steps``; dvct at its defaults and at the
  sweep of ``Plan.dvct`` (cones, gather resolution, volume size and resolution, O's opacity);
* scores: :func:`deltafield.evaluation.metrics.compare`, plus the error of the indirect
  part alone (method delta - dr delta against ref depth-3 - depth-2);
* flicker (lights orbiting ``flicker_degrees`` in ``flicker_frames`` frames) and the delta
  budget (direct, the bounce O removes or blocks, O's own bounce).
The result: a dict for results.json (:mod:`.report`); its ``_`` keys hold what :mod:`.figures` draws.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .metrics import Result, compare, relative_delta_error
from .report import fmt as _f
from .references import EvalScene, reference_orbit, with_black_object
from .runs import DUEL_VPLS, Run, configured, dir_at_equal_time, run_config, sequence_flicker, timing_duel


@dataclass(frozen=True)
class Plan:
    """Which settings to run (the defaults: the full evaluation of the docs)."""

    dir_vpls: tuple[int, ...] = (64, 256, 1024, 4096)
    lpv_resolutions: tuple[int, ...] = (16, 32, 64)
    propagation_steps: tuple[int, ...] = (8, 16, 32)
    blocked_steps: tuple[int, ...] = (8, 32)
    lpv: int = 32  # the volume of dlpv_sm, of the blocked-bounce runs, of the duel and of the flicker runs
    steps: int = 32  # their propagation steps
    rsm_resolution: int = 512
    frames: int = 7  # timed frames per setting (the best and the median are kept) ...
    warmup: int = 2  # ... after these
    duel_vpls: tuple[int, ...] = DUEL_VPLS
    duel_rounds: int = 9
    shown_vpls: int = 256  # the dir run of the deltas figure and of the flicker table
    budget_vpls: int = 1024  # the dir run of the delta budget and the parts figure
    flicker_degrees: float = 10.0
    flicker_frames: int = 11
    flicker_spp: int = 1024
    # dvct at its defaults (the first) and at the other settings of the sweep.
    dvct: tuple[tuple[str, tuple], ...] = (
        ("dvct", ()), ("dvct 9 cones", (("dvct_cones", 9),)), ("dvct 16 cones", (("dvct_cones", 16),)),
        ("dvct 64 cones", (("dvct_cones", 64),)),
        ("dvct full-res gather", (("dvct_gather_scale", 1),)), ("dvct volume x8", (("volume_scale", 8.0),)),
        ("dvct 64^3", (("lpv", 64),)), ("dvct extinction", (("dvct_object_opacity", "extinction"),)),
        ("dvct no sources", (("dvct_environment_sources", 0),)), ("dvct one bounce", (("dvct_real_bounces", 1),)))

    def __post_init__(self):
        if self.lpv not in self.lpv_resolutions or self.steps not in self.propagation_steps:
            raise ValueError(f"the plan's dlpv grid must hold {self.lpv}^3 / {self.steps} steps")
        if self.shown_vpls not in self.dir_vpls:
            raise ValueError(f"the plan's dir_vpls must hold shown_vpls = {self.shown_vpls}")


def scores(ref: Result, run: Run, direct: Result, dr_delta: np.ndarray) -> dict:
    """``compare``'s scores of ``run`` against ``ref`` and ``indirect_error``:
    the error of the run's indirect part (its delta - dr's) against the
    reference's (depth 3 - depth 2)."""
    s = compare(ref, Result(run.composite, run.delta, run.mask))
    s["indirect_error"] = relative_delta_error(ref.delta - direct.delta, run.delta - dr_delta, ~ref.mask)
    return s


def _sums(delta: np.ndarray, real: np.ndarray) -> dict:
    return {"sum": float(delta[real].mean(axis=1).sum()), "abs_sum": float(np.abs(delta[real].mean(axis=1)).sum())}


@dataclass(frozen=True)
class SweepRun:
    """One run of the sweep: a row of the results. ``config``: its settings
    (:func:`.runs.configured`'s keywords beside the plan's), ``extra``: the
    row's fields beside the scores, ``keep``: the name its delta is kept under
    for the figures (None: not kept)."""

    label: str
    method: str
    setting: str
    config: tuple = ()
    extra: tuple = ()
    keep: str | None = None


def sweep_runs(p: Plan) -> list[SweepRun]:
    """The runs of the sweep that depend on nothing but the scene (every row
    before the equal-time duel), in the order of the rows: dr first (the
    others' indirect error needs its delta). Each is one task of a ``--ray``
    evaluation."""
    out = [SweepRun("dr", "dr", "", keep="dr")]
    for n in p.dir_vpls:
        out.append(SweepRun(f"dir {n} VPLs", "dir", f"{n} VPLs", (("vpls", n),), (("vpls", n),),
                            f"dir {n}" if n == p.shown_vpls else None))
    for occlusion, tag in ((True, "dlpv"), (False, "dlpv paper")):
        for lpv in p.lpv_resolutions:
            for steps in p.propagation_steps:
                config = (("lpv", lpv), ("steps", steps), ("occlusion", occlusion))
                out.append(SweepRun(f"{tag} {lpv}^3 {steps} steps", "dlpv", f"{lpv}^3/{steps}", config, config,
                                    tag if lpv == p.lpv and steps == p.steps else None))
        sm_tag = "dlpv_sm" if occlusion else "dlpv_sm paper"
        out.append(SweepRun(f"{sm_tag} {p.lpv}^3 {p.steps} steps", "dlpv_sm", f"{p.lpv}^3/{p.steps}",
                            (("steps", p.steps), ("occlusion", occlusion)),
                            (("lpv", p.lpv), ("steps", p.steps), ("occlusion", occlusion)), f"{tag}_sm"))
    # Delta cone tracing, at its defaults and the sweep.
    for label, setting in p.dvct:
        out.append(SweepRun(label, "dvct", ", ".join(f"{k} {v}" for k, v in setting), tuple(setting), tuple(setting),
                            "dvct" if label == "dvct" else None))
    # The bounce O blocks between real surfaces (blocked_bounce).
    for method in ("dlpv", "dlpv_sm"):
        for steps in p.blocked_steps:
            out.append(SweepRun(f"{method} +blocked {p.lpv}^3 {steps} steps", method, f"{p.lpv}^3/{steps}",
                                (("steps", steps), ("blocked", True)),
                                (("lpv", p.lpv), ("steps", steps), ("occlusion", True), ("blocked", True))))
    return out


def sweep_task(scene, p: Plan, spec: SweepRun, ctx=None) -> Run:
    """One :class:`SweepRun` of ``scene``, as :func:`evaluate_scene` runs it
    (on ``ctx``; a ``--ray`` task passes its worker's)."""
    return run_config(configured(scene, spec.method, rsm=p.rsm_resolution, **{"lpv": p.lpv, **dict(spec.config)}),
                      frames=p.frames, warmup=p.warmup, ctx=ctx)


def evaluate_scene(ev: EvalScene, plan: Plan = Plan(), log: Callable[[str], None] = print,
                   measure: Callable = timing_duel, runs: dict[str, Run] | None = None) -> dict:
    """Every method at ``plan``'s settings on ``ev`` (module doc); ``measure``
    times the equal-time duel (:func:`.runs.timing_duel`). ``runs``: the
    :func:`sweep_runs` done already, by label (a cluster's); None: run here."""
    scene, ref, direct, black = ev.scene, ev.ref, ev.direct, ev.black
    real = ev.real
    name = ev.name
    p = plan

    def cfg(sc, method, **kw):
        return configured(sc, method, rsm=p.rsm_resolution, **{"lpv": p.lpv, **kw})

    def run(sc, frames=p.frames, warmup=p.warmup):
        return run_config(sc, frames=frames, warmup=warmup)

    res = {"scene": name, "size": [scene.camera.width, scene.camera.height], "rows": []}
    # The reference's delta, split (sums over real pixels, mean of RGB).
    parts = {"direct (max_depth 2)": direct.delta, "blocked and removed bounce": black.delta - direct.delta,
             "O's own bounce": ref.delta - black.delta}
    res["reference_parts"] = {k: _sums(v, real) for k, v in parts.items()}
    res["reference_parts"]["total"] = _sums(ref.delta, real)
    # A perfect shadows-only renderer: the path-traced direct-light delta.
    perfect = compare(ref, Result(direct.composite, direct.delta, ref.mask))
    perfect["indirect_error"] = 1.0
    res["perfect_dr"] = perfect
    log(f"{name}: perfect shadows-only error {perfect['relative_delta_error']:.3f}")
    keep = {}

    def add(label, method, setting, r: Run, dr_delta, **extra):
        s = scores(ref, r, direct, dr_delta)
        row = {"label": label, "method": method, "setting": setting, "ms": r.ms, "median_ms": r.median_ms,
               "stages_ms": r.stages_ms, **extra, **s}
        if r.cpu_ms is not None:
            row["cpu_ms"] = r.cpu_ms
        res["rows"].append(row)
        shadow = s["shadow_agreement"] if s["shadow_agreement"] is None else round(s["shadow_agreement"], 3)
        log(f"  {label:34s} {r.ms:8.1f} ms  err {s['relative_delta_error']:.3f}  ind {s['indirect_error']:.3f}"
            f"  shadow {shadow}  psnr {_f(s['psnr_all_db'], 2)}/{_f(s['psnr_object_db'], 2)}")
        return row

    for spec in sweep_runs(p):
        r = runs[spec.label] if runs is not None else run(cfg(scene, spec.method, **dict(spec.config)))
        if spec.label == "dr":
            dr_delta = r.delta
        add(spec.label, spec.method, spec.setting, r, dr_delta, **dict(spec.extra))
        if spec.keep is not None:
            keep[spec.keep] = r.delta
    # dir at dlpv's frame time (timed in turns); once with dir's whole frame
    # time and once with its GPU part only (as if sampling were free).
    duel, equal = dir_at_equal_time(scene, p.duel_vpls, p.duel_rounds, measure=measure, lpv=p.lpv, steps=p.steps,
                                    rsm=p.rsm_resolution)
    res["timing_duel"] = {str(k): v for k, v in duel.items()}
    log("  timing duel (median ms): " + ", ".join(f"{k}: {v['frame_ms']:.0f}/{v['gpu_ms']:.0f}" for k, v in duel.items())
        + f" -> equal frame time {equal['frame']} VPLs, equal GPU time {equal['gpu']} VPLs")
    res["dir_equal_time_vpls"] = equal
    for kind, n_eq in equal.items():
        if kind == "gpu" and n_eq == equal["frame"]:
            continue
        r = run(cfg(scene, "dir", vpls=n_eq))
        add(f"dir {n_eq} VPLs (= dlpv {'frame' if kind == 'frame' else 'GPU'} time)", "dir", f"{n_eq} VPLs", r,
            dr_delta, vpls=n_eq, equal_time=kind)
        keep[f"dir equal {kind} time"] = r.delta
    keep.setdefault("dir equal gpu time", keep["dir equal frame time"])
    # How close dr's shadow-mapped direct delta comes to the path-traced one.
    res["dr_vs_direct_reference"] = relative_delta_error(direct.delta, dr_delta, real)
    log(f"  dr against the depth-2 delta: {res['dr_vs_direct_reference']:.3f}")
    res["flicker"] = _flicker(ev, p, cfg, equal, log)  # the orbit turns point lights and the environment
    res["budget"], parts_images = _budget(ev, p, cfg, dr_delta)
    res["_images"] = {"reference": ref.delta, "perfect dr": direct.delta, **keep, "mask": ref.mask}
    res["_parts"] = parts_images
    return res


def _flicker(ev: EvalScene, p: Plan, cfg, equal: dict, log) -> dict:
    """The flicker table's runs: dr, dir (shown and equal-time), dlpv both ways, dlpv_sm."""
    scene = ev.scene
    orbit = reference_orbit(scene, ev.cache, p.flicker_degrees, p.flicker_frames, p.flicker_spp, log=log)
    volume = f"{p.lpv}^3 {p.steps}"
    flick = {}
    dr_deltas = None
    for label, sc in (("dr", cfg(scene, "dr")), (f"dir {p.shown_vpls}", cfg(scene, "dir", vpls=p.shown_vpls)),
                      (f"dir {equal['frame']} (= dlpv frame time)", cfg(scene, "dir", vpls=equal["frame"])),
                      (f"dir {equal['gpu']} (= dlpv GPU time)", cfg(scene, "dir", vpls=equal["gpu"])),
                      (f"dlpv {volume}", cfg(scene, "dlpv", steps=p.steps)),
                      (f"dlpv paper {volume}", cfg(scene, "dlpv", steps=p.steps, occlusion=False)),
                      (f"dlpv_sm {volume}", cfg(scene, "dlpv_sm", steps=p.steps)),
                      ("dvct", cfg(scene, "dvct"))):
        flick[label] = sequence_flicker(sc, p.flicker_degrees, p.flicker_frames, dr_deltas=dr_deltas, reference=orbit)
        if dr_deltas is None:
            dr_deltas = flick[label]["deltas"]
        del flick[label]["deltas"]
        ind = flick[label].get("indirect_flicker")
        log(f"  flicker {label:28s} {flick[label]['flicker']:.4f}  against the reference "
            f"{flick[label]['flicker_vs_reference']:.4f}  indirect part {_f(ind, 4)}")
    return flick


def _budget(ev: EvalScene, p: Plan, cfg, dr_delta) -> tuple[dict, dict]:
    """The delta budget of the methods that keep direct and indirect apart:
    the same run with O black gives the bounce O removes; the difference, O's
    own. Also the images of those parts (the parts figure)."""
    ref, direct, black, real = ev.ref, ev.direct, ev.black, ev.real
    black_scene = with_black_object(ev.scene)

    def total(delta):
        return float(delta[real].mean(axis=1).sum())

    budget = {}
    parts_images = {"reference": (ref.delta - black.delta, black.delta - direct.delta)}
    dr_sum = total(dr_delta)
    for label, method, setting in ((f"dir {p.budget_vpls}", "dir", {"vpls": p.budget_vpls}),
                                   ("dlpv_sm", "dlpv_sm", {"steps": p.steps, "occlusion": True}),
                                   ("dlpv_sm paper", "dlpv_sm", {"steps": p.steps, "occlusion": False}),
                                   ("dvct", "dvct", {})):
        normal = run_config(cfg(ev.scene, method, **setting), frames=1, warmup=0)
        dark = run_config(cfg(black_scene, method, **setting), frames=1, warmup=0)
        parts_images[label] = (normal.delta - dark.delta, dark.delta - dr_delta)
        budget[label] = {"direct": dr_sum, "removed bounce": total(dark.delta) - dr_sum,
                         "O's own bounce": total(normal.delta) - total(dark.delta), "total": total(normal.delta)}
    return budget, parts_images


# -- on a Ray cluster (scripts/evaluate.py --ray) ----------------------------------------

def sweep_worker_task(scene, p: Plan, spec: SweepRun) -> Run:
    """:func:`sweep_task` on a Ray worker's own GL context."""
    from ..cluster import worker_context

    return sweep_task(scene, p, spec, worker_context())


def cluster_sweeps(ray, scenes: dict, p: Plan, progress=None) -> dict[str, dict[str, Run]]:
    """Every :func:`sweep_runs` run of every scene ({name: Scene}) as a task
    (scene x method x setting) on the cluster: {name: {label: Run}}, for
    :func:`evaluate_scene`'s ``runs``. Each scene goes to the object store once."""
    from ..cluster import Task, run_tasks

    refs = {name: ray.put(scene) for name, scene in scenes.items()}
    names, tasks = zip(*[(name, Task(f"{name}: {spec.label}", (refs[name], p, spec)))
                         for name in scenes for spec in sweep_runs(p)])
    out: dict[str, dict[str, Run]] = {name: {} for name in scenes}
    for name, (task, run) in zip(names, run_tasks(ray, sweep_worker_task, list(tasks), (), progress)):
        out[name][task.args[2].label] = run
        if progress is not None:
            progress.advance()
    return out
