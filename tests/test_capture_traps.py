"""The capture tools' sharp edges, one class a section: a photo whose size differs from the
calibration's, a pose whose tilt the corners cannot decide, a marker size in the wrong
unit, a panorama read as a fisheye, a marker too small to read, "light 0" that is not the
dominant light, and help that does not say what the numbers mean.

Bad input is one ``deltafield: error:`` line, exit 2, nothing written. Synthetic marker
photos come from deltafield.capture.marker.simulate (no shared data needed).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from deltafield.capture import notes
from deltafield.capture.marker import pose_from_marker, project_points, marker_corners_world, solve_marker_pose
from deltafield.capture.marker.pose import parse_length_m
from deltafield.capture.marker.simulate import look_at, render_marker_photo
from deltafield.errors import InputError
from helpers import DESK_DATA, ROOT, needs_shared, write_toml
from test_bad_input import base

K = np.array([[657.467, 0.0, 319.5], [0.0, 657.467, 239.5], [0.0, 0.0, 1.0]])
SIZE_M = 0.08
OBLIQUE = look_at((0.12, 0.30, 0.22), (0.01, 0.0, -0.01), 15.0)


def one_error_line(run, out: Path | None = None) -> str:
    """The error contract: exit 2, one stderr line, no traceback, nothing in ``out``."""
    assert run.rc == 2, f"return code {run.rc}; stderr: {run.err!r}"
    lines = run.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("deltafield: error: "), lines
    assert "Traceback" not in run.err + run.out
    if out is not None:
        assert not out.exists() or not any(out.iterdir())
    return lines[0]


@pytest.fixture(scope="module")
def pattern(tmp_path_factory) -> Path:
    """An 8x8-cell pattern (1-cell black border around a 6x6 code) as an image file."""
    code = np.array([[1, 0, 1, 1, 0, 0], [0, 1, 0, 0, 1, 0], [1, 1, 0, 1, 0, 1],
                     [0, 0, 1, 0, 1, 1], [1, 0, 0, 1, 1, 0], [0, 1, 1, 0, 0, 0]], dtype=np.uint8)
    cells = np.zeros((8, 8), np.uint8)
    cells[1:7, 1:7] = code
    path = tmp_path_factory.mktemp("pattern") / "pattern.png"
    cv2.imwrite(str(path), cv2.resize(cells * 255, None, fx=30, fy=30, interpolation=cv2.INTER_NEAREST))
    return path


@pytest.fixture(scope="module")
def photos(pattern, tmp_path_factory) -> dict[str, Path]:
    """The marker seen obliquely: at 640x480, resized to 320x240, and cropped to 640x400."""
    folder = tmp_path_factory.mktemp("photos")
    marker = cv2.imread(str(pattern), cv2.IMREAD_GRAYSCALE)
    full = render_marker_photo(marker, SIZE_M, OBLIQUE, K, np.zeros(5), seed=2)
    paths = {"full": folder / "full.png", "half": folder / "half.png", "cropped": folder / "cropped.png"}
    cv2.imwrite(str(paths["full"]), full)
    cv2.imwrite(str(paths["half"]), cv2.resize(full, (320, 240), interpolation=cv2.INTER_AREA))
    cv2.imwrite(str(paths["cropped"]), full[40:440])
    return paths


def write_calibration(path: Path, size: tuple[int, int] | None, k: np.ndarray = K) -> Path:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("camera_matrix", k)
    fs.write("distortion_coefficients", np.zeros((1, 5)))
    if size is not None:
        fs.write("image_width", size[0])
        fs.write("image_height", size[1])
    fs.release()
    return path


def track(cli, photo, calibration, out, *extra, size="0.08", marker=None):
    return cli("track", photo, "--camera", calibration, "--marker", marker, "--size", size, "--out", out, *extra)


# -- 10. the photo's size against the calibration's ---------------------------------------------


def test_a_recorded_size_scales_the_intrinsics_for_a_resized_photo(cli, tmp_path, photos, pattern):
    calibration = write_calibration(tmp_path / "calib.yml", (640, 480))
    full = track(cli, photos["full"], calibration, tmp_path / "full", marker=pattern)
    half = track(cli, photos["half"], calibration, tmp_path / "half", marker=pattern)
    assert full.rc == 0 and full.err == "", full.err
    assert half.rc == 0
    (note,) = half.err.splitlines()
    assert note.startswith("deltafield: note: ") and "scaled by 0.5" in note and "320x240" in note
    a = json.loads((tmp_path / "full" / "pose.json").read_text())
    b = json.loads((tmp_path / "half" / "pose.json").read_text())
    assert b["camera_matrix"][0][0] == pytest.approx(K[0, 0] / 2) and b["camera_matrix"][0][2] == pytest.approx(159.5)
    assert b["calibration_image_size"] == [640, 480] and b["notes"] == [note.removeprefix("deltafield: note: ")]
    # Without the scaling the camera came out twice as far (0.95 m for the desk's 0.49 m).
    assert b["camera_height_m"] == pytest.approx(a["camera_height_m"], abs=0.005)


def test_a_recorded_size_refuses_a_photo_of_another_aspect(cli, tmp_path, photos, pattern):
    calibration = write_calibration(tmp_path / "calib.yml", (640, 480))
    out = tmp_path / "out"
    line = one_error_line(track(cli, photos["cropped"], calibration, out, marker=pattern), out)
    assert "calib.yml" in line and "640x480" in line and "640x400" in line and "aspect" in line


def test_without_a_recorded_size_an_off_centre_principal_point_warns(cli, tmp_path, photos, pattern):
    calibration = write_calibration(tmp_path / "calib.yml", None)
    full = track(cli, photos["full"], calibration, tmp_path / "full", marker=pattern)
    assert full.rc == 0 and full.err == ""  # centred: nothing to say
    half = track(cli, photos["half"], calibration, tmp_path / "half", marker=pattern)
    assert half.rc == 0
    warning = half.err.splitlines()[0]
    assert warning.startswith("deltafield: warning: ") and "principal point (319.5, 239.5)" in warning
    assert "640x480" in warning  # what the principal point is the centre of
    # Told the size, the photo is scaled as if the file recorded it.
    told = track(cli, photos["half"], calibration, tmp_path / "told", "--calibration-size", "640x480", marker=pattern)
    assert told.rc == 0 and told.err.startswith("deltafield: note: ") and len(told.err.splitlines()) == 1
    heights = [json.loads((tmp_path / name / "pose.json").read_text())["camera_height_m"] for name in ("full", "told")]
    assert heights[1] == pytest.approx(heights[0], abs=0.005)


@pytest.mark.parametrize("value, message", [("640x400", "records 640x480"), ("640", "WIDTHxHEIGHT")])
def test_a_calibration_size_that_contradicts_the_file_is_refused(cli, tmp_path, photos, pattern, value, message):
    calibration = write_calibration(tmp_path / "calib.yml", (640, 480))
    out = tmp_path / "out"
    line = one_error_line(track(cli, photos["full"], calibration, out, "--calibration-size", value, marker=pattern), out)
    assert "--calibration-size" in line and message in line


def test_a_malformed_recorded_size_names_its_node(tmp_path):
    from deltafield.capture.calibration import read_camera_calibration

    path = tmp_path / "calib.yml"
    path.write_text("%YAML:1.0\n---\nimage_width: -640\nimage_height: 480\n"
                    "camera_matrix: !!opencv-matrix\n  rows: 3\n  cols: 3\n  dt: d\n"
                    "  data: [ 657., 0., 319.5, 0., 657., 239.5, 0., 0., 1. ]\n")
    with pytest.raises(InputError, match=r"calib\.yml: image_width/image_height: expected"):
        read_camera_calibration(path)
    # OpenCV's C++ cv::Size form is read as well.
    path.write_text(path.read_text().replace("image_width: -640\nimage_height: 480\n", "image_size: [ 640, 480 ]\n"))
    assert read_camera_calibration(path).image_size == (640, 480)


def test_a_scene_fits_its_calibration_to_the_camera_and_the_marker_photo(tmp_path, photos, pattern):
    """camera.calibration is fitted to camera.width x height; from_marker's photo to the camera."""
    from deltafield.scene.loader import load_scene

    write_calibration(tmp_path / "calib.yml", (640, 480))
    doc = base()
    doc["camera"] = {"width": 320, "height": 240, "calibration": "calib.yml",
                     "from_marker": {"image": str(photos["full"]), "marker": str(pattern), "size_m": SIZE_M}}
    with notes.collected() as caught:
        scene = load_scene(write_toml(tmp_path, doc))
    # Scaled down for the camera, and back up for the 640x480 marker photo: two notes.
    assert [c.category for c in caught] == [notes.Note, notes.Note]
    assert "scaled by 0.5" in str(caught[0].message) and "scaled by 2" in str(caught[1].message)
    assert scene.camera.K[0, 0] == pytest.approx(K[0, 0] / 2)
    # The 640x480 marker photo was tracked with the intrinsics scaled back to its size.
    direct = pose_from_marker(photos["full"], (K, np.zeros(5)), pattern, SIZE_M, warn=False)
    np.testing.assert_allclose(scene.camera.world_to_camera, direct.world_to_camera, atol=1e-9)
    doc["camera"]["height"] = 200
    with pytest.raises(InputError) as err:
        load_scene(write_toml(tmp_path, doc))
    message = str(err.value)
    assert "calib.yml: calibrated for 640x480" in message and "320x200" in message and "\n" not in message


