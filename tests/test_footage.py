"""``deltafield video`` and ``deltafield.footage``: smoothing and the lost-marker policy on
known poses; ``Renderer.set_camera`` against a fresh renderer; a clip made from the real
desk photo (tests/clips.py) composited end to end (O on the marker, lost frames, the MP4,
determinism); every bad input."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np
import pytest

from deltafield import footage
from deltafield.cli import main
from deltafield.errors import InputError
from clips import assert_same_video
from helpers import demo, tiny_demo, write_toml

# -- smoothing and the policy, on poses whose truth is known -----------------------------


def _pose(rotation_vector, translation) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = cv2.Rodrigues(np.asarray(rotation_vector, dtype=np.float64).reshape(3, 1))[0]
    m[:3, 3] = translation
    return m


def _moving_poses(frames: int, noise_mm: float = 0.0, noise_deg: float = 0.0, seed: int = 0):
    """A marker 0.7 m in front, sliding and turning about a fixed axis with constant
    acceleration (a local quadratic fit returns the path exactly), plus noise."""
    rng = np.random.default_rng(seed)
    axis = np.array([0.3, 1.0, 0.2]) / np.linalg.norm([0.3, 1.0, 0.2])
    truth, noisy = [], []
    for i in range(frames):
        r = axis * math.radians(20.0 + 0.3 * i - 0.01 * i * i)
        t = np.array([0.002 * i + 1e-4 * i * i, -0.001 * i, 0.7 - 5e-5 * i * i])
        truth.append(_pose(r, t))
        noisy.append(_pose(r + np.radians(noise_deg) * rng.normal(size=3), t + 1e-3 * noise_mm * rng.normal(size=3)))
    return truth, noisy


K = np.array([[600.0, 0.0, 159.5], [0.0, 600.0, 119.5], [0.0, 0.0, 1.0]])
NO_LENS = np.zeros(5)
POINTS = np.array([[x, y, z] for x in (-0.02, 0.02) for y in (0.0, 0.05) for z in (-0.02, 0.02)])


def test_smoothing_returns_constant_acceleration_unchanged_to_the_ends():
    truth, _ = _moving_poses(20)
    for sigma in (1.0, 2.5):
        smoothed = footage.smooth_poses(truth, sigma)
        assert max(np.abs(s - t).max() for s, t in zip(smoothed, truth)) < 1e-9  # no lag, even at the ends


def test_smoothing_takes_out_noise_and_reports_it_as_jitter():
    truth, noisy = _moving_poses(40, noise_mm=1.0, noise_deg=0.3)
    smoothed = footage.smooth_poses(noisy, 2.0)
    raw_j, smooth_j = footage.jitter(noisy, K, NO_LENS, POINTS), footage.jitter(smoothed, K, NO_LENS, POINTS)
    assert raw_j["runs_of_4"] == smooth_j["runs_of_4"] == 37
    for key in ("px", "mm", "deg"):
        assert smooth_j[key] < 0.35 * raw_j[key], key
    assert footage.jitter(truth, K, NO_LENS, POINTS)["mm"] < 1e-6  # constant acceleration: no jitter at all

    def error_mm(poses):
        return np.sqrt(np.mean([np.sum((p[:3, 3] - t[:3, 3]) ** 2) for p, t in zip(poses, truth)])) * 1e3
    assert error_mm(smoothed) < 0.6 * error_mm(noisy)
    unsmoothed = footage.smooth_poses(noisy, 0.0)
    assert all(np.array_equal(a, b) for a, b in zip(unsmoothed, noisy))


def test_smoothing_skips_untracked_frames_and_never_reaches_across_the_window():
    truth, noisy = _moving_poses(30, noise_mm=1.0)
    gappy = [None if 10 <= i < 20 else p for i, p in enumerate(noisy)]
    smoothed = footage.smooth_poses(gappy, 1.0)  # window +-3 frames
    assert all(smoothed[i] is None for i in range(10, 20))
    # Frame 25's window (22..28) holds none of frames 0..9: moving them changes nothing there.
    moved = [None if p is None else (p if i >= 10 else _pose([0, 0, 0], [1.0, 1.0, 1.0])) for i, p in enumerate(gappy)]
    assert np.array_equal(footage.smooth_poses(moved, 1.0)[25], smoothed[25])


def _tracks(found: str) -> list[footage.Track]:
    """'x' a tracked frame, '.' a frame without the marker."""
    truth, _ = _moving_poses(len(found))
    return [footage.Track(p, 0.5) if c == "x" else footage.Track(None, None, "marker: not found in the image")
            for c, p in zip(found, truth)]


def test_lost_marker_is_held_for_hold_frames_then_o_dropped_one_line_a_run():
    tracks = _tracks("..xx..xx.....x......")
    plans = footage.plan_frames(tracks, 1.0, 3)
    assert "".join(p.state[0] for p in plans) == "llttHHttHHHlltHHHlll".lower()  # lost, tracked, held
    assert [p.pose_from_frame for p in plans[4:6]] == [3, 3] and plans[8].pose_from_frame == 7
    assert all(np.array_equal(p.world_to_camera, plans[p.pose_from_frame].world_to_camera)
               for p in plans if p.state == "held")
    assert all(p.world_to_camera is None for p in plans if p.state == "lost")
    assert footage.lost_runs(plans) == [(0, 1), (11, 12), (17, 19)]
    lines = footage.lost_run_lines(plans, tracks, 3)
    assert len(lines) == 3
    assert "frames 0-1" in lines[0] and "before the first tracked frame" in lines[0]
    assert "frames 11-12" in lines[1] and "after 3 held" in lines[1] and "not found" in lines[1]
    assert "frames 17-19" in lines[2]
    no_hold = footage.plan_frames(tracks, 0.0, 0)
    assert [p.state for p in no_hold[4:6]] == ["lost", "lost"]


@pytest.mark.parametrize("smoothing, hold", [(-1.0, 3), (math.nan, 3), (1e4, 3), (1.0, -1)])
def test_policy_settings_out_of_range_are_input_errors(smoothing, hold):
    with pytest.raises(InputError, match="--smoothing|--hold-frames"):
        footage.check_policy(smoothing, hold)


def test_without_h264_the_mp4_is_mpeg4_part2(tmp_path):
    encoder, h264 = footage.choose_encoder(("no_such_encoder",))
    assert (encoder, h264) == ("mpeg4", False)
    writer = footage.Mp4Writer(tmp_path / "v.mp4", (33, 25), Fraction(25), encoder)  # odd: padded
    for k in range(3):
        writer.write(np.full((25, 33, 3), 40 * k, np.uint8))
    writer.commit()
    assert [p.name for p in tmp_path.iterdir()] == ["v.mp4"]
    assert _decoded(tmp_path / "v.mp4", "mpeg4")[0] == 3


def test_an_aborted_mp4_leaves_nothing(tmp_path):
    writer = footage.Mp4Writer(tmp_path / "v.mp4", (32, 24), Fraction(30), footage.choose_encoder()[0])
    writer.write(np.zeros((24, 32, 3), np.uint8))
    writer.abort()
    assert list(tmp_path.iterdir()) == []


# -- Renderer.set_camera -------------------------------------------------------------------


def _moved_camera(camera, shift_m=(0.03, -0.02, 0.01), focal=1.0):
    pose = camera.world_to_camera.copy()
    pose[:3, 3] += shift_m
    k = camera.K.copy()
    k[0, 0] *= focal
    k[1, 1] *= focal
    return dataclasses.replace(camera, world_to_camera=pose, K=k,
                               distortion=np.array([-0.2, 0.05, 0.0, 0.0, 0.0]) if focal != 1.0 else camera.distortion)


def _frame(renderer, stages=None) -> tuple[bytes, bytes]:
    timings = renderer.render_frame()
    if stages is not None:
        stages.append(timings)
    images = renderer.images()
    return images.composite.tobytes(), images.mask.tobytes()


@pytest.mark.parametrize("method", ["dlpv", "dlpv_sm", "dr", "dir", "dvct"])
def test_a_frame_through_set_camera_is_the_frame_of_a_fresh_renderer(ctx, method):
    from deltafield.methods import open_renderer

    scene = tiny_demo(method=method)
    photo = np.random.default_rng(1).uniform(0.1, 0.9, scene.background_rgb.shape).astype(np.float32)
    for camera in (_moved_camera(scene.camera), _moved_camera(scene.camera, focal=1.1)):  # pose; intrinsics + lens
        stages = []
        with open_renderer(scene, ctx) as reused:
            first = _frame(reused)
            reused.set_camera(camera, photo)
            moved = _frame(reused, stages)
            keeps = reused.keeps_light_side
        with open_renderer(dataclasses.replace(scene, camera=camera, background_rgb=photo), ctx) as fresh:
            assert _frame(fresh) == moved
        assert moved != first
        # Only the camera changed: the light side (each light's maps, the volumes) was reused.
        assert (stages[0]["rsm"] == 0.0) == keeps and keeps == (method != "dir")


@pytest.mark.parametrize("lighting", ["two lights, dvct", "two lights, dlpv_sm", "environment, dvct"])
def test_kept_maps_serve_camera_moves_and_not_new_lights(ctx, tmp_path, lighting):
    """Two lights (each its own shadow maps, kept), or an environment light's
    compact sources and surfels: a camera-only frame is a fresh renderer's, and
    the frame after new lights is too (no stale maps)."""
    from deltafield.methods import open_renderer

    if lighting.startswith("environment"):
        from deltafield.scene.loader import load_scene
        from test_environment import _toml_scene, sky_with_sun, write_hdr

        write_hdr(tmp_path / "sky.hdr", sky_with_sun(32, 64, sky=0.05, sun=(400.0, 380.0, 350.0), row=8, col=40))
        scene = load_scene(_toml_scene(tmp_path))
        new_lights = ([], scene.environment.rotated(90.0))
        relit_scene = {"lights": [], "environment": new_lights[1]}
    else:
        scene = tiny_demo(method=lighting.split(", ")[1])
        travel = np.array([0.6, -0.6, -0.53]) / np.linalg.norm([0.6, -0.6, -0.53])
        scene.lights = [scene.lights[0], dataclasses.replace(scene.lights[0], direction_world=travel)]
        new_lights = (scene.lights[1:],)
        relit_scene = {"lights": scene.lights[1:]}
    photo = np.random.default_rng(2).uniform(0.1, 0.9, scene.background_rgb.shape).astype(np.float32)
    scene = dataclasses.replace(scene, background_rgb=photo, render_background=False)
    camera = _moved_camera(scene.camera)
    with open_renderer(scene, ctx) as reused:
        _frame(reused)
        reused.set_camera(camera, photo)
        stages = []
        moved = _frame(reused, stages)
        assert stages[0]["rsm"] == 0.0
        reused.set_lights(*new_lights)
        relit = _frame(reused)
    moved_scene = dataclasses.replace(scene, camera=camera)
    with open_renderer(moved_scene, ctx) as fresh:
        assert _frame(fresh) == moved
    with open_renderer(dataclasses.replace(moved_scene, **relit_scene), ctx) as fresh:
        assert _frame(fresh) == relit
    assert relit != moved


def test_set_camera_renders_a_photo_that_is_a_render_of_the_real_scene(ctx):
    from deltafield.methods import open_renderer

    scene = demo(80, 60)  # its photo is a render of its real scene
    camera = _moved_camera(scene.camera)
    with open_renderer(scene, ctx) as reused:
        reused.set_camera(camera)
        moved = _frame(reused)
    with open_renderer(dataclasses.replace(scene, camera=camera), ctx) as fresh:
        assert _frame(fresh) == moved


def test_set_camera_refuses_another_size_or_no_photo(ctx):
    from deltafield.methods import open_renderer

    scene = tiny_demo()
    with open_renderer(scene, ctx) as renderer:
        with pytest.raises(ValueError, match="targets"):
            renderer.set_camera(dataclasses.replace(scene.camera, width=81))
        with pytest.raises(ValueError, match="photo"):
            renderer.set_camera(scene.camera)
        with pytest.raises(ValueError, match="photo"):
            renderer.set_camera(scene.camera, np.zeros((10, 10, 3), np.float32))


# -- a clip from the real desk photo ---------------------------------------------------------

HOLD = 3
COVERED, CUT_OFF = (5, 6), (9, 10, 11, 12, 13)
EXPECTED_STATES = ["tracked"] * 5 + ["held"] * 2 + ["tracked"] * 2 + ["held"] * 3 + ["lost"] * 2 + ["tracked"] * 2


def _run(*argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def _decoded(path: Path, codec: str = "h264") -> tuple[int, tuple[int, int], list[np.ndarray]]:
    import av

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        assert stream.codec_context.name == codec
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    return len(frames), (frames[0].shape[1], frames[0].shape[0]), frames


def _scene_doc(clip, frame0: Path, from_marker: bool = True) -> dict:
    """The desk plane, a flat red tile (30 x 1 x 30 mm) centred on the marker, the desk's lights."""
    from clips import DESK_MARKER, MARKER_SIZE_M

    k = clip.K
    camera = {"width": clip.size[0], "height": clip.size[1],
              "intrinsics": {"fx": float(k[0, 0]), "fy": float(k[1, 1]), "cx": float(k[0, 2]), "cy": float(k[1, 2]),
                             "distortion": [float(d) for d in clip.distortion]}}
    if from_marker:
        camera["from_marker"] = {"image": str(frame0), "marker": str(DESK_MARKER), "size_m": MARKER_SIZE_M}
    else:
        camera["world_to_camera"] = clip.world_to_camera[0].tolist()
    return {
        "camera": camera,
        "background": {"image": str(frame0)},
        "real": [{"name": "desk", "shape": "quad", "size": [2.0, 2.0], "albedo": [0.8, 0.8, 0.8]}],
        "synthetic": [{"name": "tile", "shape": "box", "size": [0.03, 0.001, 0.03], "albedo": [0.8, 0.15, 0.1],
                       "object_to_world": [[1, 0, 0, 0], [0, 1, 0, 0.0005], [0, 0, 1, 0], [0, 0, 0, 1]]}],
        "lights": [{"type": "directional", "direction": [-0.8627, -0.5, 0.0755], "irradiance": [2.4, 2.3, 2.4]},
                   {"type": "directional", "direction": [0.0, -1.0, 0.0], "irradiance": [0.4, 0.4, 0.4]}],
        "settings": {"method": "dlpv", "lpv_resolution": 8, "propagation_steps": 4, "rsm_resolution": 64},
    }


