"""``deltafield reference ... --tile / --ray``: the path-traced reference in
tiles, each with its own seed, the same bytes in one process and on a local
two-worker Ray instance (a worker killed mid-task among them, and the failed
attempt listed at the end); the tiles against the whole image; the errors."""

from __future__ import annotations

import os

import numpy as np
import pytest

from helpers import write_json_scene
from test_cluster import cluster, needs_ray  # noqa: F401  (the module's local Ray instance)

pytest.importorskip("mitsuba", reason="Mitsuba is not installed (pip install 'deltafield[reference]')")

SPP = ("--spp", "4", "--background-from-mu")  # the scene of write_json_scene: 32x24


def _tree(folder) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    """A single-process reference in tiles of 16 px (2x2 tiles, the lower row 8 px high)."""
    from helpers import run_command

    root = tmp_path_factory.mktemp("single")
    scene = write_json_scene(root)
    assert run_command("reference", scene, *SPP, "--tile", "16", "--out", root / "out") == 0
    return scene, _tree(root / "out")


def dies_once(marker: str):
    """render_tiles, but the first attempt at the tile 1 kills its worker process."""
    def task(scene, tiles, *args):
        from deltafield.reference.render import render_tiles

        parts = render_tiles(scene, tiles, *args)
        if tiles[0].index == 1 and not os.path.exists(marker):
            open(marker, "w").close()
            os._exit(1)
        return parts
    return task


@needs_ray
@pytest.mark.parametrize("chunk", ["1", "3"])
def test_ray_tiles_are_the_bytes_of_one_process(cluster, single, tmp_path, cli, chunk):  # noqa: F811
    scene, want = single
    run = cli("reference", scene, *SPP, "--tile", "16", "--out", tmp_path / "out", "--ray", "--ray-chunk", chunk)
    assert run.rc == 0, run.err
    assert "in 4 tiles of 16 px" in run.out
    assert any(line.startswith("reference: 4/4 tiles") and "tasks " in line for line in run.err_lines)
    assert _tree(tmp_path / "out") == want


@needs_ray
def test_a_killed_tile_task_is_retried_and_listed(cluster, single, tmp_path, cli, monkeypatch):  # noqa: F811
    from deltafield.reference import render

    scene, want = single
    marker = tmp_path / "died"
    monkeypatch.setattr(render, "render_tiles", dies_once(str(marker)))
    run = cli("reference", scene, *SPP, "--tile", "16", "--out", tmp_path / "out", "--ray")
    assert run.rc == 0, run.err
    assert marker.exists()
    failed = [line for line in run.err_lines if line.startswith("reference: failed: ")]
    assert len(failed) == 1 and failed[0].startswith("reference: failed: tiles 1..1 (attempt 1 of 4): ")
    assert failed[0].endswith("; retried") and "WorkerCrashedError" in failed[0]
    assert _tree(tmp_path / "out") == want


def test_tiles_match_the_whole_image(tmp_path):
    """The tiles' mask is the whole image's bit for bit (no random numbers in
    it); their radiance is the same estimate with other random numbers: the
    image means agree to well within the noise at 64 spp."""
    from deltafield.reference.render import render_reference
    from deltafield.scene.loader import load_scene

    scene = load_scene(write_json_scene(tmp_path), background=None)
    whole = render_reference(scene, 64)
    tiled = render_reference(scene, 64, tile_px=10)  # 4x3 tiles, ragged at the right and bottom
    np.testing.assert_array_equal(tiled.object_mask, whole.object_mask)
    np.testing.assert_array_equal(tiled.coverage, whole.coverage)
    assert whole.object_mask.sum() > 0
    for a, b in ((tiled.mu, whole.mu), (tiled.rho, whole.rho)):
        assert not np.array_equal(a, b)  # other random numbers ...
        assert abs(a.mean() / b.mean() - 1.0) < 0.02  # ... the same image
        assert np.abs(a - b).mean() < 0.05 * b.mean()
    # Common random numbers in each tile: rho - mu is exactly 0 wherever no path met O,
    # on most of the floor, as in the whole image.
    untouched = [((r.rho - r.mu) == 0).all(axis=2).mean() for r in (tiled, whole)]
    assert min(untouched) > 0.5 and abs(untouched[0] - untouched[1]) < 0.1
    again = render_reference(scene, 64, tile_px=10)
    assert np.array_equal(again.rho, tiled.rho) and np.array_equal(again.mu, tiled.mu)


@pytest.mark.parametrize("argv, message", [
    (("--tile", "0"), "--tile: must be a positive number of pixels, got 0"),
    (("--ray-chunk", "2"), "--ray-chunk: only with --ray"),
    (("--ray-workers", "2"), "--ray-workers: only with --ray"),
    (("--ray", "--ray-workers", "0"), "--ray-workers: a positive count, for a local instance only (--ray "
                                      "without an address), got 0"),
    (("--ray", "--ray-chunk", "0"), "--ray-chunk: must be at least 1 tile, got 0"),
    (("--ray=nonsense",), "--ray: 'nonsense' is no cluster address (auto, host:port or ray://host:port)"),
])
def test_bad_tile_and_cluster_options_are_one_line(tmp_path, cli, argv, message):
    run = cli("reference", write_json_scene(tmp_path), *SPP, "--out", tmp_path / "out", *argv)
    assert run.rc == 2 and run.err_lines == [f"deltafield: error: {message}"]
    assert not (tmp_path / "out").exists()


@needs_ray
def test_an_address_where_no_cluster_listens_is_one_line(tmp_path, cli):
    run = cli("reference", write_json_scene(tmp_path), *SPP, "--out", tmp_path / "out", "--ray=127.0.0.1:1")
    assert run.rc == 2 and run.err_lines == ["deltafield: error: --ray: could not join 127.0.0.1:1 "
                                             "(Connection refused)"]
    assert not (tmp_path / "out").exists()
