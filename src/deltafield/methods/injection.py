"""The RSM injection (:class:`RSMInjection`), a part every volume method holds
(``dlpv``, ``dlpv_sm``, ``dvct``): it owns the compaction's texel list and the
injection atlas, and injects RSMs into the atlas:

* ``inject_real_scene`` (the static part): each light's RSM of mu, its whole
  field (the real scene's VPLs and arriving light);
* per frame, ``begin_frame`` clears the atlas and ``light_side`` (``inject_light``)
  adds one light's delta (the compacted texels that differ between rho and mu);
* ``resolve`` moves an atlas triple into a field of an SHVolumes.

docs/radiometry.md, "Injection", has what a texel injects.
"""

from __future__ import annotations

from .. import limits
from ..gpu.lpv import Atlas
from ..gpu.passes.compact import CompactPass
from ..gpu.passes.inject import InjectFieldPass, InjectionOffsets, InjectPass
from ..gpu.passes.resolve import ResolvePass
from ..limits import MethodCost
from .light_maps import LightMaps
from .part import Part


class RSMInjection(Part):
    @staticmethod
    def cost(scene) -> MethodCost:
        """The texel list and the atlas, the injection's share of a frame and of
        set-up, and the volume every injecting method reads."""
        s = scene.settings
        n, texels, lights = s.lpv_resolution, s.rsm_resolution ** 2, limits.light_count(scene)
        aw, ah = limits.atlas_pixels(n)
        texel_list = 4 * texels
        return MethodCost(
            gpu={"injection: texel list and atlas": (8 * s.rsm_resolution + 16 + texel_list)
                 + 6 * aw * ah * limits.RGBA32F},
            host_per_cell=limits.HOST_PER_CELL, per_texel_light_s=limits.S_PER_INJECTED_TEXEL,
            set_up_s=lights * texels * limits.S_PER_STATIC_TEXEL, outputs_s=n ** 3 * limits.S_OUTPUT_PER_CELL,
            needs=(limits.GLNeed("2d", max(aw, ah), lambda side: (
                       f"settings.lpv_resolution = {n}: its injection atlas is {aw}x{ah}, beyond this GL "
                       f"implementation's largest 2D target, {side} texels")),
                   limits.volume_texture_need(n),
                   limits.storage_need(texel_list, f"settings.rsm_resolution = {s.rsm_resolution}: its texel list")))

    def __init__(self, ctx, settings, grid, label: str, offsets: InjectionOffsets,
                 first_object_id: int | None = None):
        """Its texel list for ``settings.rsm_resolution``, its atlas for
        ``grid`` (the volume's grid: one level's, were the volume a clipmap);
        ``first_object_id`` None injects the DLPV's delta (all four terms), an
        id keeps O's own VPLs (ids from it on) apart, in the atlas's first triple (dvct)."""
        self.grid, self.offsets, self.first_object_id = grid, offsets, first_object_id
        self.compact_pass = CompactPass.shared(ctx)
        self.inject_pass = InjectPass.shared(ctx)
        self.inject_field_pass = InjectFieldPass.shared(ctx)
        self.resolve_pass = ResolvePass.shared(ctx)
        self.texel_list = self.compact_pass.make_list(settings.rsm_resolution, f"{label}.texels")
        self.atlas = Atlas.make(ctx, settings.lpv_resolution, label)

    def inject_real_scene(self, mu_maps) -> None:
        """The atlas holds the whole field of each RSM of ``mu_maps`` (an
        iterable, e.g. ``Renderer.real_scene_maps()``: VPLs and arriving light)."""
        self.atlas.clear()
        for rsm in mu_maps:
            self.inject_field(rsm)

    def inject_field(self, rsm) -> None:
        """One RSM's whole field added to the atlas."""
        self.inject_field_pass.run(rsm=rsm, grid=self.grid, offsets=self.offsets, atlas=self.atlas)

    def begin_frame(self, stage) -> None:
        with stage("inject"):
            self.atlas.clear()

    def light_side(self, stage, maps: LightMaps) -> None:
        self.inject_light(stage, maps)

    def inject_light(self, stage, maps: LightMaps) -> None:
        """The delta of one light's ``maps`` (drawn; a pair no larger than the texel list's) into the atlas."""
        with stage("inject"):
            self.compact_pass.run(rsm_rho=maps.rho, rsm_mu=maps.mu, texel_list=self.texel_list,
                                  points_per_texel=self.inject_pass.points_per_texel(self.first_object_id))
            self.inject_pass.run(rsm_rho=maps.rho, rsm_mu=maps.mu, texel_list=self.texel_list,
                                 grid=self.grid, offsets=self.offsets, atlas=self.atlas,
                                 first_object_id=self.first_object_id)

    def resolve(self, triple, volumes, index: int = 0) -> None:
        """An atlas triple (``atlas.everything`` or ``atlas.indirect``) into field ``index`` of ``volumes``."""
        self.resolve_pass.run(atlas=self.atlas, triple=triple, volumes=volumes, index=index)

    def release(self) -> None:
        self.texel_list.release()
        self.atlas.release()