@pytest.fixture(scope="module")
def desk(tmp_path_factory):
    """The 16-frame 320x240 clip as a folder and a scene on it, composited once."""
    from clips import desk_clip, skip_without_desk_data, write_folder

    skip_without_desk_data()
    root = tmp_path_factory.mktemp("desk_clip")
    clip = desk_clip(16, (320, 240), covered=COVERED, cut_off=CUT_OFF)
    paths = write_folder(clip, root / "clip")
    scene = write_toml(root, _scene_doc(clip, paths[0]))
    rc, out, err = _run("video", root / "clip", "--scene", scene, "--out", root / "out", "--hold-frames", HOLD)
    assert rc == 0, err
    poses = json.loads((root / "out" / "poses.json").read_text())
    return {"clip": clip, "root": root, "scene": scene, "out": root / "out", "stdout": out, "stderr": err,
            "poses": poses}


def _red_centroid(rgb: np.ndarray) -> np.ndarray | None:
    """Centroid (u, v) of the red tile in an output frame: found in the image, not from
    the renderer's mask; each pixel about the tile's own weighted by its share of the
    tile's redness, so that its antialiased edges count by their coverage."""
    r, g = rgb[..., 0].astype(int), rgb[..., 1].astype(int)
    red = r - g
    count, labels, stats, _ = cv2.connectedComponentsWithStats((red > 60).astype(np.uint8))
    if count < 2:
        return None
    # the largest red blob's box, widened by its antialiased edge (the desk's orange mug lies elsewhere)
    tile = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    x, y, w, h = stats[tile, :4]
    box = red[max(0, y - 2):y + h + 2, max(0, x - 2):x + w + 2].astype(np.float64)
    weight = np.clip(box / np.median(red[labels == tile]), 0.0, 1.0)
    weight[box < 10] = 0.0
    jj, ii = np.mgrid[max(0, y - 2):y + h + 2, max(0, x - 2):x + w + 2]
    return np.array([(ii * weight).sum(), (jj * weight).sum()]) / weight.sum()


