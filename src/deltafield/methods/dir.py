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

The VPLs, two sets of N each:

* the **delta set** lights the real surfaces. Its pool is every RSM texel whose
  object id differs between rho and mu (the texels of O's footprint in the
  light's view): rho's texel is a VPL of + its flux, mu's a VPL of - its flux.
  A texel identical in both would add the same VPL with both signs; since VPL
  visibility is ignored, it cancels exactly and is left out of the pool (as
  the DLPV's compaction does). So "no O" gives exactly zero VPLs and zero delta.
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

VPL visibility is ignored: a VPL lights every receiver in its hemisphere,
through O and through the real surfaces (Knecht et al. use imperfect shadow
maps; the delta of their indirect shadows is not modelled here).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..gpu.passes.dir_gather import VPL_FLOATS, DIRGatherPass
from ..scene.model import DirectionalLight
from .base import STAGES, read_rgb
from .dr import DRRenderer
from .registry import register

MAX_VPLS = 4096
SEED = 20100916  # fixed: the same frame always gets the same VPLs
# Footprint of a texel on a surface grazed by the light: A_t / max(cos_in, this).
MIN_COS_AREA = 0.1


@dataclass
class VPLSet:
    """K virtual point lights: flux is signed RGB (W), area in m^2."""

    position: np.ndarray  # (K, 3)
    normal: np.ndarray  # (K, 3), unit, the emitting side
    flux: np.ndarray  # (K, 3)
    area: np.ndarray  # (K,)

    def __len__(self) -> int:
        return len(self.area)

    @staticmethod
    def empty() -> "VPLSet":
        return VPLSet(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))

    def packed(self) -> np.ndarray:
        """float32 (K, 12): position, area, normal, 0, flux, 0 (the shader's layout)."""
        out = np.zeros((len(self), VPL_FLOATS), dtype=np.float32)
        out[:, 0:3] = self.position
        out[:, 3] = self.area
        out[:, 4:7] = self.normal
        out[:, 8:11] = self.flux
        return out


@dataclass
class TexelPool:
    """Candidate VPLs: RSM texels with their signed flux and surface area."""

    position: np.ndarray
    normal: np.ndarray
    flux: np.ndarray  # signed
    area: np.ndarray

    @staticmethod
    def concat(pools: list["TexelPool"]) -> "TexelPool":
        if not pools:
            e = np.zeros((0, 3))
            return TexelPool(e, e, e, np.zeros(0))
        return TexelPool(*(np.concatenate([getattr(p, f.name) for p in pools])
                           for f in dataclasses.fields(TexelPool)))

    def take(self, keep: np.ndarray, sign: float = 1.0) -> "TexelPool":
        return TexelPool(self.position[keep], self.normal[keep], sign * self.flux[keep], self.area[keep])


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
                  pool.area[idx] * np.maximum(share, 1.0))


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


def rsm_pools(rsm_rho, rsm_mu, light, view, want_object_pool: bool) -> tuple[TexelPool, TexelPool]:
    """(delta pool, object pool) of one light's RSM pair, read back from the GPU."""
    res = rsm_rho.resolution
    rho_pos, mu_pos = _read(rsm_rho.pos_id, res), _read(rsm_mu.pos_id, res)
    rho_id, mu_id = rho_pos[:, 3], mu_pos[:, 3]
    differs = rho_id != mu_id  # the criterion of the DLPV's compaction
    rho_keep = (differs | want_object_pool) & (rho_id > 0)
    mu_keep = differs & (mu_id > 0)
    parts = {}
    for name, rsm, pos, keep in (("rho", rsm_rho, rho_pos, rho_keep), ("mu", rsm_mu, mu_pos, mu_keep)):
        index = np.flatnonzero(keep)
        if len(index) == 0:
            parts[name] = (index, TexelPool.concat([]))
            continue
        normal = _read(rsm.normal, res)[index, :3].astype(np.float64)
        flux = _read(rsm.flux, res)[index, :3].astype(np.float64)
        p = pos[index, :3].astype(np.float64)
        parts[name] = (index, TexelPool(p, normal, flux, texel_areas(p, normal, light, view)))
    rho_index, rho_pool = parts["rho"]
    mu_index, mu_pool = parts["mu"]
    rho_differs = differs[rho_index] if len(rho_index) else np.zeros(0, dtype=bool)
    delta = TexelPool.concat([rho_pool.take(rho_differs), mu_pool.take(np.ones(len(mu_index), bool), -1.0)])
    obj = rho_pool if want_object_pool else TexelPool.concat([])
    return delta, obj


