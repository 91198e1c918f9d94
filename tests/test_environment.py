"""The environment light: one probe at infinity (scene/environment.py), read by
dvct's cones and median-cut into point lights for the other methods; its
prefiltering, its loading from TOML and scene JSON, the Mitsuba reference's
envmap, and the cones' analytic shadow of a disc under a uniform sky."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from deltafield.errors import InputError
from deltafield.methods import open_renderer
from deltafield.oracle import cones
from deltafield.scene import environment as env
from deltafield.scene.loader import load_scene
from helpers import demo, write_json_scene, write_toml


def write_hdr(path, image_rgb) -> str:
    cv2.imwrite(str(path), np.ascontiguousarray(np.asarray(image_rgb, np.float32)[..., ::-1]))
    return str(path)


def sky_with_sun(h=32, w=64, sky=0.5, sun=(200.0, 180.0, 150.0), row=4, col=40):
    image = np.full((h, w, 3), sky, np.float32)
    image[row, col] = sun
    return image


def test_prefilter_is_the_cone_mean_and_keeps_a_uniform_sky():
    rng = np.random.default_rng(2)
    radiance = rng.uniform(0, 1, (32, 64, 3))
    omega = env.latlong_solid_angles(64, 32)
    assert omega.sum() == pytest.approx(4 * math.pi)
    half = env.cone_half_angle_rad(16)
    out = env.prefilter(radiance, omega, half, size=(32, 16))
    src = env.latlong_directions(64, 32).reshape(-1, 3)
    d = env.latlong_directions(32, 16)
    for r, c in [(0, 0), (5, 17), (15, 31), (8, 3)]:
        inside = src @ d[r, c] >= math.cos(half)
        want = (radiance.reshape(-1, 3)[inside] * omega.reshape(-1)[inside, None]).sum(0) / omega.reshape(-1)[inside].sum()
        np.testing.assert_allclose(out[r, c], want, rtol=1e-9)
    np.testing.assert_allclose(env.prefilter(np.full((32, 64, 3), 2.0), omega, half, (32, 16)), 2.0, rtol=1e-12)


def test_binning_keeps_the_probes_energy(tmp_path):
    # A probe finer than the bins: their L dOmega is kept, to 1e-4 (measured 1.4e-5: the few
    # tiny bins at the poles that no pixel's direction falls in are sampled instead).
    light = env.load_environment(write_hdr(tmp_path / "sky.hdr", sky_with_sun(256, 512, row=30, col=320)),
                                 scale=2.0, rotate_deg=30.0)
    radiance, omega = light.world_latlong()
    g = light._geometry
    total = 2.0 * np.einsum("hw,hwc->c", g.omega_sr, light.image_rgb.astype(np.float64))
    np.testing.assert_allclose((radiance * omega[..., None]).sum((0, 1)), total, rtol=1e-4)
    # the sun lands where the rotated probe puts it
    sun_dir, _ = light.mapping.pixel_to_world(np.array(320.0), np.array(30.0))
    row, col = np.unravel_index(np.argmax(radiance[..., 0]), radiance.shape[:2])
    assert env.latlong_directions(*radiance.shape[1::-1])[row, col] @ sun_dir > 0.99


def test_a_probe_coarser_than_the_bins_is_sampled_and_a_uniform_sky_stays_uniform(tmp_path):
    light = env.load_environment(write_hdr(tmp_path / "sky.hdr", np.full((8, 16, 3), 0.7, np.float32)))
    radiance, _ = light.world_latlong()
    np.testing.assert_allclose(radiance, light.image_rgb[0, 0, 0], rtol=1e-6)  # 0.7 as RGBE stores it


def test_point_lights_carry_the_whole_sphere(tmp_path):
    light = env.load_environment(write_hdr(tmp_path / "sky.hdr", sky_with_sun()), scale=1.5)
    lights = light.point_lights(8)
    g = light._geometry
    total = 1.5 * np.einsum("hw,hwc->c", g.omega_sr, light.image_rgb.astype(np.float64))
    np.testing.assert_allclose(sum(x.irradiance_w_m2 for x in lights), total, rtol=1e-9)


def _binned_total(light):
    radiance, omega = light.world_latlong()
    return (radiance * omega[..., None]).sum(axis=(0, 1))


def test_compact_sources_take_the_sun_out_and_keep_the_energy(tmp_path):
    light = env.load_environment(write_hdr(tmp_path / "sky.hdr", sky_with_sun()), scale=1.5)
    half = env.cone_half_angle_rad(32)
    lights, rest = light.compact_sources(4, half)
    assert len(lights) == 1  # one compact patch: the sun; the uniform sky is no source
    radiance, omega = light.world_latlong()
    # exactly the environment's light, split between the two
    np.testing.assert_allclose(lights[0].irradiance_w_m2 + _binned_total(rest), _binned_total(light), rtol=1e-12)
    # the light travels away from the sun's texel, and carries nearly all of it
    sun_dir = env.latlong_directions(64, 32)[4, 40]
    assert float(-lights[0].direction_world @ sun_dir) > math.cos(math.radians(4.0))
    above_sky = (np.maximum(radiance - 1.5 * 0.5, 0.0) * omega[..., None]).sum(axis=(0, 1))
    np.testing.assert_allclose(lights[0].irradiance_w_m2, above_sky, rtol=1e-6)
    # what is left is the sky, without the sun
    np.testing.assert_allclose(rest.radiance_w_m2_sr, 1.5 * 0.5, rtol=1e-6)
    # none asked for: nothing taken, the bins as they were
    none, same = light.compact_sources(0, half)
    assert none == [] and np.array_equal(same.radiance_w_m2_sr, radiance)


def test_compact_sources_brightest_first_and_a_uniform_sky_has_none(tmp_path):
    image = sky_with_sun()
    image[20, 10] = (400.0, 400.0, 400.0)  # below the first sun, brighter
    light = env.load_environment(write_hdr(tmp_path / "two.hdr", image))
    lights, _ = light.compact_sources(4, env.cone_half_angle_rad(16))
    assert len(lights) == 2 and lights[0].irradiance_w_m2.sum() > lights[1].irradiance_w_m2.sum()
    assert len(light.compact_sources(1, env.cone_half_angle_rad(16))[0]) == 1
    uniform = env.load_environment(write_hdr(tmp_path / "uniform.hdr", np.full((32, 64, 3), 0.7, np.float32)))
    assert uniform.compact_sources(4, env.cone_half_angle_rad(16))[0] == []


def test_a_doorway_a_few_cones_wide_is_taken_out_as_one_soft_source(tmp_path):
    """A bright disc of 18 degrees radius on a dim sky (a doorway: most of the
    light, wider than a cone) is no detail against the cone-sized light about
    it, but stands out against the light twice the widest source's radius
    about it: one source, about the doorway's size, with most of its light."""
    h, w = 128, 256
    d = env.latlong_directions(w, h)
    towards = np.array([1.0, 0.3, 0.2]) / np.linalg.norm([1.0, 0.3, 0.2])
    image = np.full((h, w, 3), 0.2, np.float32)
    image[d @ towards > math.cos(math.radians(18.0))] = 20.0
    light = env.load_environment(write_hdr(tmp_path / "door.hdr", image))
    lights, rest = light.compact_sources(4, env.cone_half_angle_rad(32))
    assert len(lights) >= 1
    door = lights[0]
    assert float(-door.direction_world @ towards) > math.cos(math.radians(2.0))
    assert 14.0 < door.angular_radius_deg < 22.0
    radiance, omega = light.world_latlong()
    in_door = (np.maximum(radiance - 0.2, 0.0) * omega[..., None]).sum(axis=(0, 1))
    assert door.irradiance_w_m2[0] > 0.8 * in_door[0]
    # the split still adds up to the environment
    total = sum(x.irradiance_w_m2 for x in lights) + _binned_total(rest)
    np.testing.assert_allclose(total, _binned_total(light), rtol=1e-9)