# -- 11. the pose's uncertainty and the tilt ambiguity ------------------------------------------


def corners_seen(w2c: np.ndarray, size_m: float, noise_px: float = 0.0, seed: int = 0) -> np.ndarray:
    corners = project_points(marker_corners_world(size_m), w2c, K, np.zeros(5))
    return corners + np.random.default_rng(seed).normal(0.0, noise_px, corners.shape)


def centre_of(w2c: np.ndarray) -> np.ndarray:
    return -w2c[:3, :3].T @ w2c[:3, 3]


def test_the_uncertainty_grows_with_distance_and_covers_the_error():
    near = look_at((0.15, 0.30, 0.20), (0.0, 0.0, 0.0), 20.0)
    far_frontal = look_at((0.0, 1.2, 0.02), (0.0, 0.0, 0.0), 20.0)
    sigmas = []
    for truth in (near, far_frontal):
        errors = []
        for seed in range(8):
            pose = solve_marker_pose(corners_seen(truth, 0.1, 0.1, seed), K, np.zeros(5), 0.1)
            u = pose.uncertainty
            errors.append(np.linalg.norm(centre_of(pose.world_to_camera) - centre_of(truth)) / u.camera_position_sigma_total_m)
            assert np.all(np.isfinite(u.camera_position_sigma_m)) and u.rotation_sigma_deg > 0 and not u.ambiguous
        sigmas.append(u.camera_position_sigma_total_m)
        assert np.median(errors) < 2.0  # the reported sigma is not too small
    assert sigmas[1] > 10 * sigmas[0]  # seen face-on from 1.2 m the tilt is weakly fixed


