"""Injection: RSM texels -> SH coefficients splatted into an Atlas (the
volume's z slices tiled in 2D), summed by additive blending.

Two variants of one shader (the define ``DELTA_MODE``):

* delta: the texels of a compacted TexelList, each as four points: rho's VPL
  (+), mu's VPL (-), the light arriving at rho's texel (+, unless
  ``direct_injection = "mu_only"``) and at mu's (-). The atlas's first triple
  gets all four, its second the two VPLs (the delta's indirect part).
* regular: every texel of one RSM as its VPL and its arriving light (the LPV
  of mu, built once).
"""

from __future__ import annotations

from .. import programs
from ..lpv import Atlas, LPVGrid
from .base import RenderPass, bind_textures


class InjectPass(RenderPass):
    name = "inject"
    reads = {"rsm_rho": "RSMTargets with O (delta) or the one RSM (regular)",
             "rsm_mu": "RSMTargets of the real scene alone (delta; None: regular)",
             "texel_list": "CompactPass's list for this RSM pair (delta; None: regular)",
             "grid": "LPVGrid", "settings": "Settings (offsets, direct_injection)"}
    writes = {"atlas": "Atlas, added to (cleared by the caller)"}

    def __init__(self, ctx):
        super().__init__(ctx)
        self.programs = {delta: programs.program(ctx, "inject", ("vert", "frag"), {"DELTA_MODE": int(delta)})
                         for delta in (True, False)}
        self.vaos = {delta: ctx.vertex_array(prog, []) for delta, prog in self.programs.items()}

    def run(self, *, rsm_rho, rsm_mu, texel_list, grid: LPVGrid, settings, atlas: Atlas) -> None:
        import moderngl

        ctx = self.ctx
        delta = rsm_mu is not None
        prog = self.programs[delta]
        if delta:
            texel_list.texels.bind_to_storage_buffer(3)
        atlas.fbo.use()
        atlas.fbo.viewport = (0, 0, *atlas.size)
        ctx.enable_only(moderngl.BLEND | moderngl.PROGRAM_POINT_SIZE)
        ctx.blend_func = moderngl.ONE, moderngl.ONE
        ctx.blend_equation = moderngl.FUNC_ADD
        mu = rsm_mu if delta else rsm_rho
        bind_textures(prog, {"u_rho_pos_id": rsm_rho.pos_id, "u_rho_normal": rsm_rho.normal,
                             "u_rho_flux": rsm_rho.flux, "u_rho_flux_in": rsm_rho.flux_in,
                             "u_mu_pos_id": mu.pos_id, "u_mu_normal": mu.normal, "u_mu_flux": mu.flux,
                             "u_mu_flux_in": mu.flux_in})
        grid.set_uniforms(prog)
        prog["u_rsm_resolution"].value = rsm_rho.resolution
        prog["u_vpl_offset_cells"].value = float(settings.vpl_offset_cells)
        prog["u_lookup_offset_cells"].value = float(settings.lookup_offset_cells)
        if "u_direct_rho_term" in prog:
            prog["u_direct_rho_term"].value = settings.direct_injection == "two_step"
        prog["u_atlas_tiles"].value = atlas.tiles
        prog["u_atlas_size"].value = atlas.size
        if delta:
            self.vaos[delta].render_indirect(texel_list.draw_command, moderngl.POINTS, count=1)
        else:
            self.vaos[delta].render(moderngl.POINTS, vertices=2 * rsm_rho.resolution ** 2)
        ctx.disable(moderngl.BLEND)
