"""Settings declared once, methods as a registry, passes that declare what they
read and write, and the renderer interface callers use between frames."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from deltafield.cli import main
from deltafield.errors import InputError
from deltafield.gpu.passes.base import RenderPass
from deltafield.methods import all_methods, get_method, method_names, open_renderer
from deltafield.methods.registry import methods_using
from deltafield.scene.demo import demo_scene
from deltafield.scene.loader import load_scene
from deltafield.scene.settings import Settings, common_settings, declarations, markdown_table

ROOT = Path(__file__).resolve().parents[1]
TINY = Settings(lpv_resolution=8, propagation_steps=4, rsm_resolution=64)


def _tiny(method="dlpv"):
    scene = demo_scene(80, 60, dataclasses.replace(TINY, method=method))
    return scene


def test_docs_hold_the_declared_settings_table():
    """docs/scene-format.md's table is generated: python -m deltafield.scene.settings."""
    assert markdown_table() in (ROOT / "docs" / "scene-format.md").read_text(encoding="utf-8")


def test_every_setting_is_a_command_line_option_and_read_by_some_method(capsys):
    assert main(["render", "--help"]) == 0
    usage = capsys.readouterr().out
    for field, meta, _ in declarations():
        assert "--" + field.name.replace("_", "-") + " " in usage
        assert methods_using(field.name), f"{field.name} is read by no method"
    assert set(method_names()) == {m.name for m in all_methods()} >= {"dlpv", "dlpv_sm", "dr", "dir"}
    for spec in all_methods():
        assert spec.help and spec.renderer.method == spec.name
        assert not set(spec.settings) & common_settings()


def test_a_command_line_setting_the_method_does_not_read_is_an_error(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["demo", "--out", str(out), "--method", "dr", "--propagation-steps", "4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["deltafield: error: --propagation-steps: only the dlpv, dlpv_sm methods read it, not dr"]
    assert not out.exists()


def test_a_file_setting_its_method_does_not_read_is_an_error_at_its_line(tmp_path):
    text = (ROOT / "examples" / "tabletop" / "scene.toml").read_text(encoding="utf-8")
    text = text.replace("[settings]\n", '[settings]\nmethod = "dir"\n')
    path = tmp_path / "scene.toml"
    path.write_text(text, encoding="utf-8")
    line = next(i for i, row in enumerate(text.splitlines(), 1) if row.startswith("propagation_steps"))
    with pytest.raises(InputError) as err:
        load_scene(path)
    assert str(err.value) == (f"{path}:{line}: settings.propagation_steps: the dir method does not read it "
                              "(a setting of dlpv, dlpv_sm)")
    # The file's method reads them all: the same file with another method on the command line is fine.
    assert load_scene(ROOT / "examples" / "tabletop" / "scene.toml").settings.method == "dlpv"


def test_unknown_method_names_the_registered_ones():
    with pytest.raises(InputError, match="one of " + ", ".join(method_names())):
        get_method("ir")


def test_a_pass_must_take_exactly_what_it_declares():
    with pytest.raises(TypeError, match="declares"):
        class Wrong(RenderPass):  # noqa: F841 - defining it is the test
            name = "wrong"
            reads = {"gbuffer": "in"}
            writes = {"target": "out"}

            def run(self, *, gbuffer) -> None:
                pass


@pytest.mark.parametrize("method", ["dlpv", "dir"])
def test_moving_the_object_renders_as_a_fresh_renderer_does(ctx, method):
    """set_synthetic (O moved) then a frame equals a new renderer of the moved scene,
    bit for bit; the caller's scene is not changed."""
    scene = _tiny(method)
    moved = [m.with_transform(np.asarray(m.object_to_world) @ _translation(0.05, 0.0, -0.03))
             for m in scene.synthetic]
    with open_renderer(scene, ctx) as renderer:
        renderer.render_frame()
        before = renderer.images().composite
        renderer.set_synthetic(moved)
        renderer.render_frame()
        after = renderer.images()
    with open_renderer(dataclasses.replace(scene, synthetic=moved), ctx) as fresh:
        fresh.render_frame()
        expected = fresh.images()
    assert np.array_equal(after.composite, expected.composite)
    assert np.array_equal(after.mask, expected.mask)
    assert not np.array_equal(after.composite, before)
    assert scene.synthetic[0] is not moved[0] and np.array_equal(
        scene.synthetic[0].object_to_world, _tiny(method).synthetic[0].object_to_world)


def test_moving_the_lights_renders_as_a_fresh_renderer_does(ctx):
    scene = _tiny("dlpv_sm")
    light = scene.lights[0]
    turned = [dataclasses.replace(light, direction_world=np.array([0.4, -0.8, 0.3]))]
    with open_renderer(scene, ctx) as renderer:
        renderer.set_lights(turned)
        renderer.render_frame()
        got = renderer.images()
    with open_renderer(dataclasses.replace(scene, lights=turned), ctx) as fresh:
        fresh.render_frame()
        want = fresh.images()
    # The photo is a render of the real scene: it follows the light too.
    assert np.array_equal(got.background, want.background)
    assert np.array_equal(got.composite, want.composite)
    assert scene.lights[0] is light


def test_read_names_what_it_offers(ctx):
    with open_renderer(_tiny("dr"), ctx) as renderer:
        renderer.render_frame()
        assert renderer.read("gbuffer.pos_id").shape == (60, 80, 4)
        assert "delta_volume" not in renderer.readable()
        with pytest.raises(KeyError, match="gbuffer.pos_id"):
            renderer.read("delta_volume")
    with open_renderer(_tiny("dlpv"), ctx) as renderer:
        renderer.render_frame()
        assert renderer.read("delta_volume").shape == (8, 8, 8, 3, 4)
        assert np.any(renderer.read("delta_volume"))


def _translation(x, y, z):
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m
