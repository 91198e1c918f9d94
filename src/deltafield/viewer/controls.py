"""The page's controls: viser GUI widgets (view, O's gizmo and scale, the lights,
the settings, the files) wired to a :class:`~.core.ViewerCore`.

They run on viser's threads and change the document only through the core,
which checks every value by the scene schema (``document.py``); a value refused
is a "Rejected: ..." line in the page and a notification (O's gizmo is put back).
The page names no file: saving and screenshots take a name and write under the
output folder. What needs the render thread or the server's drag state goes
through the :class:`Callbacks` the server hands in; this module does not know
the server. :func:`per_method_settings` is the one place that lists the settings
offered besides ``method`` and which of them the method reads.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import InputError
from ..methods import method_names
from ..methods.registry import all_methods
from ..scene.settings import choices, declarations
from .core import PANELS, ViewerCore
from .document import Placement, towards_light

# The common settings the page offers; each method's spec names its own (MethodSpec.page_settings).
COMMON_SETTINGS_SHOWN = ("lpv_resolution", "rsm_resolution")


@dataclass(frozen=True)
class Callbacks:
    """What the controls ask of the server. A gizmo's drag is keyed (client id, object index)."""

    run_on_render_thread: Callable[[Callable[[], None]], None]  # a job for the thread that owns GL
    show: Callable[[], None]  # (on the render thread) send the core's shown frame to the page again
    drag_message: Callable[[tuple[int, int], bool], None]  # a gizmo spoke mid-drag (True: its start)
    let_go: Callable[[tuple[int, int]], None]  # a gizmo's drag ended (after its change)


def per_method_settings(settings) -> dict[str, tuple[tuple | None, bool]]:
    """The settings the page offers besides ``method``: name -> (its choices, None
    for a number box; whether ``settings.method`` reads it, i.e. it is shown)."""
    kinds = {d.flat: d.kind for d in declarations()}
    shown = {name: (choices(kinds[name]), True) for name in COMMON_SETTINGS_SHOWN}
    for spec in all_methods():  # each method's own, shown while it is the method
        for name in spec.page_settings:
            shown[name] = (choices(kinds[name]), shown.get(name, (None, False))[1] or spec.name == settings.method)
    return shown


def yaw_deg(wxyz) -> float:
    """The turn about +y of a rotation (degrees; positive turns +z towards +x)."""
    w, x, y, z = (float(c) for c in wxyz)
    # Row 0 and row 2 of the rotation matrix, third column: (sin yaw, cos yaw) for a turn about y.
    return math.degrees(math.atan2(2.0 * (x * z + w * y), 1.0 - 2.0 * (x * x + y * y)))


def code(message: str) -> str:
    """``message`` as inline code in the page's markdown."""
    return "`" + message.replace("`", "'") + "`"


def rejected(exc: InputError) -> str:
    return f"Rejected: {code(str(exc))}"


