"""Surfel light (``dvct``): the environment light's first bounce as VPLs.

A light's RSM says which surfaces it reaches and how much flux each texel
takes; an environment lights every surface from every direction, so its
"RSM" is a set of surfels, patches sampled on the surfaces inside the volume
(:func:`sample_surfels`), each lit by the cones through the extinction volumes
towards the prefiltered environment (``common/cones.glsl`` with the emission
volumes black). Written as two RSMs in ``rsm.frag.glsl``'s layout: mu's (the
real surfels lit with the real scene's occlusion) and rho's (the same lit with
O's too, and O's own surfels), so that the compaction and injection passes
take them as they take a light's: the real scene's field from mu's, the delta
from the texels that differ. Deterministic: the surfels are a fixed sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import programs
from .base import RenderPass, bind_textures
from .cone_gather import ConeGatherPass, cone_samplers


@dataclass
class Surfels:
    """Surfel textures (resolution x resolution texels; id 0: unused)."""

    pos_id: object
    normal: object
    albedo_area: object
    resolution: int
    count: int

    def release(self) -> None:
        for t in (self.pos_id, self.normal, self.albedo_area):
            t.release()


def sample_surfels(meshes_real, meshes_object, lo_world, hi_world, resolution: int,
                   seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pos_id (R, R, 4), normal (R, R, 4), albedo_area (R, R, 4)) float32: half the
    texels on the real meshes inside the box [lo, hi] (both sides of each point:
    real surfaces are two-sided), half on O's (the side its faces' normals give:
    O is closed, its inside sees nothing). Points are drawn by area with a fixed
    seed; each surfel's area is its share of the sampled area inside the box."""
    total = resolution * resolution
    rng = np.random.default_rng(seed)
    groups = [(meshes_real, total // 4, True, 1), (meshes_object, total // 2, False, len(meshes_real) + 1)]
    rows = []
    for meshes, points, two_sided, first_id in groups:
        if not meshes or points == 0:
            continue
        tri, ids, albedo = [], [], []
        for index, mesh in enumerate(meshes):
            t = mesh.vertices_world[np.asarray(mesh.faces)]
            tri.append(t)
            ids.append(np.full(len(t), first_id + index, np.float64))
            albedo.append(np.broadcast_to(np.asarray(mesh.albedo_rgb, np.float64), (len(t), 3)))
        tri, ids, albedo = np.concatenate(tri), np.concatenate(ids), np.concatenate(albedo)
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        area = 0.5 * np.linalg.norm(cross, axis=1)
        if area.sum() <= 0.0:
            continue
        # Oversample, keep the first points inside the box: their share is the area inside.
        draws = 8 * points
        face = rng.choice(len(tri), size=draws, p=area / area.sum())
        u, v = rng.uniform(size=(2, draws))
        flip = u + v > 1.0
        u, v = np.where(flip, 1.0 - u, u), np.where(flip, 1.0 - v, v)
        p = tri[face, 0] + u[:, None] * (tri[face, 1] - tri[face, 0]) + v[:, None] * (tri[face, 2] - tri[face, 0])
        inside = np.all((p >= lo_world) & (p <= hi_world), axis=1)
        if not inside.any():
            continue
        area_inside = area.sum() * inside.mean()
        keep = np.flatnonzero(inside)[:points]
        n = cross[face[keep]] / np.maximum(np.linalg.norm(cross[face[keep]], axis=1, keepdims=True), 1e-300)
        each = area_inside / len(keep)
        sides = (n, -n) if two_sided else (n,)
        for side in sides:
            rows.append(np.concatenate([p[keep], ids[face[keep], None], side, np.zeros((len(keep), 1)),
                                        albedo[face[keep]], np.full((len(keep), 1), each)], axis=1))
    table = np.zeros((total, 12))
    if rows:
        stacked = np.concatenate(rows)[:total]
        table[:len(stacked)] = stacked
    grid = table.reshape(resolution, resolution, 12).astype(np.float32)
    return grid[..., 0:4], grid[..., 4:8], grid[..., 8:12]


class SurfelLightPass(RenderPass):
    name = "surfel_light"
    reads = {"surfels": "Surfels", "grid": "LPVGrid",
             "volumes": "ConeVolumes (extinction and environment; its emission is not read)"}
    writes = {"rsm_rho": "RSMTargets of the surfels' size: rho's surfel light",
              "rsm_mu": "RSMTargets of the surfels' size: mu's"}
    options = {"cone_count": "cones per surfel", "start_cells": "where cones start, in cells",
               "object_opacity": "settings.dvct_object_opacity", "first_object_id": "O's first object id",
               "emission": "whether the cones read the emission volumes too (default: the environment alone)"}

    def __init__(self, ctx):
        super().__init__(ctx)
        self._variants: dict[str, object] = {}

    def _program(self, object_opacity: str, emission: bool):
        key = (object_opacity, emission)
        if key not in self._variants:
            # CONE_EMISSION 0: the cones read only the extinction, so only the environment lights the
            # surfels; 1: the emission volumes' light too (the real scene's second bounce).
            defines = {"OBJECT_COVERAGE": int(object_opacity == "coverage"), "CONE_EMISSION": int(emission)}
            prog = programs.program(self.ctx, "surfel_light", ("vert", "frag"), defines, vertex="fullscreen")
            self._variants[key] = (prog, self.ctx.vertex_array(prog, []))
        return self._variants[key]

    def upload(self, pos_id, normal, albedo_area, label: str) -> Surfels:
        import moderngl

        r = pos_id.shape[0]
        textures = []
        for name, data in (("pos_id", pos_id), ("normal", normal), ("albedo_area", albedo_area)):
            tex = self.ctx.texture((r, r), 4, np.ascontiguousarray(data).tobytes(), dtype="f4")
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            tex.label = f"{label}.{name}"
            textures.append(tex)
        return Surfels(*textures, r, int(np.count_nonzero(pos_id[..., 3])))

    def run(self, *, surfels: Surfels, grid, volumes, rsm_rho, rsm_mu, cone_count: int, start_cells: float,
            object_opacity: str, first_object_id: int, emission: bool = False) -> None:
        import moderngl

        prog, vao = self._program(object_opacity, emission)
        samplers = {"u_surfel_pos_id": surfels.pos_id, "u_surfel_normal": surfels.normal,
                    "u_surfel_albedo_area": surfels.albedo_area}
        samplers.update(cone_samplers(volumes))
        bind_textures(prog, samplers)
        ConeGatherPass.cone_uniforms(prog, grid, cone_count, start_cells)
        prog["u_first_object_id"].value = float(first_object_id)
        self.ctx.enable_only(0)
        for rsm, rho in ((rsm_rho, True), (rsm_mu, False)):
            rsm.fbo.use()
            rsm.fbo.viewport = (0, 0, surfels.resolution, surfels.resolution)
            rsm.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
            prog["u_rho"].value = rho
            vao.render(moderngl.TRIANGLES, vertices=3)
