"""The examples: the synthetic-real ones (examples/*_synth, made by
scripts/make_examples.py) and the real desk (examples/desk/scene.toml).

Each synthetic-real example is its validation scene, word for word, with a
path-traced photo and answer, and the methods score against it through the
commands users run. The desk is the Stanford bunny on the desk of a real webcam
photo, its lights registered to the photo.

Needs ../shared beside the checkout (the meshes, the validation scenes, the desk
photo; the desk scene file's paths are relative to it).
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from deltafield.imageio import read_exr
from deltafield.methods import open_renderer
from deltafield.scene.model import DirectionalLight
from helpers import EXAMPLES, SMALL, VALIDATION, needs_shared

SYNTH = {"bunny_corner_synth": "public_bunny_corner", "teapot_desk_synth": "public_teapot_desk"}
needs_synth_data = needs_shared("validation", "data/models")


@needs_synth_data
@pytest.mark.parametrize("name", sorted(SYNTH))
def test_example_is_its_validation_scene_with_a_path_traced_photo(name):
    from deltafield.scene.gtjson import load_gt_scene
    from deltafield.scene.loader import load_scene

    folder = EXAMPLES / name
    toml = load_scene(folder / "scene.toml")
    gt = load_gt_scene(VALIDATION / SYNTH[name] / "scene.json", background=None)
    assert np.allclose(toml.camera.K, gt.camera.K) and np.allclose(toml.camera.world_to_camera,
                                                                   gt.camera.world_to_camera)
    assert (toml.camera.width, toml.camera.height) == (320, 240)
    for xs, ys in ((toml.real, gt.real), (toml.synthetic, gt.synthetic)):
        assert len(xs) == len(ys) and xs
        for x, y in zip(xs, ys):
            assert np.allclose(x.vertices_world, y.vertices_world, atol=1e-9) and np.allclose(x.albedo_rgb, y.albedo_rgb)
    assert [type(light) for light in toml.lights] == [type(light) for light in gt.lights]
    # The photo is the reference's mu; the reference's composite is its rho off O
    # and on O, with its delta = rho - mu on the real surfaces.
    ref = folder / "reference"
    mu, rho = read_exr(ref / "mu.exr"), read_exr(ref / "rho.exr")
    assert np.array_equal(toml.background_rgb, mu)
    composite, delta = read_exr(ref / "composite.exr"), read_exr(ref / "delta.exr")
    assert np.allclose(composite, rho, atol=1e-6)
    assert np.allclose(composite - mu, delta, atol=1e-6)
    assert delta.min() < -0.01 and delta.mean() < 0  # O's shadow is in it


@needs_synth_data
@pytest.mark.parametrize("name", sorted(SYNTH))
def test_shadow_mapped_direct_delta_agrees_with_the_path_traced_shadow(tmp_path, cli, name):
    """dr draws shadows where the path tracer has them: of the real pixels dr
    darkens by over 5%, nearly all are darker in the reference too. It misses
    the bounce light O blocks, which here is most of the reference's delta
    (docs/evaluation.md), so its error stays well above 0 but below 1."""
    from deltafield.evaluation.metrics import compare, load_result

    folder = EXAMPLES / name
    out = tmp_path / "dr"
    assert cli("render", folder / "scene.toml", "--method", "dr", "--out", out).rc == 0
    run = cli("compare", folder / "reference", out, "--out", tmp_path / "scores.json")
    assert run.rc == 0
    printed = json.loads(run.out)
    scores = json.loads((tmp_path / "scores.json").read_text())
    assert printed == scores
    assert 0.4 < scores["relative_delta_error"] < 0.98
    assert scores["mask_iou"] > 0.9
    reverse = compare(load_result(out, "candidate"), load_result(folder / "reference", "reference"))
    assert reverse["pixels"]["reference_shadow"] > 100 and reverse["shadow_agreement"] > 0.95
    # Against the path-traced direct light alone (max_depth 2), dr's delta is
    # nearly exact (measured 0.094 / 0.091), and scored against the full answer
    # it is as good as a perfect shadows-only render (docs/evaluation.md).
    direct = load_result(folder / "reference_direct", "reference", ("mu.exr", "rho.exr"))
    assert compare(direct, load_result(out, "candidate"))["relative_delta_error"] < 0.12
    bound = compare(load_result(folder / "reference", "reference"), direct)["relative_delta_error"]
    assert scores["relative_delta_error"] < bound + 0.02
    # The answer scored against itself: no error, every shadow pixel found.
    run = cli("compare", folder / "reference", folder / "reference")
    assert run.rc == 0
    itself = json.loads(run.out)
    assert itself["relative_delta_error"] == 0.0 and itself["shadow_agreement"] == 1.0


# -- the real desk ---------------------------------------------------------------------------

DESK_SCENE = EXAMPLES / "desk" / "scene.toml"
needs_desk = needs_shared("data/desk/real_static_scene.png", "data/models/stanford-bunny.obj")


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
    volume): fitting them again gives 1, less what the render of the real scene
    adds: the sky's median cut (its 16 lights give the desk 4 % more than the sky's
    own irradiance, 1.4 % of the desk's light: 0.989 at the file's settings) and
    these small settings' 128^2 maps (about 2 %): measured 0.969."""
    from deltafield.capture.registration import fit_light_scale
    from deltafield.methods.registration import in_volume

    scene, renderer, _ = desk
    ids, positions = renderer.real_surfaces()
    render = renderer.render_real_scene()
    near = (ids > 0) & in_volume(renderer, positions)
    assert near.sum() > 10_000
    fit = fit_light_scale(scene.background_rgb, render, near, "scale_and_white_balance")
    assert fit.scale == pytest.approx(0.975, abs=0.02) and np.allclose(fit.white_balance, 1.0, atol=0.02)
    # The whole view is dimmer on average (the window's light falls off across the desk).
    assert 0.6 < fit_light_scale(scene.background_rgb, render, ids > 0, "scale").scale < 0.95


@needs_synth_data
def test_the_probe_lit_example_is_its_validation_scene_and_dvct_beats_dr_there(tmp_path, cli):
    """examples/spot_probe_synth: the Grace probe alone, as one environment light
    (the same image, scale and rotation as the validation scene's); dvct reads
    it directly and gets closer to the path tracer than dr with 16 median-cut
    lights (measured 0.662 against 0.717, docs/evaluation.md)."""
    from deltafield.scene.gtjson import load_gt_scene
    from deltafield.scene.loader import load_scene

    folder = EXAMPLES / "spot_probe_synth"
    toml = load_scene(folder / "scene.toml")
    gt = load_gt_scene(VALIDATION / "public_spot_probe" / "scene.json", background=None)
    assert toml.lights == [] and gt.lights == []
    assert toml.environment.scale == gt.environment.scale == 1.5
    assert toml.environment.mapping.describe() == gt.environment.mapping.describe()
    assert np.array_equal(toml.environment.image_rgb, gt.environment.image_rgb)
    errors = {}
    for method in ("dr", "dvct"):
        out = tmp_path / method
        assert cli("render", folder / "scene.toml", "--method", method, "--out", out).rc == 0
        run = cli("compare", folder / "reference", out)
        errors[method] = json.loads(run.out)["relative_delta_error"]
    assert errors["dvct"] < errors["dr"] < 0.8
    assert errors["dvct"] < 0.7
