"""The images a renderer gives beyond its frame's composite, drawn after
``render_frame`` with the same passes: Figure 1's panels (:func:`images`), the
real scene alone (:func:`render_real_scene`, a synthetic photo and the
registration's model; :func:`real_surfaces`), and a G-buffer image resampled
into the photo's grid (:func:`to_photo_grid`). ``Renderer``'s methods of these
names call them (docs/design.md §2).
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from ..gpu.context import park


@dataclass
class FrameImages:
    """Linear float32 (H, W, 3) images in the photo's pixel grid, row 0 = top."""

    background: np.ndarray
    composite: np.ndarray
    no_illumination: np.ndarray
    delta_only: np.ndarray
    mask: np.ndarray  # bool (H, W): pixels whose centre shows O
    volume_dc: np.ndarray  # (z, y, x, 3) DC coefficient of the delta volume (zeros without one)
    coverage: np.ndarray | None = None  # float32 (H, W) in [0, 1]: O's share of each pixel (None: the mask's 0 or 1)

    def __post_init__(self):
        if self.coverage is None:
            self.coverage = self.mask.astype(np.float32)


def read_rgb(tex) -> np.ndarray:
    w, h = tex.size
    return np.frombuffer(tex.read(), dtype=np.float32).reshape(h, w, 4)[:, :, :3].copy()


def images(renderer) -> FrameImages:
    """The frame's composite and the other panels: ``no_illumination`` (O drawn,
    the real scene untouched), ``delta_only`` (the real scene's own G-buffer, the
    method's delta relit there: ``relight_real_scene``), the volume's DC."""
    composite = read_rgb(renderer.out_tex)
    renderer.composite("no_illumination", renderer.gbuffer)
    no_illumination = read_rgb(renderer.out_tex)
    mask = to_photo_grid(renderer.photo_remap,
                         renderer.gbuffer.read("pos_id")[..., 3] > len(renderer.real) + 0.5)[0]
    # as the composite reads it: the G-buffer pixel each photo pixel maps to
    coverage = None if renderer.coverage is None else to_photo_grid(renderer.photo_remap, renderer.coverage.read())[0]
    with real_scene_gbuffer(renderer, "mu") as gbuffer_mu:
        renderer.relight_real_scene(gbuffer_mu)
        renderer.composite("delta_only", gbuffer_mu)
        delta_only = read_rgb(renderer.out_tex)
    return FrameImages(np.asarray(renderer.scene.background_rgb, dtype=np.float32), composite, no_illumination,
                       delta_only, mask, renderer.volume_dc(), coverage)


@contextmanager
def real_scene_gbuffer(renderer, label: str):
    """A G-buffer of the real scene alone (O not drawn), for the duration."""
    gbuffer = renderer.gbuffer_pass.make_targets(renderer.gbuffer.size, label)
    try:
        renderer.gbuffer_pass.run(meshes=renderer.real, clip_from_world=renderer.clip_from_world,
                                  camera_centre_world=renderer.scene.camera.centre_world, gbuffer=gbuffer)
        yield gbuffer
    finally:
        park(renderer.ctx)
        gbuffer.release()


def direct_light(renderer, gbuffer, rho_target, mu_target, lights: list, views: list, kept: bool) -> None:
    """Per light of ``lights`` (with ``views``) its RSMs drawn into the scratch
    pair, or, ``kept``, its kept maps (the scene's lights, after a frame that
    kept them: only depth is read here), and ``gbuffer``'s pixels shaded with
    rho's into ``rho_target`` and with mu's into ``mu_target`` (None: not wanted)."""
    maps_of = renderer.shadow_maps.of_light if kept else lambda index: renderer.shadow_maps.scratch
    for index, (light, view) in enumerate(zip(lights, views)):
        maps = maps_of(index)
        for meshes, rsm, target in ((renderer.real + renderer.synthetic, maps.rho, rho_target),
                                    (renderer.real, maps.mu, mu_target)):
            if target is not None:
                if not kept:
                    renderer.rsm_pass.run(meshes=meshes, light=light, view=view, rsm=rsm)
                renderer.direct.shade_one(light, view, rsm, gbuffer, target, clear=index == 0)
    if not lights:
        renderer.direct.clear(*(t for t in (rho_target, mu_target) if t is not None))


def render_real_scene(renderer) -> np.ndarray:
    """(H, W, 3) the real scene alone, lit directly (mu's shadow maps) by
    ``photo_lights()``, in the photo's grid: a synthetic photo (the demo's) and
    the registration's model."""
    with real_scene_gbuffer(renderer, "mu") as gbuffer_mu:
        # the target the "render" panel reads
        renderer.direct_light(gbuffer_mu, mu_target=renderer.direct_fbo, lights=renderer.photo_lights())
        renderer.composite("render", gbuffer_mu)
    return read_rgb(renderer.out_tex)


def real_surfaces(renderer) -> tuple[np.ndarray, np.ndarray]:
    """In the photo's grid, with O absent: (H, W) int which real mesh each
    pixel shows (``scene.real`` index + 1, 0 = none) and (H, W, 3) its world
    position (0 where none)."""
    with real_scene_gbuffer(renderer, "mu_ids") as gbuffer_mu:
        pos_id = gbuffer_mu.read("pos_id")
    ids_f, inside = to_photo_grid(renderer.photo_remap, pos_id[..., 3])
    ids = np.where(inside, np.rint(ids_f), 0).astype(np.int64)
    positions = to_photo_grid(renderer.photo_remap, pos_id[..., :3])[0].astype(np.float64)
    positions[ids == 0] = 0.0
    return ids, positions


def to_photo_grid(remap: np.ndarray, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A G-buffer-grid image resampled (nearest) into the photo's pixel grid,
    through the lens model's ``remap`` as the composite does; and (H, W) bool
    where the photo pixel falls inside the G-buffer (elsewhere the result is 0)."""
    h, w = image.shape[:2]
    i = np.floor(remap[..., 0] + 0.5).astype(np.int64)
    j = np.floor(remap[..., 1] + 0.5).astype(np.int64)
    inside = (i >= 0) & (i < w) & (j >= 0) & (j < h)
    out = np.zeros(remap.shape[:2] + image.shape[2:], dtype=image.dtype)
    out[inside] = image[j[inside], i[inside]]
    return out, inside
