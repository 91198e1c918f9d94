"""Differential Instant Radiosity (methods/dir.py), the method factory, and the
sequence command's determinism and flicker figure, on tiny scenes."""

from __future__ import annotations

import numpy as np
import pytest

from deltafield.errors import InputError
from deltafield.methods import all_methods, open_renderer
from deltafield.methods.dir import (DIRRenderer, TexelPool, VPLSet, gather_numpy, sample_vpls,
                                    stratified_indices)
from deltafield.scene.demo import demo_scene
from deltafield.scene.model import Settings

TINY = Settings(lpv_resolution=8, propagation_steps=4, rsm_resolution=64, method="dir")


def _tiny(**settings):
    import dataclasses

    scene = demo_scene(80, 60, dataclasses.replace(TINY, **settings))
    scene.render_background = False
    scene.background_rgb = np.full(scene.background_rgb.shape, 0.5, np.float32)
    return scene


def _gbuffer(renderer):
    return tuple(renderer.read(f"gbuffer.{name}") for name in ("pos_id", "normal", "albedo"))


def test_open_renderer_picks_the_registered_renderer(ctx):
    for spec in all_methods():
        with open_renderer(_tiny(method=spec.name), ctx) as renderer:
            assert type(renderer) is spec.renderer and renderer.method == spec.name
    with open_renderer(_tiny(dir_vpls=8), ctx) as renderer:
        assert isinstance(renderer, DIRRenderer) and renderer.vpls == 8


def test_vpl_count_is_checked(ctx):
    for bad in (0, 4097, 2.5):
        with pytest.raises(InputError, match="dir-vpls"):
            DIRRenderer(_tiny(dir_vpls=bad), ctx)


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
    renderer = DIRRenderer(_tiny(dir_vpls=4), ctx)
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
        with DIRRenderer(_tiny(dir_vpls=16), ctx) as renderer:
            renderer.render_frame()
            renderer.render_frame()
            images.append(renderer.images().composite)
    assert np.array_equal(images[0], images[1])
    assert not np.array_equal(images[0], np.full_like(images[0], 0.5))


def test_dir_without_object_gives_exactly_zero_delta(ctx):
    scene = _tiny()
    scene.synthetic = []
    with DIRRenderer(scene.with_settings(dir_vpls=64), ctx) as renderer:
        renderer.render_frame()
        assert len(renderer.delta_vpls) == 0 and len(renderer.object_vpls) == 0
        images = renderer.images()
    assert np.array_equal(images.composite, images.background)
    assert np.array_equal(images.delta_only, images.background)


def test_dir_darkens_the_shadow_and_lights_the_object(ctx):
    renderer = open_renderer(_tiny(dir_vpls=64), ctx)
    renderer.render_frame()
    gathered = renderer.read("gathered_irradiance")
    _, _, albedo = _gbuffer(renderer)
    assert gathered[albedo[..., 3] > 0.5].mean() > 0  # O's indirect light
    images = renderer.images()
    delta = images.composite - images.background
    assert delta[~images.mask].mean() < 0
    renderer.release()


@pytest.mark.parametrize("method", ["dir", "dr", "dlpv"])
def test_sequence_is_deterministic_and_its_flicker_is_the_mean_change(ctx, method):
    from deltafield.evaluation.metrics import flicker
    from deltafield.sequence import render_sequence

    scene = _tiny(method=method, dir_vpls=16)
    a = render_sequence(scene, 6.0, 3, ctx)
    b = render_sequence(scene, 6.0, 3, ctx)
    for x, y in zip(a["composites"], b["composites"]):
        assert np.array_equal(x, y)
    assert not np.array_equal(a["composites"][0], a["composites"][2])  # the light moved
    real = ~a["mask"]
    deltas = [d.astype(np.float64) for d in a["deltas"]]
    expected = np.mean([np.abs(q[real] - p[real]).mean() for p, q in zip(deltas, deltas[1:])]) / \
        np.mean([np.abs(d[real]).mean() for d in deltas])
    assert a["record"]["flicker"] == pytest.approx(expected, rel=1e-9)
    assert flicker(a["deltas"], real)["flicker"] == a["record"]["flicker"]
    # The first frame is the scene as given: a plain render.
    with open_renderer(scene, ctx) as renderer:
        renderer.render_frame()
        assert np.array_equal(renderer.images().composite, a["composites"][0])
    # No orbit: every frame the same, flicker exactly 0.
    still = render_sequence(scene, 0.0, 2, ctx)
    assert still["record"]["flicker"] == 0.0


def test_sequence_bad_input(ctx):
    from deltafield.sequence import render_sequence

    with pytest.raises(InputError, match="--frames"):
        render_sequence(_tiny(), 10.0, 1, ctx)


