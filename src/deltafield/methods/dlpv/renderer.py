"""``dlpv``, the Delta Light Propagation Volume (Franke 2013), and ``dlpv_sm``,
the same volume for the indirect delta with the direct delta from shadow maps.

Their parts: the RSM injection (``injection.py``; per light, the texels that
differ between rho and mu, two-step: VPLs + at rho's texels and - at mu's, and
the light arriving there) and the :class:`DeltaVolume`, which resolves the
atlas into the delta volume, propagates it (never clamped; O's cells block it,
``object_occlusion``) and publishes it; its LPV of mu, which lights O with the
delta's indirect part, is built once with the lights (``build_static``).

The delta volume has one field, the indirect delta; ``dlpv`` publishes it
twice, once with the unpropagated direct delta added (what real surfaces read)
and once alone (what lights O). With ``propagate_direct`` the direct delta
propagates too, in a second field (docs/radiometry.md has both readings).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ... import limits
from ...gpu.lpv import SHVolumes
from ...gpu.occlusion import object_opacity
from ...gpu.passes.combine import CombinePass
from ...gpu.passes.composite import CompositeVariant
from ...gpu.passes.inject import InjectionOffsets
from ...gpu.passes.propagate import PropagatePass
from ...gpu.passes.publish import PublishPass
from ...limits import MethodCost
from ..base import Renderer
from ..dr.renderer import DRRenderer
from ..injection import RSMInjection
from ..part import Part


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


@dataclass(frozen=True)
class DirectDelta:
    """What the delta volume does with the direct delta (light arriving at surfaces)."""

    fields: int = 1  # 2: it propagates with the bounce, in a second field (dlpv's propagate_direct)
    rho_term: bool = True  # rho's direct term injected: the paper's two-step injection (dlpv's direct_injection)
    unpropagated: bool = False  # it joins the published field without propagating (dlpv, one field)

    @property
    def in_volume(self) -> bool:
        """The volume holds it (dlpv): the delta-only panel reads the volume and draws no light again."""
        return self.fields == 2 or self.unpropagated


class DeltaVolume(Part):
    """The delta volume and the LPV of mu (SHVolumes of ``grid``'s cells), O's
    opacity there, and their passes: each frame the injection's atlas resolved
    into the delta, propagated and published; the LPV of mu once with the lights."""

    @staticmethod
    def cost(scene, fields: int = 1) -> MethodCost:
        s, own = scene.settings, scene.settings.method_settings
        cells = s.lpv_resolution ** 3
        # SHVolumes: injected, accumulation and its ping-pong buffers; rgba32f 3D textures per triple
        delta = 3 * cells * fields * limits.SH_CELL_FIELD + 2 * 3 * cells * limits.RGBA32F
        lpv_mu = 3 * cells * limits.SH_CELL_FIELD + 3 * cells * limits.RGBA32F
        opacity = cells * limits.F32 if own.object_occlusion and scene.synthetic else 0
        volume = cells * fields * limits.SH_CELL_FIELD

        def refusal(block: int) -> str:
            largest = math.ceil((block / (fields * limits.SH_CELL_FIELD)) ** (1.0 / 3.0))
            while largest ** 3 * fields * limits.SH_CELL_FIELD > block:  # the cube root's rounding
                largest -= 1
            return (f"settings.lpv_resolution = {s.lpv_resolution}: the volume's SH storage buffers need "
                    f"{limits.size_text(volume)} each, more than this GL implementation's "
                    f"GL_MAX_SHADER_STORAGE_BLOCK_SIZE, {limits.size_text(block)}: at most lpv_resolution = "
                    f"{largest} with {s.method}{' and propagate_direct' if fields == 2 else ''} here")

        steps = own.propagation_steps * cells * limits.S_PER_CELL_STEP
        return MethodCost(gpu={"volumes: delta, LPV of mu, O's opacity": delta + lpv_mu + opacity},
                          frame_s=steps * fields, set_up_s=steps, needs=(limits.GLNeed("storage", volume, refusal),))

    def __init__(self, ctx, settings, grid, injection: RSMInjection, synthetic_inside: list, direct: DirectDelta):
        """The volumes of ``grid`` (the one grid about O; a clipmap's level, were
        the volume multi-resolution), resolved from ``injection``'s atlas."""
        own = settings.method_settings
        self.settings, self.injection, self.direct = settings, injection, direct
        self.combine_pass = CombinePass.shared(ctx)
        self.propagate_pass = PropagatePass.shared(ctx)
        self.publish_pass = PublishPass.shared(ctx)
        # Published triple 0: what real surfaces read; triple 1: the delta's
        # indirect part, which lights O with the LPV of mu.
        self.delta = SHVolumes(ctx, settings.lpv_resolution, direct.fields, "dlpv", outputs=2)
        # The real scene alone, fixed: its VPLs, propagated once.
        self.lpv_mu = SHVolumes(ctx, settings.lpv_resolution, 1, "lpv_mu")
        self.opacity = None
        if own.object_occlusion and synthetic_inside:
            alpha = object_opacity(grid, synthetic_inside)
            if alpha.any():  # O inside the volume: all-zero opacity blocks nothing
                self.opacity = ctx.buffer(np.ascontiguousarray(alpha).tobytes())
                self.opacity.label = "object_opacity"

    def build_static(self) -> None:
        """The LPV of mu from the atlas as the injection left it (the real scene's whole fields)."""
        self.injection.resolve(self.injection.atlas.indirect, self.lpv_mu)
        steps = self.settings.method_settings.propagation_steps
        self.propagate_pass.run(opacity=None, volumes=self.lpv_mu, steps=steps)
        self.publish_pass.run(unpropagated=None, volumes=self.lpv_mu)

    def end_light_side(self, stage) -> None:
        own, atlas, delta = self.settings.method_settings, self.injection.atlas, self.delta
        with stage("inject"):
            if delta.count == 2:  # the direct delta diffuses with the bounce; O reads the bounce alone
                self.injection.resolve(atlas.everything, delta, 0)
                self.injection.resolve(atlas.indirect, delta, 1)
            else:
                self.injection.resolve(atlas.indirect, delta, 0)
        with stage("propagate"):
            blocked = self.lpv_mu if own.blocked_bounce and self.opacity is not None else None
            propagate_delta(self.combine_pass, self.propagate_pass, delta, own.propagation_steps, self.opacity,
                            blocked)
            # Light arriving at a surface goes no further: with one field the
            # direct delta joins the published field without propagating.
            unpropagated = (atlas, atlas.everything, atlas.indirect) if self.direct.unpropagated else None
            self.publish_pass.run(unpropagated=unpropagated, volumes=delta)

    def readable(self) -> dict:
        return {
            "delta_volume": lambda: self.delta.read_published(0),
            "delta_indirect_volume": lambda: self.delta.read_published(1),
            "lpv_mu_volume": lambda: self.lpv_mu.read_published(0),
        }

    def release(self) -> None:
        for obj in (self.delta, self.lpv_mu, self.opacity):
            if obj is not None:
                obj.release()


class DLPVRenderer(Renderer):
    """The paper's: the direct and the indirect delta from the volume, O lit
    directly by its shadow maps and indirectly by the volumes."""

    composite_variant = CompositeVariant(receiver_volume=True, shadow_mapped_delta=False, object_volume_light=True)
    keeps_light_side = True

    @classmethod
    def direct_delta(cls, settings) -> DirectDelta:
        own = settings.method_settings
        return DirectDelta(fields=2 if own.propagate_direct else 1, rho_term=own.direct_injection == "two_step",
                           unpropagated=not own.propagate_direct)

    @classmethod
    def cost(cls, scene) -> MethodCost:
        direct = cls.direct_delta(scene.settings)
        return RSMInjection.cost(scene) + DeltaVolume.cost(scene, direct.fields) + \
            MethodCost(delta_panel_relights=not direct.in_volume)

    def set_up_method(self) -> None:
        s = self.scene.settings
        own, direct = s.method_settings, self.direct_delta(s)
        self.injection = RSMInjection(self.ctx, s, self.grid, "delta",
                                      InjectionOffsets(own.vpl_offset_cells, own.lookup_offset_cells, direct.rho_term))
        self.volume = DeltaVolume(self.ctx, s, self.grid, self.injection, self.synthetic_inside, direct)
        self.parts = [self.injection, self.volume]

    def build_static(self) -> None:
        self.injection.inject_real_scene(self.real_scene_maps())
        self.volume.build_static()

    def camera_side(self, stage, index, light, view, maps):
        with stage("composite"):  # O's direct light
            self.shade(light, view, maps, self.gbuffer, rho=True, mu=False, clear=index == 0)

    def composite_volumes(self) -> tuple:
        return self.volume.delta, self.volume.lpv_mu

    def volume_lookup_offset_cells(self) -> float:
        return self.scene.settings.method_settings.lookup_offset_cells

    def volume_dc(self) -> np.ndarray:
        return self.volume.delta.read_published(0)[..., 0]


class DLPVSMRenderer(DLPVRenderer):
    """The DLPV with the direct delta from shadow maps, ``dr``'s: the volume
    holds the indirect delta alone."""

    composite_variant = CompositeVariant(receiver_volume=True, shadow_mapped_delta=True, object_volume_light=True)

    @classmethod
    def direct_delta(cls, settings) -> DirectDelta:
        return DirectDelta()

    # dr's direct delta: each light shades the G-buffer with both maps, and the
    # delta-only panel shades the surfaces O hid.
    camera_side = DRRenderer.camera_side
    relight_real_scene = DRRenderer.relight_real_scene