def test_o_sits_on_the_marker_in_every_tracked_frame(desk):
    clip, poses = desk["clip"], desk["poses"]
    tracked = [f for f in poses["per_frame"] if f["state"] == "tracked"]
    assert len(tracked) == EXPECTED_STATES.count("tracked")
    for f in tracked:
        truth = clip.marker_centre_px(f["frame"])
        assert np.linalg.norm(np.array(f["object_centroid_px"]) - truth) < 1.5, f["frame"]
        png = cv2.imread(str(desk["out"] / "frames" / f"frame_{f['frame']:05d}.png"))[:, :, ::-1]
        assert np.linalg.norm(_red_centroid(png) - truth) < 1.5, f["frame"]
        assert f["reprojection_error_px"] < 2.0


def test_lost_frames_follow_the_policy(desk):
    clip, poses, out = desk["clip"], desk["poses"], desk["out"]
    assert [f["state"] for f in poses["per_frame"]] == EXPECTED_STATES
    assert poses["counts"] == {"tracked": 9, "held": 5, "lost": 2} and poses["lost_runs"] == [[12, 13]]
    frames = {f["frame"]: f for f in poses["per_frame"]}
    assert [frames[i]["pose_from_frame"] for i in (5, 6, 9, 10, 11)] == [4, 4, 8, 8, 8]
    lost_lines = [line for line in desk["stderr"].splitlines() if "marker lost" in line]
    assert len(lost_lines) == 1 and "frames 12-13" in lost_lines[0] and f"after {HOLD} held" in lost_lines[0]
    for i in range(16):
        png = cv2.imread(str(out / "frames" / f"frame_{i:05d}.png"))[:, :, ::-1]
        if frames[i]["state"] == "lost":  # O dropped: the clip's frame as it is
            assert np.array_equal(png, clip.frames[i]) and frames[i]["world_to_camera_smoothed"] is None
        else:
            assert _red_centroid(png) is not None, i
    held = frames[10]
    assert held["world_to_camera_smoothed"] == frames[8]["world_to_camera_smoothed"]
    assert held["world_to_camera_tracked"] is None and "not found" in held["lost_reason"]


