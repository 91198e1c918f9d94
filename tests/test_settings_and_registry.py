"""Settings declared once (scene/settings.py) and the methods as a registry
(methods/registry.py, open_renderer): the docs' table, the command line's
options, settings a method does not read, the factory."""

from __future__ import annotations

import pytest

from deltafield.errors import InputError
from deltafield.methods import all_methods, get_method, method_names, open_renderer
from deltafield.methods.dir import DIRRenderer
from deltafield.methods.registry import methods_using
from deltafield.scene.loader import load_scene
from deltafield.scene.settings import common_settings, declarations, markdown_table
from helpers import EXAMPLES, ROOT, tiny_demo


def test_docs_hold_the_declared_settings_table():
    """docs/scene-format.md's table is generated: python -m deltafield.scene.settings."""
    assert markdown_table() in (ROOT / "docs" / "scene-format.md").read_text(encoding="utf-8")


def test_every_setting_is_a_command_line_option_and_read_by_some_method(cli):
    run = cli("render", "--help")
    assert run.rc == 0
    usage = run.out
    for field, meta, _ in declarations():
        assert "--" + field.name.replace("_", "-") + " " in usage
        assert methods_using(field.name), f"{field.name} is read by no method"
    assert set(method_names()) == {m.name for m in all_methods()} >= {"dlpv", "dlpv_sm", "dr", "dir"}
    for spec in all_methods():
        assert spec.help and spec.renderer.method == spec.name
        assert not set(spec.settings) & common_settings()


def test_a_command_line_setting_the_method_does_not_read_is_an_error(tmp_path, cli):
    out = tmp_path / "out"
    run = cli("demo", "--out", out, "--method", "dr", "--propagation-steps", "4")
    assert run.rc == 2
    err = run.err_lines
    assert err == ["deltafield: error: --propagation-steps: only the dlpv, dlpv_sm methods read it, not dr"]
    assert not out.exists()


def test_a_file_setting_its_method_does_not_read_is_an_error_at_its_line(tmp_path):
    text = (EXAMPLES / "tabletop" / "scene.toml").read_text(encoding="utf-8")
    text = text.replace("[settings]\n", '[settings]\nmethod = "dir"\npropagation_steps = 32\n')
    path = tmp_path / "scene.toml"
    path.write_text(text, encoding="utf-8")
    line = next(i for i, row in enumerate(text.splitlines(), 1) if row.startswith("propagation_steps"))
    with pytest.raises(InputError) as err:
        load_scene(path)
    assert str(err.value) == (f"{path}:{line}: settings.propagation_steps: the dir method does not read it "
                              "(a setting of dlpv, dlpv_sm)")
    # The file gives no method: the default's, which reads all it sets.
    assert load_scene(EXAMPLES / "tabletop" / "scene.toml").settings.method == "dvct"


def test_unknown_method_names_the_registered_ones():
    with pytest.raises(InputError, match="one of " + ", ".join(method_names())):
        get_method("ir")


def test_open_renderer_picks_the_registered_renderer(ctx):
    for spec in all_methods():
        with open_renderer(tiny_demo(method=spec.name), ctx) as renderer:
            assert type(renderer) is spec.renderer and renderer.method == spec.name
    with open_renderer(tiny_demo(method="dir", dir_vpls=8), ctx) as renderer:
        assert isinstance(renderer, DIRRenderer) and renderer.vpls == 8