def test_a_sky_bright_at_its_horizon_over_a_black_ground_is_no_source(tmp_path):
    """What a fisheye looking up sees of a hazy sky: brighter towards the horizon,
    nothing below it. The band above the horizon stands out against the light
    within 60 degrees of it all round, but it is a ring, not a disc: taken out as
    one light it would shine from the zenith. It stays with the cones."""
    h, w = 128, 256
    d = env.latlong_directions(w, h)
    up = d[..., 1:2]
    image = (np.where(up > 0.0, 1.0 + 3.0 * (1.0 - up) ** 4, 0.0) * np.ones(3)).astype(np.float32)
    light = env.load_environment(write_hdr(tmp_path / "haze.hdr", image))
    assert light.compact_sources(4, env.cone_half_angle_rad(32))[0] == []
    # a sun in the same sky is still taken out, from where it is
    sun = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
    image[d @ sun > math.cos(math.radians(1.5))] = 500.0
    lights, _ = env.load_environment(write_hdr(tmp_path / "haze_sun.hdr", image)).compact_sources(
        4, env.cone_half_angle_rad(32))
    assert len(lights) == 1 and float(-lights[0].direction_world @ sun) > math.cos(math.radians(2.0))


def _toml_scene(folder, **light):
    cv2.imwrite(str(folder / "photo.png"), np.full((36, 48, 3), 128, np.uint8))
    doc = {
        # examples/tabletop's camera, 0.6 m closer, at 48 x 36
        "camera": {"width": 48, "height": 36, "intrinsics": {"fx": 42.0, "fy": 42.0, "cx": 23.5, "cy": 17.5},
                   "world_to_camera": [[0.99388, 0.0, -0.11043, 0.0], [0.05338, -0.87542, 0.48041, 0.04377],
                                       [-0.09667, -0.48337, -0.87006, 0.45858], [0, 0, 0, 1]]},
        "background": {"image": "photo.png"},
        "real": [{"name": "table", "shape": "quad", "size": [1.0, 1.0], "albedo": [0.6, 0.6, 0.6]}],
        "synthetic": [{"name": "ball", "shape": "sphere", "size": [0.06], "albedo": [0.8, 0.2, 0.1],
                       "object_to_world": [[1, 0, 0, 0], [0, 1, 0, 0.061], [0, 0, 1, 0], [0, 0, 0, 1]]}],
        "lights": [{"type": "environment", "path": "sky.hdr"} | light],
        "settings": {"method": "dvct", "lpv_resolution": 16, "rsm_resolution": 64, "dvct_gather_scale": 1},
    }
    return write_toml(folder, doc)


