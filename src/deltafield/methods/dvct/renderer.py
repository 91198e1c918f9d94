"""``dvct``: delta voxel cone tracing, the default method: ``dr``'s direct
delta (shadow maps, soft for a light with an angular radius) and the indirect
delta gathered at every receiver by cones through volumes on the volume's grid.

Its parts: the RSM injection (per light, the texels that differ between rho and
mu, O's own VPLs apart: their light leaves O outwards and O's cells must not
block it) and the :class:`~.volumes.VoxelScene` (the real scene's and O's
extinction, the real scene's, the delta's and O's emission, packed with mip
chains for the cones). The real scene's emission is the static part
(``build_static``: mu's VPLs, an environment's surfels, their second bounce, or
the photo's radiance where the camera sees). Each cone is marched once for rho
and mu together; the gather runs at about one pixel per volume cell on screen
and is upsampled by depth and normal. docs/radiometry.md, "Delta cone tracing",
has the radiometry, ``oracle/cones.py`` the tests' oracle, docs/evaluation.md
the measurements.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ... import limits
from ...errors import InputError
from ...gpu.lpv import grid_for
from ...gpu.passes.cone_gather import UNFILLED_HEADER, ConeGatherPass
from ...gpu.passes.inject import InjectionOffsets
from ...gpu.passes.surfel_light import SurfelLightPass, sample_surfels
from ...limits import MethodCost
from ...scene.environment import cone_half_angle_rad
from .. import photo_radiance
from ..base import read_rgb
from ..dr.renderer import DRRenderer
from ..injection import RSMInjection
from ..light_maps import LightMaps
from .volumes import ConeVolumes, VoxelScene, environment_texture

# Surfels per side of the environment's "RSM": 128^2, half on the real surfaces
# inside the volume (both sides of 4096 points), half on O.
SURFEL_RESOLUTION = 128


def second_bounce_surfel_side(settings) -> int:
    """Surfels per side for the real scene's second bounce: the volume's cells per
    edge (a quarter of them points on the real surfaces, both sides), at most
    SURFEL_RESOLUTION: the second bounce is smooth, and more surfels cost every
    set-up, which the viewer pays each time O moves (docs/radiometry.md, "The
    real scene's second bounce", has what was measured)."""
    return min(settings.lpv_resolution, SURFEL_RESOLUTION, settings.rsm_resolution)


# The largest automatic gather scale (pixels per gather pixel along each axis).
MAX_GATHER_SCALE = 16


def gather_scale(scene, grid) -> int:
    """``dvct_gather_scale``, with ``auto`` resolved: the size in pixels of a volume
    cell at the volume's far side (its centre's distance plus half its diagonal),
    1 to MAX_GATHER_SCALE. The indirect delta varies no faster than the cells,
    so one gather per cell loses nothing the upsampling keeps (docs/performance.md
    has the errors measured at one per cell and at two)."""
    setting = scene.settings.method_settings.gather_scale
    if setting != "auto":
        return int(setting)
    half_diagonal = 0.5 * np.sqrt(3.0) * grid.cell_size_m * grid.resolution
    centre = grid.origin_world + 0.5 * grid.cell_size_m * grid.resolution
    far_m = float(np.linalg.norm(centre - scene.camera.centre_world)) + half_diagonal
    cell_px = min(scene.camera.fx, scene.camera.fy) * grid.cell_size_m / far_m
    return int(np.clip(np.floor(cell_px), 1, MAX_GATHER_SCALE))


class DVCTRenderer(DRRenderer):
    """``dr``'s direct delta, and the indirect delta gathered by cones: its parts
    are the RSM injection (each light's delta, O's own VPLs apart) and the
    :class:`VoxelScene` the cones read; the gather is its camera side."""

    reads_environment = True

    def split_environment(self, environment):
        """The environment's compact sources as shadow-mapped lights (their
        shadows and bounce as a point light's), the rest for the cones."""
        self._whole_environment = environment  # for a photo rendered of the real scene (render_real_scene)
        own = self.scene.settings.method_settings
        return environment.compact_sources(own.environment_sources, cone_half_angle_rad(own.cones))

    @classmethod
    def environment_light_count(cls, settings) -> int:
        return settings.method_settings.environment_sources  # a frame's; the photo's median cut is drawn once

    def photo_lights(self) -> list:
        """Lit by an environment, a photo rendered of the real scene takes its
        median cut into ``environment_lights`` lights, as the other methods light
        it (the compact sources and the cones give the delta, not the
        environment's whole direct light)."""
        if self.scene.environment is None:
            return self.scene.lights
        return list(self.scene.lights[:self._point_light_count]) + self._whole_environment.point_lights(
            self.scene.settings.environment_lights)

    @classmethod
    def cost(cls, scene) -> MethodCost:
        s, own, cam = scene.settings, scene.settings.method_settings, scene.camera
        n, pixels = s.lpv_resolution, cam.width * cam.height
        environment = getattr(scene, "environment", None) is not None
        surfel_side = min(SURFEL_RESOLUTION, s.rsm_resolution)
        # Made and freed at set-up, never two at once: the environment's surfels (3 rgba32f maps) while it
        # lights them; with real_radiance "photo", the photo's RSM, then a light's without what the camera
        # sees; the second bounce's surfels, their RSM pair and a black environment texel.
        bounce_side = second_bounce_surfel_side(s)
        temporaries = [3 * surfel_side ** 2 * limits.RGBA32F if environment else 0]
        if own.real_radiance == "photo":
            temporaries.append(max(max(cam.width, cam.height) ** 2, s.rsm_resolution ** 2) * limits.RSM_TEXEL)
        elif own.real_bounces == 2:
            temporaries.append(3 * bounce_side ** 2 * limits.RGBA32F + 2 * bounce_side ** 2 * limits.RSM_TEXEL
                               + 3 * limits.F32)
        scale = gather_scale(scene, grid_for(scene))
        unfilled = 4 * (UNFILLED_HEADER.size + pixels)  # the pixels the upsampling leaves: room for every one
        # scale > 1: the reduced-resolution target, and the list of the pixels the upsampling leaves unfilled
        low = 0 if scale == 1 else -(-cam.width // scale) * -(-cam.height // scale) * limits.RGBA32F + unfilled
        surfel_rsms = 2 * surfel_side ** 2 * limits.RSM_TEXEL if environment else 0  # the environment's bounce
        needs = () if scale == 1 else (limits.storage_need(
            unfilled, f"camera {cam.width}x{cam.height}: dvct's list of the pixels its upsampling leaves to their "
            "own cones", ": a smaller camera, or settings.dvct_gather_scale = 1"),)
        return RSMInjection.cost(scene) + VoxelScene.cost(scene) + MethodCost(
            gpu={"dvct: gather targets, the environment's surfel RSMs": pixels * limits.RGBA32F + low + surfel_rsms},
            largest_temporary=max(temporaries),
            gather_s=pixels / scale ** 2 * own.cones * n * limits.S_PER_GATHER_CONE_CELL, needs=needs)

    def set_up_method(self) -> None:
        ctx, s, grid = self.ctx, self.scene.settings, self.grid
        own = s.method_settings
        if own.real_radiance == "photo" and self.scene.render_background:
            raise InputError(f"{self.scene.source}: settings.dvct_real_radiance: \"photo\" needs a photo "
                             "(background.image); this scene's background is a render of its real scene")
        self.injection = RSMInjection(ctx, s, grid, "dvct", InjectionOffsets.vpls_only(own.vpl_offset_cells),
                                      first_object_id=len(self.real) + 1)
        self.gather_pass = ConeGatherPass.shared(ctx)
        self.voxels = VoxelScene(ctx, s, grid, self.scene.real, self.synthetic_inside, self.scene.environment,
                                 self.injection)
        self.parts = [self.injection, self.voxels]
        self.gather_targets = self.gather_pass.make_targets(self.gbuffer.size, self.direct_tex,
                                                            gather_scale(self.scene, grid))
        self.surfel_light = None if self.scene.environment is None else self._light_surfels()

    @property
    def volumes(self) -> ConeVolumes:
        """The cones' volumes (its VoxelScene's)."""
        return self.voxels.volumes

    def _light_surfels(self) -> LightMaps:
        """The environment's first bounce: surfels lit by the cones, as an RSM pair
        of rho and mu (gpu/passes/surfel_light.py), made when O is placed."""
        s, grid = self.scene.settings, self.grid
        own = s.method_settings
        light_pass = SurfelLightPass.shared(self.ctx)
        r = min(SURFEL_RESOLUTION, s.rsm_resolution)
        surfels = light_pass.upload(*sample_surfels(self.scene.real, self.synthetic_inside, grid.origin_world,
                                                    grid.max_world, r), "dvct.surfels")
        pair = LightMaps(self.rsm_pass.make_targets(r, "dvct.surfels.rho"),
                         self.rsm_pass.make_targets(r, "dvct.surfels.mu"))
        light_pass.run(surfels=surfels, grid=grid, volumes=self.volumes, rsm_rho=pair.rho, rsm_mu=pair.mu,
                       cone_count=own.cones, start_cells=own.start_cells, object_opacity=own.object_opacity,
                       first_object_id=len(self.real) + 1)
        surfels.release()
        return pair

    def build_static(self) -> None:
        """The real scene's emission: every light's VPLs of mu, and the
        environment's (its surfels in mu), and their second bounce
        (``dvct_real_bounces``), once. With ``dvct_real_radiance =
        "photo"`` the surfaces the camera sees emit what the photo measured
        instead, and the modelled VPLs only where the camera does not see
        (:mod:`deltafield.methods.photo_radiance`)."""
        own = self.scene.settings.method_settings
        self.voxels.published()  # the last frame's delta, before the atlas is taken for the real scene
        if own.real_radiance == "photo":
            self._inject_photo_radiance()
        else:
            self.injection.inject_real_scene(self.real_scene_maps())
            if self.surfel_light is not None:
                self.injection.inject_field(self.surfel_light.mu)
        self.voxels.publish_real()
        if own.real_radiance == "model" and own.real_bounces == 2:
            self._inject_second_bounce()

    def _inject_second_bounce(self) -> None:
        """The real scene's first bounce (the packs as built) gathered by the cones
        at surfels on the real surfaces, reflected by their albedos and added to
        the real scene's emission. The environment is black for it: its own light
        on the surfels is already the first bounce (``surfel_light``)."""
        s, grid = self.scene.settings, self.grid
        own = s.method_settings
        light_pass = SurfelLightPass.shared(self.ctx)
        r = second_bounce_surfel_side(s)
        # Only mu's light is taken: real surfels alone, seeded apart from the environment's.
        surfels = light_pass.upload(*sample_surfels(self.scene.real, [], grid.origin_world, grid.max_world, r, seed=1),
                                    "dvct.bounce_surfels")
        black = environment_texture(self.ctx, None, own.cones)
        pair = LightMaps(self.rsm_pass.make_targets(r, "dvct.bounce.rho"),
                         self.rsm_pass.make_targets(r, "dvct.bounce.mu"))
        try:
            light_pass.run(surfels=surfels, grid=grid, volumes=dataclasses.replace(self.volumes, environment=black),
                           rsm_rho=pair.rho, rsm_mu=pair.mu, cone_count=own.cones, start_cells=own.start_cells,
                           object_opacity=own.object_opacity, first_object_id=len(self.real) + 1, emission=True)
            self.injection.inject_field(pair.mu)  # onto the first
        finally:
            for obj in (surfels, black, *pair):
                obj.release()
        self.voxels.publish_real()

    def _inject_photo_radiance(self) -> None:
        with self._real_scene_gbuffer("photo_radiance") as gbuffer_mu:
            seen = photo_radiance.CameraView.of(self, gbuffer_mu)
        self.injection.atlas.clear()
        with photo_radiance.photo_rsm(self.rsm_pass, seen) as photo:
            self.injection.inject_field(photo)
        for rsm in self.real_scene_maps():
            self._inject_unseen(rsm, seen)
        if self.surfel_light is not None:
            self._inject_unseen(self.surfel_light.mu, seen)

    def _inject_unseen(self, rsm, seen) -> None:
        """``rsm``'s whole field into the atlas but the texels the camera sees."""
        copy = self.rsm_pass.make_targets(rsm.resolution, "dvct.unseen")
        try:
            photo_radiance.copy_unseen(rsm, seen, copy)
            self.injection.inject_field(copy)
        finally:
            copy.release()

    # -- per frame ------------------------------------------------------------
    def end_light_side(self, stage) -> None:
        if self.surfel_light is not None:
            self.injection.inject_light(stage, self.surfel_light)  # the environment's bounce, as one more light's
        super().end_light_side(stage)  # the parts': the cones' packs

    def end_camera_side(self, stage) -> None:
        with stage("composite"):
            self.gather(self.gbuffer)

    def gather(self, gbuffer) -> None:
        own = self.scene.settings.method_settings
        self.gather_pass.run(gbuffer=gbuffer, grid=self.grid, volumes=self.volumes, targets=self.gather_targets,
                             cone_count=own.cones, start_cells=own.start_cells,
                             object_opacity=own.object_opacity, first_object_id=len(self.real) + 1)

    def relight_real_scene(self, gbuffer_mu) -> None:
        super().relight_real_scene(gbuffer_mu)
        self.gather(gbuffer_mu)

    def volume_dc(self) -> np.ndarray:
        return self.voxels.volume_dc()

    def readable(self) -> dict:
        return super().readable() | {"cone_gather": lambda: read_rgb(self.gather_targets.gather)}

    def release_method(self) -> None:
        for rsm in self.surfel_light or ():
            rsm.release()
        super().release_method()  # the parts'
        self.gather_targets.release()
