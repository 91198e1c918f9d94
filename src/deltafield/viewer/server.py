"""The viewer's server: viser started and stopped in front of a
:class:`~.core.ViewerCore`, the page's controls (``controls.py``) and the photo's
camera wired to it, every request first checked (``guard.py``).

Threads: viser's (the websocket's event loop and its callback pool) only change
the document, through the core, under its lock; one render thread owns the GL
context and does every render, as the jobs it is woken for: a change (the
preview while the user drags when the full update is slow, the full frame when
they have let go for ``SETTLE_S``), a panel switch, a screenshot. A render the
schema refuses is a "Rejected: ..." line in the page; the server goes on with
the last accepted scene.
"""

from __future__ import annotations

import contextlib
import io
import logging
import sys
import threading
import time
import traceback

import numpy as np

from ..errors import InputError
from .controls import Callbacks, Controls, code, rejected
from .core import ViewerCore
from .framing import camera_pose, framing, padded
from .guard import RequestGuard, check_port, url_host

# After the last change, the user has let go once this long has passed (a slider
# sends no release; the gizmo does, and its release counts at once).
SETTLE_S = 0.3
JPEG_QUALITY = 90
# A gizmo held, but silent this long, counts as let go (a drag whose end never came).
HOLD_TIMEOUT_S = 2.0


def _quiet():
    """viser prints (through rich) a banner and a goodbye, which the command's own
    lines replace: silenced while it starts and stops, and sent to stderr, not
    stdout, should the goodbye come late."""
    import rich

    rich.reconfigure(stderr=True)
    return contextlib.redirect_stderr(io.StringIO())


class ViewerServer:
    """``start()`` renders the first frame, then serves the page; ``stop()``."""

    def __init__(self, core: ViewerCore, host: str = "127.0.0.1", port: int = 8080):
        self.core, self.host, self.port = core, host, port
        self.viser = None
        self._cond = threading.Condition()
        self._jobs: list = []
        self._stopping = False
        self._held: dict[tuple[int, int], float] = {}  # (client, gizmo) being dragged -> its last message
        self._guard = RequestGuard(host)
        self.controls: Controls | None = None  # the page's widgets, once serving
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

        with _quiet(), self._guard.serving():
            self.viser = viser.ViserServer(host=self.host, port=self.port, label="deltafield", verbose=False)
        if self.port and self.viser.get_port() != self.port:  # taken between the check and the bind
            self.stop()
            raise InputError(f"--port {self.port}: {self.host}:{self.port} is in use; pick another with --port")
        loop = getattr(getattr(self.viser, "_websock_server", None), "_background_event_loop", None)
        if loop is not None:
            loop.call_soon_threadsafe(loop.set_exception_handler, self._page_error)
        logging.getLogger("websockets.server").addFilter(self._log_filter)
        if not self._guard.checked and not self._guard.probe(self.viser.get_port()):
            self.stop()
            raise InputError("this viser serves requests the viewer cannot check (their Origin and Host); "
                             "install the viser pyproject.toml names")
        self.port = self.viser.get_port()
        self.viser.scene.set_up_direction("+y")
        self.viser.scene.world_axes.visible = False
        self.controls = Controls(self.viser, self.core, Callbacks(
            run_on_render_thread=self.run_on_render_thread, show=lambda: self._publish(self.core.shown),
            drag_message=self._drag_message, let_go=self._let_go))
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

    @property
    def url(self) -> str:
        return f"http://{url_host(self.host)}:{self.port}/"

    @property
    def name(self):
        """The page's name box (what saving and screenshots are named)."""
        return self.controls.name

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
                self._say(rejected(exc))
                timeout = None
            except Exception as exc:  # a bug: say so, keep serving the last good frame
                traceback.print_exc(file=sys.stderr)
                self._say(f"Render failed: {code(f'{type(exc).__name__}: {exc}')}")
                timeout = None
        self.core.release()

    def _say(self, markdown: str) -> None:
        """The page's message line (once it has one)."""
        if self._serving:
            self.controls.say(markdown)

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

    def _drag_message(self, key: tuple[int, int], start: bool) -> None:
        """A gizmo spoke: a drag it started, or one that goes on, is held until now."""
        if start or key in self._held:
            self._held[key] = time.monotonic()

    def _let_go(self, key: tuple[int, int]) -> None:
        self._held.pop(key, None)
        self._let_go_s = time.monotonic()
        self._wake()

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
        self.controls.show_status(frame)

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
