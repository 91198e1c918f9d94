"""Direct light: the shadow-mapped irradiance (W/m^2) one light gives every
G-buffer pixel, summed over lights by additive blending."""

from __future__ import annotations

import numpy as np

from .. import programs
from ..lightview import set_light_uniforms
from .base import RenderPass, colour_target, raw_depth_sampler
from .rsm import is_soft

# Shadow-map offsets in texels of the light's map (its world size near the scene).
NORMAL_OFFSET_TEXELS = 0.5
NORMAL_OFFSET_SLOPE_TEXELS = 1.0
DEPTH_BIAS_TEXELS = 2.0


class ShadePass(RenderPass):
    name = "shade"
    reads = {"gbuffer": "GBuffer of the receivers", "light": "the light", "view": "its LightView",
             "shadow_map": "its RSM depth (rho's: O casts; mu's: the real scene alone)",
             "shadow_map_mu": "mu's RSM depth as well, or None: then both at once, rho's into the first "
                              "target and mu's into the second",
             "exit_depth": "a soft light's: its RSM's exit depth (rsm.py); None for a hard light",
             "exit_depth_mu": "with shadow_map_mu, a soft light's: mu's exit depth"}
    writes = {"irradiance": "framebuffer of an rgba32f target (two with shadow_map_mu), added to"}
    options = {"clear": "clear the target first (the first light)"}

    def __init__(self, ctx):
        super().__init__(ctx)
        # The hard test, and the soft one for a light with an angular radius (its own
        # variant); each with one map, or rho's and mu's at once.
        self.programs = {(soft, pair): programs.program(ctx, "shade", ("vert", "frag"),
                                                        {"SOFT_SHADOWS": int(soft), "SHADE_PAIR": int(pair)},
                                                        vertex="fullscreen")
                         for soft in (False, True) for pair in (False, True)}
        self.vaos = {key: ctx.vertex_array(prog, []) for key, prog in self.programs.items()}
        self.raw_depth = raw_depth_sampler(ctx)  # a soft light's blocker search

    def make_target(self, size, label: str = "direct_irradiance"):
        return colour_target(self.ctx, size, label)

    def make_pair_target(self, rho_tex, mu_tex):
        """A framebuffer drawing into rho's and mu's direct-irradiance targets at once."""
        return self.ctx.framebuffer(color_attachments=[rho_tex, mu_tex])

    def run(self, *, gbuffer, light, view, shadow_map, irradiance, clear: bool, shadow_map_mu=None,
            exit_depth=None, exit_depth_mu=None) -> None:
        import moderngl

        soft = is_soft(light)
        pair = shadow_map_mu is not None
        if soft and (exit_depth is None or (pair and exit_depth_mu is None)):
            raise ValueError("a soft light's shade needs its maps' exit depths")
        key = (soft, pair)
        ctx, prog = self.ctx, self.programs[key]
        irradiance.use()
        irradiance.viewport = (0, 0, *gbuffer.size)
        if clear:
            irradiance.clear(0.0, 0.0, 0.0, 0.0)
        ctx.enable_only(moderngl.BLEND)
        ctx.blend_func = moderngl.ONE, moderngl.ONE
        gbuffer.pos_id.use(0)
        gbuffer.normal.use(1)
        shadow_map.use(2)
        prog["u_pos_id"].value = 0
        prog["u_normal"].value = 1
        prog["u_shadow_map"].value = 2
        if pair:
            shadow_map_mu.use(4)
            prog["u_shadow_map_mu"].value = 4
        prog["u_light_view_proj"].write(view.view_proj.T.astype("f4").tobytes())
        set_light_uniforms(prog, light)
        # Half a texel along the normal, growing to one and a half towards
        # grazing light, and two towards the light clear a flat-shaded surface's
        # own depth (no acne on the demo sphere from 10 to 60 degrees elevation,
        # tests/test_frame.py) while keeping the contact shadows that larger
        # offsets erase (docs/evaluation.md: direct delta within 0.05-0.09 of
        # the path tracer's).
        prog["u_normal_offset_m"].value = NORMAL_OFFSET_TEXELS * view.texel_size_m
        prog["u_normal_offset_slope_m"].value = NORMAL_OFFSET_SLOPE_TEXELS * view.texel_size_m
        prog["u_depth_bias_m"].value = DEPTH_BIAS_TEXELS * view.texel_size_m
        if soft:
            prog["u_tan_radius"].value = float(np.tan(np.radians(light.angular_radius_deg)))
            shadow_map.use(3)
            self.raw_depth.use(3)
            prog["u_depth_raw"].value = 3
            exit_depth.use(6)
            prog["u_exit_raw"].value = 6
            if pair:
                shadow_map_mu.use(5)
                self.raw_depth.use(5)
                prog["u_depth_raw_mu"].value = 5
                exit_depth_mu.use(7)
                prog["u_exit_raw_mu"].value = 7
            prog["u_depth_span_m"].value = float(view.depth_span_m)
            prog["u_map_size_m"].value = float(view.texel_size_m * shadow_map.size[0])
            prog["u_light_basis"].write(view.basis.T.astype("f4").tobytes())  # as rsm.py: rows -> GLSL rows
        self.vaos[key].render(moderngl.TRIANGLES, vertices=3)
        if soft:
            for unit in (3, 5) if pair else (3,):
                self.raw_depth.clear(unit)
        ctx.disable(moderngl.BLEND)