def test_the_mp4_decodes_to_every_frame(desk):
    out = desk["out"]
    count, size, frames = _decoded(out / "video.mp4")
    assert (count, size) == (16, (320, 240))
    assert desk["poses"]["video"] == {"file": "video.mp4", "encoder": "libx264", "h264": True}
    for i in (0, 12):
        png = cv2.imread(str(out / "frames" / f"frame_{i:05d}.png"))[:, :, ::-1]
        assert np.abs(frames[i].astype(int) - png).mean() < 4.0  # the same frames, through H.264
    assert sorted(p.name for p in out.iterdir()) == ["frames", "poses.json", "video.mp4"]  # no temporaries
    assert len(list((out / "frames").iterdir())) == 16


def test_jitter_is_reported_before_and_after_smoothing(desk):
    jitter, stdout = desk["poses"]["jitter"], desk["stdout"]
    assert jitter["tracked"]["runs_of_4"] == jitter["smoothed"]["runs_of_4"] == 2  # frames 0-3 and 1-4
    assert jitter["smoothed"]["mm"] < jitter["tracked"]["mm"] and jitter["smoothed"]["deg"] < jitter["tracked"]["deg"]
    assert f"jitter {jitter['tracked']['px']:.3f} -> {jitter['smoothed']['px']:.3f} px" in stdout
    assert desk["poses"]["smoothing_frames"] == 2.0 and desk["poses"]["hold_frames"] == HOLD
    progress = [line for line in desk["stderr"].splitlines() if line.startswith("video: ") and "/16 frames" in line]
    assert progress and progress[-1].startswith("video: 16/16 frames")


