"""Differential Instant Radiosity (methods/dir.py): VPL sampling, the gather
against its NumPy oracle, determinism and the frame's delta, on a tiny demo."""

from __future__ import annotations

import numpy as np
import pytest

from deltafield.errors import InputError
from deltafield.methods import open_renderer
from deltafield.methods.dir import (DIRRenderer, TexelPool, VPLSet, gather_numpy, sample_vpls,
                                    stratified_indices)
from helpers import tiny_demo


def _gbuffer(renderer):
    return tuple(renderer.read(f"gbuffer.{name}") for name in ("pos_id", "normal", "albedo"))


def test_vpl_count_is_checked(ctx):
    for bad in (0, 4097, 2.5):
        with pytest.raises(InputError, match="dir-vpls"):
            DIRRenderer(tiny_demo(method="dir", dir_vpls=bad), ctx)


def test_stratified_sampling_is_deterministic_and_stratified():
    rng = np.random.default_rng(3)
    weights = rng.random(500) * (rng.random(500) > 0.3)
    idx, p = stratified_indices(weights, 64)
    idx2, _ = stratified_indices(weights, 64)
    assert np.array_equal(idx, idx2)
    assert np.all(weights[idx] > 0)
    assert np.allclose(p, weights[idx] / weights.sum())
    # Stratification: how often a run of texels is chosen differs from its
    # expected count N * P(run) by less than 1.
    cdf = np.concatenate([[0.0], np.cumsum(weights) / weights.sum()])
    for lo, hi in ((0, 100), (100, 350), (0, 500), (250, 260)):
        expected = 64 * (cdf[hi] - cdf[lo])
        assert abs(np.sum((idx >= lo) & (idx < hi)) - expected) < 1.0 + 1e-9


def test_sampled_flux_sums_to_the_pool_when_every_texel_is_taken():
    # N a multiple of the pool, equal weights: every texel gets N / K samples,
    # whose fluxes add up to the texel's exactly.
    pool = TexelPool(np.zeros((4, 3)), np.tile([0.0, 1.0, 0.0], (4, 1)),
                     np.array([[1.0, 1.0, 1.0], [-1.0, -1.0, -1.0], [2.0, 0.0, 1.0], [-3.0, 0.0, 0.0]]),
                     np.full(4, 0.01))
    pool.flux /= np.abs(pool.flux).mean(axis=1, keepdims=True)  # equal weights
    vpls = sample_vpls(pool, 8)
    assert len(vpls) == 8
    assert np.allclose(vpls.flux.sum(axis=0), pool.flux.sum(axis=0))
    assert np.allclose(vpls.area, 0.01)  # never less than one texel's area


def test_gather_matches_the_numpy_oracle(ctx):
    renderer = DIRRenderer(tiny_demo(method="dir", dir_vpls=4), ctx)
    renderer.render_frame()
    assert len(renderer.delta_vpls) == 4 and len(renderer.object_vpls) == 4
    assert np.any(renderer.delta_vpls.flux < 0) and np.any(renderer.delta_vpls.flux > 0)
    gathered = renderer.read("gathered_irradiance")
    pos_id, normal, albedo = _gbuffer(renderer)
    geometry = pos_id[..., 3] > 0
    synthetic = geometry & (albedo[..., 3] > 0.5)
    real = geometry & ~synthetic
    expected = np.zeros_like(gathered, dtype=np.float64)
    expected[real] = gather_numpy(renderer.delta_vpls, pos_id[real, :3], normal[real, :3])
    expected[synthetic] = gather_numpy(renderer.object_vpls, pos_id[synthetic, :3], normal[synthetic, :3])
    assert real.sum() > 1000 and synthetic.sum() > 100
    scale = np.abs(expected).max()
    assert scale > 0
    assert np.max(np.abs(gathered - expected)) < 1e-4 * scale
    assert not np.any(gathered[~geometry])
    renderer.release()


def test_dir_is_deterministic(ctx):
    images = []
    for _ in range(2):
        with DIRRenderer(tiny_demo(method="dir", dir_vpls=16), ctx) as renderer:
            renderer.render_frame()
            renderer.render_frame()
            images.append(renderer.images().composite)
    assert np.array_equal(images[0], images[1])
    assert not np.array_equal(images[0], np.full_like(images[0], 0.5))


def test_dir_without_object_gives_exactly_zero_delta(ctx):
    scene = tiny_demo(method="dir")
    scene.synthetic = []
    with DIRRenderer(scene.with_settings(dir_vpls=64), ctx) as renderer:
        renderer.render_frame()
        assert len(renderer.delta_vpls) == 0 and len(renderer.object_vpls) == 0
        images = renderer.images()
    assert np.array_equal(images.composite, images.background)
    assert np.array_equal(images.delta_only, images.background)


def test_dir_darkens_the_shadow_and_lights_the_object(ctx):
    renderer = open_renderer(tiny_demo(method="dir", dir_vpls=64), ctx)
    renderer.render_frame()
    gathered = renderer.read("gathered_irradiance")
    _, _, albedo = _gbuffer(renderer)
    assert gathered[albedo[..., 3] > 0.5].mean() > 0  # O's indirect light
    images = renderer.images()
    delta = images.composite - images.background
    assert delta[~images.mask].mean() < 0
    renderer.release()


def test_vplset_packing():
    v = VPLSet(np.array([[1.0, 2.0, 3.0]]), np.array([[0.0, 1.0, 0.0]]), np.array([[-1.0, 0.5, 2.0]]), np.array([0.25]))
    assert np.array_equal(v.packed()[0], np.array([1, 2, 3, 0.25, 0, 1, 0, 0, -1, 0.5, 2, 0], np.float32))