def test_orbit_turns_lights_about_the_vertical_axis():
    from deltafield.sequence import orbit_lights
    from deltafield.scene.model import DirectionalLight, SpotLight

    d = DirectionalLight(np.array([1.0, -1.0, 0.0]) / np.sqrt(2), np.ones(3))
    s = SpotLight(np.array([1.0, 2.0, 0.0]), np.array([-1.0, 0.0, 0.0]), np.ones(3), 20.0, 30.0)
    d2, s2 = orbit_lights([d, s], 90.0, np.array([0.0, 0.0, 0.0]))
    assert np.allclose(d2.direction_world, np.array([0.0, -1.0, -1.0]) / np.sqrt(2))
    assert np.allclose(s2.position_world, [0.0, 2.0, -1.0])
    assert np.allclose(s2.direction_world, [0.0, 0.0, 1.0])


def test_vplset_packing():
    v = VPLSet(np.array([[1.0, 2.0, 3.0]]), np.array([[0.0, 1.0, 0.0]]), np.array([[-1.0, 0.5, 2.0]]), np.array([0.25]))
    assert np.array_equal(v.packed()[0], np.array([1, 2, 3, 0.25, 0, 1, 0, 0, -1, 0.5, 2, 0], np.float32))


TINY_TOML = """
[camera]
width = 64
height = 48
intrinsics = { fx = 60.0, fy = 60.0, cx = 31.5, cy = 23.5 }
world_to_camera = [[1.0, 0.0, 0.0, 0.0], [0.0, -0.8, 0.6, 0.0], [0.0, -0.6, -0.8, 1.0], [0.0, 0.0, 0.0, 1.0]]

[background]
render_real_scene = true

[[real]]
shape = "quad"
size = [1.2, 1.2]

[[synthetic]]
shape = "box"
size = [0.15, 0.15, 0.15]
object_to_world = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.075], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]

[[lights]]
type = "directional"
direction = [-0.5, -0.7, -0.3]
irradiance = [3.0, 3.0, 3.0]

[settings]
lpv_resolution = 8
propagation_steps = 4
rsm_resolution = 64
"""


def test_sequence_command_writes_frames_and_flicker(tmp_path):
    import argparse
    import json

    from deltafield.commands import sequence_cmd

    (tmp_path / "scene.toml").write_text(TINY_TOML)
    parser = argparse.ArgumentParser()
    sequence_cmd.add_arguments(parser)
    for run in ("a", "b"):
        args = parser.parse_args([str(tmp_path / "scene.toml"), "--orbit-light", "20", "--frames", "3", "--out",
                                  str(tmp_path / run), "--method", "dir", "--dir-vpls", "32"])
        assert sequence_cmd.run(args) == 0
    names = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert names == ["flicker.json", "frame_000.png", "frame_001.png", "frame_002.png"]
    for name in names[1:]:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    record = json.loads((tmp_path / "a" / "flicker.json").read_text())
    assert record["frames"] == 3 and record["method"] == "dir" and record["vpls"] == 32
    assert record["settings"]["dir_vpls"] == 32 and record["settings"]["method"] == "dir"
    assert record["flicker"] > 0 and len(record["per_step_change"]) == 2
    with pytest.raises(InputError, match="only the dir method"):
        sequence_cmd.run(parser.parse_args([str(tmp_path / "scene.toml"), "--orbit-light", "20", "--frames", "3",
                                            "--out", str(tmp_path / "c"), "--dir-vpls", "32"]))


def test_sequence_against_a_path_traced_reference(tmp_path):
    """--reference-spp path-traces the same orbit; a sequence scored against its
    own reference frames has flicker 0, and dr's flicker against the reference
    is finite and recorded beside the plain figure."""
    import argparse
    import json

    from deltafield.commands import sequence_cmd
    from deltafield.evaluation.metrics import flicker
    from deltafield.scene.loader import load_scene
    from deltafield.sequence import reference_sequence

    (tmp_path / "scene.toml").write_text(TINY_TOML)
    parser = argparse.ArgumentParser()
    sequence_cmd.add_arguments(parser)
    args = parser.parse_args([str(tmp_path / "scene.toml"), "--orbit-light", "30", "--frames", "3", "--out",
                              str(tmp_path / "seq"), "--method", "dr", "--reference-spp", "16"])
    assert sequence_cmd.run(args) == 0
    record = json.loads((tmp_path / "seq" / "flicker.json").read_text())
    assert record["against_reference"] and record["reference_spp"] == 16 and record["reference_max_depth"] == 3
    assert 0 < record["flicker"] < 10 and record["flicker_no_reference"] > 0
    assert record["reference_mean_abs_change"] > 0  # the path-traced shadow moves too
    scene = load_scene(tmp_path / "scene.toml")
    deltas, mask = reference_sequence(scene, 30.0, 3, 16)
    assert flicker(deltas, ~mask, deltas)["flicker"] == 0.0
    with pytest.raises(InputError, match="--reference-spp"):
        sequence_cmd.run(parser.parse_args([str(tmp_path / "scene.toml"), "--orbit-light", "30", "--frames", "3",
                                            "--out", str(tmp_path / "bad"), "--reference-spp", "0"]))
    assert not (tmp_path / "bad").exists()
