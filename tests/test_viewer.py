"""The live viewer (``deltafield view``, ``deltafield.viewer``).

Without a browser: the renderers follow the changes (nothing changed, nothing
rendered), every out-of-range change is refused with a message naming the field
and leaves the scene as it was, a saved scene renders the same bytes as the
viewer's frame, names cannot leave the output folder, the command's bad input
(port in use, a newer scene format) is one line and exit 2, and the command
prints its address and serves the page.

In a real headless browser (Debian's chromium, through Playwright; skipped
where it is missing): the page loads and shows the frame, moving a control
re-renders where the shadow moves, the saved scene and the screenshot are the
viewer's frame byte for byte, a value out of range typed in the page is refused
in the page while the server goes on, and the browser's camera stays the photo's.
A 160x120 scene with small settings keeps it to seconds.
"""

from __future__ import annotations

import re
import shutil
import socket
import subprocess
import sys
import time
import typing
import urllib.request
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("viser", reason="the viewer extra is not installed (pip install -e '.[viewer]')")
pytest.importorskip("tomlkit", reason="the viewer extra is not installed (pip install -e '.[viewer]')")

from deltafield import api  # noqa: E402
from deltafield.errors import InputError  # noqa: E402
from deltafield.imageio import srgb_to_linear  # noqa: E402
from deltafield.scene import schema  # noqa: E402
from deltafield.scene.demo import look_at_world_to_camera  # noqa: E402
from deltafield.scene.loader import load_scene  # noqa: E402
from deltafield.viewer.core import ViewerCore  # noqa: E402
from deltafield.viewer.document import PATH_FIELDS, Placement, SceneDocument  # noqa: E402
from helpers import OUTPUT_FILES, write_toml  # noqa: E402

W, H = 160, 120
CHROMIUM = Path("/usr/bin/chromium")


def write_scene(folder: Path, **changes) -> Path:
    """``folder/scene/scene.toml``: a table, a red card, O a sphere read from an OBJ
    beside the scene (so that saving has a path to rewrite), one directional light;
    the "photo" is a render of the real scene. The default method."""
    import trimesh

    scene_dir = folder / "scene"
    scene_dir.mkdir(parents=True, exist_ok=True)
    trimesh.creation.icosphere(subdivisions=2, radius=0.1).export(scene_dir / "ball.obj")
    doc = {
        "camera": {"width": W, "height": H, "intrinsics": {"fx": 144.0, "fy": 144.0, "cx": 79.5, "cy": 59.5},
                   "world_to_camera": look_at_world_to_camera((-0.02, 0.4, 0.9), (-0.1, 0.08, 0.0)).tolist()},
        "background": {"render_real_scene": True},
        "real": [{"name": "table", "shape": "quad", "size": [1.6, 1.2], "albedo": [0.75, 0.75, 0.75]},
                 {"name": "card", "shape": "quad", "size": [0.5, 0.9], "albedo": [0.85, 0.06, 0.05],
                  "object_to_world": [[0.0, 1.0, 0.0, -0.22], [-1.0, 0.0, 0.0, 0.25], [0.0, 0.0, 1.0, 0.0],
                                      [0.0, 0.0, 0.0, 1.0]]}],
        "synthetic": [{"name": "ball", "mesh": "ball.obj", "albedo": [0.95, 0.75, 0.05],
                       "object_to_world": [[1.0, 0.0, 0.0, -0.07], [0.0, 1.0, 0.0, 0.1], [0.0, 0.0, 1.0, 0.02],
                                           [0.0, 0.0, 0.0, 1.0]]}],
        "lights": [{"type": "directional", "direction": [-0.663414, -0.5, -0.556670],
                    "irradiance": [3.0, 3.0, 3.0]}],
        "settings": {"method": "dlpv", "lpv_resolution": 16, "propagation_steps": 8, "rsm_resolution": 128},
    }
    doc.update(changes)
    return write_toml(scene_dir, doc)