def test_toml_environment_loads_and_bad_values_name_the_field(tmp_path):
    write_hdr(tmp_path / "sky.hdr", sky_with_sun())
    scene = load_scene(_toml_scene(tmp_path, scale=3.0, rotate_deg=10.0))
    assert scene.lights == [] and scene.environment.scale == 3.0
    assert scene.environment.mapping.rotate_deg == 10.0
    for light, message in [({"scale": -1.0}, "scale"), ({"scale": "nan"}, "scale"), ({"path": "none.hdr"}, "none.hdr"),
                           ({"model": "fisheye9"}, "model"), ({"colour": 1}, "colour")]:
        with pytest.raises(InputError, match=message):
            load_scene(_toml_scene(tmp_path, **light))


def test_json_environment_loads_as_schema_md_says(tmp_path):
    write_hdr(tmp_path / "probe.hdr", sky_with_sun())
    path = write_json_scene(tmp_path, lights=[{"type": "environment", "file": "probe.hdr", "scale": 3.0,
                                               "rotation_deg": 15.0}])
    scene = load_scene(path) if False else __import__("deltafield.scene.gtjson", fromlist=["x"]).load_gt_scene(
        path, background=None)
    assert scene.lights == [] and scene.environment.scale == 3.0 and scene.environment.mapping.rotate_deg == 15.0
    # SCHEMA.md: d_env = Ry(a)^T d, phi = atan2(x, -z), theta = acos(y), x = phi / 2pi W - 0.5, y = theta / pi (H-1)
    d = np.array([0.3, 0.5, -0.81])
    d /= np.linalg.norm(d)
    a = math.radians(15.0)
    ry = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    de = ry.T @ d
    x = (math.atan2(de[0], -de[2]) % (2 * math.pi)) / (2 * math.pi) * 64 - 0.5
    y = math.acos(de[1]) / math.pi * 31
    u, v, _ = scene.environment.mapping.world_to_pixel(d)
    assert (float(u), float(v)) == pytest.approx((x, y), abs=1e-9)
    with pytest.raises(InputError, match="at most one environment"):
        __import__("deltafield.scene.gtjson", fromlist=["x"]).load_gt_scene(write_json_scene(
            tmp_path, lights=[{"type": "environment", "file": "probe.hdr"}] * 2), background=None)


def test_point_light_methods_get_the_median_cut(tmp_path, ctx):
    write_hdr(tmp_path / "sky.hdr", sky_with_sun())
    scene = load_scene(_toml_scene(tmp_path)).with_settings(method="dr", environment_lights=4)
    with open_renderer(scene, ctx) as renderer:
        assert len(renderer.scene.lights) == 4 and renderer.scene.environment is None
    with open_renderer(scene.with_settings(method="dvct", environment_lights=16), ctx) as renderer:
        # the sun taken out as one shadow-mapped light, the sky left to the cones
        assert len(renderer.scene.lights) == 1 and isinstance(renderer.scene.environment, env.BinnedEnvironment)
    with open_renderer(scene.with_settings(method="dvct", dvct_environment_sources=0), ctx) as renderer:
        assert renderer.scene.lights == [] and renderer.scene.environment is not None


