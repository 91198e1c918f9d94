"""Injection: RSM texels -> SH coefficients splatted into an Atlas (the
volume's z slices tiled in 2D), summed by additive blending.

Two passes, two variants of one shader (the define ``DELTA_MODE``):

* ``InjectPass``, the delta: the texels of a compacted TexelList, each as four points: rho's VPL
  (+), mu's VPL (-), the light arriving at rho's texel (+, unless
  ``direct_injection = "mu_only"``) and at mu's (-). The atlas's first triple
  gets all four, its second the two VPLs (the delta's indirect part).
* ``InjectFieldPass``: every texel of one RSM as its VPL and its arriving light (the LPV
  of mu, built once).
"""

from __future__ import annotations

from dataclasses import dataclass

from .. import programs
from ..lpv import Atlas, LPVGrid
from .base import RenderPass, bind_textures


@dataclass(frozen=True)
class InjectionOffsets:
    """Where the injection puts its points, in cells along the surface normal:
    the VPLs, and the arriving (direct) light at the distance its surface's own
    lookup reads; ``direct_rho_term`` False drops rho's direct term (the
    ``mu_only`` injection). The variants without direct terms read only the first."""

    vpl_offset_cells: float
    lookup_offset_cells: float
    direct_rho_term: bool

    @classmethod
    def vpls_only(cls, vpl_offset_cells: float) -> "InjectionOffsets":
        """For an injection whose arriving light nobody reads (dvct: its split
        variant has no direct terms; its whole fields' arriving light lands in the
        atlas triple the cones never read): the rest as the DLPV's defaults."""
        return cls(vpl_offset_cells, 0.5, True)


class _Injection:
    """The shader of both injection passes, in one variant."""

    def __init__(self, ctx, delta: bool, object_split: bool = False):
        self.ctx = ctx
        self.prog = programs.program(ctx, "inject", ("vert", "frag"),
                                     {"DELTA_MODE": int(delta), "OBJECT_SPLIT": int(object_split)})
        self.vao = ctx.vertex_array(self.prog, [])

    def begin(self, rsm_a, rsm_b, grid: LPVGrid, offsets: InjectionOffsets, atlas: Atlas):
        """Bind everything but the draw: rsm_a as the shader's rho, rsm_b as its mu."""
        import moderngl

        ctx, prog = self.ctx, self.prog
        atlas.fbo.use()
        atlas.fbo.viewport = (0, 0, *atlas.size)
        ctx.enable_only(moderngl.BLEND | moderngl.PROGRAM_POINT_SIZE)
        ctx.blend_func = moderngl.ONE, moderngl.ONE
        ctx.blend_equation = moderngl.FUNC_ADD
        bind_textures(prog, {"u_rho_pos_id": rsm_a.pos_id, "u_rho_normal": rsm_a.normal,
                             "u_rho_flux": rsm_a.flux, "u_rho_flux_in": rsm_a.flux_in,
                             "u_mu_pos_id": rsm_b.pos_id, "u_mu_normal": rsm_b.normal, "u_mu_flux": rsm_b.flux,
                             "u_mu_flux_in": rsm_b.flux_in})
        grid.set_uniforms(prog)
        prog["u_rsm_resolution"].value = rsm_a.resolution
        # A variant without direct terms (OBJECT_SPLIT) has no use for the last two.
        for name, value in (("u_vpl_offset_cells", float(offsets.vpl_offset_cells)),
                            ("u_lookup_offset_cells", float(offsets.lookup_offset_cells)),
                            ("u_direct_rho_term", bool(offsets.direct_rho_term))):
            if name in prog:
                prog[name].value = value
        prog["u_atlas_tiles"].value = atlas.tiles
        prog["u_atlas_size"].value = atlas.size

    def end(self) -> None:
        import moderngl

        self.ctx.disable(moderngl.BLEND)


class InjectPass(RenderPass):
    """The delta: a compacted RSM pair, four points a texel. With
    ``first_object_id`` (dvct) VPLs only, two points a texel, split: O's own
    (rho's texels on O, ids from ``first_object_id``) into the atlas's first
    triple alone, every other VPL into the second alone."""

    name = "inject"
    reads = {"rsm_rho": "RSMTargets of the real scene with O", "rsm_mu": "RSMTargets of the real scene alone",
             "texel_list": "CompactPass's list for this RSM pair", "grid": "LPVGrid",
             "offsets": "InjectionOffsets"}
    writes = {"atlas": "Atlas, added to (cleared by the caller)"}
    options = {"first_object_id": "None: the DLPV's delta; an id: O's VPLs apart from the others"}

    def __init__(self, ctx):
        super().__init__(ctx)
        self.injections = {split: _Injection(ctx, delta=True, object_split=split) for split in (False, True)}

    @staticmethod
    def points_per_texel(first_object_id: float | None) -> int:
        """The points drawn a listed texel (inject.vert.glsl): rho's and mu's VPL and
        direct terms, or (split) their VPLs alone."""
        return 4 if first_object_id is None else 2

    def run(self, *, rsm_rho, rsm_mu, texel_list, grid: LPVGrid, offsets: InjectionOffsets, atlas: Atlas,
            first_object_id: float | None = None) -> None:
        import moderngl

        injection = self.injections[first_object_id is not None]
        texel_list.texels.bind_to_storage_buffer(3)
        injection.begin(rsm_rho, rsm_mu, grid, offsets, atlas)
        if first_object_id is not None:
            injection.prog["u_first_object_id"].value = float(first_object_id)
        injection.vao.render_indirect(texel_list.draw_command, moderngl.POINTS, count=1)
        injection.end()


class InjectFieldPass(RenderPass):
    """A whole field: every texel of one RSM, positive (the LPV of mu)."""

    name = "inject_field"
    reads = {"rsm": "RSMTargets", "grid": "LPVGrid", "offsets": "InjectionOffsets"}
    writes = {"atlas": "Atlas, added to (cleared by the caller)"}

    def __init__(self, ctx):
        super().__init__(ctx)
        self.injection = _Injection(ctx, delta=False)

    def run(self, *, rsm, grid: LPVGrid, offsets: InjectionOffsets, atlas: Atlas) -> None:
        import moderngl

        # The shader reads its one RSM as "rho"; "mu" is never read in this variant.
        self.injection.begin(rsm, rsm, grid, offsets, atlas)
        self.injection.vao.render(moderngl.POINTS, vertices=2 * rsm.resolution ** 2)
        self.injection.end()
