"""``deltafield reference --tile N --resume``: an interrupted tiled reference keeps
its finished tiles in ``DIR/.reference-tiles`` and says so in one line; the same
command with ``--resume`` renders only the others and writes the bytes an
uninterrupted run writes; tiles of another render are refused."""

from __future__ import annotations

import pytest

from helpers import write_json_scene

pytest.importorskip("mitsuba", reason="Mitsuba is not installed (pip install 'deltafield[reference]')")

ARGS = ("--spp", "4", "--background-from-mu", "--tile", "16")  # write_json_scene's 32x24: 4 tiles


def _tree(folder) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _counting(monkeypatch, stop_after: int | None = None) -> list[int]:
    """iter_tiles, recording each tile it renders, interrupted after ``stop_after``."""
    import deltafield.reference.render as render

    original, rendered = render.iter_tiles, []

    def iter_tiles(scene, tiles, *args):
        for part in original(scene, tiles, *args):
            if stop_after is not None and len(rendered) == stop_after:
                raise KeyboardInterrupt
            rendered.append(part.tile.index)
            yield part

    monkeypatch.setattr(render, "iter_tiles", iter_tiles)
    return rendered


def test_an_interrupted_reference_goes_on_with_resume_to_the_same_bytes(cli, tmp_path, monkeypatch):
    scene = write_json_scene(tmp_path)
    assert cli("reference", scene, *ARGS, "--out", tmp_path / "whole").rc == 0
    want = _tree(tmp_path / "whole")
    assert not (tmp_path / "whole" / ".reference-tiles").exists()  # gone once the outputs are written

    out = tmp_path / "out"
    with monkeypatch.context() as patch:
        _counting(patch, stop_after=2)
        run = cli("reference", scene, *ARGS, "--out", out)
    assert run.rc == 130
    assert run.err_lines[-1] == (f"deltafield: interrupted; 2 of 4 tiles kept in {out / '.reference-tiles'}; "
                                 "the same command with --resume renders the rest")
    assert _tree(out) == {}  # no output file, only the kept tiles
    assert len(list((out / ".reference-tiles").glob("tile_*.npz"))) == 2

    with monkeypatch.context() as patch:
        rendered = _counting(patch)
        run = cli("reference", scene, *ARGS, "--out", out, "--resume")
    assert run.rc == 0, run.err
    assert sorted(rendered) == [2, 3]  # only the tiles not kept
    assert _tree(out) == want
    assert not (out / ".reference-tiles").exists()


def test_resume_refuses_the_tiles_of_another_render_and_a_whole_image(cli, tmp_path, monkeypatch):
    scene = write_json_scene(tmp_path)
    out = tmp_path / "out"
    with monkeypatch.context() as patch:
        _counting(patch, stop_after=1)
        assert cli("reference", scene, *ARGS, "--out", out).rc == 130
    run = cli("reference", scene, "--spp", "8", "--background-from-mu", "--tile", "16", "--out", out, "--resume")
    assert run.rc == 2 and run.err_lines[-1] == (
        f"deltafield: error: --resume: {out / '.reference-tiles'} holds the tiles of another render "
        "(spp 4, not 8); run without --resume to start again")
    run = cli("reference", scene, "--spp", "4", "--out", out, "--resume")
    assert run.rc == 2 and run.err_lines == [
        "deltafield: error: --resume: only with --tile or --ray (a whole-image render keeps no tiles)"]
    # Without --resume the kept tiles are dropped and the render starts again.
    assert cli("reference", scene, *ARGS, "--out", out).rc == 0
    assert not (out / ".reference-tiles").exists()


def test_a_failure_before_any_tile_leaves_no_folder(cli, tmp_path, monkeypatch):
    import deltafield.reference.render as render
    from deltafield.errors import InputError

    def broken(*args):
        raise InputError("no Mitsuba variant here")
        yield  # pragma: no cover

    scene = write_json_scene(tmp_path)
    monkeypatch.setattr(render, "iter_tiles", broken)
    run = cli("reference", scene, *ARGS, "--out", tmp_path / "new")
    assert run.rc == 2 and run.err_lines[-1] == "deltafield: error: no Mitsuba variant here"
    assert [line for line in run.err_lines if line.startswith("deltafield:")] == [run.err_lines[-1]]
    assert not (tmp_path / "new").exists()
