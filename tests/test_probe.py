"""Light from a probe: fisheye/latlong mappings, solid angles, median cut, the command."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from deltafield.capture.fisheye import (
    FISHEYE_MODELS,
    PROBE_MODELS,
    RADIAL_MODELS,
    UPWARD_CAMERA_TO_WORLD,
    make_mapping,
    pixel_geometry,
    rotation_about_up,
    sample_latlong,
    simulate_probe,
)
from deltafield.capture.probe import read_probe_image, sample_probe
from deltafield.errors import InputError
from deltafield.imageio import encode_exr, encode_png, srgb8
from deltafield.scene.environment import lights_from_probe
from helpers import GRACE, needs_shared, run_command

needs_grace = needs_shared("data/probes/grace.hdr")

# A mild real-looking cv2.fisheye distortion; f chosen so the 90-degree circle fits.
OPENCV_D = np.array([0.05, -0.01, 0.002, 0.0])


def mapping_for(model: str, size: int = 128, **kw):
    """A probe mapping of each kind: size x size fisheye, or 2 size x size latlong."""
    if model == "latlong":
        return make_mapping("latlong", 2 * size, size, **kw)
    if model == "opencv":
        f = size / 2 / 1.75  # theta_d(90 deg) = 1.72 for OPENCV_D
        k = np.array([[f, 0.0, (size - 1) / 2], [0.0, f, (size - 1) / 2], [0.0, 0.0, 1.0]])
        return make_mapping("opencv", size, size, camera_matrix=k, fisheye_distortion=OPENCV_D, **kw)
    return make_mapping(model, size, size, **kw)


def angle_deg(a, b) -> float:
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    return math.degrees(2.0 * math.asin(min(1.0, np.linalg.norm(a - b) / 2.0)))


def direction(elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    """Unit world direction; azimuth from +z towards +x (SCHEMA.md)."""
    e, a = math.radians(elevation_deg), math.radians(azimuth_deg)
    return np.array([math.cos(e) * math.sin(a), math.sin(e), math.cos(e) * math.cos(a)])


def disc_probe(mapping, towards, radius_deg, radiance_rgb, supersample=8):
    """Black probe with one disc of uniform radiance; pixels hold their covered fraction."""
    off = (np.arange(supersample) + 0.5) / supersample - 0.5
    uu, vv = np.meshgrid((np.arange(mapping.width)[:, None] + off).ravel(), (np.arange(mapping.height)[:, None] + off).ravel())
    d, _ = mapping.pixel_to_world(uu, vv)
    inside = d @ towards >= math.cos(math.radians(radius_deg))
    cover = inside.reshape(mapping.height, supersample, mapping.width, supersample).mean(axis=(1, 3))
    return (cover[..., None] * np.asarray(radiance_rgb)).astype(np.float32)


@pytest.fixture(scope="module")
def grace():
    return read_probe_image(GRACE)


# -- mappings --------------------------------------------------------------------------------


def test_equidistant_matches_schema_probe():
    m = make_mapping("equidistant", 512, 512)  # SCHEMA.md's probe: R90 = 256, centre 255.5
    f = 256 / (math.pi / 2)
    u, v = 300.25, 100.75
    dx, dy = u - 255.5, v - 255.5
    t, p = math.hypot(dx, dy) / f, math.atan2(dy, dx)
    expected = [math.sin(t) * math.cos(p), math.cos(t), -math.sin(t) * math.sin(p)]
    d, inside = m.pixel_to_world(u, v)
    assert inside and np.allclose(d, expected, atol=1e-12)
    for (u, v), world in [((255.5, 255.5), (0, 1, 0)), ((511.5, 255.5), (1, 0, 0)), ((255.5, -0.5), (0, 0, 1)),
                          ((255.5, 511.5), (0, 0, -1)), ((-0.5, 255.5), (-1, 0, 0))]:
        d, _ = m.pixel_to_world(u, v)
        assert np.allclose(d, world, atol=1e-12), (u, v)
        pu, pv, seen = m.world_to_pixel(np.array(world, float))
        assert seen and abs(pu - u) < 1e-9 and abs(pv - v) < 1e-9


def test_latlong_matches_schema_environment():
    w, h = 16, 9
    m = make_mapping("latlong", w, h)
    c, r = np.meshgrid(np.arange(w), np.arange(h))
    t, p = math.pi * r / (h - 1), 2 * math.pi * (c + 0.5) / w
    expected = np.stack([np.sin(t) * np.sin(p), np.cos(t), -np.sin(t) * np.cos(p)], axis=-1)
    d, _ = m.pixel_to_world(c, r)
    assert np.allclose(d, expected, atol=1e-12)
    u, v, _ = m.world_to_pixel(d[1:-1])  # poles have no azimuth
    assert np.allclose(u, c[1:-1]) and np.allclose(v, r[1:-1])
    # Left edge looks towards -z, a quarter of the width towards +x.
    assert np.allclose(m.pixel_to_world(-0.5, 4.0)[0], (0, 0, -1), atol=1e-12)
    assert np.allclose(m.pixel_to_world(w / 4 - 0.5, 4.0)[0], (1, 0, 0), atol=1e-12)


@pytest.mark.parametrize("model", RADIAL_MODELS + ("opencv",))
def test_fisheye_pixel_direction_round_trip(model):
    m = mapping_for(model, 96, camera_to_world=UPWARD_CAMERA_TO_WORLD @ _rx(20.0), rotate_deg=33.0, mirror=True)
    rng = np.random.default_rng(1)
    r, phi = 45.0 * np.sqrt(rng.uniform(0, 1, 200)), rng.uniform(-math.pi, math.pi, 200)
    u, v = 47.5 + r * np.cos(phi), 47.5 + r * np.sin(phi)
    d, inside = m.pixel_to_world(u, v)
    assert inside.all()
    pu, pv, seen = m.world_to_pixel(d)
    assert seen.all() and np.max(np.hypot(pu - u, pv - v)) < 1e-6


def test_opencv_model_matches_cv2_fisheye():
    import cv2

    m = mapping_for("opencv", 128)
    rng = np.random.default_rng(2)
    theta, phi = rng.uniform(0, math.radians(85), 100), rng.uniform(-math.pi, math.pi, 100)
    d_cam = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=-1)
    img, _ = cv2.fisheye.projectPoints(d_cam.reshape(1, -1, 3), np.zeros(3), np.zeros(3), m.camera_matrix, m.fisheye_distortion)
    u, v, _ = m.local_to_pixel(d_cam)
    assert np.max(np.hypot(u - img[0, :, 0], v - img[0, :, 1])) < 1e-6
    back, _ = m.pixel_to_local(img[0, :, 0], img[0, :, 1])
    assert np.max(np.abs(back - d_cam)) < 1e-9


def test_rotate_deg_turns_plus_z_towards_plus_x():
    assert np.allclose(rotation_about_up(90.0) @ [0, 0, 1], [1, 0, 0])
    # A disc photographed at the +z horizon side of an upward fisheye comes from +x when
    # the probe is declared turned by +90 degrees.
    towards = direction(30.0, 0.0)
    plain = mapping_for("equidistant", 96)
    img = disc_probe(plain, towards, 5.0, (50.0, 50.0, 50.0))
    turned = mapping_for("equidistant", 96, rotate_deg=90.0)
    travel = sample_probe(img, turned, 1).direction_world[0]
    assert angle_deg(-travel, direction(30.0, 90.0)) < 0.2


def test_mirror_flips_azimuth():
    towards = direction(30.0, 60.0)
    plain = mapping_for("equidistant", 96)
    img = disc_probe(plain, towards, 5.0, (50.0, 50.0, 50.0))
    travel = sample_probe(img[:, ::-1], mapping_for("equidistant", 96, mirror=True), 1).direction_world[0]
    assert angle_deg(-travel, towards) < 0.2


# -- solid angles and energy ---------------------------------------------------------------


@pytest.mark.parametrize("model", PROBE_MODELS)
def test_solid_angles_tile_the_sphere(model):
    m = mapping_for(model, 64)
    hemisphere = pixel_geometry(m, 0.0).omega_sr.sum()
    assert hemisphere == pytest.approx(2 * math.pi, rel=1e-9)
    if model == "latlong":
        assert pixel_geometry(m).omega_sr.sum() == pytest.approx(4 * math.pi, rel=1e-12)


@pytest.mark.parametrize("model", PROBE_MODELS)
def test_uniform_probe_gives_pi_l_on_upward_plane(model):
    m = mapping_for(model, 96)
    radiance = np.array([1.0, 0.5, 0.25])
    img = np.broadcast_to(radiance, (m.height, m.width, 3)).astype(np.float32)
    result = sample_probe(img, m, 256, min_elevation_deg=0.0)
    e_up = sum(e * max(0.0, -float(d @ [0, 1, 0])) for d, e in zip(result.direction_world, result.irradiance_w_m2))
    assert np.allclose(e_up / (math.pi * radiance), 1.0, atol=0.01)
    assert np.allclose(result.total_w_m2, 2 * math.pi * radiance, rtol=1e-9)
    assert np.all(result.direction_world[:, 1] <= 1e-9)  # all travel downwards


@pytest.mark.parametrize("model", PROBE_MODELS)
def test_bright_disc_gives_one_light_at_its_direction(model):
    towards = direction(40.0, 30.0)
    radiance = np.array([100.0, 80.0, 60.0])
    radius_deg = 3.0
    m = mapping_for(model, 160)
    img = disc_probe(m, towards, radius_deg, radiance)
    disc_w_m2 = radiance * 2 * math.pi * (1 - math.cos(math.radians(radius_deg)))

    one = sample_probe(img, m, 1)
    assert len(one.direction_world) == 1
    assert angle_deg(-one.direction_world[0], towards) < 1.0
    assert np.allclose(one.irradiance_w_m2[0] / disc_w_m2, 1.0, atol=0.01)

    # With more lights, all of them land on the disc and share its energy exactly.
    lights16 = sample_probe(img, m, 16)
    assert max(angle_deg(-d, towards) for d in lights16.direction_world) < radius_deg + 1.0
    assert np.allclose(sum(lights16.irradiance_w_m2), one.irradiance_w_m2[0], rtol=1e-12)


def test_lights_sum_to_total_and_are_deterministic():
    rng = np.random.default_rng(3)
    img = rng.exponential(1.0, (64, 64, 3)).astype(np.float32)
    img[20:22, 30:32] = 500.0
    m = mapping_for("equisolid", 64)
    a = sample_probe(img, m, 37)
    b = sample_probe(img, m, 37)
    assert a.direction_world.shape == a.irradiance_w_m2.shape == (37, 3)
    total = sum(a.irradiance_w_m2)
    assert np.allclose(total, a.total_w_m2, rtol=1e-12, atol=0)
    assert np.array_equal(a.direction_world, b.direction_world)
    assert np.array_equal(a.irradiance_w_m2, b.irradiance_w_m2)
    assert np.array_equal(a.labels, b.labels)
    # Listed by mean radiance (energy / solid angle), highest first: the 500 W/(m^2 sr) spot leads.
    lum = a.irradiance_w_m2 @ [0.2126, 0.7152, 0.0722]
    assert np.allclose(a.mean_radiance_w_m2_sr, lum / a.solid_angle_sr, rtol=1e-9)
    assert list(a.mean_radiance_w_m2_sr) == sorted(a.mean_radiance_w_m2_sr, reverse=True)
    assert a.mean_radiance_w_m2_sr[0] > 100.0 and np.isclose(a.energy_share.sum(), 1.0)
    assert np.allclose(np.linalg.norm(a.direction_world, axis=1), 1.0)


def test_below_horizon_is_ignored_for_fisheye_and_configurable_for_latlong():
    m = mapping_for("latlong", 32)
    img = np.ones((m.height, m.width, 3), np.float32)
    whole = sample_probe(img, m, 8)
    assert whole.solid_angle_total_sr == pytest.approx(4 * math.pi)
    upper = sample_probe(img, m, 8, min_elevation_deg=0.0)
    assert upper.solid_angle_total_sr == pytest.approx(2 * math.pi)
    assert (upper.labels[m.height // 2 :] == -1).all()
    # A fisheye tilted 40 degrees sees some ground; by default it is dropped.
    tilted = mapping_for("equidistant", 96, camera_to_world=UPWARD_CAMERA_TO_WORLD @ _rx(40.0))
    fe = np.ones((96, 96, 3), np.float32)
    kept = sample_probe(fe, tilted, 8)
    # Two hemispheres whose poles are 40 degrees apart overlap in a lune of 2 (pi - 40 deg).
    assert kept.solid_angle_total_sr == pytest.approx(2 * (math.pi - math.radians(40.0)), rel=2e-3)
    assert np.all(-kept.direction_world[:, 1] >= -1e-9)
    assert sample_probe(fe, tilted, 8, min_elevation_deg=-90.0).solid_angle_total_sr == pytest.approx(2 * math.pi)


# -- simulate, then sample --------------------------------------------------------------------


@needs_grace
@pytest.mark.parametrize("model", FISHEYE_MODELS)
@pytest.mark.parametrize("rotate_deg", [0.0, 40.0])
def test_simulated_fisheye_agrees_with_latlong_source(grace, model, rotate_deg):
    source = make_mapping("latlong", grace.shape[1], grace.shape[0])
    ref16 = sample_probe(grace, source, 16, min_elevation_deg=0.0)
    ref1 = sample_probe(grace, source, 1, min_elevation_deg=0.0).direction_world[0]

    lens = mapping_for(model, 128, rotate_deg=rotate_deg)
    photo = simulate_probe(grace, lens)
    got16 = sample_probe(photo, lens, 16)
    got1 = sample_probe(photo, lens, 1).direction_world[0]

    assert np.allclose(got16.total_w_m2 / ref16.total_w_m2, 1.0, atol=0.01)
    assert angle_deg(got1, ref1) < 0.3
    nearest = min(angle_deg(got16.direction_world[0], d) for d in ref16.direction_world)
    assert nearest < 1.5


@needs_grace
def test_tilted_fisheye_agrees_with_latlong_source(grace):
    tilt = UPWARD_CAMERA_TO_WORLD @ _rx(35.0)
    lens = mapping_for("equisolid", 128, camera_to_world=tilt, rotate_deg=-70.0)
    photo = simulate_probe(grace, lens)
    got = sample_probe(photo, lens, 1, min_elevation_deg=-90.0)

    # Reference: the latlong source's pixels in front of the tilted lens, summed directly.
    source = make_mapping("latlong", grace.shape[1], grace.shape[0])
    geom = pixel_geometry(source)
    axis = lens.local_to_world @ [0.0, 0.0, 1.0]
    front = geom.dir_world @ axis >= 0.0
    flux = grace * (geom.omega_sr * front)[..., None]
    ref_total = flux.reshape(-1, 3).sum(axis=0)
    ref_dir = ((flux @ [0.2126, 0.7152, 0.0722])[..., None] * geom.dir_world).reshape(-1, 3).sum(axis=0)

    assert np.allclose(got.total_w_m2 / ref_total, 1.0, atol=0.01)
    assert angle_deg(-got.direction_world[0], ref_dir) < 0.3


def test_simulator_blacks_out_beyond_the_circle():
    env = np.ones((32, 64, 3), np.float32)
    lens = mapping_for("stereographic", 64, radius=24.0)
    photo = simulate_probe(env, lens)
    assert photo[0, 0].max() == 0.0 and photo[32, 32].min() == pytest.approx(1.0)
    assert np.allclose(sample_latlong(env, np.array([0.3, 0.4, np.sqrt(0.75)])), 1.0)


# -- a real probe --------------------------------------------------------------------------


@needs_grace
def test_grace_is_stable_from_16_to_64_lights(grace):
    m = make_mapping("latlong", grace.shape[1], grace.shape[0])
    r16 = sample_probe(grace, m, 16)
    r64 = sample_probe(grace, m, 64)
    assert len(r16.direction_world) == 16 and len(r64.direction_world) == 64
    assert np.allclose(r16.total_w_m2, r64.total_w_m2, rtol=1e-12)
    assert np.allclose(sum(r64.irradiance_w_m2), r64.total_w_m2, rtol=1e-12)
    # The 64 regions refine the 16: each lies inside one of them, and every one of the 16
    # keeps its energy and, as the energy-weighted mean of its children, its direction.
    used = r16.labels >= 0
    assert np.array_equal(used, r64.labels >= 0)
    for j in range(64):
        assert np.unique(r16.labels[r64.labels == j]).size == 1
    luminance = np.array([0.2126, 0.7152, 0.0722])
    for i, (travel, irradiance) in enumerate(zip(r16.direction_world, r16.irradiance_w_m2)):
        children = np.unique(r64.labels[r16.labels == i])
        energy = sum(r64.irradiance_w_m2[children])
        assert np.allclose(energy, irradiance, rtol=1e-9)
        mean_dir = sum((r64.irradiance_w_m2[j] @ luminance) * r64.direction_world[j] for j in children)
        assert angle_deg(mean_dir, travel) < 1.5
    # The dominant lights (grace's lamps, compact regions) keep their place.
    for travel in r16.direction_world[:3]:
        assert min(angle_deg(travel, d) for d in r64.direction_world) < 1.0


@needs_grace
def test_lights_from_probe_on_grace():
    lights = lights_from_probe(GRACE, model="latlong", lights=8)
    assert len(lights) == 8
    assert all(lt.irradiance_w_m2.shape == (3,) and np.all(lt.irradiance_w_m2 >= 0) for lt in lights)


# -- bad input -----------------------------------------------------------------------------


def _write_exr(path: Path, img: np.ndarray) -> Path:
    path.write_bytes(encode_exr(img.astype(np.float32)))
    return path


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_probe_is_rejected(tmp_path, bad):
    img = np.ones((16, 16, 3), np.float32)
    img[3, 4, 1] = bad
    path = _write_exr(tmp_path / "bad.exr", img)
    with pytest.raises(InputError, match=r"bad\.exr.*(NaN|Inf)"):
        lights_from_probe(path)
    with pytest.raises(InputError, match=r"mem: pixel values: .*NaN or Inf"):
        sample_probe(img, mapping_for("equidistant", 16), 4, source="mem")


def test_negative_probe_is_rejected(tmp_path):
    img = np.ones((16, 16, 3), np.float32)
    img[5, 6, 2] = -0.5
    path = _write_exr(tmp_path / "neg.exr", img)
    with pytest.raises(InputError, match=r"neg\.exr: pixel values: 1 pixels are negative.*row 5, column 6"):
        lights_from_probe(path)


def test_circle_outside_the_image_is_rejected(tmp_path):
    path = _write_exr(tmp_path / "fish.exr", np.ones((32, 32, 3), np.float32))
    with pytest.raises(InputError, match=r"fish\.exr: center/radius: .*outside the 32x32 image"):
        lights_from_probe(path, center=(40.0, 16.0), radius=10.0)
    with pytest.raises(InputError, match=r"fish\.exr: center/radius: .*outside"):
        lights_from_probe(path, radius=30.0)
    with pytest.raises(InputError, match=r"fish\.exr: radius: "):
        lights_from_probe(path, radius=-1.0)


@pytest.mark.parametrize("k", [0, 4097, -3, 2.5, True])
def test_lights_out_of_range_is_rejected(tmp_path, k):
    path = _write_exr(tmp_path / "p.exr", np.ones((8, 8, 3), np.float32))
    with pytest.raises(InputError, match=r"p\.exr: lights: .*1\.\.4096"):
        lights_from_probe(path, lights=k)


def test_unknown_model_is_rejected(tmp_path):
    path = _write_exr(tmp_path / "p.exr", np.ones((8, 8, 3), np.float32))
    with pytest.raises(InputError, match=r"p\.exr: model: unknown probe model 'fisheye'"):
        lights_from_probe(path, model="fisheye")


def test_missing_file_is_rejected(tmp_path):
    with pytest.raises(InputError, match=r"nope\.hdr: image file not found"):
        lights_from_probe(tmp_path / "nope.hdr")


def test_bad_orientation_and_calibration_are_rejected(tmp_path):
    path = _write_exr(tmp_path / "p.exr", np.ones((32, 32, 3), np.float32))
    with pytest.raises(InputError, match=r"p\.exr: camera_to_world: not a rotation"):
        lights_from_probe(path, camera_to_world=np.ones((3, 3)))
    with pytest.raises(InputError, match=r"p\.exr: camera_to_world: determinant"):
        lights_from_probe(path, camera_to_world=np.diag([-1.0, 1.0, 1.0]))
    with pytest.raises(InputError, match=r"p\.exr: calibration: the opencv model needs"):
        lights_from_probe(path, model="opencv")
    with pytest.raises(InputError, match=r"p\.exr: min_elevation_deg: "):
        lights_from_probe(path, min_elevation_deg=95.0)
    k = np.array([[9.0, 0, 15.5], [0, 9.0, 15.5], [0, 0, 1]])
    with pytest.raises(InputError, match=r"p\.exr: calibration: .*4 coefficients"):
        lights_from_probe(path, model="opencv", calibration=(k, [0.1, 0.0, 0.0, 0.0, 0.2]))
    calib = tmp_path / "calib.yml"
    fs = __import__("cv2").FileStorage(str(calib), 1)
    fs.write("K", k)
    fs.write("D", np.array([[0.01], [0.0], [0.0], [0.0]]))
    fs.release()
    assert len(lights_from_probe(path, model="opencv", calibration=calib, lights=4)) == 4


def test_eight_bit_probe_warns(tmp_path):
    path = tmp_path / "probe.png"
    path.write_bytes(encode_png(srgb8(np.full((32, 32, 3), 0.5, np.float32))))
    with pytest.warns(UserWarning, match=r"probe\.png: not a radiometric image"):
        lights = lights_from_probe(path, lights=2)
    assert len(lights) == 2


# -- the command ---------------------------------------------------------------------------


@needs_grace
def test_probe_command_writes_lights_and_picture(tmp_path, grace):
    out = tmp_path / "out"
    assert run_command("probe", GRACE, "--model", "latlong", "--lights", "8", "--out", out) == 0
    record = json.loads((out / "lights.json").read_text())
    assert (out / "probe_regions.png").stat().st_size > 0
    assert len(record["lights"]) == 8 and record["mapping"]["model"] == "latlong"
    total = np.sum([lt["irradiance"] for lt in record["lights"]], axis=0)
    assert np.allclose(total, record["total_w_m2"], rtol=1e-12)
    assert all(abs(np.linalg.norm(lt["direction"]) - 1) < 1e-12 for lt in record["lights"])

    # A simulated fisheye EXR through the same command, turned and with an explicit circle.
    lens = make_mapping("equidistant", 96, 96, center=(47.5, 47.5), radius=46.0)
    fish = _write_exr(tmp_path / "fish.exr", simulate_probe(grace, lens))
    out2 = tmp_path / "out2"
    argv = [str(fish), "--center", "47.5", "47.5", "--radius", "46", "--rotate-deg", "15", "--out", str(out2)]
    assert run_command("probe", *argv) == 0
    record2 = json.loads((out2 / "lights.json").read_text())
    assert record2["mapping"]["radius_90_px"] == 46.0 and record2["mapping"]["rotate_deg"] == 15.0
    assert len(record2["lights"]) == 16


def test_probe_command_bad_input_writes_nothing(tmp_path):
    path = _write_exr(tmp_path / "p.exr", np.ones((8, 8, 3), np.float32))
    out = tmp_path / "out"
    with pytest.raises(InputError, match="lights"):
        run_command("probe", path, "--lights", "0", "--out", out)
    assert not out.exists()


def _rx(deg: float) -> np.ndarray:
    """Rotation about the camera's x axis (tilts the optical axis)."""
    a = math.radians(deg)
    return np.array([[1.0, 0.0, 0.0], [0.0, math.cos(a), -math.sin(a)], [0.0, math.sin(a), math.cos(a)]])


def test_no_warnings_for_a_clean_hdr_probe(tmp_path):
    path = _write_exr(tmp_path / "clean.exr", np.ones((16, 16, 3), np.float32))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lights_from_probe(path, lights=4)
