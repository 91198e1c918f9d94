"""``dir``: Differential Instant Radiosity (Knecht et al. 2010), the baseline
the DLPV paper argues against: ``dr``'s direct delta plus N virtual point
lights (VPLs) sampled from the lights' RSMs and gathered per pixel.

Per light, after ``dr``'s shade, its two RSMs are read back (:func:`rsm_pools`);
after the lights, the VPL sets are drawn by flux, stratified with a fixed seed
(:func:`sample_vpls`), and gathered on the GPU (``dir_gather.frag.glsl``): the
delta set (rho's texels where the object id differs from mu's, +, and mu's, -)
lights the real surfaces, the object set (rho's texels) lights O; with
``dir_visibility = "object"`` each VPL's light is weighted by its transmittance
through O (:class:`ObjectOcclusion`; ``oracle/dir.py`` is the shaders' oracle)
and a third, blocked set adds the real bounce O blocks. The read-back and the
sampling are CPU work, timed by the wall clock in the ``inject`` stage; the
gather counts in ``composite``. docs/radiometry.md, "Differential Instant
Radiosity", has the radiometry and the sets; docs/evaluation.md measures it.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from ... import limits
from ...errors import InputError
from ...gpu.cones import coverage
from ...gpu.occlusion import fill_enclosed, object_opacity
from ...gpu.passes.dir_gather import VPL_FLOATS, VPL_SETS, DIRGatherPass
from ...limits import MethodCost
from ...scene.model import DirectionalLight
from ..base import STAGES, read_rgb
from ..dr.renderer import DRRenderer
from . import MAX_VPLS
SEED = 20100916  # fixed: the same frame always gets the same VPLs
# Footprint of a texel on a surface grazed by the light: A_t / max(cos_in, this).
MIN_COS_AREA = 0.1
VISIBILITIES = ("none", "object")
# O's cells this near a receiver on O are left out of its segments' march: a
# trilinear sample reads cells up to one cell away, and the surface lies anywhere
# in its cell (dvct's cones start two cells off the surface for the same reason).
OBJECT_SKIP_CELLS = 2.0


@dataclass
class VPLSet:
    """K virtual point lights: flux is signed RGB (W), area in m^2."""

    position: np.ndarray  # (K, 3)
    normal: np.ndarray  # (K, 3), unit, the emitting side
    flux: np.ndarray  # (K, 3)
    area: np.ndarray  # (K,)
    tested: np.ndarray | None = None  # (K,) bool: its light is weighted by O's transmittance; None: none is

    def __post_init__(self) -> None:
        if self.tested is None:
            self.tested = np.zeros(len(self.area), dtype=bool)

    def __len__(self) -> int:
        return len(self.area)

    @staticmethod
    def empty() -> "VPLSet":
        return VPLSet(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))

    def packed(self) -> np.ndarray:
        """float32 (K, 12): position, area, normal, tested (0 / 1), flux, 0 (the shader's layout)."""
        out = np.zeros((len(self), VPL_FLOATS), dtype=np.float32)
        out[:, 0:3] = self.position
        out[:, 3] = self.area
        out[:, 4:7] = self.normal
        out[:, 7] = self.tested
        out[:, 8:11] = self.flux
        return out


@dataclass
class TexelPool:
    """Candidate VPLs: RSM texels with their signed flux and surface area."""

    position: np.ndarray
    normal: np.ndarray
    flux: np.ndarray  # signed
    area: np.ndarray
    tested: np.ndarray | None = None  # bool: weighted by O's transmittance; None: none is

    def __post_init__(self) -> None:
        if self.tested is None:
            self.tested = np.zeros(len(self.area), dtype=bool)

    @staticmethod
    def concat(pools: list["TexelPool"]) -> "TexelPool":
        if not pools:
            e = np.zeros((0, 3))
            return TexelPool(e, e, e, np.zeros(0))
        return TexelPool(*(np.concatenate([getattr(p, f.name) for p in pools])
                           for f in dataclasses.fields(TexelPool)))

    def take(self, keep: np.ndarray, sign: float = 1.0, tested: bool | None = None) -> "TexelPool":
        """The texels ``keep`` selects, flux times ``sign``, ``tested`` or not (default: as they are)."""
        flags = self.tested[keep] if tested is None else np.full(len(self.area[keep]), tested)
        return TexelPool(self.position[keep], self.normal[keep], sign * self.flux[keep], self.area[keep], flags)


def visibility(settings) -> str:
    """``dir_visibility``, checked (settings made in code bypass the scene schema)."""
    v = settings.method_settings.visibility
    if v not in VISIBILITIES:
        raise InputError(f"--dir-visibility: must be one of {', '.join(VISIBILITIES)}, got {v!r}")
    return v


def vpl_count(settings) -> int:
    """``dir_vpls``, checked against 1..MAX_VPLS (settings made in code
    bypass the scene schema)."""
    n = settings.method_settings.vpls
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= int(n) <= MAX_VPLS:
        raise InputError(f"--dir-vpls: must be an integer in 1..{MAX_VPLS}, got {n!r}")
    return int(n)


def stratified_indices(weights: np.ndarray, n: int, seed: int = SEED) -> tuple[np.ndarray, np.ndarray]:
    """N texel indices drawn with probability proportional to ``weights``,
    stratified along the CDF, and their probabilities. Deterministic."""
    weights = np.asarray(weights, dtype=np.float64)
    total = float(weights.sum())
    if n <= 0 or total <= 0.0:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    cdf = np.cumsum(weights) / total
    rng = np.random.default_rng(seed)
    u = (np.arange(n) + rng.random(n)) / n
    idx = np.searchsorted(cdf, u, side="right")
    idx = np.minimum(idx, len(weights) - 1)
    # A texel of zero weight sits on a flat step of the CDF: never chosen except
    # by rounding at the very top, where the last positive texel is meant.
    positive = np.flatnonzero(weights > 0)
    bad = weights[idx] <= 0
    if np.any(bad):
        idx[bad] = positive[np.minimum(np.searchsorted(positive, idx[bad]), len(positive) - 1)]
    return idx, weights[idx] / total


def sample_vpls(pool: TexelPool, n: int, seed: int = SEED) -> VPLSet:
    """N VPLs from the pool, importance-sampled by |flux| (mean of RGB)."""
    weights = np.abs(pool.flux).mean(axis=1) if len(pool.area) else np.zeros(0)
    idx, p = stratified_indices(weights, n, seed)
    if len(idx) == 0:
        return VPLSet.empty()
    share = 1.0 / (n * p)  # how many texels' worth one sample stands for
    return VPLSet(pool.position[idx], pool.normal[idx], pool.flux[idx] * share[:, None],
                  pool.area[idx] * np.maximum(share, 1.0), pool.tested[idx])


def texel_areas(position: np.ndarray, normal: np.ndarray, light, view) -> np.ndarray:
    """Surface area (m^2) each RSM texel covers: its footprint on the surface."""
    if isinstance(light, DirectionalLight):
        d = np.asarray(light.direction_world, dtype=np.float64)
        d = d / np.linalg.norm(d)
        cos_in = -(normal @ d)
        perpendicular = np.full(len(position), view.texel_area_m2)
    else:
        to_point = position - np.asarray(light.position_world, dtype=np.float64)
        dist2 = np.einsum("ij,ij->i", to_point, to_point)
        travel = to_point / np.sqrt(np.maximum(dist2, 1e-30))[:, None]
        cos_in = -np.einsum("ij,ij->i", normal, travel)
        local = to_point @ view.basis.T
        z = np.maximum(local[:, 2], 1e-12)
        tan2 = (local[:, 0] / z) ** 2 + (local[:, 1] / z) ** 2
        omega = view.texel_tan_size ** 2 / (1.0 + tan2) ** 1.5
        perpendicular = omega * dist2
    return perpendicular / np.maximum(cos_in, MIN_COS_AREA)


def _read(tex, res: int) -> np.ndarray:
    return np.frombuffer(tex.read(), dtype=np.float32).reshape(res * res, 4)


@dataclass
class LightPools:
    """One light's candidate VPLs: the delta pool, the object pool (empty
    without O) and the blocked pool (empty without visibility)."""

    delta: TexelPool
    object: TexelPool
    blocked: TexelPool


def rsm_pools(rsm_rho, rsm_mu, light, view, want_object_pool: bool, want_blocked_pool: bool = False,
              first_object_id: float = np.inf) -> LightPools:
    """The pools of one light's RSM pair, read back from the GPU. The texels
    of real surfaces (ids below ``first_object_id``) are tested against O, but
    mu's in the delta pool (mu has no O)."""
    res = rsm_rho.resolution
    rho_pos, mu_pos = _read(rsm_rho.pos_id, res), _read(rsm_mu.pos_id, res)
    rho_id, mu_id = rho_pos[:, 3], mu_pos[:, 3]
    differs = rho_id != mu_id  # the criterion of the DLPV's compaction
    rho_keep = (differs | want_object_pool) & (rho_id > 0)
    mu_keep = (differs | want_blocked_pool) & (mu_id > 0)
    parts = {}
    for name, rsm, pos, keep in (("rho", rsm_rho, rho_pos, rho_keep), ("mu", rsm_mu, mu_pos, mu_keep)):
        index = np.flatnonzero(keep)
        if len(index) == 0:
            parts[name] = (index, TexelPool.concat([]))
            continue
        normal = _read(rsm.normal, res)[index, :3].astype(np.float64)
        flux = _read(rsm.flux, res)[index, :3].astype(np.float64)
        p = pos[index, :3].astype(np.float64)
        tested = pos[index, 3] < first_object_id
        parts[name] = (index, TexelPool(p, normal, flux, texel_areas(p, normal, light, view), tested))
    rho_index, rho_pool = parts["rho"]
    mu_index, mu_pool = parts["mu"]
    rho_differs = differs[rho_index]
    mu_differs = differs[mu_index]
    delta = TexelPool.concat([rho_pool.take(rho_differs), mu_pool.take(mu_differs, -1.0, False)])
    obj = rho_pool if want_object_pool else TexelPool.concat([])
    blocked = mu_pool.take(~mu_differs) if want_blocked_pool else TexelPool.concat([])
    return LightPools(delta, obj, blocked)


@dataclass
class ObjectOcclusion:
    """O's coverage on the LPV grid (``dir_visibility = "object"``) and where it is non-zero."""

    coverage: np.ndarray  # (z, y, x) in [0, 1)
    grid: object  # LPVGrid
    lo_world: np.ndarray  # box of the non-empty cells, grown by half a cell
    hi_world: np.ndarray
    skip_m: float  # O's cells left out this near a receiver on O
    texture: object = None  # the GPU's copy (DIRGatherPass.make_volume)

    @staticmethod
    def of(coverage: np.ndarray, grid, skip_cells: float = OBJECT_SKIP_CELLS) -> "ObjectOcclusion":
        s = grid.cell_size_m
        cells = np.argwhere(coverage > 0)[:, ::-1]  # (x, y, z)
        if len(cells) == 0:  # an empty box: every segment misses it
            lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        else:
            # Trilinear filtering reaches half a cell beyond a cell's faces.
            lo = grid.origin_world + (cells.min(axis=0) - 0.5) * s
            hi = grid.origin_world + (cells.max(axis=0) + 1.5) * s
        return ObjectOcclusion(np.asarray(coverage, dtype=np.float32), grid, lo, hi, skip_cells * s)

    def release(self) -> None:
        if self.texture is not None:
            self.texture.release()


class DIRRenderer(DRRenderer):
    """``dr``'s G-buffer, RSMs, shadow-mapped direct terms and composite, with
    the gathered VPL light added to the direct irradiance."""

    def __init__(self, scene, ctx=None):
        vpl_count(scene.settings)  # before any GL object exists
        visibility(scene.settings)
        super().__init__(scene, ctx)

    @classmethod
    def cost(cls, scene) -> MethodCost:
        s, cam = scene.settings, scene.camera
        pixels, texels, cells = cam.width * cam.height, s.rsm_resolution ** 2, s.lpv_resolution ** 3
        with_object = s.method_settings.visibility == "object"
        coverage_bytes = cells * limits.F32 if with_object else 0
        sets = 3 if with_object else 2  # delta, (blocked,) object
        return MethodCost(
            gpu={"dir: VPLs (delta, blocked, object sets), gather, O's coverage":
                 VPL_SETS * MAX_VPLS * VPL_FLOATS * limits.F32 + pixels * limits.RGBA32F + coverage_bytes},
            host={"dir: texel pools of every light":
                  limits.HOST_PER_DIR_TEXEL_LIGHT * texels * limits.light_count(scene)},
            per_texel_light_s=limits.S_PER_READ_BACK_TEXEL,
            gather_s=pixels * sets * s.method_settings.vpls * limits.S_PER_PIXEL_VPL,
            needs=(limits.volume_texture_need(s.lpv_resolution),) if with_object else ())

    def set_up_method(self) -> None:
        self.vpls = vpl_count(self.scene.settings)
        self.gather_pass = DIRGatherPass.shared(self.ctx)
        self.vpl_buffer = self.gather_pass.make_buffer(MAX_VPLS)
        self.gather_tex, self.gather_fbo_direct, self.gather_fbo = self.gather_pass.make_targets(
            self.gbuffer.size, self.direct_tex)
        self.occlusion = None
        if visibility(self.scene.settings) == "object":
            # dvct's voxelization of O, filled inside, read as coverage (capped below 1).
            alpha = fill_enclosed(object_opacity(self.grid, self.synthetic_inside))
            self.occlusion = ObjectOcclusion.of(coverage(alpha), self.grid)
            self.occlusion.texture = self.gather_pass.make_volume(self.occlusion.coverage)
        self.delta_vpls = VPLSet.empty()
        self.blocked_vpls = VPLSet.empty()
        self.object_vpls = VPLSet.empty()
        self._pools: list[LightPools] = []

    def sample(self, pools: list[LightPools]) -> None:
        """The frame's VPL sets from the lights' texel pools, uploaded."""
        def union(name: str) -> TexelPool:
            return TexelPool.concat([getattr(p, name) for p in pools])

        self.delta_vpls = sample_vpls(union("delta"), self.vpls, SEED)
        self.object_vpls = sample_vpls(union("object"), self.vpls, SEED + 1) if self.synthetic else VPLSet.empty()
        self.blocked_vpls = (sample_vpls(union("blocked"), self.vpls, SEED + 2) if self.wants_blocked_set
                             else VPLSet.empty())
        data = np.concatenate([self.delta_vpls.packed(), self.blocked_vpls.packed(), self.object_vpls.packed()])
        if len(data):
            self.vpl_buffer.write(np.ascontiguousarray(data).tobytes())

    @property
    def wants_blocked_set(self) -> bool:
        # Without O (in the volume) T is 1 everywhere and the blocked set adds nothing.
        return self.occlusion is not None and bool(self.synthetic)

    # Its VPLs are drawn from the frame's RSMs read back, each frame.
    keeps_light_side = False

    # -- per frame ------------------------------------------------------------
    def begin_frame(self, stage) -> None:
        self._pools = []
        self.detail = {"readback_ms": 0.0, "sampling_ms": 0.0}

    def light_passes(self, stage, index, light, view, maps) -> None:
        super().light_passes(stage, index, light, view, maps)
        # The read-back is CPU work: the wall clock, counted in "inject".
        self.ctx.finish()
        start = time.perf_counter()
        self._pools.append(rsm_pools(maps.rho, maps.mu, light, view, bool(self.synthetic),
                                     self.wants_blocked_set, len(self.real) + 1))
        self.detail["readback_ms"] += (time.perf_counter() - start) * 1e3

    def end_lights(self, stage) -> None:
        start = time.perf_counter()
        self.sample(self._pools)
        self.ctx.finish()
        self.detail["sampling_ms"] += (time.perf_counter() - start) * 1e3
        with stage("gather"):
            self.gather(self.gbuffer)

    def fold_stages(self, stage) -> dict[str, float]:
        # The gather is DIR's composite work: timings.json keeps the common stages.
        timings = stage.milliseconds(STAGES + ("gather",))
        gather_ms = timings.pop("gather")
        timings["composite"] += gather_ms
        timings["inject"] += self.detail["readback_ms"] + self.detail["sampling_ms"]
        self.detail.update(gather_ms=gather_ms, delta_vpls=len(self.delta_vpls), object_vpls=len(self.object_vpls))
        if self.occlusion is not None:
            self.detail["blocked_vpls"] = len(self.blocked_vpls)
        return timings

    def gather(self, gbuffer) -> None:
        self.gather_pass.run(gbuffer=gbuffer, vpl_buffer=self.vpl_buffer, irradiance=self.gather_fbo_direct,
                             gather=self.gather_fbo, delta_count=len(self.delta_vpls),
                             object_count=len(self.object_vpls), blocked_count=len(self.blocked_vpls),
                             grid=self.grid, occlusion=self.occlusion)

    def relight_real_scene(self, gbuffer_mu) -> None:
        # Direct terms and the gather at the surfaces O hid (the frame's VPLs).
        super().relight_real_scene(gbuffer_mu)
        self.gather(gbuffer_mu)

    def readable(self) -> dict:
        # The last gather, in the G-buffer's grid: after render_frame the frame's;
        # after images() the delta-only panel's (real surfaces only).
        return super().readable() | {"gathered_irradiance": lambda: read_rgb(self.gather_tex)}

    def release_method(self) -> None:
        for obj in (self.gather_fbo_direct, self.gather_fbo, self.gather_tex, self.vpl_buffer):
            obj.release()
        if self.occlusion is not None:
            self.occlusion.release()
