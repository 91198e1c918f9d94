"""Camera pose from a marker: synthetic photos at known poses, the real desk photo, bad inputs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from deltafield.capture.marker import (
    ArucoMarker,
    draw_overlay,
    load_pattern_marker,
    marker_corners_world,
    parse_marker_spec,
    pose_from_marker,
    project_points,
)
from deltafield.capture.marker.simulate import look_at, render_marker_photo
from deltafield.errors import InputError
from helpers import DESK_DATA, needs_shared, run_command

DESK_PHOTO = DESK_DATA / "real_static_scene.png"
DESK_PATTERN = DESK_DATA / "marker.png"
DESK_CALIBRATION = DESK_DATA / "camera_parameters.xml"
needs_desk = needs_shared("data/desk/real_static_scene.png")

# The webcam of the desk photo: its intrinsics, with and without its (strong,
# barrel) lens distortion.
DESK_K = np.array([[657.46697944293521, 0.0, 319.5], [0.0, 657.46697944293521, 239.5], [0.0, 0.0, 1.0]])
DESK_DIST = np.array([-0.41802327176423804, 0.50715244063187526, 0.0, 0.0, -0.57843597214487474])


# --------------------------------------------------------------------------
# Synthetic photos: deltafield.capture.marker.simulate (look_at, render_marker_photo)


def rotation_error_deg(a: np.ndarray, b: np.ndarray) -> float:
    r = a[:3, :3] @ b[:3, :3].T
    return math.degrees(math.acos(float(np.clip((np.trace(r) - 1) / 2, -1, 1))))


def assert_pose_close(estimated: np.ndarray, truth: np.ndarray, *, max_mm: float = 1.0, max_deg: float = 0.5) -> None:
    translation_mm = 1000 * np.linalg.norm(estimated[:3, 3] - truth[:3, 3])
    centre_mm = 1000 * np.linalg.norm(
        -estimated[:3, :3].T @ estimated[:3, 3] + truth[:3, :3].T @ truth[:3, 3]
    )
    angle = rotation_error_deg(estimated, truth)
    assert translation_mm < max_mm and centre_mm < max_mm and angle < max_deg, (
        f"marker position off by {translation_mm:.3f} mm, camera centre by {centre_mm:.3f} mm, "
        f"rotation by {angle:.3f} deg"
    )


def pattern_image(cells: np.ndarray, cell_px: int = 20) -> np.ndarray:
    return cv2.resize(cells.astype(np.uint8) * 255, None, fx=cell_px, fy=cell_px, interpolation=cv2.INTER_NEAREST)


@pytest.fixture(scope="module")
def test_pattern(tmp_path_factory) -> Path:
    """An 8x8-cell pattern (1-cell black border, 6x6 code) written as an image file."""
    code = np.array(
        [
            [1, 0, 1, 1, 0, 0],
            [0, 1, 0, 0, 1, 0],
            [1, 1, 0, 1, 0, 1],
            [0, 0, 1, 0, 1, 1],
            [1, 0, 0, 1, 1, 0],
            [0, 1, 1, 0, 0, 0],
        ],
        dtype=bool,
    )
    cells = np.zeros((8, 8), dtype=bool)
    cells[1:7, 1:7] = code
    path = tmp_path_factory.mktemp("pattern") / "pattern8.png"
    cv2.imwrite(str(path), pattern_image(cells, 40))
    return path


# --------------------------------------------------------------------------
# Synthetic poses


SYNTHETIC_VIEWS = [
    # camera centre (m), target on the desk (m), roll (deg), distortion
    pytest.param((0.10, 0.32, 0.33), (0.01, 0.0, -0.01), 12.0, False, id="oblique-pinhole"),
    pytest.param((-0.22, 0.30, 0.18), (0.02, 0.0, 0.03), -35.0, True, id="oblique-desk-lens"),
    pytest.param((0.05, 0.40, -0.28), (-0.03, 0.0, 0.0), 170.0, True, id="upside-down-desk-lens"),
]


@pytest.mark.parametrize("centre, target, roll, distorted", SYNTHETIC_VIEWS)
def test_pattern_pose_recovered_from_synthetic_photo(test_pattern, centre, target, roll, distorted):
    size_m = 0.08
    truth = look_at(centre, target, roll)
    dist = DESK_DIST if distorted else np.zeros(5)
    marker_img = cv2.imread(str(test_pattern), cv2.IMREAD_GRAYSCALE)
    photo = render_marker_photo(marker_img, size_m, truth, DESK_K, dist)
    result = pose_from_marker(photo, (DESK_K, dist), test_pattern, size_m)
    assert_pose_close(result.world_to_camera, truth)
    assert result.reprojection_error_px < 0.5
    assert result.bit_errors == 0
    # Corners come back in pattern order, where the true pose puts them.
    expected = project_points(marker_corners_world(size_m), truth, DESK_K, dist)
    assert np.abs(result.corners_px - expected).max() < 0.5
    # The rejected IPPE solution is the mirrored tilt: clearly worse here.
    assert result.ippe_errors_px[1] > result.ippe_errors_px[0]


@needs_desk
def test_desk_pattern_pose_recovered_from_synthetic_photo():
    """The desk's own 12x12-cell pattern (3-cell border), through the desk lens."""
    size_m = 0.1
    truth = look_at((0.06, 0.40, 0.45), (0.0, 0.0, 0.02), 178.0)
    marker_img = cv2.imread(str(DESK_PATTERN), cv2.IMREAD_GRAYSCALE)
    photo = render_marker_photo(marker_img, size_m, truth, DESK_K, DESK_DIST, seed=3)
    result = pose_from_marker(photo, (DESK_K, DESK_DIST), DESK_PATTERN, size_m)
    assert_pose_close(result.world_to_camera, truth)


