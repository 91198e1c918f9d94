"""Downsample: the mip chain of a 3D texture, level by level (2x2x2 box
averages), so cones read wider footprints farther out."""

from __future__ import annotations

from .. import programs
from .base import RenderPass


class DownsamplePass(RenderPass):
    name = "downsample"
    reads = {}
    writes = {"texture": "a 3D texture whose mip levels 1.. are made from level 0 (allocated by mip_texture)"}

    def __init__(self, ctx):
        super().__init__(ctx)
        self.programs = {c: programs.program(ctx, "downsample", ("comp",), {"CHANNELS": c}) for c in (1, 4)}

    def run(self, *, texture) -> None:
        prog = self.programs[1 if texture.components == 1 else 4]
        size = texture.size
        level = 0
        while max(size) > 1:
            size = tuple(max(1, n // 2) for n in size)
            texture.use(0)
            prog["u_source"].value = 0
            prog["u_source_level"].value = level
            texture.bind_to_image(0, read=False, write=True, level=level + 1)
            prog.run(*(-(-n // 4) for n in size))
            self.ctx.memory_barrier()
            level += 1


def mip_texture(ctx, resolution: int, components: int, label: str, data: bytes | None = None,
                whole_levels: bool = False):
    """A float 3D texture of ``resolution^3`` cells with its whole mip chain
    allocated, clamped at the edges, sampled trilinearly within a level and
    linearly between levels, or (``whole_levels``, for readers of whole levels
    only) from the nearest level: the same values at a whole lod, and llvmpipe
    then reads one level instead of two."""
    import moderngl

    tex = ctx.texture3d((resolution,) * 3, components, data, dtype="f4")
    tex.build_mipmaps()  # allocates the chain; DownsamplePass fills it
    tex.filter = (moderngl.LINEAR_MIPMAP_NEAREST if whole_levels else moderngl.LINEAR_MIPMAP_LINEAR,
                  moderngl.LINEAR)
    tex.repeat_x = tex.repeat_y = tex.repeat_z = False
    tex.label = label
    return tex
