"""Radiometric registration (capture/registration.py, methods/registration.py):
the light scale and white balance fitted to a photo, albedo from a photo, on
synthetic arrays and on a GL render of the demo. The real desk's registration
is in test_examples.py."""

from __future__ import annotations

import numpy as np
import pytest

from deltafield.capture.registration import albedo_from_photo, fit_light_scale, irradiance_from_render
from deltafield.methods.registration import register_renderer, scale_lights
from deltafield.errors import InputError
from deltafield.scene.model import DirectionalLight, SpotLight
from helpers import TINY, demo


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

    scene = demo(160, 120, TINY)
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