def test_aruco_pose_recovered_from_synthetic_photo():
    size_m = 0.06
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    marker_img = cv2.aruco.generateImageMarker(dictionary, 7, 240)  # 6x6 cells of 40 px: border + 4x4 bits
    truth = look_at((-0.12, 0.25, 0.20), (0.0, 0.0, 0.0), -20.0)
    photo = render_marker_photo(marker_img, size_m, truth, DESK_K, DESK_DIST, seed=1)
    result = pose_from_marker(photo, (DESK_K, DESK_DIST), "DICT_4X4_50:7", size_m)
    assert_pose_close(result.world_to_camera, truth)
    assert result.marker_description == "DICT_4X4_50:7"
    with pytest.raises(InputError, match=r"DICT_4X4_50:8: not found in the image \(ids in view: 7\)"):
        pose_from_marker(photo, (DESK_K, DESK_DIST), "DICT_4X4_50:8", size_m, image_name="synthetic.png")


# --------------------------------------------------------------------------
# The real desk photo


@needs_desk
def test_real_desk_photo_puts_the_marker_on_the_desk():
    size_m = 0.1
    # The photo is already undistorted (docs/desk.md, "Lens distortion"): the camera matrix only.
    result = pose_from_marker(DESK_PHOTO, (DESK_K, np.zeros(5)), DESK_PATTERN, size_m)
    assert result.bit_errors == 0
    assert result.reprojection_error_px < 0.8
    # The two IPPE poses are told apart clearly (not a near-frontal view).
    assert result.ippe_errors_px[1] > 3 * result.ippe_errors_px[0]
    # The black square sits in the lower middle of the photo (about u 220..317, v 311..373).
    corners = result.corners_px
    assert 200 < corners[:, 0].min() and corners[:, 0].max() < 335
    assert 295 < corners[:, 1].min() and corners[:, 1].max() < 390
    # It is printed upside down relative to the camera: the pattern's top-left
    # corner is the lower-right one in the photo.
    assert np.argmax(corners.sum(axis=1)) == 0
    # Camera above the desk plane, looking down at it from a desk-top distance.
    centre = result.camera_centre_world_m
    distance = np.linalg.norm(centre)
    assert 0.3 < result.camera_height_m < 1.0
    assert 0.4 < distance < 1.2
    forward_world = result.world_to_camera[2, :3]
    assert forward_world[1] < -0.3  # the optical axis points down into the desk
    # Points of the desk plane (y = 0) near the marker project below the horizon,
    # points above it (the head stands there) higher in the image.
    on_desk = project_points(np.array([[0.0, 0.0, 0.0]]), result.world_to_camera, result.K, result.distortion)[0]
    above = project_points(np.array([[0.0, 0.1, 0.0]]), result.world_to_camera, result.K, result.distortion)[0]
    assert above[1] < on_desk[1] - 20
    overlay = draw_overlay(cv2.imread(str(DESK_PHOTO))[:, :, ::-1], result)
    assert overlay.shape == (480, 640, 3)


