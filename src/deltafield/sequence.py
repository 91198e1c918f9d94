"""Light-orbit sequences: frames of a scene while its lights turn about the
vertical (world +y) axis through the centre of O's bounding box (the world
origin without O), and their flicker, against a path-traced orbit if asked.

Frame i is turned by DEGREES * i / (N - 1), the first frame being the scene as given (an
environment light turns about +y by the same angle); every frame is rendered from scratch,
so the same frame twice gives the same image. The flicker figure is
``deltafield.evaluation.metrics.flicker``. Frames stream: :func:`orbit_frames` yields one
at a time (with its path-traced reference delta when asked), :class:`FlickerStats` keeps
only what the figure needs of the frames seen so far (the same float64 operations, in the
same order, as ``flicker()`` on the full list), and :func:`render_sequence` runs the loop,
handing each frame to a caller's ``on_frame`` and keeping frames in memory only when asked
(``keep_frames``). The orbit, the photo per frame and the reference's seed:
docs/evaluation.md, "Flicker"; what the ``sequence`` command leaves: its docstring.
"""

from __future__ import annotations

import math
import statistics
from array import array
from contextlib import closing
from dataclasses import dataclass, replace
from typing import Callable, Iterable, Iterator

import numpy as np

from .errors import InputError
from .methods import STAGES, open_renderer
from .scene.model import DirectionalLight


def orbit_pivot(scene) -> np.ndarray:
    if scene.synthetic:
        los, his = zip(*(m.bounds_world() for m in scene.synthetic))
        centre = 0.5 * (np.min(los, axis=0) + np.max(his, axis=0))
        return np.array([centre[0], 0.0, centre[2]])
    return np.zeros(3)


def orbit_lights(lights, degrees: float, pivot) -> list:
    """The lights turned by ``degrees`` about the vertical axis through ``pivot``."""
    a = np.radians(degrees)
    r = np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])
    pivot = np.asarray(pivot, dtype=np.float64)
    out = []
    for light in lights:
        d = r @ np.asarray(light.direction_world, dtype=np.float64)
        if isinstance(light, DirectionalLight):
            out.append(replace(light, direction_world=d))
        else:
            p = pivot + r @ (np.asarray(light.position_world, dtype=np.float64) - pivot)
            out.append(replace(light, position_world=p, direction_world=d))
    return out


def frame_name(index: int, frames: int) -> str:
    """``frame_NNN.png``: three digits up to 1000 frames, else as many as the
    last index needs, the same width for every frame of a run (so names sort)."""
    digits = max(3, len(str(frames - 1)))
    return f"frame_{index:0{digits}d}.png"


# frame_0000.png .. frame_9999.png: the names sort, and a run stays within days.
MAX_SEQUENCE_FRAMES = 10_000


def check_sequence_args(degrees: float, frames: int, reference_spp: int | None) -> None:
    if frames < 2:
        raise InputError(f"--frames: at least 2 frames are needed for a flicker figure, got {frames}")
    if frames > MAX_SEQUENCE_FRAMES:
        raise InputError(f"--frames: at most {MAX_SEQUENCE_FRAMES} frames, got {frames}")
    if not np.isfinite(degrees):
        raise InputError(f"--orbit-light: must be a finite angle, got {degrees}")
    if reference_spp is not None and reference_spp <= 0:
        raise InputError(f"--reference-spp: must be positive, got {reference_spp}")


def _orbit_scenes(scene, degrees: float, frames: int, start: int = 0, stop: int | None = None):
    """(index, (lights, environment) of the frame, or None for the scene's own)
    of frames ``start``..``stop - 1`` (every frame by default): the point lights
    orbit the pivot, an environment light turns about +y by the same angle."""
    base_lights = list(scene.lights)
    pivot = orbit_pivot(scene)
    for i in range(start, frames if stop is None else stop):
        if i == 0:
            yield i, None
            continue
        angle = degrees * i / (frames - 1)
        environment = None if scene.environment is None else scene.environment.rotated(angle)
        yield i, (orbit_lights(base_lights, angle, pivot), environment)


def reference_frames(scene, degrees: float, frames: int, spp: int, max_depth: int = 3, start: int = 0,
                     stop: int | None = None) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """The orbit path traced, one frame at a time: (reference delta (rho - mu
    off O), O's mask) of each frame (of frames ``start``..``stop - 1``)."""
    from .reference import differential_composite, render_reference

    for _, lighting in _orbit_scenes(scene, degrees, frames, start, stop):
        framed = scene if lighting is None else replace(scene, lights=lighting[0], environment=lighting[1])
        result = render_reference(framed, spp=spp, max_depth=max_depth, seed=0)
        yield differential_composite(result.mu, result.mu, result.rho, result.object_mask)[1], result.object_mask