def test_a_rerun_writes_the_same_bytes(desk):
    root = desk["root"]
    rc, _, err = _run("video", root / "clip", "--scene", desk["scene"], "--out", root / "again", "--hold-frames", HOLD)
    assert rc == 0, err
    # The frames are the same bytes; the MP4 decoded the same (x264 gave other bytes for
    # the same frames in a few full test-suite runs, the cause not known: clips.assert_same_video).
    assert_same_video(root / "again" / "video.mp4", desk["out"] / "video.mp4", 16)
    for i in (0, 6, 15):
        name = f"frames/frame_{i:05d}.png"
        assert (root / "again" / name).read_bytes() == (desk["out"] / name).read_bytes()
    again = json.loads((root / "again" / "poses.json").read_text())
    del again["timing"]
    assert again == {k: v for k, v in desk["poses"].items() if k != "timing"}


def test_a_video_file_with_the_marker_given_on_the_command_line(desk, tmp_path):
    from clips import DESK_MARKER, write_video

    clip = desk["clip"]
    video = write_video(clip, tmp_path / "clip.mp4", fps=25)
    scene = write_toml(tmp_path, _scene_doc(clip, desk["root"] / "clip" / "img_0000.png", from_marker=False))
    rc, out, err = _run("video", video, "--scene", scene, "--out", tmp_path / "out", "--marker", DESK_MARKER,
                        "--size", 0.1, "--hold-frames", HOLD, "--smoothing", 0)
    assert rc == 0, err
    poses = json.loads((tmp_path / "out" / "poses.json").read_text())
    assert [f["state"] for f in poses["per_frame"]] == EXPECTED_STATES
    assert poses["fps"] == 25.0 and poses["per_frame"][5]["time_s"] == 0.2
    for f in poses["per_frame"]:
        if f["state"] == "tracked":  # no smoothing: the pose rendered is the one tracked
            assert f["world_to_camera_smoothed"] == f["world_to_camera_tracked"]
            assert np.linalg.norm(np.array(f["object_centroid_px"]) - clip.marker_centre_px(f["frame"])) < 1.5
    assert _decoded(tmp_path / "out" / "video.mp4")[:2] == (16, (320, 240))


