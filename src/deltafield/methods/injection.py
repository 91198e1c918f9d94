"""The RSM injection shared by the volume methods (``dlpv``, ``dlpv_sm``,
``dvct``): a mixin of Renderer that owns the compaction list and the atlas.

* ``inject_real_scene`` (set-up): every light's RSM of mu, its whole field, into
  the atlas (the real scene's VPLs and arriving light);
* per frame, ``begin_frame`` clears the atlas and ``inject_light`` adds one
  light's delta (the compacted texels that differ between rho and mu);
* ``resolve`` moves an atlas triple into a field of an SHVolumes.
"""

from __future__ import annotations

from ..gpu.lpv import Atlas
from ..gpu.passes.compact import CompactPass
from ..gpu.passes.inject import InjectFieldPass, InjectPass
from ..gpu.passes.resolve import ResolvePass


class RSMInjection:
    def set_up_injection(self, label: str) -> None:
        ctx, s = self.ctx, self.scene.settings
        self.compact_pass = CompactPass.shared(ctx)
        self.inject_pass = InjectPass.shared(ctx)
        self.inject_field_pass = InjectFieldPass.shared(ctx)
        self.resolve_pass = ResolvePass.shared(ctx)
        self.texel_list = self.compact_pass.make_list(s.rsm_resolution, f"{label}.texels")
        self.atlas = Atlas.make(ctx, s.lpv_resolution, label)

    def inject_real_scene(self) -> None:
        """The atlas holds every light's whole field of mu (VPLs and arriving light)."""
        self.atlas.clear()
        for light, view in zip(self.scene.lights, self.views):
            self.rsm_pass.run(meshes=self.real, light=light, view=view, rsm=self.rsm_mu)
            self.inject_field_pass.run(rsm=self.rsm_mu, grid=self.grid, settings=self.scene.settings,
                                       atlas=self.atlas)

    def begin_frame(self, stage) -> None:
        with stage("inject"):
            self.atlas.clear()

    def light_side(self, stage, index, light, view) -> None:
        self.inject_light(stage)

    # False: the DLPV's delta (all four terms); dvct keeps O's own VPLs apart.
    split_object_vpls = False

    def inject_light(self, stage, rsm_rho=None, rsm_mu=None) -> None:
        """This light's delta into the atlas (its RSMs are in place; by default
        ``self.rsm_rho`` and ``self.rsm_mu``, or another pair no larger)."""
        first_object_id = len(self.real) + 1 if self.split_object_vpls else None
        rsm_rho = self.rsm_rho if rsm_rho is None else rsm_rho
        rsm_mu = self.rsm_mu if rsm_mu is None else rsm_mu
        with stage("inject"):
            self.compact_pass.run(rsm_rho=rsm_rho, rsm_mu=rsm_mu, texel_list=self.texel_list,
                                  points_per_texel=self.inject_pass.points_per_texel(first_object_id))
            self.inject_pass.run(rsm_rho=rsm_rho, rsm_mu=rsm_mu, texel_list=self.texel_list,
                                 grid=self.grid, settings=self.scene.settings, atlas=self.atlas,
                                 first_object_id=first_object_id)

    def resolve(self, triple, volumes, index: int = 0) -> None:
        self.resolve_pass.run(atlas=self.atlas, triple=triple, volumes=volumes, index=index)

    def release_injection(self) -> None:
        self.texel_list.release()
        self.atlas.release()
