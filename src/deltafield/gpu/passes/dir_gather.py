"""DIR gather (Differential Instant Radiosity, Knecht et al. 2010): the
irradiance of a VPL buffer (delta set and, with visibility, blocked set for
real surfaces, then object set for O; ``deltafield.methods.dir``) at every
G-buffer pixel, added to the direct irradiance target (so the composite's
shadow-mapped delta carries it) and alone into its own target (for tests and
inspection). With an ``occlusion`` (``dir_visibility = "object"``) each VPL's
light is weighted by its transmittance through O's coverage volume
(``dir_visibility.glsl``); without one the shader is compiled without it."""

from __future__ import annotations

import numpy as np

from .. import programs
from .base import RenderPass, bind_textures, colour_target

# Floats per VPL in the buffer: (position, area), (normal, tested), (flux, 0).
VPL_FLOATS = 12
VPL_SETS = 3  # the buffer's sets: delta, blocked, object


class DIRGatherPass(RenderPass):
    name = "dir_gather"
    reads = {"gbuffer": "GBuffer of the receivers",
             "vpl_buffer": "VPLs (delta set, blocked set, then object set)",
             "grid": "LPVGrid of the occlusion's volume (with an occlusion)",
             "occlusion": "None, or O's coverage: .texture (3D, on grid), .lo_world / .hi_world (where it "
                          "is non-zero), .skip_m (O's cells left out next to a receiver on O)"}
    writes = {"irradiance": "framebuffer drawing into [direct irradiance (added to), gather]",
              "gather": "framebuffer of the gather alone (cleared first)"}
    options = {"delta_count": "VPLs of the delta set", "blocked_count": "VPLs of the blocked set",
               "object_count": "VPLs of the object set"}

    def __init__(self, ctx):
        super().__init__(ctx)
        self._variants: dict[bool, tuple] = {}

    def _program(self, visibility: bool) -> tuple:
        """(program, vao), with or without the visibility march, compiled once each."""
        if visibility not in self._variants:
            prog = programs.program(self.ctx, "dir_gather", ("vert", "frag"), {"DIR_VISIBILITY": int(visibility)},
                                    vertex="fullscreen")
            self._variants[visibility] = (prog, self.ctx.vertex_array(prog, []))
        return self._variants[visibility]

    def make_buffer(self, max_vpls: int):
        """Room for a delta, a blocked and an object set of ``max_vpls`` each."""
        buf = self.ctx.buffer(reserve=VPL_SETS * max_vpls * VPL_FLOATS * 4)
        buf.label = "dir.vpls"
        return buf

    def make_targets(self, size, direct_tex):
        """(gather texture, fbo drawing into [direct_tex, gather], fbo of the gather alone)."""
        tex, alone = colour_target(self.ctx, size, "dir_gather")
        return tex, self.ctx.framebuffer(color_attachments=[direct_tex, tex]), alone

    def make_volume(self, coverage: np.ndarray):
        """O's coverage, (z, y, x) on the LPV grid, as a trilinear 3D texture clamped at its edges."""
        import moderngl

        n = coverage.shape[0]
        tex = self.ctx.texture3d((n, n, n), 1, np.ascontiguousarray(coverage, dtype=np.float32).tobytes(),
                                 dtype="f4")
        tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        tex.repeat_x = tex.repeat_y = tex.repeat_z = False
        tex.label = "dir.object_coverage"
        return tex

    def run(self, *, gbuffer, vpl_buffer, irradiance, gather, delta_count: int, object_count: int,
            blocked_count: int = 0, grid=None, occlusion=None) -> None:
        import moderngl

        ctx = self.ctx
        prog, vao = self._program(occlusion is not None)
        gather.clear(0.0, 0.0, 0.0, 0.0)
        irradiance.use()
        irradiance.viewport = (0, 0, *gbuffer.size)
        ctx.enable_only(moderngl.BLEND)
        ctx.blend_func = moderngl.ONE, moderngl.ONE
        ctx.blend_equation = moderngl.FUNC_ADD
        textures = {"u_pos_id": gbuffer.pos_id, "u_normal": gbuffer.normal, "u_albedo": gbuffer.albedo}
        if occlusion is not None:
            textures["u_object_coverage"] = occlusion.texture
            grid.set_uniforms(prog)
            prog["u_object_lo_world"].value = tuple(float(c) for c in occlusion.lo_world)
            prog["u_object_hi_world"].value = tuple(float(c) for c in occlusion.hi_world)
            prog["u_object_skip_m"].value = float(occlusion.skip_m)
        elif blocked_count:
            raise ValueError("dir_gather: a blocked set needs an occlusion")
        bind_textures(prog, textures)
        prog["u_delta_count"].value = int(delta_count)
        prog["u_blocked_count"].value = int(blocked_count)
        prog["u_object_count"].value = int(object_count)
        vpl_buffer.bind_to_storage_buffer(0)
        vao.render(moderngl.TRIANGLES, vertices=3)
        ctx.disable(moderngl.BLEND)
