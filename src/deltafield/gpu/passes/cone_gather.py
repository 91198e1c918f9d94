"""Cone gather (``dvct``): the delta's indirect irradiance at every G-buffer
pixel by cones through the volumes of rho and mu (``cone_gather.frag.glsl``;
its oracle ``oracle/cones.py``), added to the direct-irradiance target so the
composite's shadow-mapped delta carries it, and alone into its own target.

At a reduced resolution (``scale`` > 1: one gather pixel per scale x scale
G-buffer pixels) the cones run on the low-resolution grid and
``cone_upsample.frag.glsl`` brings the result to every pixel, weighting the
neighbours by how alike their surfaces are; the pixels without an alike
neighbour it lists, and ``cone_unfilled.comp.glsl`` traces them, as many work
groups as the list needs (an indirect dispatch)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from .. import programs
from ..cones import cone_set
from .base import RenderPass, bind_textures, colour_target

MAX_CONES = 64  # as common/cones.glsl
# The unfilled list's header as the upsampling starts: the indirect dispatch's
# size (0 x 1 x 1 work groups, counted up as pixels are listed) and the count.
UNFILLED_HEADER = np.array([0, 1, 1, 0], dtype=np.uint32)
# The most work groups the unfilled pixels' dispatch asks for: the least
# GL_MAX_COMPUTE_WORK_GROUP_COUNT GL allows (beyond it a group takes several pixels).
MAX_UNFILLED_GROUPS = 65535
UNFILLED_GROUP_SIZE = 64  # invocations a work group of that dispatch


@dataclass
class GatherTargets:
    gather: object  # full-resolution texture of the gather alone
    into_direct: object  # fbo drawing into [direct irradiance, gather]
    alone: object  # fbo of the gather alone
    low: object | None  # reduced-resolution texture (scale > 1)
    low_fbo: object | None
    unfilled: object | None  # the upsampling's unfilled pixels (scale > 1): dispatch size, count, list
    direct: object  # the direct-irradiance texture the gather is added to
    scale: int

    def unfilled_pixels(self) -> np.ndarray:
        """The last gather's pixels the upsampling left to their own cones, (x, y) rows sorted."""
        if self.unfilled is None:
            return np.zeros((0, 2), dtype=np.int64)
        count = int(np.frombuffer(self.unfilled.read(size=16), np.uint32)[3])
        packed = np.frombuffer(self.unfilled.read(size=4 * count, offset=16), np.uint32).astype(np.int64)
        return np.sort(np.stack([packed & 0xFFFF, packed >> 16], axis=1).view("i8,i8"), axis=0).view(np.int64)

    def release(self) -> None:
        for obj in (self.into_direct, self.alone, self.gather, self.low_fbo, self.low, self.unfilled):
            if obj is not None:
                obj.release()


@cache
def _cone_table(cone_count: int) -> tuple[bytes, float]:
    """The u_cones array (direction, weight; MAX_CONES vec4) and each cone's solid angle."""
    dirs, weights, omega = cone_set(cone_count)
    cones = np.zeros((MAX_CONES, 4), dtype=np.float32)
    cones[:cone_count, :3] = dirs
    cones[:cone_count, 3] = weights
    return cones.tobytes(), float(omega)


def cone_samplers(volumes) -> dict:
    """common/cones.glsl's samplers: the ConeVolumes' packs and the environment."""
    samplers = {f"u_real_pack{i}": tex for i, tex in enumerate(volumes.real_pack)}
    samplers.update({f"u_delta_pack{i}": tex for i, tex in enumerate(volumes.delta_pack)})
    samplers["u_environment"] = volumes.environment
    return samplers


