"""``deltafield video ... --ray``: the tracking and smoothing on the driver,
the frames rendered in chunks on a local two-worker Ray instance, the files
the same bytes as a single-process run's; --resume; the cluster options'
errors. The clip is tests/clips.py's desk clip (needs ../shared)."""

from __future__ import annotations

import json
import os
import shutil

import pytest

from clips import assert_same_video
from helpers import write_toml
from test_cluster import cluster, needs_ray  # noqa: F401  (the module's local Ray instance)
from test_footage import _scene_doc

FRAMES, HOLD = 10, "1"
COVERED, CUT_OFF = (3,), (6, 7, 8)  # held 3 and 6, lost 7 and 8: frames passed through in a chunk too
NOT_TIMING = ("timing",)  # wall clock: differs between any two runs


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    from clips import desk_clip, skip_without_desk_data, write_folder
    from helpers import run_command

    skip_without_desk_data()
    root = tmp_path_factory.mktemp("video")
    clip = desk_clip(FRAMES, (320, 240), covered=COVERED, cut_off=CUT_OFF)
    paths = write_folder(clip, root / "clip")
    scene = write_toml(root, _scene_doc(clip, paths[0]))
    assert run_command("video", root / "clip", "--scene", scene, "--out", root / "out", "--hold-frames", HOLD) == 0
    return root / "clip", scene, root / "out"


def _files(out) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


def _poses(out) -> dict:
    record = json.loads((out / "poses.json").read_text())
    for key in NOT_TIMING:
        assert record.pop(key)
    return record


def recording(folder: str):
    """render_frames_task, leaving a file named after its frames in ``folder``."""
    def task(scene, plans, frames):
        from deltafield.footage import render_frames_task

        open(os.path.join(folder, f"{plans[0].index}-{plans[-1].index}"), "w").close()
        return render_frames_task(scene, plans, frames)
    return task


@needs_ray
def test_a_ray_run_writes_the_bytes_of_a_single_process_run(cluster, single, tmp_path, cli):  # noqa: F811
    clip, scene, want = single
    run = cli("video", clip, "--scene", scene, "--out", tmp_path / "out", "--hold-frames", HOLD, "--ray",
              "--ray-chunk", "3")
    assert run.rc == 0, run.err
    got, expected = _files(tmp_path / "out"), _files(want)
    assert sorted(got) == sorted(expected) and len(got) == FRAMES + 2
    for name in expected:
        if name not in ("poses.json", "video.mp4"):
            assert got[name] == expected[name], name  # every frame
    assert_same_video(tmp_path / "out" / "video.mp4", want / "video.mp4", FRAMES)  # clips.assert_same_video
    assert _poses(tmp_path / "out") == _poses(want)
    assert any(line.startswith(f"video: {FRAMES}/{FRAMES} frames") and "tasks 4/4" in line for line in run.err_lines)


@needs_ray
def test_resume_renders_only_the_missing_frames(cluster, single, tmp_path, cli, monkeypatch):  # noqa: F811
    from deltafield import footage

    clip, scene, want = single
    out = tmp_path / "out"
    shutil.copytree(want, out)
    (out / "video.mp4").unlink()
    for i in (2, 3, 7):
        (out / "frames" / f"frame_{i:05d}.png").unlink()
    whole = (out / "frames" / "frame_00005.png").read_bytes()
    (out / "frames" / "frame_00005.png").write_bytes(whole[:-30])  # cut short: not complete
    tasks = tmp_path / "tasks"
    tasks.mkdir()
    monkeypatch.setattr(footage, "render_frames_task", recording(str(tasks)))
    run = cli("video", clip, "--scene", scene, "--out", out, "--hold-frames", HOLD, "--ray", "--resume")
    assert run.rc == 0, run.err
    assert sorted(p.name for p in tasks.iterdir()) == ["2-3", "5-5", "7-7"]
    got, expected = _files(out), _files(want)
    assert sorted(got) == sorted(expected)
    for name in expected:
        if name.startswith("frames/"):
            assert got[name] == expected[name], name
    # The MP4, its frames read back from frames/: the same frames given to the encoder
    # (checked once by hashing each), but x264 gave other bytes for them in 3 of 5
    # resumed runs (never in a run that renders every frame; the cause is not known),
    # so it is compared decoded, within H.264's error.
    assert_same_video(out / "video.mp4", want / "video.mp4", FRAMES)
    poses, full = _poses(out), _poses(want)
    assert poses.pop("frames_from_disk") == 6
    for frame, whole_frame in zip(poses.pop("per_frame"), full.pop("per_frame")):
        if frame["frame"] not in (2, 3, 5, 7):
            assert frame["object_centroid_px"] is None and frame["object_pixels"] is None
            frame = frame | {k: whole_frame[k] for k in ("object_centroid_px", "object_pixels")}
        assert frame == whole_frame
    assert poses == full


@pytest.mark.parametrize("argv, message", [
    (("--resume",), "--resume: only with --ray"),
    (("--ray-chunk", "2"), "--ray-chunk: only with --ray"),
    (("--ray", "--ray-workers", "0"), "--ray-workers: a positive count, for a local instance only (--ray "
                                      "without an address), got 0"),
    (("--ray", "--ray-chunk", "0"), "--ray-chunk: must be at least 1 frame, got 0"),
    (("--ray=host:port",), "--ray: 'host:port' is no cluster address (auto, host:port or ray://host:port)"),
])
def test_bad_cluster_options_are_one_line(single, tmp_path, cli, argv, message):
    clip, scene, _ = single
    run = cli("video", clip, "--scene", scene, "--out", tmp_path / "out", *argv)
    assert run.rc == 2 and run.err_lines == [f"deltafield: error: {message}"]
    assert not (tmp_path / "out").exists()
