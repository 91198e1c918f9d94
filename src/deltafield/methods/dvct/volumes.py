"""``dvct``'s volumes: :class:`ConeVolumes`, what the cone passes read, and the
part that owns them, :class:`VoxelScene` (the real scene and O voxelized on the
volume's grid, the emission the injection's atlas is resolved into, the packs
the cones read, the environment prefiltered to the cones' aperture).
docs/radiometry.md, "Delta cone tracing", has what they hold; the extinction
and coverage: ``gpu/cones.py``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ... import limits
from ...gpu.cones import OBJECT_CELL_OPTICAL_DEPTH, coverage, extinction
from ...gpu.lpv import SHVolumes
from ...gpu.occlusion import fill_enclosed, object_opacity
from ...gpu.passes.cone_pack import DELTA_PACKS, REAL_PACKS, ConePackPass, make_packs
from ...gpu.passes.publish import PublishPass
from ...limits import MethodCost
from ...scene.environment import PREFILTER_SIZE, cone_half_angle_rad
from ..injection import RSMInjection
from ..part import Part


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


class VoxelScene(Part):
    """The cones' volumes of one grid, filled from an injection's atlas: the real
    scene's emission with the static part (``publish_real``), the delta's packs
    each frame (``end_light_side``); the delta's and O's emission volumes are
    published from the atlas only when read (``published``)."""

    @staticmethod
    def cost(scene) -> MethodCost:
        n = scene.settings.lpv_resolution
        cells = n ** 3
        emission = 3 * (3 * cells * limits.SH_CELL_FIELD + 3 * cells * limits.RGBA32F)  # real, delta, object
        extinction_bytes = 2 * cells * limits.F32  # real and O, one channel, level 0 (the packs have the mips)
        packs = (REAL_PACKS + DELTA_PACKS) * limits.mip_cells(n) * limits.RGBA32F  # what the cones read, mipmapped
        env_w, env_h = PREFILTER_SIZE if getattr(scene, "environment", None) is not None else (1, 1)
        return MethodCost(gpu={"dvct: emission and extinction volumes, their packs, the environment":
                               emission + extinction_bytes + packs + env_w * env_h * 3 * limits.F32})

    def __init__(self, ctx, settings, grid, real: list, synthetic_inside: list, environment,
                 injection: RSMInjection):
        """The volumes of ``grid`` (one level's, were the volume a clipmap about O)
        for the ``real`` and ``synthetic_inside`` meshes (scene meshes) and the
        ``environment`` (or None), filled from ``injection``'s atlas."""
        own = settings.method_settings
        self.injection = injection
        self.publish_pass = PublishPass.shared(ctx)
        n = grid.resolution
        # Extinction (1/m) of the real scene; O's cells, filled inside, as extinction
        # or as coverage (dvct_object_opacity; cones.glsl reads it accordingly).
        opacity_object = fill_enclosed(object_opacity(grid, synthetic_inside))
        sigma = {"real": extinction(object_opacity(grid, real), grid.cell_size_m).astype(np.float32),
                 "object": (extinction(opacity_object, grid.cell_size_m, OBJECT_CELL_OPTICAL_DEPTH)
                            if own.object_opacity == "extinction"
                            else coverage(opacity_object)).astype(np.float32)}
        self.volumes = ConeVolumes(
            cell_texture(ctx, "dvct.sigma_real", sigma["real"]),
            cell_texture(ctx, "dvct.sigma_object", sigma["object"]),
            SHVolumes(ctx, n, 1, "dvct.real"),
            SHVolumes(ctx, n, 1, "dvct.delta"),
            SHVolumes(ctx, n, 1, "dvct.object"),
            environment_texture(ctx, environment, own.cones))
        self.pack_pass = ConePackPass.shared(ctx)
        self.volumes.real_pack = make_packs(ctx, n, REAL_PACKS, "dvct.real_pack")
        self.volumes.delta_pack = make_packs(ctx, n, DELTA_PACKS, "dvct.delta_pack")
        injection.atlas.clear()
        self._emission_published = True  # the delta and O's volumes: empty, as the atlas
        for part, packs in (("real", self.volumes.real_pack), ("delta", self.volumes.delta_pack)):
            # the extinction; no emission yet
            self.pack_pass.run(volumes=self.volumes, packs=packs, part=part, atlas=injection.atlas)

    def publish(self, volumes: SHVolumes, triple=None) -> None:
        """An atlas triple (default its VPLs) into ``volumes``' textures (level 0 only:
        the cones read the packs, which have their own mip chains)."""
        atlas = self.injection.atlas
        self.injection.resolve(atlas.indirect if triple is None else triple, volumes)
        self.publish_pass.run(unpropagated=None, volumes=volumes)

    def publish_real(self) -> None:
        """The atlas's VPLs as the real scene's emission, and its pack."""
        self.publish(self.volumes.real)
        self.pack_pass.run(volumes=self.volumes, packs=self.volumes.real_pack, part="real")

    def end_light_side(self, stage) -> None:
        with stage("propagate"):  # the volumes' work: no propagation, the packs and their mip chains
            self.pack_pass.run(volumes=self.volumes, packs=self.volumes.delta_pack, part="delta",
                               atlas=self.injection.atlas)
        self._emission_published = False

    def published(self) -> ConeVolumes:
        """The volumes with the last frame's delta and O's own emission published
        (the cones read the packs, made from the atlas; these are for reading)."""
        if not self._emission_published:
            self.publish(self.volumes.delta)  # the atlas's second triple: every VPL but O's
            self.publish(self.volumes.object, self.injection.atlas.everything)  # its first: O's own VPLs
            self._emission_published = True
        return self.volumes

    def volume_dc(self) -> np.ndarray:
        volumes = self.published()
        return (volumes.delta.read_published(0) + volumes.object.read_published(0))[..., 0]

    def readable(self) -> dict:
        return {
            "delta_emission_volume": lambda: self.published().delta.read_published(0),
            "object_emission_volume": lambda: self.published().object.read_published(0),
            "real_emission_volume": lambda: self.volumes.real.read_published(0),
        }

    def release(self) -> None:
        self.volumes.release()