# -- bad input: one line, exit 2, nothing written ------------------------------------------------


def _bad_clip(kind: str, root: Path, frame: np.ndarray) -> Path:
    folder = root / kind
    folder.mkdir()
    if kind == "empty folder":
        (folder / "notes.txt").write_text("no images here")
        return folder
    if kind == "undecodable video":
        (folder / "clip.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42" + bytes(range(256)) * 8)
        return folder / "clip.mp4"
    if kind == "truncated video":
        from clips import Clip, write_video

        whole = write_video(Clip([frame] * 3, [], np.eye(3), np.zeros(5)), root / "whole.mp4")
        (folder / "clip.mp4").write_bytes(whole.read_bytes()[: whole.stat().st_size // 3])
        return folder / "clip.mp4"
    cv2.imwrite(str(folder / "a.png"), frame)
    if kind == "mixed sizes":
        cv2.imwrite(str(folder / "b.png"), frame[:, :300])
    elif kind == "unreadable image":
        (folder / "b.png").write_bytes(b"\x89PNG\r\n\x1a\n but not really")
    elif kind == "frame declaring 10^10 pixels":
        from test_hostile_inputs import HUGE_PNG

        (folder / "b.png").write_bytes(HUGE_PNG)
    elif kind == "not the camera's size":
        (folder / "a.png").unlink()
        cv2.imwrite(str(folder / "a.png"), frame[:120, :160])
    return folder


BAD_CLIPS = {
    "undecodable video": "clip.mp4: not a video that can be decoded",
    "truncated video": "clip.mp4: not a video that can be decoded",
    "empty folder": "no images in the folder",
    "mixed sizes": "b.png: 300x240, but the clip's first frame is 320x240 (frames of mixed sizes)",
    "unreadable image": "b.png: not a readable image",
    "frame declaring 10^10 pixels": "b.png: not a readable image",
    "not the camera's size": "a.png: the clip's frames are 160x120 but the scene's camera is 320x240",
}


@pytest.mark.parametrize("kind", BAD_CLIPS)
def test_bad_clips_are_one_line_and_nothing_is_written(tmp_path, kind):
    frame = np.full((240, 320, 3), 128, np.uint8)
    cv2.imwrite(str(tmp_path / "photo.png"), frame)
    scene = write_toml(tmp_path, _plain_scene(tmp_path / "photo.png"))
    rc, out, err = _run("video", _bad_clip(kind, tmp_path, frame), "--scene", scene, "--out", tmp_path / "out",
                        "--marker", "DICT_4X4_50:0", "--size", 0.1)
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("deltafield: error: "), err
    assert BAD_CLIPS[kind] in err
    assert not (tmp_path / "out").exists()


def _plain_scene(photo: Path, **camera) -> dict:
    """A 320x240 scene without a marker of its own."""
    return {
        "camera": {"width": 320, "height": 240,
                   "intrinsics": {"fx": 300.0, "fy": 300.0, "cx": 159.5, "cy": 119.5},
                   "world_to_camera": [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 1], [0, 0, 0, 1]]} | camera,
        "background": {"image": str(photo)},
        "real": [{"shape": "quad", "size": [2.0, 2.0], "albedo": [0.8, 0.8, 0.8]}],
        "synthetic": [{"shape": "box", "size": [0.05, 0.05, 0.05]}],
        "lights": [{"type": "directional", "direction": [0.0, -1.0, 0.0], "irradiance": [1.0, 1.0, 1.0]}],
    }


@pytest.mark.parametrize("args, message", [
    ((), "camera has no from_marker: give the marker to track with --marker and --size"),
    (("--marker", "DICT_4X4_50:0"), "camera has no from_marker"),
    (("--marker", "DICT_4X4_50:0", "--size", -1), "marker size"),
    (("--marker", "nowhere.png", "--size", 0.1), "nowhere.png: marker: neither an ArUco dictionary"),
    (("--marker", "DICT_4X4_50:0", "--size", 0.1, "--smoothing", -1), "--smoothing"),
    (("--marker", "DICT_4X4_50:0", "--size", 0.1, "--hold-frames", -2), "--hold-frames"),
    (("--marker", "DICT_4X4_50:0", "--size", 0.1, "--fps", 0), "--fps"),
])
def test_bad_arguments_are_one_line(tmp_path, args, message):
    frame = np.full((240, 320, 3), 128, np.uint8)
    cv2.imwrite(str(tmp_path / "photo.png"), frame)
    (tmp_path / "clip").mkdir()
    cv2.imwrite(str(tmp_path / "clip" / "a.png"), frame)
    scene = write_toml(tmp_path, _plain_scene(tmp_path / "photo.png"))
    rc, out, err = _run("video", tmp_path / "clip", "--scene", scene, "--out", tmp_path / "out", *args)
    assert rc == 2 and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "out").exists()