def test_dvct_renders_the_photo_of_an_environment_lit_scene_as_the_median_cut_lights_it(tmp_path, ctx):
    write_hdr(tmp_path / "sky.hdr", sky_with_sun())
    scene = load_scene(_toml_scene(tmp_path)).with_settings(environment_lights=8)
    scene.render_background = True
    photos = {}
    for method in ("dr", "dvct"):
        with open_renderer(scene.with_settings(method=method), ctx) as renderer:
            photos[method] = np.asarray(renderer.scene.background_rgb).copy()
            lights = renderer.scene.lights
        if method == "dvct":  # its frame keeps the sun as its one light, the photo had all eight
            assert len(lights) == 1
    assert photos["dvct"].max() > 0.1 and np.array_equal(photos["dvct"], photos["dr"])


def test_dvct_under_a_sky_shades_o_and_darkens_the_table_under_it(tmp_path, ctx):
    write_hdr(tmp_path / "sky.hdr", np.full((16, 32, 3), 1.0, np.float32))
    scene = load_scene(_toml_scene(tmp_path))
    with open_renderer(scene, ctx) as renderer:
        renderer.render_frame()
        images = renderer.images()
    delta_rgb = images.composite - images.background
    delta = delta_rgb[..., 0]
    real = images.coverage == 0.0  # the pixels O does not touch
    assert images.mask.any() and np.all(np.isfinite(images.composite))
    # a shadow, and the orange ball's own bounce (through the surfels) far weaker
    # (measured 0.022 of the shadow's depth) and orange
    assert delta[real].min() < -0.05 and 0.0 < delta[real].max() < 0.05 * -delta[real].min()
    bright = real & (delta > 0)
    assert delta_rgb[bright].sum(0)[0] > 3 * delta_rgb[bright].sum(0)[2]
    # the darkest real pixel lies next to O (the contact shadow), not at the image edge
    rows, cols = np.nonzero(images.mask)
    r, c = np.unravel_index(np.argmin(np.where(real, delta, 0.0)), delta.shape)
    assert abs(r - rows.mean()) < 12 and abs(c - cols.mean()) < 12
    # O is lit by the sky: about albedo * L on its upper half (pi L irradiance, over pi), less below
    assert 0.2 < images.composite[images.mask][:, 0].max() < 0.8 * 1.05
    scene.synthetic = []
    with open_renderer(scene, ctx) as renderer:
        renderer.render_frame()
        empty = renderer.images()
    assert np.array_equal(empty.composite, empty.background)


def _sky_volumes(sigma_object, n):
    zero, zero_sh = np.zeros((n, n, n)), np.zeros((n, n, n, 3, 4))
    return {"sigma_real": cones.mip_chain(zero), "sigma_object": cones.mip_chain(sigma_object),
            "emission_real": cones.mip_chain(zero_sh), "emission_delta": cones.mip_chain(zero_sh),
            "emission_object": cones.mip_chain(zero_sh)}


@pytest.mark.parametrize("height_cells, radius_cells", [(6, 3), (8, 4), (10, 6), (12, 4)])
def test_cones_block_about_pi_l_sin2_of_a_solid_ball_under_a_uniform_sky(height_cells, radius_cells):
    """A solid opaque ball (radius r, centre h above a receiver) under a uniform
    sky L blocks pi L (r / h)^2. Measured with 32 cones: coverage (the default)
    1.19-1.25 of it (the footprint's blur fattens the ball a little),
    extinction 1.8-3.7 (a footprint the ball partly covers is closed)."""
    n, s = 32, 0.1
    x = (np.arange(n) + 0.5) * s
    gx, gy = np.meshgrid(x, x, indexing="xy")
    ball = ((gx[None] - 1.6) ** 2 + (gy[None] - 1.6) ** 2 + (x[:, None, None] - height_cells * s - 0.05) ** 2
            < (radius_cells * s) ** 2).astype(np.float64)
    analytic = math.pi * (radius_cells / height_cells) ** 2
    sky = np.ones((8, 16, 3))
    blocked = {}
    for mode, sigma in (("coverage", cones.coverage(ball)),
                        ("extinction", cones.extinction(ball, s, cones.OBJECT_CELL_OPTICAL_DEPTH))):
        e_rho, e_mu = cones.gather(np.array([1.6, 1.6, 0.05]), np.array([0.0, 0.0, 1.0]), 32, _sky_volumes(sigma, n),
                                   np.zeros(3), s, 2.0, object_opacity=mode, environment=sky)
        blocked[mode] = (e_mu[0] - e_rho[0]) / analytic
    assert 1.0 < blocked["coverage"] < 1.35
    assert blocked["extinction"] > 1.6


