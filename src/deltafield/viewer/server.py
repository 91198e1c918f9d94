"""The page: a viser server (GUI controls, O's transform gizmo, the composite as
the background image) in front of a :class:`~.core.ViewerCore`.

Threads: viser's (the websocket's event loop and its callback pool) only change
the document, through the core, under its lock; one render thread owns the GL
context and does every render, as the jobs it is woken for: a change (the
preview while the user drags when the full update is slow, the full frame when
they have let go for ``SETTLE_S``), a panel switch, a screenshot.

Everything the page sends is checked by the scene schema (``document.py``); a
value refused is a line in the page ("Rejected: ...") and a notification, and
the server goes on with the last accepted scene. The page names no file: saving
and screenshots take a name and write under the output folder.
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import socket
import sys
import threading
import time
import traceback

import numpy as np

from ..errors import InputError
from ..methods import method_names
from ..methods.registry import methods_using
from ..scene.settings import choices, declarations
from .core import PANELS, ViewerCore
from .document import Placement, towards_light
from .framing import camera_pose, framing, padded

# After the last change, the user has let go once this long has passed (a slider
# sends no release; the gizmo does, and its release counts at once).
SETTLE_S = 0.3
JPEG_QUALITY = 90
# Settings the page offers, each shown while the method reads it.
SETTINGS_SHOWN = ("lpv_resolution", "propagation_steps", "rsm_resolution", "dvct_cones", "dir_vpls")
# A gizmo held, but silent this long, counts as let go (a drag whose end never came).
HOLD_TIMEOUT_S = 2.0
# Names a page on this machine reaches a loopback-bound viewer by.
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")
# websockets' serve is patched while a viser server starts (one at a time).
_SERVE_PATCH = threading.Lock()


def check_port(host: str, port: int) -> None:
    """Refuse a port another program holds (viser itself would quietly take the next one)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        # As the server binds it: a port that only lingers in TIME_WAIT is free.
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except socket.gaierror as exc:
            raise InputError(f"--host {host}: not an address to listen on ({exc.strerror})") from None
        except OSError as exc:
            raise InputError(f"--port {port}: {host}:{port} is in use or not allowed ({exc.strerror}); "
                             "pick another with --port") from None


def yaw_deg(wxyz) -> float:
    """The turn about +y of a rotation (degrees; positive turns +z towards +x)."""
    w, x, y, z = (float(c) for c in wxyz)
    # Row 0 and row 2 of the rotation matrix, third column: (sin yaw, cos yaw) for a turn about y.
    return math.degrees(math.atan2(2.0 * (x * z + w * y), 1.0 - 2.0 * (x * x + y * y)))


def _quiet():
    """viser prints (through rich) a banner and a goodbye, which the command's own
    lines replace: silenced while it starts and stops, and sent to stderr, not
    stdout, should the goodbye come late."""
    import rich

    rich.reconfigure(stderr=True)
    return contextlib.redirect_stderr(io.StringIO())


def _code(message: str) -> str:
    return "`" + message.replace("`", "'") + "`"