@needs_desk
def test_desk_pattern_is_read_from_its_image():
    marker = load_pattern_marker(DESK_PATTERN)
    assert marker.cells_per_side == 12
    assert marker.border_rings == 3
    assert marker.cells.sum() == 14
    assert 1 <= marker.max_bit_errors <= 6


@needs_desk
def test_track_command_writes_pose_and_overlay(tmp_path):
    out = tmp_path / "track"
    assert run_command("track", DESK_PHOTO, "--camera", DESK_CALIBRATION, "--undistorted", "--marker", DESK_PATTERN,
                       "--size", "10cm", "--out", out) == 0
    pose = json.loads((out / "pose.json").read_text())
    assert pose["distortion"] == [0.0] * 5 and pose["camera_height_m"] == pytest.approx(0.500, abs=0.002)
    w2c = np.array(pose["world_to_camera"])
    assert w2c.shape == (4, 4)
    assert np.allclose(w2c[:3, :3] @ w2c[:3, :3].T, np.eye(3), atol=1e-9)
    assert pose["reprojection_error_px"] < 1.0
    assert set(pose["ippe_reprojection_errors_px"]) == {"chosen", "rejected"}
    assert len(pose["corners_px"]) == 4
    overlay = cv2.imread(str(out / "overlay.png"))
    assert overlay is not None and overlay.shape == (480, 640, 3)
    assert sorted(p.name for p in out.iterdir()) == ["overlay.png", "pose.json"]


# --------------------------------------------------------------------------
# Bad inputs


def blank_photo(tmp_path) -> Path:
    path = tmp_path / "empty_desk.png"
    rng = np.random.default_rng(5)
    cv2.imwrite(str(path), np.clip(rng.normal(180, 4, (480, 640)), 0, 255).astype(np.uint8))
    return path


def test_no_marker_in_view_names_image_and_marker(tmp_path, test_pattern):
    photo = blank_photo(tmp_path)
    with pytest.raises(InputError) as info:
        pose_from_marker(photo, (DESK_K, DESK_DIST), test_pattern, 0.1)
    message = str(info.value)
    assert str(photo) in message and "pattern8.png" in message and "not found" in message
    with pytest.raises(InputError, match=r"empty_desk\.png: marker DICT_4X4_50:3: not found"):
        pose_from_marker(photo, (DESK_K, DESK_DIST), "DICT_4X4_50:3", 0.1)


@pytest.mark.parametrize("size", [0.0, -0.05, float("nan"), float("inf")])
def test_marker_size_must_be_positive(tmp_path, test_pattern, size):
    with pytest.raises(InputError, match="marker size: side length must be a positive number of metres"):
        pose_from_marker(blank_photo(tmp_path), (DESK_K, DESK_DIST), test_pattern, size)


def test_marker_size_in_millimetres_is_caught(tmp_path, test_pattern):
    with pytest.raises(InputError, match="in metres"):
        pose_from_marker(blank_photo(tmp_path), (DESK_K, DESK_DIST), test_pattern, 80)


