"""``dr``: differential rendering restricted to direct light (shadows only).

Real surfaces get the photo plus albedo * (E_rho - E_mu) / pi, both irradiances
shadow-mapped (rho's maps hold O, mu's do not); O is lit directly. No volume,
no bounce: the bound a perfect shadows-only renderer gives
(docs/evaluation.md). The smallest method, and the example of how one is
defined (deltafield.methods.registry).
"""

from __future__ import annotations

from ...gpu.passes.composite import CompositeVariant
from ..base import Renderer


class DRRenderer(Renderer):
    composite_variant = CompositeVariant(receiver_volume=False, shadow_mapped_delta=True, object_volume_light=False)
    keeps_light_side = True

    def camera_side(self, stage, index, light, view, maps):
        with stage("composite"):
            self.shade(light, view, maps, self.gbuffer, rho=True, mu=True, clear=index == 0)

    def relight_real_scene(self, gbuffer_mu):
        # The shadow-mapped direct delta, now at the surfaces O hid.
        self.direct_light(gbuffer_mu, rho_target=self.direct_fbo, mu_target=self.direct_mu_fbo)
