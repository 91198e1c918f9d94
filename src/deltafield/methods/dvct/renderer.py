"""``dvct``: delta voxel cone tracing, the default method (docs/evaluation.md
measures it; docs/radiometry.md, "Delta cone tracing", has its radiometry).

The direct delta is ``dr``'s (shadow maps, soft for a light with an angular
radius). The indirect delta is gathered at every receiver by cones through
volumes on the LPV grid (``oracle/cones.py`` has the radiometry and is the
tests' oracle):

* the real scene's extinction, voxelized from the real meshes once, and O's
  cells, filled inside, read by coverage or extinction (``dvct_object_opacity``);
* the real scene's emission: the VPLs of mu's RSMs, and an environment's surfels,
  and (``dvct_real_bounces`` 2) their light gathered once more at real surfels,
  built once with the lights (``build_static``); or, with ``dvct_real_radiance
  = "photo"``, the photo's radiance where the camera sees (``photo_radiance``);
* the delta's emission: the RSM texels that differ between rho and mu, O's lit
  surface + and the real surface O shadows - (compacted and injected each
  frame, not propagated), O's own apart: its light leaves O's surface outwards
  and O's cells must not block it.

The cones read them packed (``cone_pack``: band-1 emission and extinction, with
mip chains). Each cone is marched once for rho and mu together; real receivers
get the difference, so the bounce O blocks between real surfaces, the bounce it
removes and its own bounce are all there; O's receivers get rho's gather. An
environment light's compact sources become shadow-mapped lights
(``split_environment``); the rest is where the cones end, its bounce from
surfels lit by the same cones. The gather runs at about one pixel per volume
cell on screen (``gather_scale``) and is upsampled by depth and normal.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ...errors import InputError
from ...gpu.lpv import SHVolumes
from ...gpu.occlusion import fill_enclosed, object_opacity
from ...gpu.passes.cone_gather import ConeGatherPass
from ...gpu.passes.cone_pack import DELTA_PACKS, REAL_PACKS, ConePackPass, make_packs
from ...gpu.passes.publish import PublishPass
from ...gpu.passes.surfel_light import SurfelLightPass, sample_surfels
from ...oracle.cones import OBJECT_CELL_OPTICAL_DEPTH, coverage, extinction
from ...scene.environment import cone_half_angle_rad
from .. import photo_radiance
from ..base import read_rgb
from ..dr.renderer import DRRenderer
from ..injection import RSMInjection
from ..registry import register


@dataclass
class ConeVolumes:
    """The cones' volumes: extinction (1/m) of the real scene and of O (3D
    textures with mip chains), and the emission (SH intensity per cell) of the
    real scene, of the delta on the real surfaces and of O's own surface; what
    the cones read of them, packed with mip chains; and the environment's
    radiance prefiltered to the cones' aperture (a 2D world lat-long texture,
    black without an environment light)."""

    sigma_real: object
    sigma_object: object
    real: SHVolumes
    delta: SHVolumes
    object: SHVolumes
    environment: object
    # What the cones read of the above (gpu/passes/cone_pack.py): made from them.
    real_pack: list = field(default_factory=list)
    delta_pack: list = field(default_factory=list)

    def release(self) -> None:
        for obj in (self.sigma_real, self.sigma_object, self.real, self.delta, self.object, self.environment,
                    *self.real_pack, *self.delta_pack):
            obj.release()


# Surfels per side of the environment's "RSM": 128^2, half on the real surfaces
# inside the volume (both sides of 4096 points), half on O.
SURFEL_RESOLUTION = 128


def second_bounce_surfel_side(settings) -> int:
    """Surfels per side for the real scene's second bounce: the volume's cells per
    edge (a quarter of them points on the real surfaces, both sides), at most
    SURFEL_RESOLUTION. The second bounce is smooth: on the four evaluation scenes
    32^2 (at 32^3 cells) gave the errors of 64^2 and 128^2 within 0.006, and 128^2
    cost 280 ms of every set-up on the demo at 640 x 480, which the viewer pays
    each time O moves (docs/performance.md, "Viewer")."""
    return min(settings.lpv_resolution, SURFEL_RESOLUTION, settings.rsm_resolution)


# The largest automatic gather scale (pixels per gather pixel along each axis).
MAX_GATHER_SCALE = 16


def gather_scale(scene, grid) -> int:
    """``dvct_gather_scale``, with ``auto`` resolved: the size in pixels of a volume
    cell at the volume's far side (its centre's distance plus half its diagonal),
    1 to MAX_GATHER_SCALE. The indirect delta varies no faster than the cells,
    so one gather per cell loses nothing the upsampling keeps (docs/evaluation.md:
    one per 8 pixels at 320 x 240, about a cell there, gave the same errors as
    one per 4; one per 16, two cells, did not)."""
    setting = scene.settings.dvct_gather_scale
    if setting != "auto":
        return int(setting)
    half_diagonal = 0.5 * np.sqrt(3.0) * grid.cell_size_m * grid.resolution
    centre = grid.origin_world + 0.5 * grid.cell_size_m * grid.resolution
    far_m = float(np.linalg.norm(centre - scene.camera.centre_world)) + half_diagonal
    cell_px = min(scene.camera.fx, scene.camera.fy) * grid.cell_size_m / far_m
    return int(np.clip(np.floor(cell_px), 1, MAX_GATHER_SCALE))


def cell_texture(ctx, label: str, cells: np.ndarray):
    """One float per cell ((z, y, x) array) as a 3D texture, level 0 only: the packs
    read it cell by cell and have their own mip chains."""
    import moderngl

    texture = ctx.texture3d(cells.shape[::-1], 1, np.ascontiguousarray(cells, dtype=np.float32).tobytes(),
                            dtype="f4")
    texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
    texture.label = label
    return texture


def environment_texture(ctx, environment, cone_count: int):
    """The environment as the cones see it (black, 1 texel, without one)."""
    import moderngl

    if environment is None:
        texture = ctx.texture((1, 1), 3, np.zeros(3, np.float32).tobytes(), dtype="f4")
    else:
        radiance = environment.prefiltered_latlong(cone_half_angle_rad(cone_count)).astype(np.float32)
        texture = ctx.texture((radiance.shape[1], radiance.shape[0]), 3, np.ascontiguousarray(radiance).tobytes(),
                              dtype="f4")
    texture.filter = (moderngl.LINEAR, moderngl.LINEAR)
    texture.repeat_x, texture.repeat_y = True, False
    texture.label = "dvct.environment"
    return texture


@register("dvct", settings=("vpl_offset_cells", "dvct_cones", "dvct_start_cells", "dvct_gather_scale",
                            "dvct_object_opacity", "dvct_environment_sources", "dvct_real_radiance", "dvct_real_bounces",
                            "environment_lights"),
          help="delta voxel cone tracing: dr's shadows plus the indirect delta (O's bounce, the bounce it "
               "removes and the bounce it blocks) gathered by cones through the real scene's and the delta's "
               "volumes")
class DVCTRenderer(RSMInjection, DRRenderer):
    split_object_vpls = True
    reads_environment = True

    def split_environment(self, environment):
        """The environment's compact sources as shadow-mapped lights (their
        shadows and bounce as a point light's), the rest for the cones."""
        self._whole_environment = environment  # for a photo rendered of the real scene (render_real_scene)
        s = self.scene.settings
        return environment.compact_sources(s.dvct_environment_sources, cone_half_angle_rad(s.dvct_cones))

    @classmethod
    def environment_light_count(cls, settings) -> int:
        return settings.dvct_environment_sources  # a frame's; the photo's median cut is drawn once

    def photo_lights(self) -> list:
        """Lit by an environment, a photo rendered of the real scene takes its
        median cut into ``environment_lights`` lights, as the other methods light
        it (the compact sources and the cones give the delta, not the
        environment's whole direct light)."""
        if self.scene.environment is None:
            return self.scene.lights
        return list(self.scene.lights[:self._point_light_count]) + self._whole_environment.point_lights(
            self.scene.settings.environment_lights)

    def set_up_method(self) -> None:
        ctx, s, grid = self.ctx, self.scene.settings, self.grid
        if s.dvct_real_radiance == "photo" and self.scene.render_background:
            raise InputError(f"{self.scene.source}: settings.dvct_real_radiance: \"photo\" needs a photo "
                             "(background.image); this scene's background is a render of its real scene")
        self.set_up_injection("dvct")
        self.publish_pass = PublishPass.shared(ctx)
        self.gather_pass = ConeGatherPass.shared(ctx)
        n = grid.resolution
        # Extinction (1/m) of the real scene; O's cells, filled inside, as extinction
        # or as coverage (dvct_object_opacity; cones.glsl reads it accordingly).
        opacity_object = fill_enclosed(object_opacity(grid, self.synthetic_inside))
        sigma = {"real": extinction(object_opacity(grid, self.scene.real), grid.cell_size_m).astype(np.float32),
                 "object": (extinction(opacity_object, grid.cell_size_m, OBJECT_CELL_OPTICAL_DEPTH)
                            if s.dvct_object_opacity == "extinction"
                            else coverage(opacity_object)).astype(np.float32)}
        self.volumes = ConeVolumes(
            cell_texture(ctx, "dvct.sigma_real", sigma["real"]),
            cell_texture(ctx, "dvct.sigma_object", sigma["object"]),
            SHVolumes(ctx, n, 1, "dvct.real"),
            SHVolumes(ctx, n, 1, "dvct.delta"),
            SHVolumes(ctx, n, 1, "dvct.object"),
            environment_texture(ctx, self.scene.environment, s.dvct_cones))
        self.pack_pass = ConePackPass.shared(ctx)
        self.volumes.real_pack = make_packs(ctx, n, REAL_PACKS, "dvct.real_pack")
        self.volumes.delta_pack = make_packs(ctx, n, DELTA_PACKS, "dvct.delta_pack")
        self.atlas.clear()
        self._emission_published = True  # the delta and O's volumes: empty, as the atlas
        for part, packs in (("real", self.volumes.real_pack), ("delta", self.volumes.delta_pack)):
            # the extinction; no emission yet
            self.pack_pass.run(volumes=self.volumes, packs=packs, part=part, atlas=self.atlas)
        self.gather_targets = self.gather_pass.make_targets(self.gbuffer.size, self.direct_tex,
                                                            gather_scale(self.scene, grid))
        self.surfel_light = None if self.scene.environment is None else self._light_surfels()

    def _light_surfels(self):
        """The environment's first bounce: surfels lit by the cones, as an RSM pair
        of rho and mu (gpu/passes/surfel_light.py), made when O is placed."""
        s, grid = self.scene.settings, self.grid
        light_pass = SurfelLightPass.shared(self.ctx)
        r = min(SURFEL_RESOLUTION, s.rsm_resolution)
        surfels = light_pass.upload(*sample_surfels(self.scene.real, self.synthetic_inside, grid.origin_world,
                                                    grid.max_world, r), "dvct.surfels")
        pair = (self.rsm_pass.make_targets(r, "dvct.surfels.rho"), self.rsm_pass.make_targets(r, "dvct.surfels.mu"))
        light_pass.run(surfels=surfels, grid=grid, volumes=self.volumes, rsm_rho=pair[0], rsm_mu=pair[1],
                       cone_count=s.dvct_cones, start_cells=s.dvct_start_cells, object_opacity=s.dvct_object_opacity,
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
        s = self.scene.settings
        self._published_emission()  # the last frame's delta, before the atlas is taken for the real scene
        if s.dvct_real_radiance == "photo":
            self._inject_photo_radiance()
        else:
            self.inject_real_scene()
            if self.surfel_light is not None:
                self.inject_field_pass.run(rsm=self.surfel_light[1], grid=self.grid, settings=s, atlas=self.atlas)
        self._publish(self.volumes.real)
        self.pack_pass.run(volumes=self.volumes, packs=self.volumes.real_pack, part="real")
        if s.dvct_real_radiance == "model" and s.dvct_real_bounces == 2:
            self._inject_second_bounce()

    def _inject_second_bounce(self) -> None:
        """The real scene's first bounce (the packs as built) gathered by the cones
        at surfels on the real surfaces, reflected by their albedos and added to
        the real scene's emission. The environment is black for it: its own light
        on the surfels is already the first bounce (``surfel_light``)."""
        s, grid = self.scene.settings, self.grid
        light_pass = SurfelLightPass.shared(self.ctx)
        r = second_bounce_surfel_side(s)
        # Only mu's light is taken: real surfels alone, seeded apart from the environment's.
        surfels = light_pass.upload(*sample_surfels(self.scene.real, [], grid.origin_world, grid.max_world, r, seed=1),
                                    "dvct.bounce_surfels")
        black = environment_texture(self.ctx, None, s.dvct_cones)
        pair = (self.rsm_pass.make_targets(r, "dvct.bounce.rho"), self.rsm_pass.make_targets(r, "dvct.bounce.mu"))
        try:
            light_pass.run(surfels=surfels, grid=grid, volumes=dataclasses.replace(self.volumes, environment=black),
                           rsm_rho=pair[0], rsm_mu=pair[1], cone_count=s.dvct_cones, start_cells=s.dvct_start_cells,
                           object_opacity=s.dvct_object_opacity, first_object_id=len(self.real) + 1, emission=True)
            self.inject_field_pass.run(rsm=pair[1], grid=grid, settings=s, atlas=self.atlas)  # onto the first
        finally:
            for obj in (surfels, black, *pair):
                obj.release()
        self._publish(self.volumes.real)
        self.pack_pass.run(volumes=self.volumes, packs=self.volumes.real_pack, part="real")

    def _inject_photo_radiance(self) -> None:
        with self._real_scene_gbuffer("photo_radiance") as gbuffer_mu:
            seen = photo_radiance.CameraView.of(self, gbuffer_mu)
        self.atlas.clear()
        with photo_radiance.photo_rsm(self, seen) as photo:
            self.inject_field_pass.run(rsm=photo, grid=self.grid, settings=self.scene.settings, atlas=self.atlas)
        for light, view in zip(self.scene.lights, self.views):
            self.rsm_pass.run(meshes=self.real, light=light, view=view, rsm=self.rsm_mu)
            self._inject_unseen(self.rsm_mu, seen)
        if self.surfel_light is not None:
            self._inject_unseen(self.surfel_light[1], seen)

    def _inject_unseen(self, rsm, seen) -> None:
        """``rsm``'s whole field into the atlas but the texels the camera sees."""
        copy = self.rsm_pass.make_targets(rsm.resolution, "dvct.unseen")
        try:
            photo_radiance.copy_unseen(rsm, seen, copy)
            self.inject_field_pass.run(rsm=copy, grid=self.grid, settings=self.scene.settings, atlas=self.atlas)
        finally:
            copy.release()

    def _publish(self, volumes: SHVolumes, triple=None) -> None:
        """An atlas triple (default its VPLs) into ``volumes``' textures (level 0 only:
        the cones read the packs, which have their own mip chains)."""
        self.resolve(self.atlas.indirect if triple is None else triple, volumes)
        self.publish_pass.run(unpropagated=None, volumes=volumes)

    # -- per frame ------------------------------------------------------------
    def end_light_side(self, stage) -> None:
        if self.surfel_light is not None:
            self.inject_light(stage, *self.surfel_light)  # the environment's bounce, as one more light's
        with stage("propagate"):  # the volumes' work: no propagation, the packs and their mip chains
            self.pack_pass.run(volumes=self.volumes, packs=self.volumes.delta_pack, part="delta", atlas=self.atlas)
        self._emission_published = False

    def end_camera_side(self, stage) -> None:
        with stage("composite"):
            self.gather(self.gbuffer)

    def gather(self, gbuffer) -> None:
        s = self.scene.settings
        self.gather_pass.run(gbuffer=gbuffer, grid=self.grid, volumes=self.volumes, targets=self.gather_targets,
                             cone_count=s.dvct_cones, start_cells=s.dvct_start_cells,
                             object_opacity=s.dvct_object_opacity, first_object_id=len(self.real) + 1)

    def relight_real_scene(self, gbuffer_mu) -> None:
        super().relight_real_scene(gbuffer_mu)
        self.gather(gbuffer_mu)

    def _published_emission(self) -> ConeVolumes:
        """The volumes with the last frame's delta and O's own emission published
        (the cones read the packs, made from the atlas; these are for reading)."""
        if not self._emission_published:
            self._publish(self.volumes.delta)  # the atlas's second triple: every VPL but O's
            self._publish(self.volumes.object, self.atlas.everything)  # its first: O's own VPLs
            self._emission_published = True
        return self.volumes

    def volume_dc(self) -> np.ndarray:
        volumes = self._published_emission()
        return (volumes.delta.read_published(0) + volumes.object.read_published(0))[..., 0]

    def readable(self) -> dict:
        return super().readable() | {
            "cone_gather": lambda: read_rgb(self.gather_targets.gather),
            "delta_emission_volume": lambda: self._published_emission().delta.read_published(0),
            "object_emission_volume": lambda: self._published_emission().object.read_published(0),
            "real_emission_volume": lambda: self.volumes.real.read_published(0),
        }

    def release_method(self) -> None:
        for rsm in self.surfel_light or ():
            rsm.release()
        self.release_injection()
        self.volumes.release()
        self.gather_targets.release()
