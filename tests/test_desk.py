"""The real desk example (examples/desk/scene.toml) and radiometric registration.

The desk test needs ../shared/data beside the checkout (the scene file's paths are
relative to it); the registration tests are synthetic and always run.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from deltafield.methods import open_renderer
from deltafield.capture.registration import (
    albedo_from_photo,
    fit_light_scale,
    in_volume,
    irradiance_from_render,
    register_renderer,
    scale_lights,
)
from deltafield.errors import InputError
from deltafield.scene.model import DirectionalLight, SpotLight

ROOT = Path(__file__).resolve().parents[1]
DESK_SCENE = ROOT / "examples" / "desk" / "scene.toml"
# The scene file reaches the data as ../../../shared/data: beside the checkout.
DESK_DATA = DESK_SCENE.parent / ".." / ".." / ".." / "shared" / "data"
needs_desk = pytest.mark.skipif(
    not (DESK_DATA / "desk" / "real_static_scene.png").is_file()
    or not (DESK_DATA / "models" / "stanford-bunny.obj").is_file(),
    reason="../shared/data (desk photo, Stanford bunny) is not beside the checkout",
)
SMALL = {"rsm_resolution": 128, "lpv_resolution": 16, "propagation_steps": 16}


def _project(camera, points) -> np.ndarray:
    pose = camera.world_to_camera
    rvec, _ = cv2.Rodrigues(pose[:3, :3])
    uv, _ = cv2.projectPoints(np.asarray(points, np.float64).reshape(-1, 1, 3), rvec, pose[:3, 3], camera.K,
                              camera.distortion)
    return uv.reshape(-1, 2)


@pytest.fixture(scope="module")
def desk(gl_context):
    from deltafield.scene.loader import load_scene

    scene = load_scene(DESK_SCENE).with_settings(**SMALL)
    renderer = open_renderer(scene, gl_context)  # not released: that would end the shared context
    renderer.render_frame()
    return scene, renderer, renderer.images()


@needs_desk
def test_bunny_stands_on_the_marker(desk):
    scene, _, images = desk
    (u, v), = _project(scene.camera, [[0.0, 0.0, 0.0]])
    assert images.mask[int(round(v)), int(round(u))], f"the marker centre ({u:.1f}, {v:.1f}) is not on O"
    # Upright and about 9 cm tall, base on the desk, centred on the marker.
    lo, hi = scene.synthetic[0].bounds_world()
    assert abs(lo[1]) < 1e-6 and 0.08 < hi[1] < 0.10
    assert np.all(np.abs(0.5 * (lo + hi)[[0, 2]]) < 1e-3)


@needs_desk
def test_shadow_falls_away_from_the_light(desk):
    scene, _, images = desk
    sun = max((light for light in scene.lights if isinstance(light, DirectionalLight)),
              key=lambda light: float(np.sum(light.irradiance_w_m2)))
    travel = np.array([sun.direction_world[0], 0.0, sun.direction_world[2]])
    travel /= np.linalg.norm(travel)
    lo, hi = scene.synthetic[0].bounds_world()
    base = np.array([0.5 * (lo[0] + hi[0]), 0.0, 0.5 * (lo[2] + hi[2])])
    reach = 0.5 * float(np.max(hi - lo))  # about the footprint's half-size
    delta = (images.composite - images.background).mean(axis=2)
    shadow_uv = _project(scene.camera, [base + travel * (reach + d) for d in (0.03, 0.05)])
    far_uv = _project(scene.camera, [base - travel * (reach + 0.15)])  # towards the light, outside the volume
    for u, v in shadow_uv:
        i, j = int(round(u)), int(round(v))
        assert not images.mask[j, i], "the shadow sample is hidden by O"
        assert delta[j, i] < -0.02, f"no shadow at ({i}, {j}): delta {delta[j, i]:.4f}"
    for u, v in far_uv:
        assert delta[int(round(v)), int(round(u))] == 0.0


@needs_desk
def test_desk_lights_are_registered_to_the_photo(desk):
    """The file's irradiances are the registration's result (on the desk inside the
    volume): fitting them again gives 1."""
    scene, renderer, _ = desk
    ids, positions = renderer.real_surfaces()
    render = renderer.render_real_scene()
    near = (ids > 0) & in_volume(renderer, positions)
    assert near.sum() > 10_000
    fit = fit_light_scale(scene.background_rgb, render, near, "scale_and_white_balance")
    assert fit.scale == pytest.approx(1.0, abs=0.02) and np.allclose(fit.white_balance, 1.0, atol=0.02)
    # The whole view is dimmer on average (the window's light falls off across the desk).
    assert 0.6 < fit_light_scale(scene.background_rgb, render, ids > 0, "scale").scale < 0.95


# -- registration, synthetic -------------------------------------------------------

def _synthetic_render(seed=0, shape=(60, 80)):
    rng = np.random.default_rng(seed)
    render = rng.uniform(0.05, 0.3, size=shape + (3,))
    mask = np.ones(shape, dtype=bool)
    mask[:10] = False  # sky: not a real surface
    return render, mask


def test_scale_recovers_a_global_factor():
    render, mask = _synthetic_render()
    photo = 2.5 * render
    photo[:10] = 0.9  # outside the mask: ignored
    fit = fit_light_scale(photo, render, mask, "scale")
    assert fit.scale == pytest.approx(2.5, rel=1e-9)
    assert np.allclose(fit.white_balance, 1.0) and np.allclose(fit.rgb_scale, 2.5)
    assert fit.rms_after < 1e-9 < fit.rms_before
    assert fit.pixels == int(mask.sum())


def test_white_balance_recovers_per_channel_factors():
    render, mask = _synthetic_render(1)
    factors = np.array([1.8, 2.2, 2.9])
    fit = fit_light_scale(render * factors, render, mask, "scale_and_white_balance")
    assert np.allclose(fit.rgb_scale, factors, rtol=1e-9)
    assert fit.scale * fit.white_balance == pytest.approx(factors)
    assert fit.scale == pytest.approx(float(np.dot([0.2126, 0.7152, 0.0722], factors)))
    # The scalar mode on the same photo: the least-squares compromise, between the factors.
    scalar = fit_light_scale(render * factors, render, mask, "scale", robust=False)
    assert factors.min() < scalar.scale < factors.max()


def test_scale_ignores_unmodelled_objects_and_clipped_pixels():
    render, mask = _synthetic_render(2)
    photo = 2.5 * render
    photo[20:35, 10:40] = 0.02  # a dark real object the model does not have (a marker, a mug)
    photo[40:50, 50:70] = 1.0  # clipped highlights
    robust = fit_light_scale(photo, render, mask, "scale")
    assert robust.scale == pytest.approx(2.5, rel=1e-6)
    naive = fit_light_scale(photo, render, mask, "scale", robust=False, saturation=10.0)
    assert abs(naive.scale - 2.5) > 0.1
    with pytest.raises(InputError, match="no real-surface pixel"):
        fit_light_scale(np.ones_like(render), render, mask)  # every pixel clipped


def test_albedo_from_photo_recovers_albedo_per_mesh_and_per_pixel():
    shape = (40, 50)
    rng = np.random.default_rng(3)
    irradiance = rng.uniform(0.5, 3.0, size=shape + (3,))
    ids = np.zeros(shape, dtype=int)
    ids[:, :25], ids[:, 25:] = 1, 2
    true = {1: np.array([0.6, 0.4, 0.2]), 2: np.array([0.1, 0.8, 0.5])}
    albedo = np.where((ids == 1)[..., None], true[1], true[2])
    photo = albedo * irradiance / np.pi
    est = albedo_from_photo(photo, irradiance, ids > 0, ids)
    for k in (1, 2):
        assert np.allclose(est.per_mesh[k], true[k], rtol=1e-9) and not est.clamped[k]
        assert est.pixels[k] == int((ids == k).sum())
    assert np.allclose(est.albedo_map, albedo, rtol=1e-9)
    # irradiance_from_render undoes a render at a known albedo.
    render = 0.8 * irradiance / np.pi
    assert np.allclose(irradiance_from_render(render, [0.8, 0.8, 0.8]), irradiance)


def test_albedo_from_photo_clamps_to_the_unit_interval():
    shape = (20, 20)
    irradiance = np.full(shape + (3,), 2.0)
    photo = np.full(shape + (3,), 0.9)  # pi * 0.9 / 2 = 1.41: brighter than white
    photo[:, :, 2] = -0.01  # a negative (noisy) channel
    est = albedo_from_photo(photo, irradiance, np.ones(shape, bool))
    assert np.allclose(est.per_mesh[1], [1.0, 1.0, 0.0]) and est.clamped[1]
    assert np.nanmax(est.albedo_map) == 1.0 and np.nanmin(est.albedo_map) == 0.0
    # Unlit pixels (no irradiance) get no albedo.
    irradiance[:5] = 0.0
    est = albedo_from_photo(np.full(shape + (3,), 0.2), irradiance, np.ones(shape, bool), per="pixel")
    assert np.isnan(est.albedo_map[:5]).all() and not np.isnan(est.albedo_map[5:]).any()
    assert est.per_mesh == {}


def test_scale_lights_multiplies_every_light():
    lights = [DirectionalLight(np.array([0.0, -1.0, 0.0]), np.array([1.0, 2.0, 3.0])),
              SpotLight(np.zeros(3), np.array([0.0, -1.0, 0.0]), np.array([4.0, 4.0, 4.0]), 20.0, 30.0)]
    out = scale_lights(lights, [2.0, 1.0, 0.5])
    assert np.allclose(out[0].irradiance_w_m2, [2.0, 2.0, 1.5]) and np.allclose(out[1].intensity_w_sr, [8, 4, 2])
    assert np.allclose(lights[0].irradiance_w_m2, [1.0, 2.0, 3.0])  # the input is untouched


def test_register_renderer_scales_lights_and_estimates_albedo(gl_context):
    """On a GL render: a photo 1.7 x the render of the real scene gives a scale of 1.7;
    a second real mesh marked from_photo gets the albedo the photo implies."""
    from deltafield.methods import open_renderer
    from deltafield.scene.demo import demo_scene
    from deltafield.scene.model import Settings

    scene = demo_scene(160, 120, Settings(lpv_resolution=8, propagation_steps=4, rsm_resolution=64))
    renderer = open_renderer(scene, gl_context)
    assert len(scene.real) >= 2
    photo = 1.7 * renderer.render_real_scene()
    ids, _ = renderer.real_surfaces()
    # Make mesh 2 look 0.5 x as bright as the model says on top of that.
    photo[ids == 2] *= 0.5
    wanted = np.clip(0.5 * np.asarray(scene.real[1].albedo_rgb), 0, 1)
    before = [np.array(light_irradiance(light)) for light in scene.lights]
    report = register_renderer(renderer, "scale", [1], photo=photo, region="all")
    assert report["light"]["scale"] == pytest.approx(1.7, rel=1e-3)
    for light, old in zip(renderer.scene.lights, before):
        assert np.allclose(light_irradiance(light), 1.7 * old, rtol=1e-3)
    assert np.allclose(renderer.scene.real[1].albedo_rgb, wanted, rtol=1e-2, atol=1e-3)
    assert np.allclose(renderer.real[1].albedo_rgb, wanted, rtol=1e-2, atol=1e-3)
    renderer.render_frame()  # still renders (no GL state left broken)
    with pytest.raises(InputError, match="known albedo"):
        register_renderer(renderer, "scale", range(len(scene.real)), photo=photo, region="all")


def light_irradiance(light):
    return light.irradiance_w_m2 if isinstance(light, DirectionalLight) else light.intensity_w_sr
