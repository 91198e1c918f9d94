"""The Mitsuba path-traced reference (reference/, the reference command).

Mitsuba renders here are tiny (tens of pixels, tens of samples) so the file stays
fast; the tests that need Mitsuba skip without it. The validation-scene loader is
tested in test_scene_loading.py, the analytic shapes in test_shapes.py.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from deltafield.errors import InputError
from deltafield.scene.gtjson import load_gt_scene
from deltafield.scene.demo import look_at_world_to_camera
from deltafield.scene.model import Camera, DirectionalLight, MeshInstance, Scene, SpotLight
from deltafield.scene.shapes import box_mesh, quad_mesh
from helpers import VALIDATION, needs_shared, run_command, scaled_camera, translation, write_json_scene

TEAPOT = VALIDATION / "public_teapot_desk" / "scene.json"
needs_teapot = needs_shared("validation/public_teapot_desk/scene.json")


# --------------------------------------------------------------------------- helpers


def block_mean(img: np.ndarray, n: int) -> np.ndarray:
    h, w = img.shape[:2]
    return img.reshape(h // n, n, w // n, n, *img.shape[2:]).mean(axis=(1, 3))


def mesh(name, vertices_faces, o2w=None, albedo=(0.5, 0.5, 0.5)) -> MeshInstance:
    v, f = vertices_faces
    return MeshInstance(name, v, f, np.eye(4) if o2w is None else np.asarray(o2w, dtype=np.float64),
                        np.asarray(albedo, dtype=np.float64))


# --------------------------------------------------------------------------- composite & inputs (no Mitsuba)


def test_differential_composite_definition():
    from deltafield.reference.render import differential_composite

    rng = np.random.default_rng(0)
    background, mu, rho = (rng.random((4, 5, 3)).astype(np.float32) for _ in range(3))
    mask = np.zeros((4, 5), dtype=bool)
    mask[1:3, 2] = True
    composite, delta = differential_composite(background, mu, rho, mask)
    np.testing.assert_allclose(composite[mask], rho[mask])
    np.testing.assert_array_equal(composite[~mask], (background + (rho - mu))[~mask])
    np.testing.assert_allclose(delta, composite - background)
    # A background equal to mu makes the composite rho everywhere.
    np.testing.assert_allclose(differential_composite(mu, mu, rho, mask)[0], rho, atol=1e-6)
    with pytest.raises(InputError, match="same size"):
        differential_composite(background[:2], mu, rho, mask)


@pytest.mark.parametrize("argv, message", [
    (["--spp", "0"], "--spp must be a positive"),
    (["--spp", "-3"], "--spp must be a positive"),
    (["--spp", "4", "--max-depth", "0"], "--max-depth"),
])
def test_reference_rejects_bad_numbers(tmp_path, argv, message):
    with pytest.raises(InputError, match=message):
        run_command("reference", write_json_scene(tmp_path), "--out", tmp_path / "out", *argv)


def test_reference_rejects_missing_and_unknown_scene_files(tmp_path):
    with pytest.raises(InputError, match="scene file not found"):
        run_command("reference", tmp_path / "absent.json", "--spp", "4", "--out", tmp_path / "o")
    (tmp_path / "scene.obj").write_text("")
    with pytest.raises(InputError, match="unknown scene format"):
        run_command("reference", tmp_path / "scene.obj", "--spp", "4", "--out", tmp_path / "o")


def test_missing_mitsuba_is_an_input_error(monkeypatch):
    from deltafield.reference import render

    monkeypatch.setitem(sys.modules, "mitsuba", None)  # makes `import mitsuba` fail
    monkeypatch.setattr(render, "_chosen_variant", None)
    with pytest.raises(InputError, match=r"pip install 'deltafield\[reference\]'"):
        render.select_variant()


def test_find_libllvm_picks_the_newest_recent_enough(tmp_path, monkeypatch):
    from deltafield.reference import render

    for name in ["libLLVM-14.so.1", "libLLVM-15.so", "libLLVM.so.19.1", "libLLVM-17.so.1", "libLLVMfoo.so"]:
        (tmp_path / name).write_bytes(b"")
    monkeypatch.setattr(render, "_LLVM_DIRS", (str(tmp_path),))
    assert render.find_libllvm().name == "libLLVM.so.19.1"
    assert render.find_libllvm(min_major=20) is None


# --------------------------------------------------------------------------- Mitsuba renders (the mi fixture)


FLOOR_ALBEDO = np.array([0.3, 0.5, 0.7])
FLOOR_IRRADIANCE = np.array([2.0, 3.0, 4.0])
FLOOR_TRAVEL = np.array([0.3, -1.0, 0.2]) / np.linalg.norm([0.3, -1.0, 0.2])


def _lit_floor(angular_radius_deg: float = 0.0) -> Scene:
    """A 4 m grey-ish quad seen from above, lit by one directional light."""
    cam = Camera(16, 12, np.array([[40.0, 0, 7.5], [0, 40.0, 5.5], [0, 0, 1]]), np.zeros(5),
                 look_at_world_to_camera([0.2, 1.0, 0.6], [0.0, 0.0, 0.0]))
    return Scene(cam, np.zeros((12, 16, 3), np.float32), [mesh("floor", quad_mesh(4.0, 4.0), albedo=FLOOR_ALBEDO)],
                 [], [DirectionalLight(FLOOR_TRAVEL, FLOOR_IRRADIANCE, angular_radius_deg)])


def test_lambertian_quad_under_directional_light_is_albedo_e_over_pi(mi):
    from deltafield.reference.render import render_radiance

    img = render_radiance(_lit_floor(), include_synthetic=False, spp=4, max_depth=2)  # direct light only
    expected = FLOOR_ALBEDO * FLOOR_IRRADIANCE * (-FLOOR_TRAVEL[1]) / np.pi
    np.testing.assert_allclose(img.reshape(-1, 3), np.broadcast_to(expected, (16 * 12, 3)), rtol=1e-4)


def test_a_soft_directional_light_is_a_distant_disc_of_the_same_irradiance(mi):
    from deltafield.reference.render import render_radiance

    expected = FLOOR_ALBEDO * FLOOR_IRRADIANCE * (-FLOOR_TRAVEL[1]) / np.pi
    for degrees in (1.0, 8.0):
        img = render_radiance(_lit_floor(degrees), include_synthetic=False, spp=64, max_depth=2)
        # a disc of radius a gives E cos, to within its directions' spread of cos
        np.testing.assert_allclose(img.reshape(-1, 3).mean(axis=0), expected, rtol=0.01)


def test_spot_light_inverse_square_cosine_and_linear_falloff(mi):
    from deltafield.reference.render import render_radiance

    width, height, f_px = 80, 80, 60.0
    cam = Camera(width, height, np.array([[f_px, 0, 39.5], [0, f_px, 39.5], [0, 0, 1]]), np.zeros(5),
                 look_at_world_to_camera([0.0, 1.2, 0.001], [0.0, 0.0, 0.0]))
    spot_pos = np.array([0.1, 0.5, -0.05])
    axis = np.array([0.1, -1.0, 0.05])
    axis /= np.linalg.norm(axis)
    albedo, intensity, inner, outer = 0.8, 5.0, 20.0, 45.0
    spot = SpotLight(spot_pos, axis, np.full(3, intensity), inner, outer)
    scene = Scene(cam, np.zeros((height, width, 3), np.float32),
                  [mesh("floor", quad_mesh(4.0, 4.0), albedo=(albedo,) * 3)], [], [spot])
    img = render_radiance(scene, False, spp=256, max_depth=2)[:, :, 0]

    # Analytic radiance where each pixel centre's ray meets the floor (y = 0).
    r = cam.world_to_camera[:3, :3]
    jj, ii = np.mgrid[0:height, 0:width]
    d = np.stack([(ii - 39.5) / f_px, (jj - 39.5) / f_px, np.ones_like(ii, dtype=float)], -1) @ r
    centre = cam.centre_world
    p = centre + d * (-centre[1] / d[..., 1])[..., None]
    to_p = p - spot_pos
    dist = np.linalg.norm(to_p, axis=-1)
    theta = np.degrees(np.arccos(np.clip(to_p @ axis / dist, -1, 1)))
    falloff = np.clip((outer - theta) / (outer - inner), 0.0, 1.0)
    cos_incidence = -to_p[..., 1] / dist
    expected = albedo / np.pi * intensity * falloff * cos_incidence / dist**2
    # A pixel spans about 2.5 degrees of the cone here: stay that far from its kinks.
    inside = theta < inner - 3.0
    ramp = (theta > inner + 3.0) & (theta < outer - 3.0)
    outside = theta > outer + 3.0
    assert inside.sum() > 20 and ramp.sum() > 20 and outside.sum() > 20
    # Sub-pixel positions are random (the value varies ~15 % over a pixel here), and a
    # pixel average differs from the centre value only to second order.
    np.testing.assert_allclose(img[inside], expected[inside], rtol=5e-3)
    # On the ramp the value falls to 0 within a few pixels: relative noise grows there,
    # so bound the error against the peak and check the ramp is unbiased on average.
    assert np.abs(img[ramp] - expected[ramp]).max() < 0.01 * expected.max()
    assert (img[ramp] / expected[ramp]).mean() == pytest.approx(1.0, abs=2e-3)
    assert np.all(img[outside] == 0.0)


@pytest.mark.parametrize("fx, fy", [(80.0, 80.0), (82.0, 76.0)])  # Mitsuba's sensor; the fx != fy one
def test_a_point_lands_where_cv2_projectpoints_puts_it(mi, fx, fy):
    import cv2

    width, height = 96, 72
    k = np.array([[fx, 0, width / 2 - 0.5 + 9.3], [0, fy, height / 2 - 0.5 - 6.7], [0, 0, 1]])  # off-centre
    rvec, tvec = np.array([0.3, -0.4, 0.2]), np.array([0.05, -0.1, 0.8])
    w2c = np.eye(4)
    w2c[:3, :3] = cv2.Rodrigues(rvec)[0]
    w2c[:3, 3] = tvec
    cam = Camera(width, height, k, np.zeros(5), w2c)
    from deltafield.reference.mitsuba_scene import mitsuba_scene_dict
    from deltafield.reference.render import object_mask

    # Points near the centre and corners of the image, 1 m in front of the camera.
    points_cam = np.array([[0.0, 0.0, 1.0], [0.4, 0.25, 1.0], [-0.45, -0.3, 1.0], [0.5, -0.3, 1.2]])
    points_world = (points_cam - tvec) @ w2c[:3, :3]
    jj, ii = np.mgrid[0:height, 0:width]
    for point in points_world:
        cube = mesh("cube", box_mesh(0.03, 0.03, 0.03), translation(point), albedo=(0.5, 0.5, 0.5))
        scene = Scene(cam, np.zeros((height, width, 3), np.float32), [], [cube],
                      [DirectionalLight(np.array([0.0, -1.0, 0.0]), np.ones(3))])
        # A uniform white sky lights a convex cube evenly: the image is albedo x pixel coverage,
        # whose centroid is the projected centre (to O((size / depth)^2)).
        d = mitsuba_scene_dict(scene, include_synthetic=True, max_depth=2)
        del d["light_0"]
        d["sky"] = {"type": "constant", "radiance": {"type": "rgb", "value": [1.0, 1.0, 1.0]}}
        mscene = mi.load_dict(d)
        img = np.asarray(mi.render(mscene, spp=64, seed=0))[:, :, 0]
        u, v = (img * ii).sum() / img.sum(), (img * jj).sum() / img.sum()
        expected = cv2.projectPoints(point[None], rvec, tvec, k, None)[0].ravel()
        assert np.hypot(u - expected[0], v - expected[1]) < 0.15, (u, v, expected)  # measured <= 0.05
        mask, coverage = object_mask(scene, mscene)
        assert mask[int(round(expected[1])), int(round(expected[0]))]
        # The mask's 4x4 grid and the render's random sub-pixel samples agree wherever
        # the cube covers a good part of the pixel (slivers may be missed by either).
        assert np.all(img[coverage >= 0.5] > 0) and np.all(mask[img >= 0.5 * 0.5])


@needs_teapot
def test_teapot_mu_matches_the_validation_ground_truth(mi):
    """Same scene as gt.npz: our low-resolution mu agrees with its mu block-averaged."""
    from deltafield.reference.render import render_reference

    factor = 4
    scene = load_gt_scene(TEAPOT, background=None)
    full = scene.camera
    scene.camera = scaled_camera(full, full.width // factor, full.height // factor)
    result = render_reference(scene, spp=64, seed=7)
    with np.load(TEAPOT.parent / "gt.npz") as gt:
        gt_mu, gt_rho, gt_mask = block_mean(gt["mu"], factor), block_mean(gt["rho"], factor), gt["mask"]
    lit = gt_mu.mean(axis=-1) > 0
    for ours, truth in [(result.mu, gt_mu), (result.rho, gt_rho)]:
        relative_error = np.abs(ours - truth)[lit].mean() / truth[lit].mean()
        bias = (ours - truth)[lit].mean() / truth[lit].mean()
        # 64 spp leaves ~2.5 % noise per pixel (it halves with 4x the samples); the bias is noise-free.
        assert relative_error < 0.05 and abs(bias) < 0.01, (relative_error, bias)
    # Our 4x4 sub-pixel rays are the centres of the full-resolution pixels, each of which is
    # an object pixel of gt when its centre ray hits the teapot: ours must lie inside gt's.
    gt_any = gt_mask.reshape(full.height // factor, factor, full.width // factor, factor).any(axis=(1, 3))
    assert result.object_mask.sum() > 100 and not np.any(result.object_mask & ~gt_any)
    # Common random numbers: where no path touched the teapot, rho equals mu bit for bit.
    real = ~result.object_mask
    assert np.all(result.rho == result.mu, axis=-1)[real].mean() > 0.15


def test_reference_command_writes_all_outputs(mi, tmp_path):
    import cv2

    from deltafield.imageio import read_exr

    path = write_json_scene(tmp_path)
    background = np.full((24, 32, 3), 0.25, dtype=np.float32)
    np.savez(tmp_path / "gt.npz", mu=background)
    out = tmp_path / "out"
    assert run_command("reference", path, "--spp", "8", "--out", out) == 0
    names = {"composite.exr", "delta.exr", "mask.png", "composite.png", "mu.exr", "rho.exr"}
    assert names <= {p.name for p in out.iterdir()}
    composite, delta, mu, rho = (read_exr(out / f"{n}.exr") for n in ("composite", "delta", "mu", "rho"))
    mask8 = cv2.imread(str(out / "mask.png"), cv2.IMREAD_UNCHANGED)
    assert mask8.shape == (24, 32) and set(np.unique(mask8)) == {0, 255}
    mask = mask8 == 255
    np.testing.assert_array_equal(composite[mask], rho[mask])
    np.testing.assert_allclose(composite[~mask], (background + rho - mu)[~mask], atol=1e-6)
    np.testing.assert_allclose(delta, composite - background, atol=1e-6)
    assert (rho - mu)[~mask].min() < -0.01  # the cube's shadow on the floor
    png = cv2.imread(str(out / "composite.png"))
    assert png.shape == (24, 32, 3) and png.dtype == np.uint8

    out_mu = tmp_path / "out_mu"
    assert run_command("reference", path, "--spp", "8", "--background-from-mu", "--out", out_mu) == 0
    np.testing.assert_allclose(read_exr(out_mu / "composite.exr"), read_exr(out_mu / "rho.exr"), atol=1e-6)


def test_reference_command_reads_toml_scenes_through_the_scene_loader(mi, tmp_path, monkeypatch):
    """TOML scenes go through deltafield.scene.loader.load_scene; its photo is the background."""
    import types

    import cv2

    from deltafield.imageio import read_exr

    json_scene = load_gt_scene(write_json_scene(tmp_path), background=None)
    photo = np.full((24, 32, 3), 0.1, dtype=np.float32)
    loaded = []

    def load_scene(path):
        loaded.append(Path(path))
        return replace(json_scene, background_rgb=photo)

    monkeypatch.setitem(sys.modules, "deltafield.scene.loader", types.SimpleNamespace(load_scene=load_scene))
    toml = tmp_path / "scene.toml"
    toml.write_text("# read by the stand-in loader\n")
    assert run_command("reference", toml, "--spp", "4", "--out", tmp_path / "out") == 0 and loaded == [toml]
    out = tmp_path / "out"
    composite, delta, mu, rho = (read_exr(out / f"{n}.exr") for n in ("composite", "delta", "mu", "rho"))
    np.testing.assert_allclose(delta, composite - photo, atol=1e-6)
    object_pixels = cv2.imread(str(out / "mask.png"), cv2.IMREAD_UNCHANGED) == 255
    # Pixels no path of O touched: the photo shows through unchanged.
    real = np.all(rho == mu, axis=-1) & ~object_pixels
    assert real.any()
    np.testing.assert_allclose(composite[real], photo[real], atol=1e-6)

    # A TOML scene whose photo is a render of its real scene: the reference uses its own mu.
    def load_rendered_background_scene(path):
        scene = replace(json_scene, background_rgb=np.zeros_like(photo))
        scene.render_background = True
        return scene

    monkeypatch.setitem(sys.modules, "deltafield.scene.loader",
                        types.SimpleNamespace(load_scene=load_rendered_background_scene))
    assert run_command("reference", toml, "--spp", "4", "--out", tmp_path / "out2") == 0
    np.testing.assert_allclose(read_exr(tmp_path / "out2" / "composite.exr"), read_exr(tmp_path / "out2" / "rho.exr"),
                               atol=1e-6)


def test_without_a_recent_libllvm_the_scalar_variant_is_used_with_a_notice(mi):
    import os
    import subprocess

    code = (
        "from deltafield.reference import render\n"
        "render._LLVM_DIRS = ()\n"  # as on a machine without libLLVM >= 17
        "print(render.select_variant())\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DRJIT_LIBLLVM_PATH", "DELTAFIELD_MITSUBA_VARIANT")}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "scalar_rgb"
    assert "notice: Mitsuba variant llvm_ad_rgb unavailable" in done.stderr and "libllvm19" in done.stderr
