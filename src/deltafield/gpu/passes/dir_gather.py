"""DIR gather (Differential Instant Radiosity, Knecht et al. 2010): the
irradiance of a VPL buffer (delta set for real surfaces, then object set for
O; ``deltafield.methods.dir``) at every G-buffer pixel, added to the direct
irradiance target (so the composite's shadow-mapped delta carries it) and
alone into its own target (for tests and inspection)."""

from __future__ import annotations

from .. import programs
from .base import RenderPass, bind_textures, colour_target

# Floats per VPL in the buffer: (position, area), (normal, 0), (flux, 0).
VPL_FLOATS = 12


class DIRGatherPass(RenderPass):
    name = "dir_gather"
    reads = {"gbuffer": "GBuffer of the receivers", "vpl_buffer": "VPLs (delta set, then object set)"}
    writes = {"irradiance": "framebuffer drawing into [direct irradiance (added to), gather]",
              "gather": "framebuffer of the gather alone (cleared first)"}
    options = {"delta_count": "VPLs of the delta set", "object_count": "VPLs of the object set"}

    def __init__(self, ctx):
        super().__init__(ctx)
        self.prog = programs.program(ctx, "dir_gather", ("vert", "frag"), vertex="fullscreen")
        self.vao = ctx.vertex_array(self.prog, [])

    def make_buffer(self, max_vpls: int):
        """Room for a delta set and an object set of ``max_vpls`` each."""
        buf = self.ctx.buffer(reserve=2 * max_vpls * VPL_FLOATS * 4)
        buf.label = "dir.vpls"
        return buf

    def make_targets(self, size, direct_tex):
        """(gather texture, fbo drawing into [direct_tex, gather], fbo of the gather alone)."""
        tex, alone = colour_target(self.ctx, size, "dir_gather")
        return tex, self.ctx.framebuffer(color_attachments=[direct_tex, tex]), alone

    def run(self, *, gbuffer, vpl_buffer, irradiance, gather, delta_count: int, object_count: int) -> None:
        import moderngl

        ctx, prog = self.ctx, self.prog
        gather.clear(0.0, 0.0, 0.0, 0.0)
        irradiance.use()
        irradiance.viewport = (0, 0, *gbuffer.size)
        ctx.enable_only(moderngl.BLEND)
        ctx.blend_func = moderngl.ONE, moderngl.ONE
        ctx.blend_equation = moderngl.FUNC_ADD
        bind_textures(prog, {"u_pos_id": gbuffer.pos_id, "u_normal": gbuffer.normal, "u_albedo": gbuffer.albedo})
        prog["u_delta_count"].value = int(delta_count)
        prog["u_object_count"].value = int(object_count)
        vpl_buffer.bind_to_storage_buffer(0)
        self.vao.render(moderngl.TRIANGLES, vertices=3)
        ctx.disable(moderngl.BLEND)