@pytest.mark.parametrize("height_cells, radius_cells", [(4, 4), (6, 6), (8, 4), (4, 8)])
def test_cones_block_about_pi_l_sin2_of_a_disc_under_a_uniform_sky(height_cells, radius_cells):
    """An opaque disc one cell thin above a receiver under a uniform sky L blocks
    pi L sin^2(a) of its irradiance (a: the disc's half-angle seen from the
    receiver). With 64 cones, measured: extinction (OBJECT_CELL_OPTICAL_DEPTH)
    1.01-1.22 of it; coverage 0.2-0.7 (a coarse footprint averages the disc with
    the empty cells beside it: a thin O leaks)."""
    n, s = 32, 0.1
    x = (np.arange(n) + 0.5) * s
    gx, gy = np.meshgrid(x, x, indexing="xy")
    sigma = np.zeros((n, n, n))
    sigma[height_cells][(gx - 1.6) ** 2 + (gy - 1.6) ** 2 < (radius_cells * s) ** 2] = \
        cones.extinction(1.0, s, cones.OBJECT_CELL_OPTICAL_DEPTH)
    sky = np.ones((8, 16, 3))
    e_rho, e_mu = cones.gather(np.array([1.6, 1.6, 0.05]), np.array([0.0, 0.0, 1.0]), 64, _sky_volumes(sigma, n),
                               np.zeros(3), s, 2.0, object_opacity="extinction", environment=sky)
    assert e_mu[0] == pytest.approx(math.pi, rel=1e-12)  # nothing in the way: pi L exactly
    analytic = math.pi * radius_cells ** 2 / (radius_cells ** 2 + height_cells ** 2)
    assert 0.95 < (e_mu[0] - e_rho[0]) / analytic < 1.25


@pytest.mark.parametrize("emission", [False, True])
def test_surfel_light_matches_the_oracle_and_marks_what_o_changes(ctx, emission):
    """The environment's light on surfels (emission False), and with the emission
    volumes' light too (True: the real scene's second bounce reads them)."""
    from deltafield.gpu.lpv import LPVGrid
    from deltafield.gpu.passes.rsm import RSMPass
    from deltafield.gpu.passes.surfel_light import SurfelLightPass
    from test_dvct import CELL, ORIGIN, RES, _empty_volumes, _gpu_volumes

    rng = np.random.default_rng(3)
    n = RES
    ball = np.zeros((n, n, n))
    ball[4:6, 4:6, 3:5] = 0.9  # O's coverage
    glow = rng.uniform(0, 0.5, (n, n, n, 3, 4)) * (rng.uniform(size=(n, n, n, 1, 1)) < 0.3) if emission else None
    vol = _empty_volumes(n, sigma_object=ball, **({"emission_real": glow} if emission else {}))
    sky = rng.uniform(0.2, 1.0, (4, 8, 3))
    volumes = _gpu_volumes(ctx, vol, sky)
    r = 4
    pos = ORIGIN + rng.uniform(1.5, n - 1.5, (r, r, 3)) * CELL
    pos[0, 0] = ORIGIN + np.array([4.5, 2.5, 4.0]) * CELL  # right under O
    normal = rng.normal(size=(r, r, 3))
    normal[0, 0] = (0.0, 1.0, 0.0)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    ids = np.ones((r, r))
    ids[3] = 2.0  # the last row on O (first_object_id 2)
    ids[2, 3] = 0.0  # an unused texel
    albedo_area = np.concatenate([rng.uniform(0.1, 0.9, (r, r, 3)), rng.uniform(1e-4, 1e-3, (r, r, 1))], -1)
    light_pass = SurfelLightPass(ctx)
    surfels = light_pass.upload(np.concatenate([pos, ids[..., None]], -1).astype("f4"),
                                np.concatenate([normal, np.zeros((r, r, 1))], -1).astype("f4"),
                                albedo_area.astype("f4"), "test")
    rsm_rho, rsm_mu = RSMPass(ctx).make_targets(r, "rho"), RSMPass(ctx).make_targets(r, "mu")
    light_pass.run(surfels=surfels, grid=LPVGrid(ORIGIN, CELL, n), volumes=volumes, rsm_rho=rsm_rho, rsm_mu=rsm_mu,
                   cone_count=16, start_cells=1.0, object_opacity="coverage", first_object_id=2, emission=emission)
    read = {name: {k: np.frombuffer(getattr(rsm, k).read(), np.float32).reshape(r, r, 4) for k in ("pos_id", "flux")}
            for name, rsm in (("rho", rsm_rho), ("mu", rsm_mu))}
    for j in range(r):
        for i in range(r):
            if ids[j, i] == 0:
                assert read["rho"]["pos_id"][j, i, 3] == 0 and read["mu"]["pos_id"][j, i, 3] == 0
                continue
            on_o = ids[j, i] == 2
            e_rho, e_mu = cones.gather(pos[j, i], normal[j, i], 16, vol, ORIGIN, CELL, 1.0, receiver_is_object=on_o,
                                       object_opacity="coverage", environment=sky)
            scale = albedo_area[j, i, :3] * albedo_area[j, i, 3]
            np.testing.assert_allclose(read["rho"]["flux"][j, i, :3], scale * e_rho, rtol=1e-4)
            if on_o:
                assert read["mu"]["pos_id"][j, i, 3] == 0  # O is not in mu
            else:
                np.testing.assert_allclose(read["mu"]["flux"][j, i, :3], scale * e_mu, rtol=1e-4)
                shaded = not np.array_equal(e_rho, e_mu)
                assert read["rho"]["pos_id"][j, i, 3] == ids[j, i] + (0.5 if shaded else 0.0)
    assert read["rho"]["pos_id"][0, 0, 3] == 1.5  # the surfel under O is one O shades


