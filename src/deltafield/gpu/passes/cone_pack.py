"""Cone pack (``dvct``): the cone volumes packed so that a cone step reads 8
textures instead of 11 (the gather is bound by its texture lookups: leaving
out 3 of 11 made it 27 % faster on llvmpipe). The real scene's band-1 emission
with its extinction in 3 rgba textures, the delta's and O's own band-1 emission
with O's opacity in 5 (``cone_pack.comp.glsl`` has the layout), each with its
mip chain. The real part is made from the published real volume when the real
scene's emission is built; the delta part every frame straight from the
injection atlas (a resolve and a publish of its two volumes cost about 10 ms a
frame at 640x480 on llvmpipe)."""

from __future__ import annotations

from .. import programs
from .base import RenderPass, bind_textures
from .downsample import DownsamplePass, mip_texture

REAL_PACKS = 3
DELTA_PACKS = 5


def make_packs(ctx, resolution: int, count: int, label: str) -> list:
    # The cones read whole levels (common/cones.glsl).
    return [mip_texture(ctx, resolution, 4, f"{label}.{i}", whole_levels=True) for i in range(count)]


class ConePackPass(RenderPass):
    name = "cone_pack"
    reads = {"volumes": "ConeVolumes: the published real emission volume and the extinction (level 0)",
             "atlas": "the injection Atlas: the delta's VPLs but O's (indirect), O's own (everything); "
                      "for the delta part"}
    writes = {"packs": "the ConeVolumes' packs of ``part``, level 0 and their mip chains"}
    options = {"part": "\"real\" (3 packs) or \"delta\" (5 packs)"}

    def __init__(self, ctx):
        super().__init__(ctx)
        self.programs = {part: programs.program(ctx, "cone_pack", ("comp",), {"PACK_DELTA": int(part == "delta")})
                         for part in ("real", "delta")}
        self.downsample = DownsamplePass.shared(ctx)

    def run(self, *, volumes, packs: list, part: str, atlas=None) -> None:
        prog = self.programs[part]
        if part == "real":
            samplers = {f"u_real_{ch}": tex for ch, tex in zip("rgb", volumes.real.textures[0])}
            samplers["u_sigma_real"] = volumes.sigma_real
        else:
            samplers = {f"u_delta_{ch}": tex for ch, tex in zip("rgb", atlas.indirect)}
            samplers.update({f"u_object_{ch}": tex for ch, tex in zip("rgb", atlas.everything)})
            samplers["u_sigma_object"] = volumes.sigma_object
            prog["u_atlas_tiles"].value = atlas.tiles
        bind_textures(prog, samplers)
        for unit, tex in enumerate(packs):
            tex.bind_to_image(unit, read=False, write=True, level=0)
        groups = -(-packs[0].size[0] // 4)
        prog.run(groups, groups, groups)
        self.ctx.memory_barrier()
        for tex in packs:
            self.downsample.run(texture=tex)
