"""The direct light of the camera's pixels (:class:`DirectLight`), a part every
renderer holds: the irradiance targets of rho and mu, into which the shade pass
adds each light's, shadow-mapped with that light's maps (``LightMaps``: rho's
map holds O, mu's does not), and what it keeps of a soft light's screen box
until the camera moves (docs/radiometry.md, "Soft lights").
"""

from __future__ import annotations

import numpy as np

from ..gpu.passes.rsm import is_soft
from ..gpu.passes.shade import ShadePass, SoftBounds, soft_shading_bounds
from .light_maps import LightMaps


class DirectLight:
    def __init__(self, ctx, size: tuple[int, int], rsm_resolution: int, object_points_world, scene_box):
        """Targets of ``size``; O's points (world, or None) and the scene's box
        bound where O can change a soft light's shade."""
        self.shade_pass = ShadePass.shared(ctx)
        self.size, self.rsm_resolution = size, rsm_resolution
        self.object_points_world, self.scene_box = object_points_world, scene_box
        self.rho_tex, self.rho_fbo = self.shade_pass.make_target(size)
        self.mu_tex, self.mu_fbo = self.shade_pass.make_target(size, "direct_irradiance_mu")
        self.pair_fbo = self.shade_pass.make_pair_target(self.rho_tex, self.mu_tex)
        self.forget_soft_bounds()

    def shade(self, light, view, maps: LightMaps, gbuffer, rho: bool, mu: bool, clear: bool,
              clip_from_world) -> None:
        """``gbuffer``'s pixels (seen through ``clip_from_world``) shaded with
        ``maps.rho`` into rho's target and with ``maps.mu`` into mu's; both at
        once in one pass (a soft light's within the box O can change)."""
        if rho and mu:
            self.shade_pass.run(gbuffer=gbuffer, light=light, view=view, shadow_map=maps.rho.depth,
                                shadow_map_mu=maps.mu.depth, exit_depth=maps.rho.exit_depth,
                                exit_depth_mu=maps.mu.exit_depth, irradiance=self.pair_fbo, clear=clear,
                                soft_bounds=self.soft_bounds(light, view, clip_from_world) if is_soft(light) else None)
            return
        for wanted, rsm, target in ((rho, maps.rho, self.rho_fbo), (mu, maps.mu, self.mu_fbo)):
            if wanted:
                self.shade_one(light, view, rsm, gbuffer, target, clear)

    def shade_one(self, light, view, rsm, gbuffer, target, clear: bool) -> None:
        """``gbuffer``'s pixels shaded with one map (``rsm``) into the framebuffer ``target``."""
        self.shade_pass.run(gbuffer=gbuffer, light=light, view=view, shadow_map=rsm.depth,
                            exit_depth=rsm.exit_depth, irradiance=target, clear=clear)

    def soft_bounds(self, light, view, clip_from_world) -> SoftBounds:
        """Where O can change this soft light's paired shade, kept per view until
        the camera moves (O and the lights moving make new views)."""
        kept = self._soft_bounds_kept.get(id(view))
        if kept is None or kept[0] is not view or kept[1] is not clip_from_world:
            bounds = soft_shading_bounds(view, float(np.tan(np.radians(light.angular_radius_deg))),
                                         self.rsm_resolution, self.object_points_world, self.scene_box,
                                         clip_from_world, self.size)
            kept = self._soft_bounds_kept[id(view)] = (view, clip_from_world, bounds)
        return kept[2]

    def forget_soft_bounds(self) -> None:
        """New lights: new views."""
        self._soft_bounds_kept: dict = {}  # id(view) -> (view, clip_from_world, SoftBounds)

    @staticmethod
    def clear(*targets) -> None:
        """Zero irradiance in each framebuffer of ``targets`` (no light drew into them)."""
        for fbo in targets:
            fbo.clear(0.0, 0.0, 0.0, 0.0)

    def release(self) -> None:
        for obj in (self.pair_fbo, self.rho_tex, self.rho_fbo, self.mu_tex, self.mu_fbo):
            obj.release()
