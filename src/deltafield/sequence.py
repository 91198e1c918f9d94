"""Light-orbit sequences: frames of a scene while its lights turn about the
vertical (world +y) axis through the centre of O's bounding box (the world
origin without O), and their flicker, against a path-traced orbit if asked.

Frame i is turned by DEGREES * i / (N - 1), so the first frame is the scene as
given. Every frame is rendered from scratch (same VPL seed, no temporal
state), so the same frame twice gives the same image. Where the photo is a
render of the real scene it is re-rendered for each light position
(``Renderer.set_lights``); a photo file stays as it is. The flicker figure is
``deltafield.evaluation.metrics.flicker``: mean |delta_{t+1} - delta_t| on real
pixels over the mean |delta|; with a reference, the change beyond the
reference's own (the path tracer runs with seed 0 in every frame so that its
noise largely cancels between frames).
"""

from __future__ import annotations

import statistics
from dataclasses import replace

import numpy as np

from .errors import InputError
from .evaluation.metrics import flicker
from .methods import get_method, open_renderer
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


def reference_sequence(scene, degrees: float, frames: int, spp: int, max_depth: int = 3) -> tuple[list, np.ndarray]:
    """The orbit path traced: the reference delta (rho - mu off O) of every
    frame and O's mask (the union over frames)."""
    from .reference import differential_composite, render_reference

    base_lights = list(scene.lights)
    pivot = orbit_pivot(scene)
    deltas, mask = [], None
    for i in range(frames):
        angle = degrees * i / (frames - 1)
        framed = replace(scene, lights=orbit_lights(base_lights, angle, pivot) if i > 0 else base_lights)
        result = render_reference(framed, spp=spp, max_depth=max_depth, seed=0)
        deltas.append(differential_composite(result.mu, result.mu, result.rho, result.object_mask)[1])
        mask = result.object_mask if mask is None else mask | result.object_mask
    return deltas, mask


def render_sequence(scene, degrees: float, frames: int, ctx=None, reference_spp: int | None = None,
                    reference_max_depth: int = 3) -> dict:
    """Render the orbit; returns composites, deltas (linear), the mask, per-frame
    timings and the flicker record (against a path-traced reference of the
    same orbit when ``reference_spp`` is given)."""
    if frames < 2:
        raise InputError(f"--frames: at least 2 frames are needed for a flicker figure, got {frames}")
    if not np.isfinite(degrees):
        raise InputError(f"--orbit-light: must be a finite angle, got {degrees}")
    if reference_spp is not None and reference_spp <= 0:
        raise InputError(f"--reference-spp: must be positive, got {reference_spp}")
    reference = reference_sequence(scene, degrees, frames, reference_spp, reference_max_depth) \
        if reference_spp is not None else None
    base_lights = list(scene.lights)
    pivot = orbit_pivot(scene)
    composites, deltas, timings = [], [], []
    mask = None
    with open_renderer(scene, ctx) as renderer:  # a caller's context stays the caller's
        for i in range(frames):
            angle = degrees * i / (frames - 1)
            if i > 0:
                renderer.set_lights(orbit_lights(base_lights, angle, pivot))
            timings.append(renderer.render_frame())
            images = renderer.images()
            composites.append(images.composite)
            deltas.append(images.composite - images.background)
            mask = images.mask if mask is None else mask
    record = flicker(deltas, ~mask)
    if reference is not None:
        ref_deltas, ref_mask = reference
        plain = record
        record = flicker(deltas, ~(mask | ref_mask), ref_deltas)
        record.update({"flicker_no_reference": plain["flicker"], "reference_spp": reference_spp,
                       "reference_max_depth": reference_max_depth})
    stages = list(timings[0])
    record.update({
        "frames": frames, "orbit_deg": degrees, "pivot_world": [float(c) for c in pivot],
        "method": scene.settings.method,
        "vpls": scene.settings.dir_vpls if "dir_vpls" in get_method(scene.settings.method).settings else None,
        "stages_ms": {s: round(statistics.median(t[s] for t in timings), 4) for s in stages},
        "total_ms": round(statistics.median(sum(t.values()) for t in timings), 4),
    })
    return {"composites": composites, "deltas": deltas, "mask": mask, "timings": timings, "record": record}
