"""Frame timing: the one loop that times a renderer's frames (``deltafield
bench`` through :func:`deltafield.api.benchmark`, and the evaluation).

A frame's time is the sum of ``render_frame``'s stages (GL timer queries; for
``dir`` the RSM read-back and VPL sampling by wall clock, counted in
``inject``). The machine may be shared: the least-disturbed frame (``best``)
estimates the cost, the median is kept too.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass
from typing import Hashable, Mapping

from ..methods import STAGES

# Per-frame figures of ``Renderer.detail`` measured on the CPU (dir's).
CPU_DETAIL = ("readback_ms", "sampling_ms")


@dataclass(frozen=True)
class Timing:
    """The timed frames of one renderer."""

    frames: tuple[dict[str, float], ...]  # render_frame's milliseconds per stage, per frame
    details: tuple[dict, ...]  # the renderer's ``detail`` after each frame

    @property
    def totals_ms(self) -> list[float]:
        return [sum(f.values()) for f in self.frames]

    @property
    def best(self) -> int:
        """Index of the least-disturbed (fastest) frame, the first of equals."""
        totals = self.totals_ms
        return totals.index(min(totals))

    @property
    def best_ms(self) -> float:
        return self.totals_ms[self.best]

    @property
    def median_ms(self) -> float:
        return statistics.median(self.totals_ms)

    @property
    def best_stages_ms(self) -> dict[str, float]:
        """The stages of the best frame."""
        return self.frames[self.best]

    @property
    def median_stages_ms(self) -> dict[str, float]:
        """The median of each stage of STAGES over the frames."""
        return {stage: statistics.median(f[stage] for f in self.frames) for stage in STAGES}

    @property
    def best_detail(self) -> dict:
        return self.details[self.best]

    @property
    def cpu_ms(self) -> list[float]:
        """Per frame, the CPU part of its total (0 for methods without one)."""
        return [sum(d.get(k, 0.0) for k in CPU_DETAIL) for d in self.details]

    @property
    def median_gpu_ms(self) -> float:
        """The median over frames of the total less its CPU part."""
        return statistics.median(t - c for t, c in zip(self.totals_ms, self.cpu_ms))


def time_in_turns(renderers: Mapping[Hashable, object], frames: int, warmup: int,
                  camera_only: bool = False) -> dict[Hashable, Timing]:
    """Time ``frames`` frames of every renderer after ``warmup`` untimed ones,
    in turns (round after round, every renderer once, in the mapping's order),
    so that the load of a shared machine falls on all of them alike. Whole
    frames, as if O moved before each; ``camera_only``: frames after which only
    the camera changed, which reuse their light side (footage)."""
    if frames < 1:
        raise ValueError(f"at least one timed frame is needed, got {frames}")

    def frame(renderer):
        if not camera_only:
            renderer.forget_light_side()
        return renderer.render_frame()

    for _ in range(warmup):
        for renderer in renderers.values():
            frame(renderer)
    runs: dict[Hashable, list] = {k: [] for k in renderers}
    details: dict[Hashable, list] = {k: [] for k in renderers}
    for _ in range(frames):
        for k, renderer in renderers.items():
            runs[k].append(frame(renderer))
            details[k].append(dict(renderer.detail))
    return {k: Timing(tuple(runs[k]), tuple(details[k])) for k in renderers}


def time_frames(renderer, frames: int = 7, warmup: int = 2, camera_only: bool = False) -> Timing:
    """Time ``frames`` frames of one renderer after ``warmup`` untimed ones."""
    return time_in_turns({0: renderer}, frames, warmup, camera_only)[0]