@pytest.fixture
def core(tmp_path, ctx):
    viewer = ViewerCore(SceneDocument.from_file(write_scene(tmp_path)), tmp_path / "out", ctx)
    yield viewer
    viewer.release()


# -- without a browser --------------------------------------------------------------------

def test_only_what_changed_is_rendered(core):
    first = core.render()
    assert first is not None and first.composite.shape == (H, W, 3)
    assert core.render() is None, "nothing changed: nothing is rendered"
    assert not core.set_settings(lpv_resolution=16), "the same value is no change"
    assert core.render() is None
    assert core.set_light(0, azimuth_deg=-30.0)
    lit = core.render()
    assert lit is not None and lit.number == first.number + 1
    moved = np.abs(lit.composite - first.composite).max(axis=-1) > 0.02
    assert moved.sum() > 50, "the shadow moved with the light"
    pivot = core.document.pivots[0]
    assert core.move_object(0, Placement(pivot[0] + 0.1, pivot[2], 30.0, 1.2))
    assert core.render() is not None and core.render() is None


def test_preview_is_smaller_and_follows_the_same_changes(tmp_path, ctx):
    viewer = ViewerCore(SceneDocument.from_file(write_scene(tmp_path)), tmp_path / "out", ctx, preview="always")
    try:
        full = viewer.render()
        assert viewer.wants_preview()
        viewer.set_light(0, azimuth_deg=-30.0)
        preview = viewer.render(preview=True)
        assert preview.preview and preview.composite.shape == (H // 2, W // 2, 3)
        assert viewer.render(preview=True) is None
        after = viewer.render()  # the full frame catches up on release
        assert not after.preview and np.abs(after.composite - full.composite).max() > 0.02
    finally:
        viewer.release()


def test_saved_scene_renders_the_viewers_frame_byte_for_byte(core, cli, tmp_path):
    core.render()
    pivot = core.document.pivots[0]
    core.move_object(0, Placement(pivot[0] + 0.12, pivot[2] - 0.05, 40.0, 0.8))
    core.set_light(0, azimuth_deg=20.0, elevation_deg=40.0, intensity=4.5, angular_radius_deg=6.0)
    core.set_settings(rsm_resolution=96)
    core.render()
    saved = core.save("moved")
    assert saved == core.out_dir / "moved.toml"
    assert "format_version = 1" in saved.read_text()
    shot = core.screenshot("moved")
    assert {p.name for p in shot.iterdir()} == OUTPUT_FILES, "the screenshot writes what render writes"
    rendered = tmp_path / "rendered"
    run = cli("render", saved, "--out", rendered)  # loads from the output folder: the OBJ path was rewritten
    assert run.rc == 0, run.err
    assert (rendered / "composite.png").read_bytes() == core.frame_png() == (shot / "composite.png").read_bytes()


@pytest.mark.parametrize("settings", [{"method": "dr"}, {"method": "dvct", "dvct_cones": 9}])
def test_saved_scene_of_another_method_renders_the_same(core, settings):
    core.set_settings(**settings)
    core.set_light(0, azimuth_deg=10.0)
    frame = core.render()
    assert frame is not None and core.document.settings.method == settings["method"]
    saved = core.save("other")
    assert api.render_files(load_scene(saved), core.ctx)["composite.png"] == core.frame_png()


def test_registration_to_the_photo_is_done_once_and_saved_as_its_result(tmp_path, ctx):
    """A scene whose lights are registered to its photo: the viewer registers once
    (the fit follows the light volume, i.e. O) and keeps the result as explicit
    lights, so moving O does not refit them and the saved scene renders the same."""
    from deltafield.imageio import encode_png

    folder = tmp_path / "scene"
    folder.mkdir()
    (folder / "photo.png").write_bytes(encode_png(np.full((H, W, 3), 150, np.uint8)))
    scene = write_scene(tmp_path, background={"image": "photo.png"},
                        settings={"method": "dlpv", "lpv_resolution": 16, "propagation_steps": 8, "rsm_resolution": 128,
                                  "light_registration": "scale"})
    viewer = ViewerCore(SceneDocument.from_file(scene), tmp_path / "out", ctx)
    try:
        viewer.render()
        registered = viewer.document.light_specs[0]["irradiance"]
        assert registered != [3.0, 3.0, 3.0] and viewer.document.settings.light_registration == "off"
        pivot = viewer.document.pivots[0]
        viewer.move_object(0, Placement(pivot[0] + 0.1, pivot[2]))
        viewer.render()
        assert viewer.document.light_specs[0]["irradiance"] == registered, "not refitted after the move"
        saved = viewer.save("registered")
        assert 'light_registration = "off"' in saved.read_text()
        assert api.render_files(load_scene(saved), ctx)["composite.png"] == viewer.frame_png()
    finally:
        viewer.release()


@pytest.mark.parametrize("change, message", [
    (lambda c: c.set_light(0, intensity=-1.0), "lights[0].irradiance[0]: Input should be greater than or equal to 0"),
    (lambda c: c.set_light(0, intensity=2e9), "lights[0].irradiance[0]: Input should be less than or equal to"),
    (lambda c: c.set_light(0, intensity=float("nan")), "lights[0].intensity: must be a finite number"),
    (lambda c: c.set_light(0, azimuth_deg="east"), "lights[0].azimuth_deg: must be a finite number"),
    (lambda c: c.set_light(0, rotate_deg=10.0), "lights[0]: a directional light has no rotate_deg"),
    (lambda c: c.set_light(0, angular_radius_deg=35.0),
     "lights[0].angular_radius_deg: Input should be less than or equal to 30"),
    (lambda c: c.set_light(3, intensity=1.0), "lights[3]: there is no such entry"),
    (lambda c: c.set_settings(lpv_resolution=1000),
     "settings.lpv_resolution: Input should be less than or equal to 256"),
    (lambda c: c.set_settings(lpv_resolution=2.5), "settings.lpv_resolution: Input should be a valid integer"),
    (lambda c: c.set_settings(method="magic"), "settings.method: Input should be"),
    (lambda c: c.set_settings(dvct_cones=16), "settings.dvct_cones: the dlpv method does not read it"),
    (lambda c: c.set_settings(dvct_cones=7), "settings.dvct_cones: Input should be 6, 9, 16, 32 or 64"),
    (lambda c: c.set_settings(no_such_setting=1), "settings.no_such_setting: Extra inputs are not permitted"),
    (lambda c: c.move_object(0, Placement(2e6, 0.0)), "synthetic[0].object_to_world[0][3]: Input should be less"),
    (lambda c: c.move_object(0, Placement(0.0, float("inf"))), "synthetic[0]: the placement must be finite"),
    (lambda c: c.move_object(0, Placement(0.0, 0.0, 0.0, 0.0)), "synthetic[0]: scale must be > 0"),
    (lambda c: c.move_object(1, Placement(0.0, 0.0)), "synthetic[1]: there is no such entry"),
    (lambda c: c.set_panel("x-ray"), "panel 'x-ray': one of full, no illumination, delta only, volume"),
])
def test_out_of_range_changes_are_refused_and_change_nothing(core, change, message):
    core.render()
    before = dict(core.document.versions), core.document.scene()
    with pytest.raises(InputError) as exc:
        change(core)
    assert message in str(exc.value)
    assert core.document.versions == before[0]
    after = core.document.scene()
    assert after.settings == before[1].settings and core.panel == "full"
    assert np.array_equal(after.synthetic[0].object_to_world, before[1].synthetic[0].object_to_world)
    assert core.render() is None, "a refused change renders nothing"


@pytest.mark.parametrize("name", ["../evil", "/tmp/evil", "a/b", "", ".hidden", "x" * 65, "name.toml", "a b"])
def test_names_cannot_leave_the_output_folder(core, tmp_path, name):
    with pytest.raises(InputError, match="a name, not a path"):
        core.save(name)
    with pytest.raises(InputError, match="a name, not a path"):
        core.screenshot(name)
    assert not core.out_dir.exists() and not (tmp_path / "evil").exists() and not (tmp_path / "evil.toml").exists()


def test_a_link_out_of_the_output_folder_is_not_written_through(core, tmp_path):
    elsewhere = tmp_path / "elsewhere.toml"
    elsewhere.write_text("keep")
    core.out_dir.mkdir()
    (core.out_dir / "trap.toml").symlink_to(elsewhere)
    with pytest.raises(InputError, match="is a link out of the output folder"):
        core.save("trap")
    assert elsewhere.read_text() == "keep"


def test_saving_does_not_overwrite_the_scene_it_opened(tmp_path, ctx):
    scene = write_scene(tmp_path)
    viewer = ViewerCore(SceneDocument.from_file(scene), scene.parent, ctx)
    text = scene.read_text()
    with pytest.raises(InputError, match="is the scene the viewer opened"):
        viewer.save("scene")
    assert scene.read_text() == text and viewer.save("other").parent == scene.parent
    viewer.release()


def test_every_file_key_of_the_schema_is_rewritten_when_saving():
    """A saved scene lives in the output folder: each schema key that names a file
    must be in PATH_FIELDS (a new one added to the schema fails here)."""
    found = set()

    def walk(model, path):
        for name, field in model.model_fields.items():
            for kind in _leaf_types(field.annotation):
                if isinstance(kind, type) and issubclass(kind, schema.BaseModel):
                    walk(kind, path + (name,))
                elif kind is str:
                    found.add(path + (name,))
    walk(schema.SceneSpec, ())
    not_files = {("real", "name"), ("synthetic", "name"), ("lights", "model")}
    assert found - not_files == {tuple(p for p in path if p != "*") for path in PATH_FIELDS}


def _leaf_types(annotation):
    args = typing.get_args(annotation)
    if typing.get_origin(annotation) is typing.Literal:
        return []
    if not args:
        return [annotation]
    return [leaf for arg in args for leaf in _leaf_types(arg)]


def test_port_in_use_is_one_line(cli, tmp_path):
    scene = write_scene(tmp_path)
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        port = holder.getsockname()[1]
        run = cli("view", scene, "--port", port)
        assert run.rc == 2 and run.err_lines == [f"deltafield: error: --port {port}: 127.0.0.1:{port} is in use "
                                                 "or not allowed (Address already in use); pick another with --port"]
        run = cli("view", scene, "--port", port, "--host", "0.0.0.0")
        assert run.rc == 2 and len(run.err_lines) == 2
        assert run.err_lines[0].startswith("deltafield view: listening on 0.0.0.0, not this machine only")
        assert "is in use" in run.err_lines[1]
    assert run.out == ""


def test_a_scene_saved_by_a_newer_format_is_one_line(cli, tmp_path):
    scene = write_scene(tmp_path, format_version=2, a_table_from_the_future={"key": 1})
    for command in ("view", "render"):
        run = cli(command, scene, "--port", "0") if command == "view" else cli(command, scene, "--out", tmp_path / "o")
        assert run.rc == 2 and run.err_lines == [
            f"deltafield: error: {scene}: scene: format_version = 2: saved by a newer deltafield (this one reads "
            "format 1); update deltafield to read it"]


def test_view_takes_toml_scenes_only(cli, tmp_path):
    (tmp_path / "scene.json").write_text("{}")
    run = cli("view", tmp_path / "scene.json")
    assert run.rc == 2 and run.err_lines == [f"deltafield: error: {tmp_path / 'scene.json'}: the viewer edits TOML "
                                             "scenes (docs/scene-format.md), not validation JSON"]


def test_the_command_prints_its_address_and_serves_the_page(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "deltafield.cli", "view", str(write_scene(tmp_path)), "--port", "0",
                             "--out", str(tmp_path / "out")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        match = re.fullmatch(r"deltafield view: \S+scene\.toml at (http://127\.0\.0\.1:\d+/) \(Ctrl-C to stop\)\n",
                             line)
        assert match, line + proc.stderr.read() if proc.poll() is not None else line
        with urllib.request.urlopen(match.group(1), timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read().lower()
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0 and out == "" and err == "deltafield view: stopped\n"


# -- in a headless browser ------------------------------------------------------------------

needs_browser = pytest.mark.skipif(not CHROMIUM.exists() or shutil.which("chromium") is None,
                                   reason="Debian's chromium is not installed (apt-get install chromium; "
                                          "scripts/setup.sh installs it where it is root)")


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """A viewer on a free port and a chromium page on it (1000x700; the page's
    panel floats over the canvas's right side)."""
    pytest.importorskip("playwright", reason="playwright is not installed (the test extra)")
    if not CHROMIUM.exists():
        pytest.skip("Debian's chromium is not installed (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    from deltafield.viewer.server import ViewerServer

    folder = tmp_path_factory.mktemp("viewer")
    viewer = ViewerCore(SceneDocument.from_file(write_scene(folder)), folder / "out")
    server = ViewerServer(viewer, "127.0.0.1", 0)
    server.start()
    with sync_playwright() as playwright:
        # Chromium's WebGL on a machine without a GPU: its software rasteriser.
        browser = playwright.chromium.launch(executable_path=str(CHROMIUM), args=["--enable-unsafe-swiftshader"])
        page = browser.new_page(viewport={"width": 1000, "height": 700})
        page.goto(server.url)
        page.get_by_text("frame #1").wait_for(timeout=30_000)
        time.sleep(2.0)  # the page fades in
        yield server, page, folder
        browser.close()
    server.stop()


def field(page, label: str):
    """The text input of the control labelled ``label`` (a number box, a slider's box)."""
    text_box = "input[not(@type) or @type='text']"
    return page.locator(f"xpath=//label[normalize-space()='{label}']/ancestor::div[.//{text_box}][1]//{text_box}").first


def wait_for_frame(server, page, after: int):
    """Until the page says a full frame newer than ``after`` is shown."""
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        shown = server.core.shown
        if shown.number > after and not shown.preview and page.get_by_text(f"frame #{shown.number}").count():
            time.sleep(0.5)  # the image follows the status line; let it land
            return shown
        time.sleep(0.1)
    raise AssertionError(f"no frame after #{after}")


def canvas_photo(server, page) -> tuple[np.ndarray, tuple]:
    """A screenshot of the page as linear float (H, W, 3), and (left, top, width,
    height) of the photo in it (from the server's framing of this client's canvas)."""
    from deltafield.viewer.framing import framing

    import cv2

    png = np.frombuffer(page.screenshot(), np.uint8)
    image = srgb_to_linear(cv2.imdecode(png, cv2.IMREAD_COLOR)[:, :, ::-1].astype(np.float32) / 255.0)
    client = next(iter(server.viser.get_clients().values()))
    cam = client.camera
    f = framing(server.core.document.loaded.camera, W, H, cam.image_width, cam.image_height)
    sx, sy = image.shape[1] / f.width, image.shape[0] / f.height
    return image, (f.left * sx, f.top * sy, W * sx, H * sy)


def photo_pixels(image, box, composite, rows_from: float = 0.3, columns_to: float = 0.55):
    """The screenshot resampled to the composite's grid, and the composite, over
    the part of the photo no panel or notification covers (left of the control
    panel, below the notification)."""
    import cv2

    left, top, width, height = box
    xs = left + (np.arange(W) + 0.5) * width / W
    ys = top + (np.arange(H) + 0.5) * height / H
    grid_x, grid_y = np.meshgrid(xs.astype(np.float32), ys.astype(np.float32))
    seen = cv2.remap(image.astype(np.float32), grid_x, grid_y, cv2.INTER_AREA)
    keep = (slice(int(rows_from * H), H), slice(0, int(columns_to * W)))
    return seen[keep], composite[keep]


@needs_browser
def test_page_loads_and_shows_the_frame(served):
    server, page, _ = served
    frame = server.core.shown
    image, box = canvas_photo(server, page)
    seen, expected = photo_pixels(image, box, np.clip(frame.composite, 0.0, 1.0))
    assert np.abs(seen - expected).mean() < 0.03, "the page shows the server's composite at the photo's place"
    assert page.get_by_text("GPU ms:").count() == 1


@needs_browser
def test_moving_a_control_rerenders_where_the_shadow_moves(served):
    server, page, _ = served
    before = server.core.shown
    image_before, box = canvas_photo(server, page)
    azimuth = field(page, "azimuth °")
    azimuth.fill("-40")
    azimuth.press("Enter")
    after = wait_for_frame(server, page, before.number)
    image_after, box = canvas_photo(server, page)
    changed = np.abs(after.composite - before.composite).max(axis=-1) > 0.05
    seen_before, changed_kept = photo_pixels(image_before, box, changed[..., None].astype(np.float32))
    seen_after, _ = photo_pixels(image_after, box, changed[..., None].astype(np.float32))
    moved = changed_kept[..., 0] > 0.5
    assert moved.sum() > 30, "the shadow moved in the view of the test"
    difference = np.abs(seen_after - seen_before).max(axis=-1)
    assert difference[moved].mean() > 0.05, "the page's image changed where the shadow moved"
    assert difference[~moved].mean() < 0.02, "and stayed elsewhere"


@needs_browser
def test_saved_scene_and_screenshot_from_the_page_are_the_viewers_frame(served, tmp_path):
    server, page, folder = served
    name = field(page, "name")
    name.fill("from_page")
    deadline = time.monotonic() + 10
    while server.name.value != "from_page" and time.monotonic() < deadline:  # the box's text reaches the server
        time.sleep(0.05)
    page.get_by_role("button", name="save scene").click()
    page.get_by_text("saved").wait_for(timeout=10_000)
    page.get_by_role("button", name="screenshot").click()
    page.get_by_text("wrote").wait_for(timeout=30_000)
    out = folder / "out"
    files = api.render_files(load_scene(out / "from_page.toml"))
    assert files["composite.png"] == server.core.frame_png() == (out / "from_page" / "composite.png").read_bytes()


@needs_browser
def test_a_value_out_of_range_typed_in_the_page_is_refused_there(served):
    server, page, _ = served
    before = server.core.shown.number
    versions = dict(server.core.document.versions)
    box = field(page, "irradiance W/m²")
    box.fill("-5")
    box.press("Tab")
    page.get_by_text("lights[0].irradiance[0]: Input should be greater than or equal to 0").first.wait_for(
        timeout=10_000)
    assert server.core.document.versions == versions and server._thread.is_alive()
    box.fill("4")
    box.press("Tab")
    assert wait_for_frame(server, page, before).number > before, "the server goes on"


@needs_browser
def test_the_browsers_camera_stays_the_photos(served):
    server, page, _ = served
    page.mouse.move(200, 400)
    page.mouse.down()
    page.mouse.move(320, 330, steps=8)
    page.mouse.up()
    page.mouse.wheel(0, -400)
    time.sleep(1.5)
    from deltafield.viewer.framing import camera_pose

    position, look_at, _ = camera_pose(server.core.document.loaded.camera)
    cam = next(iter(server.viser.get_clients().values())).camera
    assert np.allclose(cam.position, position, atol=1e-4) and np.allclose(cam.look_at, look_at, atol=1e-4)


@needs_browser
def test_dragging_the_gizmo_moves_o_over_the_ground(served):
    """Drag the gizmo's ground-plane square (found by its colour) to the left: O's
    placement follows, frames are rendered on the way, and the one shown when the
    mouse is let go is a full frame of the new placement."""
    import cv2

    server, page, _ = served
    shot = cv2.imdecode(np.frombuffer(page.screenshot(), np.uint8), cv2.IMREAD_COLOR).astype(int)
    blue, green, red = shot[..., 0], shot[..., 1], shot[..., 2]
    square = ((green > 180) & (red < 170) & (blue < 190) & (green - red > 50)).astype(np.uint8)
    square = cv2.morphologyEx(square, cv2.MORPH_OPEN, np.ones((7, 7), np.uint8))  # not the thin ring
    ys, xs = np.nonzero(square)
    assert len(xs) > 100, "the gizmo's square is in view"
    x0, y0 = float(xs.mean()), float(ys.mean())
    before_frame = server.core.shown.number
    before_x = server.core.document.synthetic[0].bounds_world()[0][0]
    page.mouse.move(x0, y0)
    page.mouse.down()
    page.mouse.move(x0 - 120, y0 + 10, steps=12)
    page.mouse.up()
    after = wait_for_frame(server, page, before_frame)
    placement = server.core.document.placements[0]
    assert placement is not None and server.core.document.synthetic[0].bounds_world()[0][0] < before_x - 0.02
    assert placement.yaw_deg == 0.0 and placement.scale == 1.0, "only moved, in the ground plane"
    pivot_y = server.core.document.pivots[0][1]
    assert abs(server.core.document.synthetic[0].bounds_world()[0][1] - pivot_y) < 1e-9, "it stays on the ground"
    assert not after.preview and server.core.render() is None


@needs_browser
def test_the_panels_switch(served):
    server, page, _ = served
    for panel, image in (("delta only", "delta_only"), ("full", "composite")):
        number = server.core.shown.number
        page.get_by_role("combobox", name="panel").click()
        page.get_by_role("option", name=panel).click()
        deadline = time.monotonic() + 10
        while server.core.panel != panel and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)
        frame = server.core.shown
        assert frame.number == number, "a panel is no new frame"
        shown = np.clip(frame.composite if image == "composite" else getattr(frame.images, image), 0.0, 1.0)
        other = np.clip(frame.images.delta_only if image == "composite" else frame.composite, 0.0, 1.0)
        shot, box = canvas_photo(server, page)
        seen, wanted = photo_pixels(shot, box, shown)
        _, unwanted = photo_pixels(shot, box, other)
        where = np.abs(wanted - unwanted).max(axis=-1) > 0.1  # O's pixels: the panels differ there
        assert where.sum() > 30
        assert np.abs(seen - wanted)[where].mean() < 0.05 < 0.1 < np.abs(seen - unwanted)[where].mean(), panel


def _websocket_outcome(port: int, host: str = "127.0.0.1", origin: str | None = None) -> tuple[str, int | None]:
    """("refused", HTTP status) when the viewer refuses the handshake of a
    websocket with this Host and Origin, ("closed", code) when it closes one,
    else ("open", None)."""
    import asyncio
    import socket

    import viser
    import websockets

    async def attempt():
        sock = socket.create_connection(("127.0.0.1", port))  # the name resolves here, as a rebound one would
        async with websockets.connect(f"ws://{host}:{port}/", sock=sock, origin=origin, max_size=None,
                                      subprotocols=[f"viser-v{viser.__version__}"], open_timeout=20) as ws:
            deadline = time.monotonic() + 3.0
            while time.monotonic() < deadline:
                await asyncio.wait_for(ws.recv(), timeout=deadline - time.monotonic() + 0.1)
        return "open", None

    from concurrent.futures import ThreadPoolExecutor

    try:
        with ThreadPoolExecutor(1) as pool:  # playwright's loop holds this thread
            return pool.submit(asyncio.run, attempt()).result()
    except websockets.InvalidStatus as exc:
        return "refused", exc.response.status_code
    except websockets.ConnectionClosed as exc:
        return "closed", exc.rcvd.code if exc.rcvd is not None else None
    except TimeoutError:
        return "open", None


def test_another_sites_page_cannot_drive_the_viewer(served):
    """Any page in the user's browser may open a websocket to 127.0.0.1: only the
    viewer's own page (its Origin, a loopback Host) gets one; the page's files
    likewise."""
    server, _, _ = served
    port = server.port
    assert _websocket_outcome(port, origin="http://evil.example") == ("refused", 403)
    assert _websocket_outcome(port, origin="null") == ("refused", 403)
    # DNS rebinding: evil.example resolved to 127.0.0.1, the page is then same-origin with its Host
    assert _websocket_outcome(port, host="evil.example", origin=f"http://evil.example:{port}") == ("refused", 403)
    assert _websocket_outcome(port, origin=f"http://127.0.0.1:{port}") == ("open", None)
    assert _websocket_outcome(port, host="localhost", origin=f"http://localhost:{port}") == ("open", None)
    assert _websocket_outcome(port) == ("open", None)  # no browser: no Origin
    import urllib.error
    import urllib.request

    request = urllib.request.Request(f"http://127.0.0.1:{port}/", headers={"Host": f"evil.example:{port}"})
    with pytest.raises(urllib.error.HTTPError) as refused:
        urllib.request.urlopen(request, timeout=10)
    assert refused.value.code == 403
    assert urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10).status == 200
    with pytest.raises(urllib.error.HTTPError) as missing:  # a name longer than any file's
        urllib.request.urlopen(f"http://127.0.0.1:{port}/{'a' * 300}", timeout=10)
    assert missing.value.code == 404


@pytest.mark.parametrize("canvas", [(100_000, 1), (1, 100_000), (0, 700), (2_147_483_647, 1)])
def test_a_canvas_of_any_shape_frames_a_bounded_image(canvas):
    from deltafield.scene.model import Camera
    from deltafield.viewer.framing import MAX_ASPECT, framing

    camera = Camera(width=160, height=120, K=np.array([[150.0, 0, 79.5], [0, 150.0, 59.5], [0, 0, 1]]),
                    distortion=np.zeros(5), world_to_camera=np.eye(4))
    f = framing(camera, 160, 120, *canvas)
    assert f.width * f.height <= MAX_ASPECT * 160 * 160 and f.width >= 160 and f.height >= 120


def test_a_drag_whose_end_never_comes_is_let_go(served):
    server, _, _ = served

    class Client:
        client_id = 12345

    server._held[(Client.client_id, 0)] = time.monotonic()
    assert server._holding()
    server._held[(Client.client_id, 0)] = time.monotonic() - 10.0  # silent since
    assert not server._holding()
    server._held[(Client.client_id, 0)] = time.monotonic()
    server._disconnected(Client())  # its page closed mid-drag
    assert not server._holding()


def test_settings_this_gl_cannot_hold_leave_the_scene_as_it_was(core, monkeypatch):
    """A setting the schema takes but the renderer refuses at set-up (its memory or
    the GL's limits) is not kept: neither the next frame nor a saved scene has it."""
    import deltafield.viewer.core as viewer_core

    assert core.render() is not None
    before = core.document.settings
    real_open = viewer_core.open_renderer

    def refusing(scene, ctx=None):
        if scene.settings.lpv_resolution == 24:
            raise InputError("settings.lpv_resolution: SH storage buffers need more than this GL offers")
        return real_open(scene, ctx)

    monkeypatch.setattr(viewer_core, "open_renderer", refusing)
    assert core.set_settings(lpv_resolution=24)
    with pytest.raises(InputError, match="lpv_resolution"):
        core.render()
    assert core.document.settings == before
    assert core.render() is not None  # the last scene that rendered, again
    assert "lpv_resolution = 24" not in core.document.to_toml(core.out_dir)


def test_messages_viser_cannot_read_give_a_line_a_second_not_tracebacks(served, capsys):
    """A page sending a word for a number, or frames that are no message: viser's
    failure is one line, at most one a second (2000 such messages were 2000 tracebacks)."""
    server, _, _ = served
    capsys.readouterr()
    server._page_error_said_s, server._page_errors = -1e9, 0
    for i in range(50):
        server._page_error(None, {"exception": ValueError(f"could not convert string to float: 'east{i}'")})
    assert capsys.readouterr().err.splitlines() == [
        "deltafield view: ignored a message viser could not handle: ValueError: could not convert string to "
        "float: 'east0'"]
    server._page_error_said_s -= 2.0  # a second later
    server._page_error(None, {"exception": TypeError("no")})
    assert capsys.readouterr().err.splitlines() == [
        "deltafield view: ignored a message viser could not handle: TypeError: no (and 49 more since the last line)"]