def test_calibration_without_its_nodes(tmp_path, test_pattern):
    calibration = tmp_path / "calib.xml"
    fs = cv2.FileStorage(str(calibration), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.release()
    with pytest.raises(InputError, match=r"calib\.xml: no camera matrix node"):
        pose_from_marker(blank_photo(tmp_path), calibration, test_pattern, 0.1)


def test_calibration_for_another_resolution(tmp_path, test_pattern):
    K = DESK_K.copy()
    K[0, 2], K[1, 2] = 959.5, 539.5  # a 1920x1080 calibration on a 640x480 photo
    with pytest.raises(InputError, match="principal point .* outside the 640x480 image"):
        pose_from_marker(blank_photo(tmp_path), (K, DESK_DIST), test_pattern, 0.1)


def test_missing_files(tmp_path, test_pattern):
    photo = blank_photo(tmp_path)
    with pytest.raises(InputError, match=r"nope\.png: image file not found"):
        pose_from_marker(tmp_path / "nope.png", (DESK_K, DESK_DIST), test_pattern, 0.1)
    with pytest.raises(InputError, match=r"nope\.xml: calibration file not found"):
        pose_from_marker(photo, tmp_path / "nope.xml", test_pattern, 0.1)
    with pytest.raises(InputError, match=r"gone\.png: marker: neither an ArUco dictionary name"):
        pose_from_marker(photo, (DESK_K, DESK_DIST), tmp_path / "gone.png", 0.1)
    not_image = tmp_path / "photo.png"
    not_image.write_text("not a png")
    with pytest.raises(InputError, match=r"photo\.png: not a readable image"):
        pose_from_marker(not_image, (DESK_K, DESK_DIST), test_pattern, 0.1)


def test_track_command_reports_missing_image(tmp_path, test_pattern):
    with pytest.raises(InputError, match="image file not found"):
        run_command("track", tmp_path / "nope.png", "--camera", "c.xml", "--marker", test_pattern, "--size", "0.1",
                    "--out", tmp_path / "o")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "spec, message",
    [
        ("DICT_9X9_50:1", "unknown ArUco dictionary"),
        ("DICT_4X4_50:50", "id 50 is outside DICT_4X4_50, which has ids 0 to 49"),
        ("DICT_4X4_50:seven", "is not an integer"),
    ],
)
def test_bad_aruco_specs(spec, message):
    with pytest.raises(InputError, match=message):
        parse_marker_spec(spec)


def test_aruco_spec_forms():
    assert parse_marker_spec("DICT_4X4_50:7") == ArucoMarker("DICT_4X4_50", 7)
    assert parse_marker_spec("aruco:dict_6x6_250:12") == ArucoMarker("DICT_6X6_250", 12)
    april = parse_marker_spec("DICT_APRILTAG_36h11")
    assert april.dictionary_name.upper() == "DICT_APRILTAG_36H11" and april.marker_id is None


def test_bad_pattern_images(tmp_path):
    symmetric = np.zeros((6, 6), dtype=bool)
    symmetric[2:4, 2:4] = True
    path = tmp_path / "symmetric.png"
    cv2.imwrite(str(path), pattern_image(symmetric))
    with pytest.raises(InputError, match="symmetric.png: marker pattern: looks the same rotated"):
        load_pattern_marker(path)
    open_border = np.zeros((6, 6), dtype=bool)
    open_border[0, 2] = open_border[2, 3] = True
    path = tmp_path / "open.png"
    cv2.imwrite(str(path), pattern_image(open_border))
    with pytest.raises(InputError, match="outer ring of cells must be all black"):
        load_pattern_marker(path)
    path = tmp_path / "white.png"
    cv2.imwrite(str(path), np.full((64, 64), 255, np.uint8))
    with pytest.raises(InputError, match="no black square"):
        load_pattern_marker(path)