def test_an_unresolved_tilt_is_reported_and_warned(cli, tmp_path):
    """A 6 cm ArUco marker 3 m away (13 px): IPPE's two poses fit its corners equally well."""
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    image = cv2.aruco.generateImageMarker(dictionary, 7, 240)
    tilt = math.radians(20.0)
    truth = look_at((0.0, 3.0 * math.cos(tilt), 3.0 * math.sin(tilt) + 0.01), (0.0, 0.0, 0.0), 10.0)
    photo = tmp_path / "far.png"
    cv2.imwrite(str(photo), render_marker_photo(image, 0.06, truth, K, np.zeros(5)))
    with pytest.warns(UserWarning, match="tilt is ambiguous"):
        result = pose_from_marker(photo, (K, np.zeros(5)), "DICT_4X4_50:7", 0.06)
    assert result.uncertainty.ambiguous and any("ambiguous" in note for note in result.notes)
    assert result.uncertainty.alternative_camera_offset_m > 0.1

    calibration = write_calibration(tmp_path / "calib.yml", (640, 480))
    run = track(cli, photo, calibration, tmp_path / "out", size="6cm", marker="DICT_4X4_50:7")
    assert run.rc == 0 and "tilt ambiguous" in run.out
    (warning,) = run.err.splitlines()
    assert warning.startswith("deltafield: warning: ") and "the other one puts the camera" in warning
    record = json.loads((tmp_path / "out" / "pose.json").read_text())
    assert record["uncertainty"]["ambiguous"] is True
    assert record["uncertainty"]["alternative_pose"]["camera_offset_m"] > 0.1


def test_a_clear_view_is_not_ambiguous(cli, tmp_path, photos, pattern):
    run = track(cli, photos["full"], write_calibration(tmp_path / "c.yml", (640, 480)), tmp_path / "o", marker=pattern)
    assert run.rc == 0 and run.err == ""
    u = json.loads((tmp_path / "o" / "pose.json").read_text())["uncertainty"]
    assert u["ambiguous"] is False and 0 < u["camera_position_sigma_total_m"] < 0.005


