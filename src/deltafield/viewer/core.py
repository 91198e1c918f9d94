"""The viewer's rendering, without the page: renderers kept in step with the
scene document, the frames they make, the panels, the screenshot and the saved
scene. The page (:mod:`.server`) and ``scripts/bench_viewer.py`` drive it the
same way: a change (``move_object``, ``set_light``, ``set_settings``; any thread),
then ``render`` on the thread that owns the GL context.

Two renderers: the full frame, and a preview (half the pixels and the volume's
cells per side, a quarter of the RSM's side, and what the method's spec cuts:
:func:`preview_settings`) shown while the user drags a slow scene
(:meth:`ViewerCore.wants_preview`). A renderer is brought up to date by what
changed since its last frame: new lights -> ``set_lights``, O moved ->
``set_synthetic``, new settings or environment -> a new renderer; nothing
changed -> nothing rendered (``render`` returns None). docs/viewer.md.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..api import check_finite
from ..errors import InputError
from ..gpu.camera import resized
from ..imageio import encode_png, srgb8, write_files_atomically
from ..methods import get_method, open_renderer
from ..methods.base import FrameImages
from ..outputs import frame_files, timings_record, volume_overlay
from ..scene.model import Scene, Settings
from .document import Placement, SceneDocument, checked_name

# The page's panels (Figure 1 of the paper) and the image each shows.
PANELS = {"full": "composite", "no illumination": "no_illumination", "delta only": "delta_only", "volume": "volume"}

# A full update slower than this (5 frames a second) makes dragging use the preview.
PREVIEW_ABOVE_S = 0.2
PREVIEW_SCALE = 0.5


@dataclass
class Frame:
    """One rendered frame: its composite (linear, the renderer's photo grid),
    the GPU milliseconds per stage, and the wall time it took to bring the
    renderer up to date and render (set-up after a change included)."""

    number: int
    preview: bool
    composite: np.ndarray
    stages_ms: dict
    update_ms: float
    camera: object  # the scene.model.Camera it was rendered with
    images: FrameImages | None = None  # the other panels, made when one is shown


def preview_settings(s: Settings) -> Settings:
    """The preview's settings: half the volume's cells per edge and a quarter of
    the RSM's side (the static part injects every texel of the real scene's maps:
    that injection was the largest part of an update after O moved), and what
    the method's spec cuts of its own (``MethodSpec.preview``: fewer cones,
    VPLs, steps in proportion)."""
    common = dataclasses.replace(s, lpv_resolution=max(4, s.lpv_resolution // 2),
                                 rsm_resolution=max(16, s.rsm_resolution // 4))
    return common.replace(**get_method(s.method).preview(s, common))


def scaled_camera(camera, factor: float):
    """The same camera with ``factor`` times the pixels per side (at least 8)."""
    return resized(camera, max(8, round(camera.width * factor)), max(8, round(camera.height * factor)))


class _Slot:
    """A renderer and the document versions it was brought up to."""

    def __init__(self, preview: bool):
        self.preview = preview
        self.renderer = None
        self.versions: dict | None = None
        self.frame: Frame | None = None

    def release(self) -> None:
        if self.renderer is not None:
            self.renderer.release()
        self.renderer = self.versions = self.frame = None


class ViewerCore:
    """The document, its renderers and the output folder. ``preview``: "auto"
    (while dragging, when the full update is slower than 5 frames a second),
    "always" or "never"."""

    def __init__(self, document: SceneDocument, out_dir: str | Path, ctx=None, preview: str = "auto"):
        if preview not in ("auto", "always", "never"):
            raise ValueError(f"preview: auto, always or never, not {preview!r}")
        self.document = document
        self.out_dir = Path(out_dir)
        self.lock = threading.RLock()  # around the document: the page changes it from other threads
        self.preview_mode = preview
        self.panel = "full"
        self.frames_rendered = 0
        self.last_change_s = 0.0  # time.monotonic() of the last accepted change
        self.full_update_s: float | None = None
        self.listeners: list = []  # called (no arguments) after each accepted change
        self._ctx = ctx
        self._owns_ctx = ctx is None
        self._full, self._preview = _Slot(False), _Slot(True)
        self._preview_base: tuple | None = None  # (camera, background) of the preview
        self.shown: Frame | None = None  # the last frame rendered, preview or full
        self._rendered_settings = None  # the document's settings the full renderer last opened with

    # -- changes (any thread) -------------------------------------------------------
    def _changed(self, accepted: bool) -> bool:
        if accepted:
            self.last_change_s = time.monotonic()
            for listener in self.listeners:
                listener()
        return accepted

    def move_object(self, index: int, placement: Placement) -> bool:
        with self.lock:
            return self._changed(self.document.move_object(index, placement))

    def set_light(self, index: int, **values) -> bool:
        with self.lock:
            return self._changed(self.document.set_light(index, **values))

    def set_settings(self, **values) -> bool:
        with self.lock:
            return self._changed(self.document.set_settings(**values))

    def set_panel(self, panel: str) -> None:
        if panel not in PANELS:
            raise InputError(f"panel {panel!r}: one of {', '.join(PANELS)}")
        self.panel = panel

    def wants_preview(self) -> bool:
        if self.preview_mode != "auto":
            return self.preview_mode == "always"
        return self.full_update_s is None or self.full_update_s > PREVIEW_ABOVE_S

    # -- rendering (the GL thread) ------------------------------------------------
    @property
    def ctx(self):
        if self._ctx is None:
            from ..gpu.context import create_context

            self._ctx = create_context()
        return self._ctx

    def render(self, preview: bool = False) -> Frame | None:
        """Bring the full (or preview) renderer up to date and render a frame;
        None where nothing changed since its last frame."""
        slot = self._preview if preview else self._full
        with self.lock:
            if slot.renderer is not None and slot.versions == self.document.versions:
                return None
        start = time.perf_counter()
        self._register_photo()
        self._sync(slot)
        renderer = slot.renderer
        stages = renderer.render_frame()
        composite = renderer.read("composite")
        images = renderer.images() if self.panel != "full" else None
        elapsed = time.perf_counter() - start
        self.frames_rendered += 1
        frame = Frame(self.frames_rendered, preview, composite, stages, elapsed * 1e3, renderer.scene.camera, images)
        if not preview:
            self.full_update_s = elapsed
        slot.frame = self.shown = frame
        return frame

    def _register_photo(self) -> None:
        """Where the scene registers its lights or albedos to the photo, do it
        once and keep the result as the scene's own (SceneDocument.bake_registration)."""
        with self.lock:
            doc = self.document
            if doc.settings.light_registration == "off" and not doc.albedo_from_photo:
                return
            scene = doc.scene()
        with open_renderer(scene, self.ctx) as renderer:
            registered = renderer.scene
        with self.lock:
            doc.bake_registration(registered)

    def _sync(self, slot: _Slot) -> None:
        with self.lock:
            versions = dict(self.document.versions)
            scene = self.document.scene()
        if slot.preview:
            scene = self._preview_scene(scene)
        old = slot.versions
        # set_lights keeps an environment's cut into directional lights (methods/base.py).
        fresh = slot.renderer is None or versions["settings"] != old["settings"] or \
            versions["environment"] != old["environment"]
        if fresh:
            slot.release()
            try:
                slot.renderer = open_renderer(scene, self.ctx)
            except InputError:
                # Settings the schema takes but this GL cannot hold (docs/performance.md,
                # "Limits"): the scene goes back to the last that rendered, so that
                # neither a saved scene nor the next change keeps them.
                with self.lock:
                    if self._rendered_settings is not None and self.document.settings != self._rendered_settings:
                        self.document.settings = self._rendered_settings
                        self.document.versions["settings"] += 1
                raise
            if not slot.preview:
                self._rendered_settings = scene.settings
        else:
            if versions["lights"] != old["lights"]:
                slot.renderer.set_lights(scene.lights)
            if versions["synthetic"] != old["synthetic"]:
                slot.renderer.set_synthetic(scene.synthetic)
        slot.versions = versions

    def _preview_scene(self, scene: Scene) -> Scene:
        if self._preview_base is None:
            import cv2

            camera = scaled_camera(scene.camera, PREVIEW_SCALE)
            background = np.zeros((camera.height, camera.width, 3), np.float32) if scene.render_background else \
                cv2.resize(np.asarray(scene.background_rgb, np.float32), (camera.width, camera.height),
                           interpolation=cv2.INTER_AREA)
            self._preview_base = camera, background
        camera, background = self._preview_base
        return dataclasses.replace(scene, camera=camera, background_rgb=background,
                                   settings=preview_settings(scene.settings))

    def panel_image(self, frame: Frame | None = None) -> np.ndarray:
        """(H, W, 3) uint8 sRGB of the current panel of ``frame`` (default: the
        last shown), its other panels rendered now where not yet (GL thread)."""
        frame = frame or self.shown
        if self.panel == "full":
            return srgb8(frame.composite)
        slot = self._preview if frame.preview else self._full
        if frame.images is None:
            if slot.frame is not frame:
                raise RuntimeError("panel_image: the frame's renderer has moved on")
            frame.images = slot.renderer.images()
        if self.panel == "volume":
            return volume_overlay(slot.renderer.scene, slot.renderer.grid, frame.composite, frame.images.volume_dc)
        return srgb8(getattr(frame.images, PANELS[self.panel]))

    def frame_png(self) -> bytes:
        """The last full frame's composite as ``composite.png`` holds it."""
        return encode_png(srgb8(self._full.frame.composite))

    # -- files ----------------------------------------------------------------------
    def _target(self, name: str, suffix: str = "") -> Path:
        """``out_dir / name`` (a checked name); refused where it resolves elsewhere (a link)."""
        target = self.out_dir / (checked_name(name) + suffix)
        if target.exists() and target.resolve().parent != self.out_dir.resolve():
            raise InputError(f"{target}: is a link out of the output folder; not written")
        return target

    def save(self, name: str) -> Path:
        """The scene as it stands, as ``out_dir/NAME.toml`` (loads back and renders
        the same bytes as the viewer's full frame)."""
        target = self._target(name, ".toml")
        if target.resolve() == self.document.path:
            raise InputError(f"{target}: is the scene the viewer opened; save under another name")
        with self.lock:  # the write too: two clicks on one name replace each other's temporary file
            text = self.document.to_toml(self.out_dir)
            write_files_atomically(self.out_dir, {target.name: text.encode("utf-8")})
        return target

    def screenshot(self, name: str) -> Path:
        """The full frame as ``render`` writes it, into ``out_dir/NAME/`` (GL thread)."""
        target = self._target(name)
        self.render(preview=False)
        renderer = self._full.renderer
        stages = renderer.render_frame()
        images = renderer.images()
        check_finite(images)
        record = timings_record(renderer.gl_renderer, renderer.scene.settings, stages,
                                {"static_ms": {"lpv_mu": round(renderer.static_ms, 4)}})
        write_files_atomically(target, frame_files(renderer.scene, renderer.grid, images, record))
        if self._full.frame is not None:
            self._full.frame.images = images
        return target

    def release(self) -> None:
        for slot in (self._full, self._preview):
            slot.release()
        if self._owns_ctx and self._ctx is not None:
            self._ctx.release()
            self._ctx = None
