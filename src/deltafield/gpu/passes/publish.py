"""Publish: an SHVolumes' accumulated fields -> its 3D textures (trilinear
lookups), optionally with light that was injected but not propagated (the
direct delta: an atlas's whole field minus its moving part) added to triple 0.
Triples beyond the fields repeat the last field (one field published twice:
with and without the unpropagated light)."""

from __future__ import annotations

from .. import programs
from ..lpv import SHVolumes
from .base import RenderPass, bind_textures


class PublishPass(RenderPass):
    name = "publish"
    reads = {"unpropagated": "(atlas, whole triple, moving triple) added to triple 0, or None"}
    writes = {"volumes": "SHVolumes: its 3D texture triples"}

    def __init__(self, ctx):
        super().__init__(ctx)
        self.prog = programs.program(ctx, "publish", ("comp",))

    def run(self, *, unpropagated, volumes: SHVolumes) -> None:
        prog = self.prog
        n = volumes.resolution
        prog["u_lpv_resolution"].value = n
        prog["u_volume_count"].value = volumes.count
        volumes.accum.bind_to_storage_buffer(0)
        if unpropagated is not None:
            atlas, everything, moving = unpropagated
            names = [f"u_all_{c}" for c in "rgb"] + [f"u_moving_{c}" for c in "rgb"]
            bind_textures(prog, dict(zip(names, list(everything) + list(moving))))
            prog["u_atlas_tiles"].value = atlas.tiles
        groups = -(-n // 4)
        for index, triple in enumerate(volumes.textures):
            prog["u_volume"].value = min(index, volumes.count - 1)
            prog["u_add_unpropagated"].value = unpropagated is not None and index == 0
            for unit, tex in enumerate(triple):
                tex.bind_to_image(unit, read=False, write=True)
            prog.run(groups, groups, groups)
        self.ctx.memory_barrier()