# -- 13. newcomer traps -------------------------------------------------------------------------


@pytest.mark.parametrize("text, metres, explicit", [
    ("0.1", 0.1, False), ("0.1m", 0.1, True), ("10cm", 0.1, True), (" 10 cm ", 0.1, True), ("100mm", 0.1, True),
    ("1e-1", 0.1, False),
])
def test_a_marker_size_takes_a_unit(text, metres, explicit):
    value, unit = parse_length_m(text)
    assert value == pytest.approx(metres) and unit is explicit


@pytest.mark.parametrize("text", ["abc", "10 inch", "", "cm", "1,5"])
def test_a_marker_size_that_is_no_length_is_refused(cli, tmp_path, photos, pattern, text):
    out = tmp_path / "out"
    line = one_error_line(track(cli, photos["full"], "c.yml", out, size=text, marker=pattern), out)
    assert "--size" in line and "not a length" in line


def test_centimetres_read_as_metres_are_refused(cli, tmp_path, photos, pattern):
    calibration = write_calibration(tmp_path / "calib.yml", (640, 480))
    out = tmp_path / "out"
    line = one_error_line(track(cli, photos["full"], calibration, out, size="8", marker=pattern), out)
    assert "--size" in line and "puts the camera" in line and "8cm" in line
    # With its unit the same number is fine, and so is a large size said in metres.
    assert track(cli, photos["full"], calibration, tmp_path / "cm", size="8cm", marker=pattern).rc == 0
    assert track(cli, photos["full"], calibration, tmp_path / "m", size="8m", marker=pattern).rc == 0
    cm = json.loads((tmp_path / "cm" / "pose.json").read_text())
    assert cm["marker_size_m"] == pytest.approx(0.08) and 0.3 < cm["distance_to_marker_m"] < 0.5


def test_a_panorama_read_as_a_fisheye_is_refused(cli, tmp_path):
    path = tmp_path / "sky.hdr"
    cv2.imwrite(str(path), np.full((32, 64, 3), 0.5, np.float32))
    out = tmp_path / "out"
    line = one_error_line(cli("probe", path, "--out", out), out)
    assert "sky.hdr" in line and "64x32" in line and "latlong" in line
    assert cli("probe", path, "--model", "latlong", "--lights", "4", "--out", out).rc == 0
    # A fisheye photo of that shape, its circle given, is taken.
    argv = ["--center", "31.5", "15.5", "--radius", "15.5", "--lights", "4", "--out", tmp_path / "fish"]
    assert cli("probe", path, *argv).rc == 0


@pytest.mark.parametrize("command", ["track", "probe"])
def test_help_says_frame_direction_and_example(cli, command):
    run = cli(command, "--help")
    assert run.rc == 0
    text = " ".join(run.out.split())
    for words in ("World frame", "+y up", "travels", "example", f"deltafield {command} "):
        assert words in text, f"{command} --help lacks {words!r}"


@pytest.mark.parametrize("kind", ["pattern", "aruco"])
def test_a_marker_too_small_to_decode_says_so(tmp_path, pattern, kind):
    if kind == "pattern":
        image, spec, size = cv2.imread(str(pattern), cv2.IMREAD_GRAYSCALE), pattern, SIZE_M
    else:
        dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
        image, spec, size = cv2.aruco.generateImageMarker(dictionary, 7, 240), "DICT_4X4_50:7", 0.06
    # 657 px x 8 cm / 4 m = 13 px across: under 2 px per cell.
    photo = render_marker_photo(image, size, look_at((0.0, 4.0, 0.01), (0.0, 0.0, 0.0), 10.0), K, np.zeros(5))
    with pytest.raises(InputError) as err:
        pose_from_marker(photo, (K, np.zeros(5)), spec, size)
    message = str(err.value)
    assert "too small to decode" in message and "px per cell" in message and "cells wrong" not in message


