"""Frames rendered: :func:`composite_frames` renders each frame with one renderer (one GL
context, the programs, the real scene's volumes and the lights' maps made once; per frame only
the camera, moved to the frame's plan, and the photo, the clip's frame, change:
``Renderer.set_camera``), or passes the frame through where O is dropped. A single-process run
and a ``--ray`` task (:func:`render_frames_task`, its frames sent back as PNGs for
:func:`decode_png`) run the same code. :class:`RenderedFrame` is one frame's result,
:class:`ObjectCentroid` O's pixels in it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Iterator

import numpy as np

from ..errors import InputError
from ..imageio import encode_png, srgb8, srgb_to_linear
from .poses import FramePlan


class ObjectCentroid:
    """O's pixels in the photo's grid (as ``Renderer.images().mask``, through the lens
    model, the renderer's own remap): their centroid (u, v) and count."""

    def __call__(self, renderer) -> tuple[list[float] | None, int]:
        import cv2

        ids = renderer.read("gbuffer.pos_id")[..., 3]
        on_o = (ids > len(renderer.real) + 0.5).astype(np.uint8)
        mask = cv2.remap(on_o, renderer.photo_remap, None, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=0)  # a two-channel float map: (x, y) per photo pixel
        count = int(mask.sum())
        if count == 0:
            return None, 0
        v, u = np.nonzero(mask)
        return [round(float(u.mean()), 4), round(float(v.mean()), 4)], count


@dataclass
class RenderedFrame:
    """One output frame: its PNG (and its pixels, where at hand), O's centroid
    and pixel count (None for a frame not rendered in this run) and, for a
    rendered frame, the renderer's stage milliseconds and the seconds it took."""

    index: int
    png: bytes
    rgb8: np.ndarray | None = None
    centroid: list[float] | None = None
    pixels: int | None = 0
    stage_ms: dict | None = None
    render_s: float = 0.0


def composite_frames(renderer, camera, items) -> Iterator[RenderedFrame]:
    """Each (index, frame, plan) of ``items`` rendered with ``renderer`` (the
    camera moved to the plan's pose, the frame as its photo) or passed through
    where O is dropped: the code of a single-process run and of a ``--ray``
    task alike (a frame depends on nothing rendered before it)."""
    object_centroid = ObjectCentroid()
    for index, frame, plan in items:
        if plan.world_to_camera is None:
            yield RenderedFrame(index, encode_png(frame), frame)  # O dropped: the clip's frame as it is
            continue
        t0 = time.perf_counter()
        renderer.set_camera(replace(camera, world_to_camera=plan.world_to_camera),
                            srgb_to_linear(frame.astype(np.float32) / 255.0))
        stage_ms = renderer.render_frame()
        composite = renderer.read("composite")
        if not np.all(np.isfinite(composite)):
            raise InputError("the composite holds NaN or Inf: a light, exposure or size beyond what "
                             "float32 carries through the pipeline")
        out = srgb8(composite)
        centroid, pixels = object_centroid(renderer)
        render_s = time.perf_counter() - t0
        yield RenderedFrame(index, encode_png(out), out, centroid, pixels, stage_ms, render_s)


def render_frames_task(scene, plans: list[FramePlan], frames: list[np.ndarray]) -> list[RenderedFrame]:
    """A ``--ray`` task (``deltafield.cluster``): ``plans``' frames composited on
    the worker's GL context, sent back as PNGs (the driver decodes them for
    the MP4: fewer bytes to send than the pixels)."""
    from ..cluster import worker_context
    from ..methods import open_renderer

    with open_renderer(scene, worker_context()) as renderer:
        items = ((plan.index, frame, plan) for plan, frame in zip(plans, frames))
        return [replace(f, rgb8=None) for f in composite_frames(renderer, scene.camera, items)]


def decode_png(png: bytes) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a frame's PNG."""
    import cv2

    return np.ascontiguousarray(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1])
