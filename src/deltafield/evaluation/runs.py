"""Running the methods for the evaluation: a method at one setting, timed
(:func:`run_config`); ``dir`` at the VPL count whose frame time equals
``dlpv``'s (:func:`dir_at_equal_time`); light-orbit flicker (:func:`sequence_flicker`).
"""

from __future__ import annotations

from contextlib import ExitStack
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .. import api
from ..gpu.context import create_context
from ..methods import get_method, open_renderer
from ..sequence import render_sequence
from .metrics import flicker
from .timing import time_frames, time_in_turns

# The evaluation's settings where a run does not name them (RSMs 512^2, a
# 32^3 volume, 32 propagation steps, O's occlusion of the delta on).
RSM_RESOLUTION, LPV_RESOLUTION, PROPAGATION_STEPS = 512, 32, 32
VOLUME_DEFAULTS = {"propagation_steps": PROPAGATION_STEPS, "object_occlusion": True, "blocked_bounce": False}
DUEL_VPLS = (1, 4, 16, 32, 64, 128, 256, 512)
MAX_VPLS = 4096


def configured(scene, method: str, *, lpv: int = LPV_RESOLUTION, rsm: int = RSM_RESOLUTION, steps: int | None = None,
               occlusion: bool | None = None, blocked: bool | None = None, vpls: int | None = None, **settings):
    """``scene`` set to ``method`` at one evaluation setting, validated by the
    scene schema (:func:`deltafield.api.apply_overrides`). The volume methods
    get VOLUME_DEFAULTS for what is not given; giving a setting the method
    does not read (``steps`` for dr, ``vpls`` for dlpv, ...) is an InputError.
    ``vpls`` None leaves dir at the scene's ``dir_vpls``; ``settings``: any
    other setting by its name (``dvct_cones=9``)."""
    overrides = {"method": method, "lpv_resolution": lpv, "rsm_resolution": rsm, "propagation_steps": steps,
                 "object_occlusion": occlusion, "blocked_bounce": blocked, "dir_vpls": vpls, **settings}
    own = get_method(method).setting_names
    for name, default in VOLUME_DEFAULTS.items():
        if name in own and overrides[name] is None:
            overrides[name] = default
    return api.apply_overrides(scene, overrides)


@dataclass
class Run:
    """One timed setting: frame milliseconds and the last frame's images."""

    ms: float  # the best frame's total
    median_ms: float
    stages_ms: dict[str, float]  # the best frame's stages
    cpu_ms: float | None  # the best frame's CPU part (dir: RSM read-back + VPL sampling); None without one
    composite: np.ndarray
    delta: np.ndarray  # composite - background
    mask: np.ndarray


def run_config(scene, frames: int = 7, warmup: int = 2, ctx=None) -> Run:
    """Render ``scene``'s method: ``frames`` timed frames after ``warmup``
    (:func:`deltafield.evaluation.timing.time_frames`), then the images."""
    with open_renderer(scene, ctx) as renderer:
        timing = time_frames(renderer, frames, warmup)
        images = renderer.images()
    detail = timing.best_detail
    cpu = detail["readback_ms"] + detail["sampling_ms"] if detail else None
    return Run(timing.best_ms, timing.median_ms, timing.best_stages_ms, cpu, images.composite,
               images.composite - images.background, images.mask)


# -- dir at dlpv's frame time ----------------------------------------------------------

