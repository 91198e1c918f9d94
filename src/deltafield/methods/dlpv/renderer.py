"""``dlpv``, the Delta Light Propagation Volume (Franke 2013), and ``dlpv_sm``,
the same volume for the indirect delta with the direct delta from shadow maps.

Per frame, after each light's RSMs: the texels that differ between rho and mu
are compacted and injected into an atlas (two-step: VPLs + at rho's texels and
- at mu's, and the light arriving there), then resolved into the delta volume,
propagated (never clamped; O's cells block it, ``object_occlusion``) and
published as 3D textures. The regular LPV of mu, which lights O together with
the delta's indirect part, depends only on the real scene and the lights: it
is built once (``build_static``).

The delta volume has one field, the indirect delta; ``dlpv`` publishes it
twice, once with the unpropagated direct delta added (what real surfaces read)
and once alone (what lights O). With ``propagate_direct`` the direct delta
propagates too, in a second field.
"""

from __future__ import annotations

import numpy as np

from ...gpu.lpv import SHVolumes
from ...gpu.occlusion import object_opacity
from ...gpu.passes.combine import CombinePass
from ...gpu.passes.composite import CompositeVariant
from ...gpu.passes.propagate import PropagatePass
from ...gpu.passes.publish import PublishPass
from ..base import Renderer
from ..dr.renderer import DRRenderer
from ..injection import RSMInjection
from ..registry import register

VOLUME_SETTINGS = ("propagation_steps", "vpl_offset_cells", "lookup_offset_cells",
                   "object_occlusion", "blocked_bounce", "environment_lights")


def propagate_delta(combine: CombinePass, propagate: PropagatePass, delta: SHVolumes, steps: int, opacity,
                    blocked: SHVolumes | None = None) -> None:
    """Propagate the delta's fields, field 0 blocked by O's ``opacity`` (with two
    fields, field 1 lights O itself and must reach into O's cells).

    ``blocked`` (``blocked_bounce``): a propagated one-field set B (the LPV of
    mu); field 0 becomes P_O(V_0 + V_B) - P(V_B), i.e. it also holds the change
    O's occlusion makes to B's light (by linearity, P_O(V_B) - P(V_B)): the
    real bounce O blocks, in the same single propagation."""
    if blocked is not None:
        if blocked.count != 1 or blocked.resolution != delta.resolution:
            raise ValueError("blocked: a one-field set of the same resolution is needed")
        for buffer in (delta.injected, delta.accum):
            combine.run(source=blocked.injected, target=buffer, target_fields=delta.count, scale=1.0)
    propagate.run(opacity=opacity, volumes=delta, steps=steps, occluded_fields=1)
    if blocked is not None:
        combine.run(source=blocked.accum, target=delta.accum, target_fields=delta.count, scale=-1.0)


class DeltaVolumeFrame(RSMInjection):
    """The volume half of a frame, shared by ``dlpv`` and ``dlpv_sm`` (a mixin
    of Renderer: it fills the hooks of the volume's passes)."""

    propagates_direct_delta = False  # dlpv with propagate_direct: a second field

    def set_up_method(self) -> None:
        ctx, s = self.ctx, self.scene.settings
        self.set_up_injection("delta")
        self.combine_pass = CombinePass.shared(ctx)
        self.propagate_pass = PropagatePass.shared(ctx)
        self.publish_pass = PublishPass.shared(ctx)
        # Published triple 0: what real surfaces read; triple 1: the delta's
        # indirect part, which lights O with the LPV of mu.
        self.delta = SHVolumes(ctx, s.lpv_resolution, 2 if self.propagates_direct_delta else 1, "dlpv", outputs=2)
        # The real scene alone, fixed: its VPLs, propagated once.
        self.lpv_mu = SHVolumes(ctx, s.lpv_resolution, 1, "lpv_mu")
        self.opacity = None
        if s.object_occlusion and self.synthetic:
            alpha = object_opacity(self.grid, self.synthetic_inside)
            if alpha.any():  # O inside the volume: all-zero opacity blocks nothing
                self.opacity = ctx.buffer(np.ascontiguousarray(alpha).tobytes())
                self.opacity.label = "object_opacity"

    def build_static(self) -> None:
        self.inject_real_scene()
        self.resolve(self.atlas.indirect, self.lpv_mu)
        self.propagate_pass.run(opacity=None, volumes=self.lpv_mu, steps=self.scene.settings.propagation_steps)
        self.publish_pass.run(unpropagated=None, volumes=self.lpv_mu)

    def end_light_side(self, stage) -> None:
        s, atlas, delta = self.scene.settings, self.atlas, self.delta
        with stage("inject"):
            if delta.count == 2:  # the direct delta diffuses with the bounce; O reads the bounce alone
                self.resolve(atlas.everything, delta, 0)
                self.resolve(atlas.indirect, delta, 1)
            else:
                self.resolve(atlas.indirect, delta, 0)
        with stage("propagate"):
            blocked = self.lpv_mu if s.blocked_bounce and self.opacity is not None else None
            propagate_delta(self.combine_pass, self.propagate_pass, delta, s.propagation_steps, self.opacity,
                            blocked)
            self.publish_pass.run(unpropagated=self.unpropagated(), volumes=delta)

    def unpropagated(self):
        """Light that joins the published field without propagating (None: none)."""
        return None

    def composite_volumes(self) -> tuple:
        return self.delta, self.lpv_mu

    def volume_dc(self) -> np.ndarray:
        return self.delta.read_published(0)[..., 0]

    def readable(self) -> dict:
        return super().readable() | {
            "delta_volume": lambda: self.delta.read_published(0),
            "delta_indirect_volume": lambda: self.delta.read_published(1),
            "lpv_mu_volume": lambda: self.lpv_mu.read_published(0),
        }

    def release_method(self) -> None:
        self.release_injection()
        for obj in (self.delta, self.lpv_mu, self.opacity):
            if obj is not None:
                obj.release()


@register("dlpv", settings=VOLUME_SETTINGS + ("direct_injection", "propagate_direct"),
          help="the Delta Light Propagation Volume (the paper): direct and indirect delta from the volume")
class DLPVRenderer(DeltaVolumeFrame, Renderer):
    composite_variant = CompositeVariant(receiver_volume=True, shadow_mapped_delta=False, object_volume_light=True)

    @property
    def propagates_direct_delta(self) -> bool:
        return self.scene.settings.propagate_direct

    keeps_light_side = True

    def camera_side(self, stage, index, light, view):
        with stage("composite"):  # O's direct light
            self.shade(light, view, self.gbuffer, rho=True, mu=False, clear=index == 0)

    def unpropagated(self):
        # Light arriving at a surface goes no further: the direct delta joins the
        # published field without propagating.
        if self.delta.count == 2:
            return None
        return self.atlas, self.atlas.everything, self.atlas.indirect


@register("dlpv_sm", settings=VOLUME_SETTINGS,
          help="the DLPV's indirect delta with the direct delta from shadow maps (crisp shadows)")
class DLPVSMRenderer(DeltaVolumeFrame, DRRenderer):
    composite_variant = CompositeVariant(receiver_volume=True, shadow_mapped_delta=True, object_volume_light=True)