def test_surfels_cover_the_real_surfaces_inside_the_volume_and_o():
    from deltafield.gpu.passes.surfel_light import sample_surfels

    scene = demo(32, 24)
    lo, hi = np.array([-0.3, -0.1, -0.3]), np.array([0.3, 0.5, 0.3])
    pos_id, normal, albedo_area = sample_surfels(scene.real, scene.synthetic, lo, hi, 32)
    used = pos_id[..., 3] > 0
    assert np.all(pos_id[used][:, :3] >= lo - 1e-9) and np.all(pos_id[used][:, :3] <= hi + 1e-9)
    real = used & (pos_id[..., 3] <= len(scene.real))
    # both sides of every real point: the normals sum to nothing
    assert np.abs(normal[real][:, :3].sum(0)).max() < 1e-3 * real.sum()
    # O's area is its surface's (a sphere of the demo, inside the box)
    o = pos_id[..., 3] > len(scene.real)
    sphere = scene.synthetic[0]
    tri = sphere.vertices_world[sphere.faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    assert albedo_area[o][:, 3].sum() == pytest.approx(area, rel=1e-5)
    again = sample_surfels(scene.real, scene.synthetic, lo, hi, 32)
    assert all(np.array_equal(a, b) for a, b in zip((pos_id, normal, albedo_area), again))


@pytest.mark.parametrize("method", ["dr", "dvct"])
def test_turning_the_environment_moves_the_shadow_and_a_full_turn_gives_it_back(tmp_path, ctx, method):
    write_hdr(tmp_path / "sky.hdr", sky_with_sun(32, 64, sky=0.05, sun=(400.0, 380.0, 350.0), row=8, col=40))
    scene = load_scene(_toml_scene(tmp_path)).with_settings(method=method, environment_lights=4)
    with open_renderer(scene, ctx) as renderer:
        renderer.render_frame()
        first = renderer.read("composite")
        renderer.set_lights([], scene.environment.rotated(90.0))
        assert len(renderer.scene.lights) == (4 if method == "dr" else 1)  # dvct: the sun taken out
        renderer.render_frame()
        turned = renderer.read("composite")
        renderer.set_lights([], scene.environment.rotated(360.0))
        renderer.render_frame()
        back = renderer.read("composite")
    assert np.abs(turned - first).max() > 0.05  # the sun's shadow went elsewhere
    # A full turn: the same light, to rounding; for dvct a direction on a bin's edge may
    # land in the next bin (measured: 6 of 5184 values, at most 0.6 %, the one-pixel sun's).
    np.testing.assert_allclose(back, first, rtol=1e-2, atol=2e-3)
