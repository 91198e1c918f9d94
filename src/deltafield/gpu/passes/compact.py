"""Compaction: the list of RSM texels whose object id differs between rho and
mu, in texel order every run (only those inject anything: identical texels
cancel exactly), and the indirect draw command for the injection (its points a
texel)."""

from __future__ import annotations

from dataclasses import dataclass

from .. import programs
from .base import RenderPass


@dataclass
class TexelList:
    row_counts: object
    row_offsets: object
    draw_command: object  # DrawArraysIndirectCommand
    texels: object  # uint texel indices

    def release(self) -> None:
        for buf in (self.row_counts, self.row_offsets, self.draw_command, self.texels):
            buf.release()


class CompactPass(RenderPass):
    name = "compact"
    reads = {"rsm_rho": "RSMTargets of the real scene with O", "rsm_mu": "RSMTargets of the real scene alone"}
    writes = {"texel_list": "TexelList of rsm_rho's resolution"}
    options = {"points_per_texel": "points the injection draws a listed texel (InjectPass.points_per_texel)"}

    def __init__(self, ctx):
        super().__init__(ctx)
        self.prog = programs.program(ctx, "compact", ("comp",))

    def make_list(self, rsm_resolution: int, label: str) -> TexelList:
        ctx, n = self.ctx, rsm_resolution
        texel_list = TexelList(ctx.buffer(reserve=4 * n), ctx.buffer(reserve=4 * n), ctx.buffer(reserve=16),
                               ctx.buffer(reserve=4 * n * n))
        for field in ("row_counts", "row_offsets", "draw_command", "texels"):
            getattr(texel_list, field).label = f"{label}.{field}"
        return texel_list

    def run(self, *, rsm_rho, rsm_mu, texel_list: TexelList, points_per_texel: int) -> None:
        prog = self.prog
        prog["u_points_per_texel"].value = int(points_per_texel)
        for binding, buf in enumerate((texel_list.row_counts, texel_list.row_offsets, texel_list.draw_command,
                                       texel_list.texels)):
            buf.bind_to_storage_buffer(binding)
        rsm_rho.pos_id.use(0)
        rsm_mu.pos_id.use(1)
        prog["u_rho_pos_id"].value = 0
        prog["u_mu_pos_id"].value = 1
        prog["u_rsm_resolution"].value = rsm_rho.resolution
        groups = -(-rsm_rho.resolution // 64)
        for stage, count in ((0, groups), (1, 1), (2, groups)):
            prog["u_stage"].value = stage
            prog.run(count)
            self.ctx.memory_barrier()