def test_a_clip_without_the_marker_anywhere_writes_the_frames_as_they_are(tmp_path):
    frame = np.full((240, 320, 3), 128, np.uint8)
    cv2.imwrite(str(tmp_path / "photo.png"), frame)
    (tmp_path / "clip").mkdir()
    for i in range(3):
        cv2.imwrite(str(tmp_path / "clip" / f"{i}.png"), frame)
    scene = write_toml(tmp_path, _plain_scene(tmp_path / "photo.png"))
    rc, out, err = _run("video", tmp_path / "clip", "--scene", scene, "--out", tmp_path / "out",
                        "--marker", "DICT_4X4_50:0", "--size", 0.1)
    assert rc == 0, err
    assert "jitter n/a" in out and "0 tracked, 0 held, 3 lost" in out
    assert [line for line in err.splitlines() if "marker lost" in line] == [
        line for line in err.splitlines() if "frames 0-2 (3 frames, before the first tracked frame)" in line]
    assert _decoded(tmp_path / "out" / "video.mp4")[:2] == (3, (320, 240))


def test_an_output_that_is_a_folder_is_refused_before_any_frame(tmp_path):
    frame = np.full((240, 320, 3), 128, np.uint8)
    cv2.imwrite(str(tmp_path / "photo.png"), frame)
    (tmp_path / "clip").mkdir()
    cv2.imwrite(str(tmp_path / "clip" / "a.png"), frame)
    (tmp_path / "out" / "video.mp4").mkdir(parents=True)
    scene = write_toml(tmp_path, _plain_scene(tmp_path / "photo.png"))
    rc, _, err = _run("video", tmp_path / "clip", "--scene", scene, "--out", tmp_path / "out",
                      "--marker", "DICT_4X4_50:0", "--size", 0.1)
    assert rc == 2 and "video.mp4: is a folder" in err.splitlines()[-1]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["video.mp4"]