def reference_sequence(scene, degrees: float, frames: int, spp: int, max_depth: int = 3) -> tuple[list, np.ndarray]:
    """The orbit path traced: the reference delta of every frame (a list, all
    in memory) and O's mask (the union over frames)."""
    deltas, mask = [], None
    for delta, frame_mask in reference_frames(scene, degrees, frames, spp, max_depth):
        deltas.append(delta)
        mask = frame_mask if mask is None else mask | frame_mask
    return deltas, mask


@dataclass
class SequenceFrame:
    """One frame of the orbit: linear float32 images in the photo's grid."""

    index: int
    composite: np.ndarray  # (H, W, 3)
    delta: np.ndarray  # composite - background (H, W, 3)
    mask: np.ndarray  # (H, W) bool, O's pixels (the same in every frame: O and the camera do not move)
    timings_ms: dict[str, float]  # render_frame's milliseconds per stage
    reference_delta: np.ndarray | None = None  # the path-traced delta of the same frame
    reference_mask: np.ndarray | None = None
    png: bytes | None = None  # the composite encoded already (a cluster worker's), else None


def orbit_frames(scene, degrees: float, frames: int, ctx=None, reference_spp: int | None = None,
                 reference_max_depth: int = 3, start: int = 0, stop: int | None = None) -> Iterator[SequenceFrame]:
    """The orbit's frames, one at a time (nothing is kept between them here).
    With ``reference_spp`` each frame carries its path-traced delta, rendered
    just before it. ``start``/``stop``: frames ``start``..``stop - 1`` of the
    N-frame orbit only (a cluster task's chunk), each the same image as in the
    whole run, since no frame depends on the one before."""
    check_sequence_args(degrees, frames, reference_spp)
    stop = frames if stop is None else stop
    if not 0 <= start < stop <= frames:
        raise ValueError(f"frame range {start}..{stop - 1} is not within 0..{frames - 1}")
    reference = reference_frames(scene, degrees, frames, reference_spp, reference_max_depth, start, stop) \
        if reference_spp is not None else None
    mask = None
    with open_renderer(scene, ctx) as renderer:  # a caller's context stays the caller's
        for i, lighting in _orbit_scenes(scene, degrees, frames, start, stop):
            ref_delta, ref_mask = next(reference) if reference is not None else (None, None)
            if lighting is not None:
                renderer.set_lights(*lighting)
            timings = renderer.render_frame()
            if mask is None:  # O's pixels depend on the geometry and camera only: read once
                images = renderer.images()
                composite, mask = images.composite, images.mask
            else:  # the composite alone: the other panels of images() are not needed
                composite = renderer.read("composite")
            if not np.all(np.isfinite(composite)):
                raise InputError(f"frame {i}: the composite holds NaN or Inf: a light, exposure or size beyond "
                                 "what float32 carries through the pipeline")
            background = np.asarray(renderer.scene.background_rgb, dtype=np.float32)
            yield SequenceFrame(i, composite, composite - background, mask, timings, ref_delta, ref_mask)