@register("dir", settings=("dir_vpls", "environment_lights"),
          help="differential instant radiosity (Knecht et al. 2010): dr's shadows plus dir_vpls VPLs "
               "sampled from the RSMs, gathered per pixel without VPL visibility")
class DIRRenderer(DRRenderer):
    """``dr``'s G-buffer, RSMs, shadow-mapped direct terms and composite, with
    the gathered VPL light added to the direct irradiance."""

    def __init__(self, scene, ctx=None):
        vpl_count(scene.settings)  # before any GL object exists
        super().__init__(scene, ctx)

    def set_up_method(self) -> None:
        self.vpls = vpl_count(self.scene.settings)
        self.gather_pass = DIRGatherPass.shared(self.ctx)
        self.vpl_buffer = self.gather_pass.make_buffer(MAX_VPLS)
        self.gather_tex, self.gather_fbo_direct, self.gather_fbo = self.gather_pass.make_targets(
            self.gbuffer.size, self.direct_tex)
        self.delta_vpls = VPLSet.empty()
        self.object_vpls = VPLSet.empty()
        self._pools: list[tuple[TexelPool, TexelPool]] = []

    def sample(self, pools: list[tuple[TexelPool, TexelPool]]) -> None:
        """The frame's two VPL sets from the lights' texel pools, uploaded."""
        delta = TexelPool.concat([d for d, _ in pools])
        obj = TexelPool.concat([o for _, o in pools])
        self.delta_vpls = sample_vpls(delta, self.vpls, SEED)
        self.object_vpls = sample_vpls(obj, self.vpls, SEED + 1) if self.synthetic else VPLSet.empty()
        data = np.concatenate([self.delta_vpls.packed(), self.object_vpls.packed()])
        if len(data):
            self.vpl_buffer.write(np.ascontiguousarray(data).tobytes())

    # -- per frame ------------------------------------------------------------
    def begin_frame(self, stage) -> None:
        self._pools = []
        self.detail = {"readback_ms": 0.0, "sampling_ms": 0.0}

    def light_passes(self, stage, index, light, view) -> None:
        super().light_passes(stage, index, light, view)
        # The read-back is CPU work: the wall clock, counted in "inject".
        self.ctx.finish()
        start = time.perf_counter()
        self._pools.append(rsm_pools(self.rsm_rho, self.rsm_mu, light, view, bool(self.synthetic)))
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
        return timings

    def gather(self, gbuffer) -> None:
        self.gather_pass.run(gbuffer=gbuffer, vpl_buffer=self.vpl_buffer, irradiance=self.gather_fbo_direct,
                             gather=self.gather_fbo, delta_count=len(self.delta_vpls),
                             object_count=len(self.object_vpls))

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


def gather_numpy(vpls: VPLSet, position: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """The oracle of dir_gather.frag.glsl: irradiance (..., 3) at receivers."""
    pos = np.asarray(position, dtype=np.float64).reshape(-1, 3)
    nrm = np.asarray(normal, dtype=np.float64).reshape(-1, 3)
    e = np.zeros_like(pos)
    for k in range(len(vpls)):
        d = pos - vpls.position[k]
        r2 = np.einsum("ij,ij->i", d, d)
        w = d / np.sqrt(np.maximum(r2, 1e-30))[:, None]
        geometry = np.maximum(w @ vpls.normal[k], 0.0) * np.maximum(-np.einsum("ij,ij->i", nrm, w), 0.0)
        e += vpls.flux[k] * (geometry / (np.pi * r2 + vpls.area[k]))[:, None]
    return e.reshape(np.shape(position))