class ViewerServer:
    """``start()`` renders the first frame, then serves the page; ``stop()``."""

    def __init__(self, core: ViewerCore, host: str = "127.0.0.1", port: int = 8080):
        self.core, self.host, self.port = core, host, port
        self.viser = None
        self._cond = threading.Condition()
        self._jobs: list = []
        self._stopping = False
        self._held: dict[tuple[int, int], float] = {}  # (client, gizmo) being dragged -> its last message
        self._requests_checked = False  # _checked_requests saw a request
        self._page_errors, self._page_error_said_s = 0, -1e9  # _page_error's count and last line
        self._let_go_s = 0.0  # time.monotonic() when a gizmo was last let go
        self._woken = False  # a change or a job came since the render thread last looked
        self._ready = threading.Event()
        self._failure: BaseException | None = None
        self._serving = False  # the page's controls exist
        self._image = None  # (uint8 panel image, the camera it was rendered with)
        self._client_fov: dict[int, float] = {}
        self._thread = threading.Thread(target=self._loop, name="deltafield-render", daemon=True)
        core.listeners.append(self._wake)

    # -- life ---------------------------------------------------------------------
    def start(self) -> None:
        if self.port:
            check_port(self.host, self.port)
        self._thread.start()
        self._ready.wait()
        if self._failure is not None:
            raise self._failure
        import viser
        import websockets.asyncio.server as ws_server

        with _quiet(), _SERVE_PATCH:
            original = ws_server.serve
            ws_server.serve = self._checked_requests(original)
            try:
                self.viser = viser.ViserServer(host=self.host, port=self.port, label="deltafield", verbose=False)
            finally:
                ws_server.serve = original
        if self.port and self.viser.get_port() != self.port:  # taken between the check and the bind
            self.stop()
            raise InputError(f"--port {self.port}: {self.host}:{self.port} is in use; pick another with --port")
        loop = getattr(getattr(self.viser, "_websock_server", None), "_background_event_loop", None)
        if loop is not None:
            loop.call_soon_threadsafe(loop.set_exception_handler, self._page_error)
        logging.getLogger("websockets.server").addFilter(self._log_filter)
        if not self._requests_checked and not self._probe_checks():
            self.stop()
            raise InputError("this viser serves requests the viewer cannot check (their Origin and Host); "
                             "install the viser pyproject.toml names")
        self.port = self.viser.get_port()
        self.viser.scene.set_up_direction("+y")
        self.viser.scene.world_axes.visible = False
        self._build_gui()
        self.viser.on_client_connect(self._connected)
        self.viser.on_client_disconnect(self._disconnected)
        self._serving = True
        self.run_on_render_thread(lambda: self._publish(self.core.shown))

    def _log_filter(self, record) -> bool:
        """websockets' log of a connection whose frames viser could not read (garbage,
        not msgpack): _page_error's line instead of the traceback."""
        if record.exc_info and record.exc_info[1] is not None:
            self._page_error(None, {"exception": record.exc_info[1]})
            return False
        return True

    def _page_error(self, loop, context) -> None:
        """viser's handling of a message it cannot read (a page sending a word for a
        number, a frame that is no message) failed: one line, at most one a second,
        not a traceback for each."""
        now = time.monotonic()
        self._page_errors += 1
        if now - self._page_error_said_s < 1.0:
            return
        exc = context.get("exception")
        what = f"{type(exc).__name__}: {exc}" if exc is not None else context.get("message", "?")
        more = f" (and {self._page_errors - 1} more since the last line)" if self._page_errors > 1 else ""
        print(f"deltafield view: ignored a message viser could not handle: {' '.join(what.split())[:200]}{more}",
              file=sys.stderr)
        self._page_error_said_s, self._page_errors = now, 0

    def _probe_checks(self) -> bool:
        """One request of our own, to see that _checked_requests is in viser's path."""
        import urllib.request

        bound = self.host.strip("[]")
        name = ("::1" if ":" in bound else "127.0.0.1") if _is_wildcard(bound) else bound
        with contextlib.suppress(OSError):
            urllib.request.urlopen(f"http://{_url_host(name)}:{self.viser.get_port()}/", timeout=10).read(1)
        return self._requests_checked

    @property
    def url(self) -> str:
        return f"http://{_url_host(self.host)}:{self.port}/"

    def stop(self) -> None:
        logging.getLogger("websockets.server").removeFilter(self._log_filter)
        if self.viser is not None:
            with _quiet():
                self.viser.stop()
                # its goodbye comes from its own thread: waited for here, so that it is silenced too
                thread = getattr(getattr(self.viser, "_websock_server", None), "_server_thread", None)
                if thread is not None and thread is not threading.current_thread():
                    thread.join(timeout=10)
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout=30)

    def _wake(self) -> None:
        with self._cond:
            self._woken = True
            self._cond.notify_all()

    def run_on_render_thread(self, job) -> None:
        with self._cond:
            self._jobs.append(job)
            self._woken = True
            self._cond.notify_all()

    # -- the render thread ------------------------------------------------------------
    def _loop(self) -> None:
        try:
            self.core.render(preview=False)
        except BaseException as exc:  # reported by start(), on the caller's thread
            self._failure = exc
            self._ready.set()
            self.core.release()
            return
        self._ready.set()
        timeout = None
        while True:
            with self._cond:
                if not self._stopping and not self._woken:  # (a change made while rendering is not lost)
                    self._cond.wait(timeout)
                if self._stopping:
                    break
                jobs, self._jobs, self._woken = self._jobs, [], False
            try:
                for job in jobs:
                    job()
                timeout = self._render_due()
            except InputError as exc:
                self._say(f"Rejected: {_code(str(exc))}")
                timeout = None
            except Exception as exc:  # a bug: say so, keep serving the last good frame
                traceback.print_exc(file=sys.stderr)
                self._say(f"Render failed: {_code(f'{type(exc).__name__}: {exc}')}")
                timeout = None
        self.core.release()

    def _render_due(self) -> float | None:
        """Render what is due; the seconds until the loop should look again (None: when woken)."""
        since_change = time.monotonic() - self.core.last_change_s
        # A control changed within SETTLE_S (sliders send no release), unless that was a
        # gizmo that has since been let go.
        held = self._holding()
        interacting = held or (since_change < SETTLE_S and self._let_go_s < self.core.last_change_s)
        frame = self.core.render(preview=interacting and self.core.wants_preview())
        if frame is not None:
            self._publish(frame)
        if held:
            return SETTLE_S
        return SETTLE_S - since_change + 0.01 if interacting else None

    def _holding(self) -> bool:
        """A gizmo is being dragged: its start came, its end has not, and it spoke lately."""
        now = time.monotonic()
        for key, last in list(self._held.items()):
            if now - last > HOLD_TIMEOUT_S:
                self._held.pop(key, None)
        return bool(self._held)

    def _publish(self, frame) -> None:
        if frame is None or not self._serving:
            return
        self._image = (self.core.panel_image(frame), frame.camera)
        for client in list(self.viser.get_clients().values()):
            self._send_image(client)
        stages = " · ".join(f"{name} {ms:.1f}" for name, ms in frame.stages_ms.items())
        w, h = frame.composite.shape[1], frame.composite.shape[0]
        self.status.content = (f"**{'preview' if frame.preview else 'full'}** {w}×{h} · frame #{frame.number}  \n"
                               f"GPU ms: {stages} (total {sum(frame.stages_ms.values()):.1f})  \n"
                               f"update {frame.update_ms:.0f} ms (set-up after a change included)")

    def _send_image(self, client) -> None:
        if self._image is None:
            return
        image, camera = self._image
        cam = client.camera
        f = framing(camera, image.shape[1], image.shape[0], cam.image_width, cam.image_height)
        client.scene.set_background_image(padded(image, f), format="jpeg", jpeg_quality=JPEG_QUALITY)
        if self._client_fov.get(client.client_id) != f.fov_y_rad:
            self._client_fov[client.client_id] = f.fov_y_rad
            cam.fov = f.fov_y_rad

    # -- clients: the camera is the photo's --------------------------------------------
    def _connected(self, client) -> None:
        client.camera.near, client.camera.far = 0.01, 1000.0
        self._lock_camera(client.camera)
        client.camera.on_update(self._camera_message)
        self._send_image(client)

    def _disconnected(self, client) -> None:
        for key in [k for k in self._held if k[0] == client.client_id]:
            self._held.pop(key, None)
        self._client_fov.pop(client.client_id, None)
        self._wake()

    def _foreign(self, headers) -> str | None:
        """Why a request with these headers is not from the viewer's own page, or
        None. The Host it asked for must be a name of this server (a loopback
        name when bound to loopback: a DNS-rebound name is not), and a browser's
        Origin must be that same host and port."""
        hosts, origins = headers.get_all("Host"), headers.get_all("Origin")
        if len(hosts) != 1 or len(origins) > 1:
            return f"{len(hosts)} Host and {len(origins)} Origin headers"
        host = hosts[0]
        bound = self.host.strip("[]")
        if not _is_wildcard(bound) and _host_name(host) not in {bound, *(LOOPBACK_NAMES if _is_loopback(bound) else ())}:
            return f"Host {host!r} is not this viewer's ({self.host})"
        origin = origins[0] if origins else None
        if origin is not None and origin.rstrip("/") not in (f"http://{host}", f"https://{host}"):
            return f"Origin {origin!r} is not the viewer's own page (http://{host})"
        return None

    def _checked_requests(self, serve):
        """websockets' ``serve`` with every request (the page's files and the
        websocket) first checked by :meth:`_foreign`: another site's page in the
        user's browser would otherwise drive the viewer and write files."""
        import http

        def checked_serve(*args, process_request=None, **kwargs):
            def process(connection, request):
                self._requests_checked = True
                try:
                    why = self._foreign(request.headers)
                except Exception as exc:  # refused, whatever the headers held
                    why = f"its headers could not be checked ({type(exc).__name__})"
                if why is not None:
                    print(f"deltafield view: refused a request: {why}", file=sys.stderr)
                    return connection.respond(http.HTTPStatus.FORBIDDEN, "deltafield view: only its own page\n")
                if process_request is None:
                    return None
                try:
                    return process_request(connection, request)
                except OSError:  # a path the file system cannot hold (a name over 255 bytes): no such file
                    return connection.respond(http.HTTPStatus.NOT_FOUND, "not found\n")
            return serve(*args, process_request=process, **kwargs)
        return checked_serve

    def _lock_camera(self, cam) -> None:
        position, look_at, up = camera_pose(self.core.document.loaded.camera)
        cam.position = position
        cam.look_at = look_at
        cam.up_direction = up

    def _camera_message(self, cam) -> None:
        """The browser moved its camera (orbit, zoom) or its canvas changed size:
        put the photo's camera back; re-frame the image for the canvas."""
        position, look_at, _ = camera_pose(self.core.document.loaded.camera)
        try:
            moved = not (np.allclose(cam.position, position, atol=1e-6)
                         and np.allclose(cam.look_at, look_at, atol=1e-6))
        except (TypeError, ValueError):  # not three numbers each
            moved = True
        if moved:
            with contextlib.suppress(ValueError, TypeError):  # viser refuses NaN in the message it sends back
                self._lock_camera(cam)
        if self._image is not None:
            image, camera = self._image
            f = framing(camera, image.shape[1], image.shape[0], cam.image_width, cam.image_height)
            if self._client_fov.get(cam.client.client_id) != f.fov_y_rad:
                self._send_image(cam.client)

    # -- the controls -----------------------------------------------------------------
    def _say(self, markdown: str) -> None:
        if self._serving:
            self.message.content = markdown

    def _guarded(self, change):
        """A control's callback: the change through the core; a refusal said in the page."""
        def callback(event):
            if event.client is None:  # the server set the value itself
                return
            try:
                if change():
                    self._say("")
            except InputError as exc:
                self._say(f"Rejected: {_code(str(exc))}")
                event.client.add_notification("Rejected", str(exc), color="red", auto_close_seconds=8.0)
        return callback

    def _build_gui(self) -> None:
        gui, core, doc = self.viser.gui, self.core, self.core.document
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
            gui.add_markdown(f"into {_code(str(core.out_dir))}: NAME.toml, NAME/ (render's files)")
        save.on_click(self._guarded(lambda: self._said(f"saved {_code(str(core.save(self.name.value)))}")))
        shot.on_click(self._guarded(self._screenshot))

    def _said(self, markdown: str) -> bool:
        self._say(markdown)
        return False  # keeps the line just said

    def _panel_changed(self) -> bool:
        self.core.set_panel(self.panel.value)
        self.run_on_render_thread(lambda: self._publish(self.core.shown))
        return True

    def _screenshot(self) -> bool:
        name = self.name.value

        def job():
            try:
                folder = self.core.screenshot(name)
            except InputError as exc:
                self._say(f"Rejected: {_code(str(exc))}")
                return
            self._publish(self.core.shown)
            self._say(f"wrote {_code(str(folder))}")
        self.run_on_render_thread(job)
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
                if event.phase == "start" or key in self._held:
                    self._held[key] = time.monotonic()
            try:
                if move():
                    self._say("")
            except InputError as exc:
                self._say(f"Rejected: {_code(str(exc))}")
            finally:
                if event.phase == "end":
                    self._held.pop(key, None)
                    self._let_go_s = time.monotonic()
                    self._wake()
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
        kinds = {f.name: kind for f, _, kind in declarations()}
        with gui.add_folder("Settings"):
            method = gui.add_dropdown("method", method_names(), initial_value=settings.method)
            controls = {}
            for name in SETTINGS_SHOWN:
                value = getattr(settings, name)
                options = choices(kinds[name])
                if options:
                    controls[name] = gui.add_dropdown(name, tuple(str(c) for c in options), initial_value=str(value))
                else:
                    controls[name] = gui.add_number(name, value, step=1)

        def show() -> None:
            for name, control in controls.items():
                control.visible = core.document.settings.method in methods_using(name)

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


def _host_name(host: str) -> str:
    """The name in a Host header (``[::1]:8080`` -> ``::1``, ``a:80`` -> ``a``)."""
    if host.startswith("["):
        return host[1:].split("]", 1)[0]
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


def _is_wildcard(name: str) -> bool:
    """An address that listens on every interface (the viewer then takes any Host)."""
    return name in ("0.0.0.0", "::", "")


def _url_host(name: str) -> str:
    """A host as a URL writes it (an IPv6 address in brackets)."""
    name = name.strip("[]")
    return f"[{name}]" if ":" in name else name


def _is_loopback(name: str) -> bool:
    import ipaddress

    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False