class FlickerStats:
    """The flicker figure of a stream of deltas (``add`` one frame at a time),
    equal to ``metrics.flicker(deltas, real, reference)`` on the full lists:
    the same float64 steps on the same pixels, the same means in the same
    order. Kept: the previous frame's real pixels (and its reference's), and
    per frame its mean |delta| and its step's mean change."""

    def __init__(self, real: np.ndarray, against_reference: bool = False):
        self.real = np.asarray(real, dtype=bool)
        self.against_reference = against_reference
        self._previous = self._previous_ref = None
        self._changes = array("d")
        self._sizes = array("d")  # mean |delta| of each frame (the reference's, against one)
        self._ref_changes = array("d")

    @property
    def frames(self) -> int:
        return len(self._sizes)

    def add(self, delta: np.ndarray, reference_delta: np.ndarray | None = None) -> None:
        if (reference_delta is not None) != self.against_reference:
            raise ValueError("a reference delta is needed for every frame against a reference, and only then")
        ref_shape = None if reference_delta is None else reference_delta.shape
        if delta.shape[:2] != self.real.shape or (ref_shape is not None and ref_shape != delta.shape):
            raise InputError(f"flicker: frame {self.frames} is {delta.shape}, its reference {ref_shape}, "
                             f"the mask {self.real.shape}")
        frame = delta[self.real].astype(np.float64)
        ref = reference_delta[self.real].astype(np.float64) if reference_delta is not None else None
        if self._previous is not None:
            step = frame - self._previous
            if ref is not None:
                ref_step = ref - self._previous_ref
                self._ref_changes.append(float(np.abs(ref_step).mean()))
                step = step - ref_step
            self._changes.append(float(np.abs(step).mean()))
        self._sizes.append(float(np.abs(ref if ref is not None else frame).mean()))
        self._previous, self._previous_ref = frame, ref

    def record(self) -> dict:
        """As ``metrics.flicker`` returns it."""
        if self.frames < 2:
            raise InputError(f"flicker needs at least 2 frames, got {self.frames}")
        record: dict = {}
        if self.against_reference:
            record["reference_mean_abs_change"] = float(np.mean(self._ref_changes))
        changes = list(self._changes)
        mean_change = float(np.mean(changes))
        mean_abs = float(np.mean(self._sizes))
        value = mean_change / mean_abs if mean_abs > 0 else (0.0 if max(changes) == 0 else math.inf)
        record.update({"flicker": value, "mean_abs_change": mean_change, "mean_abs_delta": mean_abs,
                       "per_step_change": changes, "against_reference": self.against_reference})
        return record


def render_sequence(scene, degrees: float, frames: int, ctx=None, reference_spp: int | None = None,
                    reference_max_depth: int = 3, on_frame: Callable[[SequenceFrame], None] | None = None,
                    keep_frames: bool = True, source: Iterable[SequenceFrame] | None = None) -> dict:
    """Render the orbit; returns the flicker record (against a path-traced
    reference of the same orbit when ``reference_spp`` is given, with the
    median per-stage milliseconds), O's mask and, with ``keep_frames``, the
    composites and deltas (linear) of every frame. ``on_frame(frame)`` is
    called with each :class:`SequenceFrame` as soon as it is rendered; with
    ``keep_frames=False`` nothing of a frame outlives it (flat memory).
    ``source``: a generator of the frames 0..N-1, in order, rendered elsewhere
    (``deltafield.cluster``'s) instead of here; closed however the loop ends."""
    check_sequence_args(degrees, frames, reference_spp)
    composites, deltas = [], []
    stage_ms = {s: array("d") for s in STAGES}
    plain = against = mask = None
    if source is None:
        source = orbit_frames(scene, degrees, frames, ctx, reference_spp, reference_max_depth)
    with closing(iter(source)) as stream:
        for frame in stream:  # closed (the renderer released) however the loop ends
            if plain is None:
                mask = frame.mask
                plain = FlickerStats(~mask)
                if frame.reference_mask is not None:
                    ref_mask = frame.reference_mask
                    against = FlickerStats(~(mask | ref_mask), against_reference=True)
            elif against is not None and not np.array_equal(frame.reference_mask, ref_mask):
                # The path tracer's mask is where camera rays hit O: geometry only.
                raise RuntimeError(f"frame {frame.index}: the reference's mask of O changed, but O and the "
                                   "camera do not move")
            plain.add(frame.delta)
            if against is not None:
                against.add(frame.delta, frame.reference_delta)
            for s in STAGES:
                stage_ms[s].append(frame.timings_ms[s])
            if keep_frames:
                composites.append(frame.composite)
                deltas.append(frame.delta)
            if on_frame is not None:
                on_frame(frame)
    record = plain.record()
    if against is not None:
        record = against.record() | {"flicker_no_reference": record["flicker"], "reference_spp": reference_spp,
                                     "reference_max_depth": reference_max_depth}
    totals = [sum(t) for t in zip(*stage_ms.values())]
    record.update({
        "frames": frames, "orbit_deg": degrees, "pivot_world": [float(c) for c in orbit_pivot(scene)],
        "method": scene.settings.method,
        "vpls": scene.settings.flat().get("dir_vpls"),
        "stages_ms": {s: round(statistics.median(t), 4) for s, t in stage_ms.items()},
        "total_ms": round(statistics.median(totals), 4),
    })
    out = {"record": record, "mask": mask}
    if keep_frames:
        out.update(composites=composites, deltas=deltas)
    return out
