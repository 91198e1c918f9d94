"""Differential Instant Radiosity (Knecht et al. 2010), the baseline the DLPV
paper argues against: N virtual point lights (VPLs), gathered per pixel.

One frame:

    gbuffer     as DLPV
    per light:  rsm (rho, mu); shade (direct light with rho's and mu's shadow
                maps, as ``dr``); read the two RSMs back to the CPU
    sample      N VPLs by flux, stratified, fixed seed (CPU, NumPy)
    gather      per pixel, sum of the VPLs (GPU, dir_gather.frag.glsl)
    composite   ``dr``'s composite: real surfaces get
                background + albedo * (E_rho - E_mu + E_vpl) / pi, O gets
                albedo / pi * (E_direct + E_vpl)

The VPLs, two sets of N each (three with visibility, below):

* the **delta set** lights the real surfaces. Its pool is every RSM texel whose
  object id differs between rho and mu (the texels of O's footprint in the
  light's view): rho's texel is a VPL of + its flux, mu's a VPL of - its flux.
  A texel identical in both would add the same VPL with both signs; without
  VPL visibility it cancels exactly and is left out of the pool (as the DLPV's
  compaction does; with visibility it is the blocked set's). So "no O" gives exactly zero VPLs and zero delta.
* the **object set** lights O: its pool is every texel of rho's RSM (the real
  surfaces' bounce and O's own), all positive.

Sampling is by the texel's flux (mean of RGB), stratified along the CDF:
u_k = (k + xi_k) / N, xi_k from a generator with a fixed seed, so the same frame
gives the same VPLs and the same image; a VPL landing on texel i carries
Phi_i / (N p_i). It is done on the CPU after reading the RSMs back (a baseline:
about six rgba32f textures of rsm_resolution^2 per light per frame); the time of
the read-back and the sampling is counted in the ``inject`` stage, by the wall
clock. The gather is GPU work, counted in ``composite``.

Radiometry as docs/design.md section 3: VPL intensity Phi / pi max(0, n . w),
irradiance I cos_r / r^2, with r^2 replaced by r^2 + A / pi (A: the surface area
the VPL stands for), the on-axis irradiance of a Lambertian disk of area A with
the VPL's flux: exact far away, the exitance Phi / A at r = 0. A texel's area is
its footprint on the surface, (texel area perpendicular to the light) / cos_in,
with cos_in clamped at ``MIN_COS_AREA``; a VPL standing for 1 / (N p_i) texels
has that many times the area (never less than one texel's).

VPL visibility (``dir_visibility``): with "none" (the default) a VPL lights
every receiver in its hemisphere, through O and through the real surfaces, so
the bounce O blocks is not there. With "object" (Knecht et al. test VPL
visibility with imperfect shadow maps; here against O alone, since the real
scene's own visibility is in the photo for both rho and mu) each VPL's light
is weighted by T, its transmittance through O along the segment to the
receiver: a march through O's opacity volume on the LPV grid (dvct's
voxelization, ``gpu/occlusion.py``, filled inside, read as coverage: a step of
dt lets (1 - alpha)^(dt / cell) through; :func:`transmittance_numpy` is the
oracle of ``dir_visibility.glsl``). Per set:

* delta set: rho's VPLs are all on O, and O's own light is not blocked by O
  (as dvct: it leaves O's surface outwards, and the VPL's cosine already keeps
  it off O's far side); mu's (-) are not tested either, mu has no O. So the
  delta set is gathered as without visibility;
* blocked set (real receivers, a third N VPLs): mu's texels on real surfaces
  lit in both rho and mu (the pool's complement of the delta's), weighted by
  T - 1: the real bounce O blocks between real surfaces;
* object set: the real surfaces' VPLs weighted by T, O's cells within
  ``OBJECT_SKIP_CELLS`` of the receiver left out (a trilinear sample there
  reads the receiver's own cells); O's own VPLs untested, as above.

Measured (examples/bunny_corner_synth and teapot_desk_synth, 1024 VPLs): testing O's own VPLs too,
with O's cells within 2 cells of the VPL left out, gave a relative delta error
of 0.187 / 0.264 (bunny / teapot) against 0.175 / 0.252 untested.

T is exactly 1 where the segment misses the box of O's non-empty cells (grown
by the half cell trilinear filtering reaches): the march is bounded to the
segment's part inside it, one cell a step, and stops below T = 0.01. So "no O"
still gives exactly zero delta, and VPLs far from O cost one box test.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ...gpu.occlusion import fill_enclosed, object_opacity
from ...gpu.passes.dir_gather import VPL_FLOATS, DIRGatherPass
from ...oracle.cones import coverage
from ...oracle.cones import sample as sample_volume
from ...scene.model import DirectionalLight
from ..base import STAGES, read_rgb
from ..dr.renderer import DRRenderer
from ..registry import register

MAX_VPLS = 4096
SEED = 20100916  # fixed: the same frame always gets the same VPLs
# Footprint of a texel on a surface grazed by the light: A_t / max(cos_in, this).
MIN_COS_AREA = 0.1
VISIBILITIES = ("none", "object")
# O's cells this near a receiver on O are left out of its segments' march: a
# trilinear sample reads cells up to one cell away, and the surface lies anywhere
# in its cell (dvct's cones start two cells off the surface for the same reason).
OBJECT_SKIP_CELLS = 2.0
# As dir_visibility.glsl: the march stops below this transmittance, and takes at most this many steps.
MARCH_T_MIN = 0.01
MAX_MARCH_STEPS = 1024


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
    """``settings.dir_visibility``, checked (settings made in code bypass the scene schema)."""
    v = settings.dir_visibility
    if v not in VISIBILITIES:
        raise InputError(f"--dir-visibility: must be one of {', '.join(VISIBILITIES)}, got {v!r}")
    return v


def vpl_count(settings) -> int:
    """``settings.dir_vpls``, checked against 1..4096 (settings made in code
    bypass the scene schema)."""
    n = settings.dir_vpls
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


@register("dir", settings=("dir_vpls", "dir_visibility", "environment_lights"),
          help="differential instant radiosity (Knecht et al. 2010): dr's shadows plus dir_vpls VPLs "
               "sampled from the RSMs, gathered per pixel, without VPL visibility or (dir_visibility) with "
               "visibility against O")
class DIRRenderer(DRRenderer):
    """``dr``'s G-buffer, RSMs, shadow-mapped direct terms and composite, with
    the gathered VPL light added to the direct irradiance."""

    def __init__(self, scene, ctx=None):
        vpl_count(scene.settings)  # before any GL object exists
        visibility(scene.settings)
        super().__init__(scene, ctx)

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

    def light_passes(self, stage, index, light, view) -> None:
        super().light_passes(stage, index, light, view)
        # The read-back is CPU work: the wall clock, counted in "inject".
        self.ctx.finish()
        start = time.perf_counter()
        self._pools.append(rsm_pools(self.rsm_rho, self.rsm_mu, light, view, bool(self.synthetic),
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


def gather_numpy(vpls: VPLSet, position: np.ndarray, normal: np.ndarray, occlusion: ObjectOcclusion | None = None,
                 receiver_on_object: bool = False, blocked: bool = False) -> np.ndarray:
    """The oracle of dir_gather.frag.glsl: irradiance (..., 3) at receivers of
    one set; with ``occlusion`` each VPL's weighted by its transmittance T
    (``blocked``: by T - 1, the blocked set's weight)."""
    pos = np.asarray(position, dtype=np.float64).reshape(-1, 3)
    nrm = np.asarray(normal, dtype=np.float64).reshape(-1, 3)
    e = np.zeros_like(pos)
    for k in range(len(vpls)):
        d = pos - vpls.position[k]
        r2 = np.einsum("ij,ij->i", d, d)
        w = d / np.sqrt(np.maximum(r2, 1e-30))[:, None]
        geometry = np.maximum(w @ vpls.normal[k], 0.0) * np.maximum(-np.einsum("ij,ij->i", nrm, w), 0.0)
        weight = np.ones(len(pos))
        if occlusion is not None and vpls.tested[k]:
            skip = occlusion.skip_m if receiver_on_object else 0.0
            weight = np.array([transmittance_numpy(occlusion, vpls.position[k], p, skip_b=skip)
                               if g > 0 else 1.0 for p, g in zip(pos, geometry)])
        if blocked:
            weight = weight - 1.0
        e += vpls.flux[k] * (geometry * weight / (np.pi * r2 + vpls.area[k]))[:, None]
    return e.reshape(np.shape(position))


def transmittance_numpy(occlusion: ObjectOcclusion, a, b, skip_a: float = 0.0, skip_b: float = 0.0) -> float:
    """The oracle of dir_visibility.glsl's segment_transmittance: O's
    transmittance from a to b, O's cells within skip_a of a and skip_b of b left out."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    lo, hi = occlusion.lo_world, occlusion.hi_world
    if np.any(np.minimum(a, b) > hi) or np.any(np.maximum(a, b) < lo):
        return 1.0
    length = float(np.linalg.norm(b - a))
    if length <= 0.0:
        return 1.0
    direction = (b - a) / length
    t_lo, t_hi = skip_a, length - skip_b
    for i in range(3):
        if abs(direction[i]) < 1e-12:
            continue
        t0, t1 = (lo[i] - a[i]) / direction[i], (hi[i] - a[i]) / direction[i]
        t_lo, t_hi = max(t_lo, min(t0, t1)), min(t_hi, max(t0, t1))
    if t_hi <= t_lo:
        return 1.0
    grid = occlusion.grid
    s = grid.cell_size_m
    steps = min(max(int(np.ceil((t_hi - t_lo) / s)), 1), MAX_MARCH_STEPS)
    dt = (t_hi - t_lo) / steps
    levels = [occlusion.coverage.astype(np.float64)]
    t = 1.0
    for i in range(steps):
        cell = (a + (t_lo + (i + 0.5) * dt) * direction - grid.origin_world) / s
        alpha = float(sample_volume(levels, cell, 0.0))
        t *= (1.0 - alpha) ** (dt / s)
        if t < MARCH_T_MIN:
            break
    return t