def test_light_0_is_the_dominant_source_and_lights_json_loads(cli, tmp_path):
    """A dim sky and a small bright sun: median cut gives them equal power; light 0 is the sun."""
    from deltafield.capture.fisheye import make_mapping, pixel_geometry
    from deltafield.scene.loader import load_scene

    height, width = 64, 128
    geometry = pixel_geometry(make_mapping("latlong", width, height))
    sun = np.array([math.cos(math.radians(40)) * math.sin(1.0), math.sin(math.radians(40)),
                    math.cos(math.radians(40)) * math.cos(1.0)])
    sky = np.where((geometry.dir_world[..., 1] > 0)[..., None], 1.0, 0.05) * np.ones(3)
    disc = geometry.dir_world @ sun > math.cos(math.radians(4.0))
    sky[disc] = 300.0
    path = tmp_path / "sun.exr"
    from deltafield.imageio import encode_exr

    path.write_bytes(encode_exr(sky.astype(np.float32)))
    out = tmp_path / "out"
    assert cli("probe", path, "--model", "latlong", "--lights", "8", "--out", out).rc == 0
    record = json.loads((out / "lights.json").read_text())
    lights = record["lights"]
    towards = -np.array(lights[0]["direction"])
    assert math.degrees(math.acos(float(np.clip(towards @ sun, -1, 1)))) < 3.0
    radiance = [lt["mean_radiance_w_m2_sr"] for lt in lights]
    assert radiance == sorted(radiance, reverse=True)
    assert sum(lt["energy_share"] for lt in lights) == pytest.approx(1.0)
    # The entries are SCHEMA.md's directional lights: a gt-scene file takes them as they are.
    scene_path = tmp_path / "scene.json"
    scene_path.write_text(json.dumps({
        "units": "meters",
        "camera": {"width": 16, "height": 12, "fx": 20.0, "fy": 20.0, "cx": 7.5, "cy": 5.5,
                   "world_to_camera": look_at((0.0, 1.0, 0.5), (0.0, 0.0, 0.0)).tolist()},
        "real": [{"type": "quad", "size": [1.0, 1.0], "object_to_world": np.eye(4).tolist(), "albedo": [0.5] * 3}],
        "lights": lights,
    }))
    scene = load_scene(scene_path, background=None)
    assert len(scene.lights) == 8
    np.testing.assert_allclose(scene.lights[0].direction_world, lights[0]["direction"], atol=1e-9)
    np.testing.assert_allclose(scene.lights[0].irradiance_w_m2, lights[0]["irradiance"])


# -- 12. the desk photo is already undistorted --------------------------------------------------


@needs_shared("data/desk/real_static_scene.png")
def test_the_desk_photo_is_straight_as_photographed():
    """Its cork board's lower edge (347 px, near the top) is straight without the calibration's
    distortion and bows once undistorted with it; the marker fits a square better without."""
    from deltafield.capture.calibration import read_calibration
    from deltafield.capture.marker.detection import edge_offsets_px, undistort_to_normalized

    grey = cv2.imread(str(DESK_DATA / "real_static_scene.png"), cv2.IMREAD_GRAYSCALE)
    k, dist = read_calibration(DESK_DATA / "camera_parameters.xml")
    smooth = cv2.GaussianBlur(grey.astype(np.float32), (0, 0), 1.0)
    base = np.stack([np.linspace(285.0, 632.0, 170), np.full(170, 61.0)], axis=1)
    offset, valid = edge_offsets_px(smooth, base, np.array([0.0, 1.0]), 3.0, polarity=0)
    points = base[valid] + offset[valid, None] * [0.0, 1.0]

    def off_line_rms(p: np.ndarray) -> float:
        centred = p - p.mean(axis=0)
        return float(np.sqrt(np.mean((centred @ np.linalg.svd(centred)[2][1]) ** 2)))

    undistorted = undistort_to_normalized(points, k, dist) * [k[0, 0], k[1, 1]] + k[:2, 2]
    assert valid.sum() > 150
    assert off_line_rms(points) < 0.3 < 1.0 < off_line_rms(undistorted)
    marker = DESK_DATA / "marker.png"
    plain = pose_from_marker(DESK_DATA / "real_static_scene.png", (k, np.zeros(5)), marker, 0.1, warn=False)
    lensed = pose_from_marker(DESK_DATA / "real_static_scene.png", (k, dist), marker, 0.1, warn=False)
    assert plain.reprojection_error_px < lensed.reprojection_error_px - 0.2
    # And the desk example is set up so.
    from deltafield.scene.loader import load_scene

    camera = load_scene(ROOT / "examples" / "desk" / "scene.toml").camera
    assert not np.any(camera.distortion)
    np.testing.assert_allclose(camera.world_to_camera, plain.world_to_camera, atol=1e-6)  # K: the file holds float32