class ConeGatherPass(RenderPass):
    name = "cone_gather"
    reads = {"gbuffer": "GBuffer of the receivers", "grid": "LPVGrid",
             "volumes": "ConeVolumes: their packs (extinction of the real scene and O, emission of the real "
                        "scene, the delta and O) and the prefiltered environment"}
    writes = {"targets": "GatherTargets: added to the direct irradiance, and alone"}
    options = {"cone_count": "cones per receiver (gpu.cones.CONE_COUNTS)",
               "start_cells": "where cones start, in cells from the surface",
               "object_opacity": "how O's cells are read: extinction or coverage (settings.dvct_object_opacity)",
               "first_object_id": "the G-buffer ids from here on are O's (its receivers take E_rho)"}

    def __init__(self, ctx, max_unfilled_groups: int = MAX_UNFILLED_GROUPS,
                 unfilled_group_size: int = UNFILLED_GROUP_SIZE):
        super().__init__(ctx)
        self.max_unfilled_groups = max_unfilled_groups
        self.unfilled_group_size = unfilled_group_size
        self._variants: dict[str, tuple] = {}

    def _programs(self, object_opacity: str) -> tuple:
        """(gather program, its vao, upsample program, its vao, reduced-resolution
        gather compute program, unfilled pixels' compute program) reading O's
        cells as ``object_opacity`` ("extinction" | "coverage"), compiled once each."""
        if object_opacity not in self._variants:
            defines = {"OBJECT_COVERAGE": int(object_opacity == "coverage"),
                       "MAX_UNFILLED_GROUPS": self.max_unfilled_groups,
                       "UNFILLED_GROUP_SIZE": self.unfilled_group_size}
            gather = programs.program(self.ctx, "cone_gather", ("vert", "frag"), defines, vertex="fullscreen")
            upsample = programs.program(self.ctx, "cone_upsample", ("vert", "frag"), defines, vertex="fullscreen")
            low = programs.program(self.ctx, "cone_gather", ("comp",), defines)
            unfilled = programs.program(self.ctx, "cone_unfilled", ("comp",), defines)
            self._variants[object_opacity] = (gather, self.ctx.vertex_array(gather, []), upsample,
                                              self.ctx.vertex_array(upsample, []), low, unfilled)
        return self._variants[object_opacity]

    def make_targets(self, size, direct_tex, scale: int) -> GatherTargets:
        tex, alone = colour_target(self.ctx, size, "cone_gather")
        low = low_fbo = unfilled = None
        if scale > 1:
            low, low_fbo = colour_target(self.ctx, tuple(-(-n // scale) for n in size), "cone_gather.low")
            # Room for every pixel: how many are unfilled depends on the scene.
            unfilled = self.ctx.buffer(reserve=4 * (UNFILLED_HEADER.size + size[0] * size[1]))
            unfilled.label = "cone_gather.unfilled"
        return GatherTargets(tex, self.ctx.framebuffer(color_attachments=[direct_tex, tex]), alone, low, low_fbo,
                             unfilled, direct_tex, scale)

    def run(self, *, gbuffer, grid, volumes, targets: GatherTargets, cone_count: int, start_cells: float,
            object_opacity: str, first_object_id: int) -> None:
        prog, vao, up, up_vao, low, unfilled = self._programs(object_opacity)
        targets.alone.clear(0.0, 0.0, 0.0, 0.0)
        geometry = {"u_pos_id": gbuffer.pos_id, "u_normal": gbuffer.normal}
        samplers = geometry | cone_samplers(volumes)

        def prepare(program, textures, traces: bool = True):
            bind_textures(program, textures)
            if traces:
                self.cone_uniforms(program, grid, cone_count, start_cells)
            program["u_first_object_id"].value = float(first_object_id)

        def on_grid(program):
            program["u_scale"].value = targets.scale
            program["u_gbuffer_size"].value = gbuffer.size

        if targets.scale == 1:
            prepare(prog, samplers)
            on_grid(prog)
            self._draw(targets.into_direct, gbuffer.size, vao, blend=True)
            return
        prepare(low, samplers)
        on_grid(low)
        targets.low.bind_to_image(0, read=False, write=True)
        low.run(-(-targets.low.size[0] // 8), -(-targets.low.size[1] // 8))
        self.ctx.memory_barrier()
        prepare(up, geometry | {"u_gather": targets.low}, traces=False)
        on_grid(up)
        grid.set_uniforms(up)
        targets.unfilled.write(UNFILLED_HEADER.tobytes())
        targets.unfilled.bind_to_storage_buffer(0)
        self._draw(targets.into_direct, gbuffer.size, up_vao, blend=True)
        self.ctx.memory_barrier()
        prepare(unfilled, samplers)
        targets.direct.bind_to_image(0, read=True, write=True)
        targets.gather.bind_to_image(1, read=False, write=True)
        unfilled.run_indirect(targets.unfilled)  # the list stays bound as storage buffer 0
        self.ctx.memory_barrier()

    @staticmethod
    def cone_uniforms(prog, grid, cone_count: int, start_cells: float) -> None:
        grid.set_uniforms(prog)
        table, omega = _cone_table(cone_count)
        prog["u_cones"].write(table)
        prog["u_cone_count"].value = cone_count
        prog["u_cone_solid_angle"].value = omega
        prog["u_start_cells"].value = float(start_cells)

    def _draw(self, fbo, size, vao, blend: bool) -> None:
        import moderngl

        ctx = self.ctx
        fbo.use()
        fbo.viewport = (0, 0, *size)
        if blend:
            ctx.enable_only(moderngl.BLEND)
            ctx.blend_func = moderngl.ONE, moderngl.ONE
            ctx.blend_equation = moderngl.FUNC_ADD
        else:
            ctx.enable_only(0)
        vao.render(moderngl.TRIANGLES, vertices=3)
        ctx.disable(moderngl.BLEND)