def test_an_interrupted_run_leaves_whole_frames_and_no_video_or_poses(tmp_path, monkeypatch):
    from deltafield.progress import Progress

    frame = np.full((240, 320, 3), 128, np.uint8)
    cv2.imwrite(str(tmp_path / "photo.png"), frame)
    (tmp_path / "clip").mkdir()
    for i in range(4):
        cv2.imwrite(str(tmp_path / "clip" / f"{i}.png"), frame)
    out = tmp_path / "out"
    out.mkdir()
    (out / "video.mp4").write_bytes(b"an earlier run's")  # would describe other frames
    (out / "poses.json").write_text("{}")
    advance = Progress.advance

    def interrupt_at_third(self, n=1):
        if self.label == "video" and self.done == 2:
            raise KeyboardInterrupt
        advance(self, n)

    monkeypatch.setattr(Progress, "advance", interrupt_at_third)
    scene = write_toml(tmp_path, _plain_scene(tmp_path / "photo.png"))
    rc, _, err = _run("video", tmp_path / "clip", "--scene", scene, "--out", out, "--marker", "DICT_4X4_50:0",
                      "--size", 0.1)
    assert rc == 130
    assert err.splitlines()[-1] == (f"deltafield: interrupted; frame_00000.png..frame_00002.png (3 of 4) are complete "
                                    f"in {out / 'frames'}, no video.mp4 or poses.json")
    assert sorted(p.name for p in out.iterdir()) == ["frames"]  # no temporaries either
    assert sorted(p.name for p in (out / "frames").iterdir()) == ["frame_00000.png", "frame_00001.png",
                                                                  "frame_00002.png"]
