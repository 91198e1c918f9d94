"""Settings declared once (scene/settings.py, and each method's own in its
package) and the methods as a registry (methods/registry.py, open_renderer):
the docs' table, the command line's options, the per-method tables and the
flat keys, settings a method does not read, the factory, and that reading a
scene imports no GL module."""

from __future__ import annotations

import subprocess
import sys

import pytest

from deltafield.errors import InputError
from deltafield.methods import all_methods, get_method, method_names, open_renderer
from deltafield.methods.dir import DIRRenderer
from deltafield.scene.loader import load_scene
from deltafield.scene.settings import (Settings, common_declarations, declarations, markdown_table,
                                       method_declarations, methods_using)
from helpers import EXAMPLES, ROOT, tiny_demo


def test_docs_hold_the_declared_settings_table():
    """docs/scene-format.md's tables are generated: python -m deltafield.scene.settings."""
    assert markdown_table() in (ROOT / "docs" / "scene-format.md").read_text(encoding="utf-8")


def test_every_setting_is_a_command_line_option_and_read_by_some_method(cli):
    run = cli("render", "--help")
    assert run.rc == 0
    usage = run.out
    for d in declarations():
        assert "--" + d.flat.replace("_", "-") + " " in usage
        assert methods_using(d.flat), f"{d.flat} is read by no method"
    assert set(method_names()) == {m.name for m in all_methods()} >= {"dlpv", "dlpv_sm", "dr", "dir", "dvct"}
    common = {d.name for d in common_declarations()}
    for spec in all_methods():
        assert spec.help and spec.renderer.__name__.endswith("Renderer")
        assert not set(spec.setting_names) & common
        assert set(spec.page_settings) <= set(spec.setting_names)


def test_a_command_line_setting_the_method_does_not_read_is_an_error(tmp_path, cli):
    out = tmp_path / "out"
    run = cli("demo", "--out", out, "--method", "dr", "--propagation-steps", "4")
    assert run.rc == 2
    err = run.err_lines
    assert err == ["deltafield: error: --propagation-steps: only the dlpv, dlpv_sm methods read it, not dr"]
    assert not out.exists()


def _tabletop_with(tmp_path, settings_text: str, tables: str = ""):
    text = (EXAMPLES / "tabletop" / "scene.toml").read_text(encoding="utf-8")
    text = text.replace("[settings]\n", "[settings]\n" + settings_text) + tables
    path = tmp_path / "scene.toml"
    path.write_text(text, encoding="utf-8")
    return path, text


def _line(text: str, start: str) -> int:
    return next(i for i, row in enumerate(text.splitlines(), 1) if row.startswith(start))


def test_a_file_setting_its_method_does_not_read_is_an_error_at_its_line(tmp_path):
    path, text = _tabletop_with(tmp_path, 'method = "dir"\npropagation_steps = 32\n')
    with pytest.raises(InputError) as err:
        load_scene(path)
    assert str(err.value) == (f"{path}:{_line(text, 'propagation_steps')}: settings.propagation_steps: the dir "
                              "method does not read it (a setting of dlpv, dlpv_sm)")
    # The file gives no method: the default's, which reads all it sets.
    assert load_scene(EXAMPLES / "tabletop" / "scene.toml").settings.method == "dvct"


def test_a_method_table_and_the_flat_keys_give_the_same_settings(tmp_path):
    flat, _ = _tabletop_with(tmp_path, "dvct_cones = 16\nvpl_offset_cells = 1.0\n")
    by_flat = load_scene(flat).settings
    table, _ = _tabletop_with(tmp_path, "", "\n[settings.dvct]\ncones = 16\nvpl_offset_cells = 1.0\n")
    by_table = load_scene(table).settings
    assert by_flat == by_table and by_table.method_settings.cones == 16
    assert by_table.flat()["dvct_cones"] == 16 and by_table.method_settings.vpl_offset_cells == 1.0


