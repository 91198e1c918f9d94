"""Composite: the photo plus the delta on real surfaces, O lit, the photo
elsewhere; linear radiance (rgba32f) in the photo's own (distorted) pixel
grid. One program per variant (a method's choice, compile-time defines) and a
panel uniform (the composite or one of Figure 1's other panels)."""

from __future__ import annotations

from dataclasses import dataclass

from .. import programs
from .base import RenderPass, bind_textures, colour_target

PANELS = {"composite": 0, "no_illumination": 1, "delta_only": 2, "render": 3}


@dataclass(frozen=True)
class CompositeVariant:
    """Where a method's delta comes from."""

    receiver_volume: bool  # real surfaces read the delta volume (its triple 0)
    shadow_mapped_delta: bool  # real surfaces add E_rho - E_mu of the shadow maps
    object_volume_light: bool  # O is lit indirectly by the LPV of mu and the delta's indirect part

    def defines(self) -> dict[str, int]:
        return {"RECEIVER_VOLUME": int(self.receiver_volume), "SHADOW_MAPPED_DELTA": int(self.shadow_mapped_delta),
                "OBJECT_VOLUME_LIGHT": int(self.object_volume_light)}


class CompositePass(RenderPass):
    name = "composite"
    reads = {"background": "the photo (linear, rgb32f)", "gbuffer": "GBuffer",
             "direct_irradiance": "shadow-mapped direct irradiance with rho's maps",
             "direct_irradiance_mu": "the same with mu's maps (shadow_mapped_delta)",
             "remap": "photo pixel -> pinhole pixel (lens distortion)", "grid": "LPVGrid (volumes)",
             "coverage": "O's coverage of the G-buffer's pixels (a CoverageTarget), or None: O's pixels whole",
             "object_region": "(x, y, width, height) G-buffer pixels O can cover (with coverage)",
             "delta": "SHVolumes of the delta, triples (what real surfaces read, the indirect part); or None",
             "lpv_mu": "SHVolumes of the LPV of mu (lights O); or None",
             "lookup_offset_cells": "where receivers read the volumes, along their normal (cells; volume variants)",
             "exposure": "multiplies every output radiance"}
    writes = {"radiance": "framebuffer of the output target"}
    options = {"variant": "CompositeVariant", "panel": "a key of PANELS"}

    def __init__(self, ctx):
        super().__init__(ctx)
        self._variants: dict[CompositeVariant, tuple] = {}

    def _program(self, variant: CompositeVariant):
        if variant not in self._variants:
            prog = programs.program(self.ctx, "composite", ("vert", "frag"), variant.defines(), vertex="fullscreen")
            self._variants[variant] = prog, self.ctx.vertex_array(prog, [])
        return self._variants[variant]

    def make_target(self, size):
        return colour_target(self.ctx, size, "composite")

    def run(self, *, background, gbuffer, direct_irradiance, direct_irradiance_mu, remap, grid, coverage,
            object_region, delta, lpv_mu, lookup_offset_cells: float | None, exposure: float, radiance, variant: CompositeVariant,
            panel: str) -> None:
        import moderngl

        prog, vao = self._program(variant)
        radiance.use()
        radiance.viewport = (0, 0, *radiance.size)
        self.ctx.enable_only(0)
        samplers = {"u_background": background, "u_pos_id": gbuffer.pos_id, "u_normal": gbuffer.normal,
                    "u_albedo": gbuffer.albedo, "u_direct_irradiance": direct_irradiance,
                    "u_direct_irradiance_mu": direct_irradiance_mu, "u_remap": remap}
        # Without coverage it is not read, but its sampler needs a 2D texture of its own unit (a stale unit
        # shared with a 3D sampler is an error at the draw).
        samplers["u_coverage"] = coverage.fine if coverage is not None else background
        volumes = []
        if delta is not None:
            volumes += [("u_delta", delta.textures[0]), ("u_delta_ind", delta.textures[1])]
        if lpv_mu is not None:
            volumes.append(("u_lpv_mu", lpv_mu.textures[0]))
        for prefix, triple in volumes:
            samplers.update({f"{prefix}_{ch}": tex for ch, tex in zip("rgb", triple)})
        bind_textures(prog, samplers)
        grid.set_uniforms(prog)
        if "u_lookup_offset_cells" in prog:
            prog["u_lookup_offset_cells"].value = float(lookup_offset_cells)
        prog["u_exposure"].value = float(exposure)
        prog["u_mode"].value = PANELS[panel]
        prog["u_gbuffer_size"].value = gbuffer.size
        if "u_use_coverage" in prog:
            prog["u_use_coverage"].value = coverage is not None
        if "u_coverage_scale" in prog:
            prog["u_coverage_scale"].value = coverage.scale if coverage is not None else 1
            prog["u_object_region"].value = tuple(object_region) if object_region is not None else \
                (0, 0, *gbuffer.size)
        vao.render(moderngl.TRIANGLES, vertices=3)