class Controls:
    """Builds the page's widgets on ``viser`` (a started ``ViserServer``)."""

    def __init__(self, viser, core: ViewerCore, callbacks: Callbacks):
        self.viser, self.core, self.callbacks = viser, core, callbacks
        gui, doc = viser.gui, core.document
        with gui.add_folder("View"):
            self.panel = gui.add_dropdown("panel", tuple(PANELS), initial_value="full")
            self.status = gui.add_markdown("")
            self.message = gui.add_markdown("")
        self.panel.on_update(self._guarded(self._panel_changed))
        self._add_object_controls()
        with gui.add_folder("Lights"):
            for i, spec in enumerate(doc.light_specs):
                self._add_light_controls(i, spec, f"{i + 1}: " if len(doc.light_specs) > 1 else "")
        self._add_settings_controls()
        with gui.add_folder("Files"):
            self.name = gui.add_text("name", "scene", hint="a name, not a path: letters, digits, _ and -")
            save = gui.add_button("save scene")
            shot = gui.add_button("screenshot")
            gui.add_markdown(f"into {code(str(core.out_dir))}: NAME.toml, NAME/ (render's files)")
        save.on_click(self._guarded(lambda: self._said(f"saved {code(str(core.save(self.name.value)))}")))
        shot.on_click(self._guarded(self._screenshot))

    def say(self, markdown: str) -> None:
        """The page's message line."""
        self.message.content = markdown

    def show_status(self, frame) -> None:
        """The page's status line for the frame it now shows."""
        stages = " · ".join(f"{name} {ms:.1f}" for name, ms in frame.stages_ms.items())
        w, h = frame.composite.shape[1], frame.composite.shape[0]
        self.status.content = (f"**{'preview' if frame.preview else 'full'}** {w}×{h} · frame #{frame.number}  \n"
                               f"GPU ms: {stages} (total {sum(frame.stages_ms.values()):.1f})  \n"
                               f"update {frame.update_ms:.0f} ms (set-up after a change included)")

    def _guarded(self, change):
        """A control's callback: the change through the core; a refusal said in the page."""
        def callback(event):
            if event.client is None:  # the server set the value itself
                return
            try:
                if change():
                    self.say("")
            except InputError as exc:
                self.say(rejected(exc))
                event.client.add_notification("Rejected", str(exc), color="red", auto_close_seconds=8.0)
        return callback

    def _said(self, markdown: str) -> bool:
        self.say(markdown)
        return False  # keeps the line just said

    def _panel_changed(self) -> bool:
        self.core.set_panel(self.panel.value)
        self.callbacks.run_on_render_thread(self.callbacks.show)
        return True

    def _screenshot(self) -> bool:
        name = self.name.value

        def job():
            try:
                folder = self.core.screenshot(name)
            except InputError as exc:
                self.say(rejected(exc))
                return
            self.callbacks.show()
            self.say(f"wrote {code(str(folder))}")
        self.callbacks.run_on_render_thread(job)
        return False

    def _add_object_controls(self) -> None:
        gui, doc = self.viser.gui, self.core.document
        if not doc.synthetic:
            return
        with gui.add_folder("Object"):
            gui.add_markdown("Drag the gizmo: arrows and square move O over the ground, the ring turns it.")
            for i, mesh in enumerate(doc.synthetic):
                lo, hi = mesh.bounds_world()
                pivot = doc.pivots[i]
                gizmo = self.viser.scene.add_transform_controls(
                    f"/object_{i}", scale=max(1.5 * float(np.max(hi - lo)), 0.05), active_axes=(True, False, True),
                    depth_test=False, position=tuple(float(c) for c in pivot))
                scale = gui.add_slider(f"{mesh.name} scale", 0.1, 5.0, 0.01, 1.0)
                self._wire_object(i, gizmo, scale)

    def _wire_object(self, index: int, gizmo, scale) -> None:
        doc = self.core.document

        def placement() -> Placement:
            try:
                x, _, z = (float(c) for c in gizmo.position)
                return Placement(x, z, yaw_deg(gizmo.wxyz), float(scale.value))
            except (TypeError, ValueError):
                raise InputError(f"synthetic[{index}]: the gizmo's position must be 3 numbers and its rotation "
                                 f"4, got {gizmo.position!r}, {gizmo.wxyz!r}") from None

        def put_back() -> None:
            """The controls as the last accepted placement: a refused value stays in neither."""
            with self.core.lock:
                accepted = doc.placements[index]
                pivot = doc.pivots[index]
            x, z, yaw, factor = (pivot[0], pivot[2], 0.0, 1.0) if accepted is None else \
                (accepted.x_m, accepted.z_m, accepted.yaw_deg, accepted.scale)
            half = math.radians(yaw) / 2.0
            # viser compares with the value held first, which a malformed message may have left unreadable
            with contextlib.suppress(ValueError, TypeError):
                gizmo.position = (float(x), float(pivot[1]), float(z))
            with contextlib.suppress(ValueError, TypeError):
                gizmo.wxyz = (math.cos(half), 0.0, math.sin(half), 0.0)
            scale.value = float(factor)

        def move() -> bool:
            try:
                return self.core.move_object(index, placement())
            except InputError:
                put_back()
                raise

        async def moved(event) -> None:
            # async: run in order on viser's event loop, so that "end" comes last.
            key = (event.client.client_id if event.client is not None else -1, index)
            if event.phase != "end":
                self.callbacks.drag_message(key, event.phase == "start")
            try:
                if move():
                    self.say("")
            except InputError as exc:
                self.say(rejected(exc))
            finally:
                if event.phase == "end":
                    self.callbacks.let_go(key)
        gizmo.on_update(moved)
        scale.on_update(self._guarded(move))

    def _add_light_controls(self, index: int, spec: dict, prefix: str) -> None:
        gui, core = self.viser.gui, self.core
        if spec["type"] in ("directional", "spot"):
            azimuth, elevation = towards_light(spec["direction"])
            key, unit = ("irradiance", "W/m²") if spec["type"] == "directional" else ("intensity", "W/sr")
            az = gui.add_slider(f"{prefix}azimuth °", -180.0, 180.0, 1.0, round(azimuth, 3),
                                hint="towards the light, from +z towards +x")
            el = gui.add_slider(f"{prefix}elevation °", -90.0, 90.0, 1.0, round(elevation, 3),
                                hint="towards the light, above the ground plane")
            power = gui.add_number(f"{prefix}{key} {unit}", float(max(spec[key])), step=0.1,
                                   hint="its brightest channel; the colour is kept")
            az.on_update(self._guarded(lambda: core.set_light(index, azimuth_deg=az.value)))
            el.on_update(self._guarded(lambda: core.set_light(index, elevation_deg=el.value)))
            power.on_update(self._guarded(lambda: core.set_light(index, intensity=power.value)))
            if spec["type"] == "directional":
                disc = gui.add_slider(f"{prefix}disc radius °", 0.0, 30.0, 0.5,
                                      float(spec.get("angular_radius_deg", 0.0)),
                                      hint="the light seen as a disc: its shadows' penumbra (0: a point)")
                disc.on_update(self._guarded(lambda: core.set_light(index, angular_radius_deg=disc.value)))
            return
        turn = gui.add_slider(f"{prefix}{spec['type']} rotation °", -180.0, 180.0, 1.0,
                              float(spec.get("rotate_deg", 0.0)), hint="about +y; +z towards +x")
        turn.on_update(self._guarded(lambda: core.set_light(index, rotate_deg=turn.value)))
        if spec["type"] == "environment":
            scale = gui.add_number(f"{prefix}environment scale", float(spec.get("scale", 1.0)), step=0.1)
            scale.on_update(self._guarded(lambda: core.set_light(index, scale=scale.value)))

    def _add_settings_controls(self) -> None:
        gui, core = self.viser.gui, self.core
        settings = core.document.settings
        with gui.add_folder("Settings"):
            method = gui.add_dropdown("method", method_names(), initial_value=settings.method)
            controls = {}
            defaults = {d.flat: d.default for d in declarations()}
            for name, (options, _) in per_method_settings(settings).items():
                value = settings.flat().get(name, defaults[name])  # another method's: its default until shown
                if options:
                    controls[name] = gui.add_dropdown(name, tuple(str(c) for c in options), initial_value=str(value))
                else:
                    controls[name] = gui.add_number(name, value, step=1)

        def show() -> None:
            for name, (_, shown) in per_method_settings(core.document.settings).items():
                controls[name].visible = shown

        def method_changed() -> bool:
            changed = core.set_settings(method=method.value)
            show()
            return changed
        method.on_update(self._guarded(method_changed))
        for name, control in controls.items():
            control.on_update(self._guarded(lambda name=name, control=control: core.set_settings(
                **{name: _as_number(control.value)})))
        show()


def _as_number(value):
    """A dropdown's text as the number it shows (the schema checks the result)."""
    if isinstance(value, str) and value.lstrip("-").isdigit():
        return int(value)
    return value