@pytest.mark.parametrize("settings_text, tables, key, start, message", [
    # another method's table
    ("", "\n[settings.dir]\nvpls = 8\n", "settings.dir", "[settings.dir]",
     'the dvct method (the default; set method = "dir" to use it) does not read it (the dir method\'s own settings)'),
    # the same field twice
    ("dvct_cones = 16\n", "\n[settings.dvct]\ncones = 9\n", "settings.dvct.cones", "cones",
     "given twice: as settings.dvct_cones and here"),
    # a key the table does not hold
    ("", "\n[settings.dvct]\ncone = 9\n", "settings.dvct.cone", "cone", None),
    # a value out of its range, in a table
    ("", "\n[settings.dir]\nvpls = 0\n", "settings.dir.vpls", "vpls", None),
])
def test_a_method_tables_mistakes_name_their_line(tmp_path, settings_text, tables, key, start, message):
    path, text = _tabletop_with(tmp_path, settings_text, tables)
    with pytest.raises(InputError) as err:
        load_scene(path)
    # the last line starting so: the one in the appended table
    line = max(i for i, row in enumerate(text.splitlines(), 1) if row.startswith(start))
    shown = str(err.value)
    assert shown.startswith(f"{path}:{line}: ") and key in shown, shown
    if message:
        assert shown.endswith(message), shown


def test_a_rule_between_a_methods_settings_holds_for_flat_keys_and_tables(tmp_path):
    for text, tables in (('method = "dlpv"\nblocked_bounce = true\nobject_occlusion = false\n', ""),
                         ('method = "dlpv"\n', "\n[settings.dlpv]\nblocked_bounce = true\nobject_occlusion = false\n")):
        path, _ = _tabletop_with(tmp_path, text, tables)
        with pytest.raises(InputError, match="blocked_bounce = true needs object_occlusion = true"):
            load_scene(path)
    with pytest.raises(ValueError, match="needs object_occlusion"):
        Settings.of(method="dlpv", blocked_bounce=True, object_occlusion=False)


def test_switching_method_keeps_what_both_read_and_refuses_what_the_new_one_does_not():
    s = Settings.of(method="dlpv", vpl_offset_cells=1.5, propagation_steps=8)
    dvct = s.replace(method="dvct")
    assert dvct.method_settings.vpl_offset_cells == 1.5 and "propagation_steps" not in dvct.flat()
    assert dvct.replace(method="dlpv").method_settings.propagation_steps == 32  # dvct did not hold it
    with pytest.raises(ValueError, match="dr method does not read dir_vpls"):
        Settings.of(method="dr", dir_vpls=8)
    assert [d.flat for d in method_declarations("dir")] == ["dir_vpls", "dir_visibility"]


def test_reading_a_scene_file_imports_no_gl_or_renderer_module():
    """The settings of every method come from their specs; the renderers (and
    moderngl) are imported only when a renderer is opened."""
    code = ("import sys; from deltafield.scene.loader import load_scene; "
            f"s = load_scene({str(EXAMPLES / 'tabletop' / 'scene.toml')!r}); "
            "from deltafield.scene.settings_schema import settings_model; settings_model(); "
            "bad = sorted(m for m in sys.modules if m == 'moderngl' or m.startswith(('glcontext', 'deltafield.gpu')) "
            "or m.endswith('.renderer') or m in ('deltafield.methods.base', 'deltafield.methods.injection')); "
            "print(s.settings.method, bad)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "dvct []", run.stdout


def test_unknown_method_names_the_registered_ones():
    with pytest.raises(InputError, match="one of " + ", ".join(method_names())):
        get_method("ir")


def test_open_renderer_picks_the_registered_renderer(ctx):
    for spec in all_methods():
        with open_renderer(tiny_demo(method=spec.name), ctx) as renderer:
            assert type(renderer) is spec.renderer and renderer.method == spec.name
    with open_renderer(tiny_demo(method="dir", dir_vpls=8), ctx) as renderer:
        assert isinstance(renderer, DIRRenderer) and renderer.vpls == 8
