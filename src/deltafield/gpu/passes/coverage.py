"""O's coverage of each camera pixel, for antialiased edges: the meshes drawn
with ``samples`` per pixel, depth-tested per sample, each sample 1 on O and 0
elsewhere, within the screen box O can cover. The samples are multisampled as
far as the GL holds (``GL_MAX_SAMPLES``) and made up by a grid 2 or 4 times
finer per side; on a software rasteriser (llvmpipe), where a multisampled
triangle costs more than a finer grid's, by the grid alone (docs/performance.md).
The composite averages a camera pixel's fine texels (at most 16) and blends O
over the delta-lit photo by that share (docs/design.md §4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..context import sides_2d
from .base import MeshPass, draw_meshes


def sample_layout(samples: int, max_multisamples: int, max_scale: int = 4,
                  software: bool = False) -> tuple[int, int]:
    """(multisamples, pixels per side of a camera pixel) that make ``samples`` a
    pixel: as many multisamples as the GL holds (none on a ``software``
    rasteriser), the rest by a finer grid, whose side is at most ``max_scale``
    (4, and what the GL's largest 2D target holds) times the camera's: fewer
    samples beyond that."""
    multisamples = 1 if software else max(1, min(samples, max_multisamples))
    scale = 1
    while multisamples * scale * scale < samples and 2 * scale <= max_scale:
        scale *= 2
    return multisamples, scale


def is_software(renderer: str) -> bool:
    """A GL renderer string of a software rasteriser (Mesa's llvmpipe, softpipe, swrast)."""
    return any(name in renderer.lower() for name in ("llvmpipe", "softpipe", "swrast"))


def coverage_layout(samples: int, size: tuple[int, int], info: dict) -> tuple[int, int]:
    """(multisamples, scale) of a coverage target of ``samples`` for a camera of
    ``size`` under the GL limits ``info`` (a context's ``info``, or limits.gl_limits())."""
    max_side = min(sides_2d(info).values(), default=4096)
    return sample_layout(samples, int(info.get("GL_MAX_SAMPLES") or 1), max(1, min(4, max_side // max(size))),
                         is_software(str(info.get("GL_RENDERER", ""))))


def coverage_bytes(samples: int, size: tuple[int, int], info: dict) -> int:
    """Bytes of the target :meth:`CoveragePass.make_target` makes: the 8-bit fine
    texture, its depth, and with multisampling an 8-bit colour of as many samples."""
    multisamples, scale = coverage_layout(samples, size, info)
    fine = size[0] * scale * size[1] * scale
    return fine + fine * 4 * multisamples + (fine * multisamples if multisamples > 1 else 0)


def screen_box(clip_from_world: np.ndarray, lo_world: np.ndarray, hi_world: np.ndarray,
               size: tuple[int, int], margin_px: int = 2) -> tuple[int, int, int, int] | None:
    """(x, y, width, height) in camera pixels holding the box (lo, hi)'s image,
    widened by ``margin_px`` and clipped to the image: the only pixels O can
    cover. None (the whole image) where part of the box lies behind the camera."""
    corners = np.array([[x, y, z, 1.0] for x in (lo_world[0], hi_world[0]) for y in (lo_world[1], hi_world[1])
                        for z in (lo_world[2], hi_world[2])])
    clip = corners @ np.asarray(clip_from_world, dtype=np.float64).T
    if np.any(clip[:, 3] <= 1e-9):
        return None
    ndc = clip[:, :2] / clip[:, 3:4]
    w, h = size
    u = (ndc[:, 0] + 1.0) * 0.5 * w
    v = (ndc[:, 1] + 1.0) * 0.5 * h
    x0, y0 = max(0, int(np.floor(u.min())) - margin_px), max(0, int(np.floor(v.min())) - margin_px)
    x1, y1 = min(w, int(np.ceil(u.max())) + margin_px), min(h, int(np.ceil(v.max())) + margin_px)
    return x0, y0, max(0, x1 - x0), max(0, y1 - y0)


@dataclass
class CoverageTarget:
    """Where the samples are drawn (multisampled, or straight into the fine texture)
    and the fine texture they end in: ``scale`` times the camera's side, one 8-bit
    channel, O's share of each fine pixel's ``multisamples``."""

    samples: int
    multisamples: int
    scale: int
    draw_fbo: object  # the multisampled target (resolved into ``fbo``), or ``fbo`` itself
    fbo: object
    fine: object  # (scale W, scale H) texture
    held: tuple  # every GL object it made
    size: tuple[int, int]  # the camera's

    def read(self) -> np.ndarray:
        """(H, W) float32 in [0, 1], O's share of each camera pixel (the mean of its
        fine texels, as the composite takes it), row i the image's row v = i."""
        w, h, k = *self.size, self.scale
        fine = np.frombuffer(self.fine.read(), np.uint8).reshape(h * k, w * k).astype(np.float32) / np.float32(255.0)
        return fine.reshape(h, k, w, k).mean(axis=(1, 3), dtype=np.float32)

    def release(self) -> None:
        for obj in self.held:
            obj.release()


class CoveragePass(MeshPass):
    name = program = "coverage"
    reads = {"meshes": "GPU meshes to draw (real and O)", "clip_from_world": "the camera's 4x4 view-projection",
             "region": "(x, y, width, height) camera pixels O can cover (screen_box), or None: all"}
    writes = {"target": "CoverageTarget (cleared first, then resolved)"}

    def make_target(self, size: tuple[int, int], samples: int) -> CoverageTarget:
        import moderngl

        ctx = self.ctx
        multisamples, scale = coverage_layout(samples, size, ctx.info)
        fine_size = (size[0] * scale, size[1] * scale)
        fine = ctx.texture(fine_size, 1, dtype="f1")
        fine.filter = (moderngl.NEAREST, moderngl.NEAREST)
        fine.label = "coverage"
        if multisamples > 1:
            colour = ctx.renderbuffer(fine_size, 1, samples=multisamples, dtype="f1")
            depth = ctx.depth_renderbuffer(fine_size, samples=multisamples)
            fbo, draw_fbo = ctx.framebuffer([fine]), ctx.framebuffer([colour], depth)
            held = (draw_fbo, fbo, colour, depth, fine)
        else:
            depth = ctx.depth_renderbuffer(fine_size)
            fbo = draw_fbo = ctx.framebuffer([fine], depth)
            held = (fbo, depth, fine)
        return CoverageTarget(samples, multisamples, scale, draw_fbo, fbo, fine, held, size)

    def run(self, *, meshes, clip_from_world, region, target: CoverageTarget) -> None:
        ctx, prog, draw = self.ctx, self.prog, target.draw_fbo
        k = target.scale
        draw.use()
        draw.viewport = (0, 0, target.size[0] * k, target.size[1] * k)
        draw.scissor = None
        draw.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        # Only where O can be: every other pixel keeps the clear's zero coverage.
        draw.scissor = None if region is None else tuple(int(c) * k for c in region)

        def on_object(mesh):
            prog["u_synthetic"].value = mesh.synthetic
        draw_meshes(ctx, prog, meshes, clip_from_world, on_object)
        draw.scissor = None
        if draw is not target.fbo:
            ctx.copy_framebuffer(target.fbo, draw)  # the resolve: the mean of each fine pixel's samples
