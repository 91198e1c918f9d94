"""Resolve: one Atlas triple -> field ``index`` of an SHVolumes, as both its
injected field and the start of its accumulation."""

from __future__ import annotations

from .. import programs
from ..lpv import Atlas, SHVolumes
from .base import RenderPass, bind_textures


class ResolvePass(RenderPass):
    name = "resolve"
    reads = {"atlas": "Atlas (for its tiling)", "triple": "three atlas textures (r, g, b)"}
    writes = {"volumes": "SHVolumes: injected and accum of field ``index``"}
    options = {"index": "which field"}

    def __init__(self, ctx):
        super().__init__(ctx)
        self.prog = programs.program(ctx, "resolve", ("comp",))

    def run(self, *, atlas: Atlas, triple, volumes: SHVolumes, index: int = 0) -> None:
        prog = self.prog
        bind_textures(prog, dict(zip(("u_atlas_r", "u_atlas_g", "u_atlas_b"), triple)))
        prog["u_atlas_tiles"].value = atlas.tiles
        prog["u_lpv_resolution"].value = volumes.resolution
        prog["u_volume"].value = index
        prog["u_volume_count"].value = volumes.count
        volumes.injected.bind_to_storage_buffer(0)
        volumes.accum.bind_to_storage_buffer(1)
        groups = (volumes.resolution + 3) // 4
        prog.run(groups, groups, groups)
        self.ctx.memory_barrier()