def timing_duel(scene, vpls_list=DUEL_VPLS, rounds: int = 9, *, lpv: int = LPV_RESOLUTION,
                steps: int = PROPAGATION_STEPS, rsm: int = RSM_RESOLUTION) -> dict:
    """Frame ms of dlpv (``lpv``^3, ``steps`` steps) and of dir at each of
    ``vpls_list``, timed in turns on one context (one warm-up round, then
    ``rounds`` rounds: the load of a shared machine falls on all alike).
    {"dlpv" or VPL count: {"frame_ms", "gpu_ms" (less dir's CPU part)}}, medians over rounds."""
    ctx = create_context()
    try:
        with ExitStack() as stack:
            renderers = {"dlpv": stack.enter_context(
                open_renderer(configured(scene, "dlpv", lpv=lpv, steps=steps, rsm=rsm), ctx))}
            for n in vpls_list:
                renderers[n] = stack.enter_context(
                    open_renderer(configured(scene, "dir", lpv=lpv, rsm=rsm, vpls=n), ctx))
            timings = time_in_turns(renderers, frames=rounds, warmup=1)
    finally:
        ctx.release()
    return {k: {"frame_ms": t.median_ms, "gpu_ms": t.median_gpu_ms} for k, t in timings.items()}


def equal_time_vpls(duel: dict, target: str = "dlpv", max_vpls: int = MAX_VPLS) -> dict[str, int]:
    """The VPL counts at which dir's frame time, and its GPU time alone, equal
    ``target``'s frame time: ``duel`` as :func:`timing_duel` gives it, time
    made non-decreasing in N and interpolated piecewise linearly (extrapolated
    from the end segments), rounded and clipped to 1..max_vpls."""
    target_ms = duel[target]["frame_ms"]
    ns = np.array(sorted(k for k in duel if k != target), float)
    if len(ns) < 2:
        raise ValueError(f"the equal-time search needs at least 2 VPL counts, got {len(ns)}")
    equal = {}
    for kind in ("frame", "gpu"):
        ms = np.maximum.accumulate([duel[int(n)][f"{kind}_ms"] for n in ns])  # time grows with N
        k = int(np.clip(np.searchsorted(ms, target_ms) - 1, 0, len(ns) - 2))
        slope = (ms[k + 1] - ms[k]) / (ns[k + 1] - ns[k])
        n = ns[k] + (target_ms - ms[k]) / slope if slope > 0 else ns[k]
        equal[kind] = int(np.clip(round(n), 1, max_vpls))
    return equal


def dir_at_equal_time(scene, vpls_list=DUEL_VPLS, rounds: int = 9, measure: Callable = timing_duel,
                      **setting) -> tuple[dict, dict[str, int]]:
    """(the duel's timings, {"frame": N, "gpu": N}): the VPL counts of dir at
    dlpv's frame time (:func:`equal_time_vpls`) as ``measure(scene,
    vpls_list, rounds, **setting)`` times them (by default :func:`timing_duel`)."""
    duel = measure(scene, vpls_list, rounds, **setting)
    return duel, equal_time_vpls(duel)


# -- flicker -----------------------------------------------------------------------------

def sequence_flicker(scene, degrees: float, frames: int, dr_deltas: list | None = None,
                     reference: tuple | None = None, ctx=None) -> dict:
    """The flicker of ``scene``'s method over a light orbit
    (:func:`deltafield.sequence.render_sequence`): ``flicker`` and the frames'
    median ``total_ms``; against ``reference`` (the path-traced orbit: deltas,
    mask) the change beyond the reference's own (``flicker_vs_reference``);
    with ``dr_deltas`` (the same orbit with dr) also the flicker of the
    indirect part alone (delta - dr's delta), which leaves out the shadow's
    own, legitimate motion (``indirect_flicker``; None where that part is 0)."""
    seq = render_sequence(scene, degrees, frames, ctx)
    record = seq["record"]
    out = {"flicker": record["flicker"], "total_ms": record["total_ms"], "mean_abs_delta": record["mean_abs_delta"],
           "deltas": seq["deltas"]}
    if reference is not None:
        ref_deltas, ref_mask = reference
        out["flicker_vs_reference"] = flicker(seq["deltas"], ~(seq["mask"] | ref_mask), ref_deltas)["flicker"]
    if dr_deltas is not None:
        indirect = [d - e for d, e in zip(seq["deltas"], dr_deltas)]
        out["indirect_flicker"] = flicker(indirect, ~seq["mask"])["flicker"] if np.any(indirect[0]) else None
    return out
