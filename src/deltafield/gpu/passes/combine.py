"""Combine: field 0 of a storage buffer += scale * a one-field buffer. It runs
the real scene's bounce through O's occlusion inside the delta
(``blocked_bounce``): mu's injection is added before the propagation and mu's
free propagation subtracted after it."""

from __future__ import annotations

from .. import programs
from .base import RenderPass


class CombinePass(RenderPass):
    name = "combine"
    reads = {"source": "a one-field SH buffer (injected or accum of an SHVolumes)"}
    writes = {"target": "an SH buffer of ``target_fields`` fields: field 0 is added to"}
    options = {"target_fields": "fields of the target buffer", "scale": "the source's factor"}

    def __init__(self, ctx):
        super().__init__(ctx)
        self.prog = programs.program(ctx, "combine", ("comp",))

    def run(self, *, source, target, target_fields: int, scale: float) -> None:
        prog = self.prog
        cells = source.size // (3 * 16)
        prog["u_cells"].value = cells
        prog["u_dst_fields"].value = target_fields
        prog["u_scale"].value = scale
        target.bind_to_storage_buffer(0)
        source.bind_to_storage_buffer(1)
        prog.run(-(-cells // 64))
        self.ctx.memory_barrier()
