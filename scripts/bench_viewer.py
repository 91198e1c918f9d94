"""Frames per second of the viewer while O is dragged (docs/performance.md, "Viewer").

Replays a scripted drag of O over the table (a 20 cm arc, turning it as it goes)
through the viewer's own update path, without a browser: each step is the change
the page's gizmo makes (``ViewerCore.move_object``), the render the server's
render thread makes (``ViewerCore.render``: the renderer brought up to date, the
frame rendered and read back), and the image it sends (the panel, padded to a
1000x700 canvas, JPEG-encoded as viser does). Once with the preview (what the
page shows while the user drags when the full update is slow), once with full
frames; then the full frame the page shows when they let go.

Usage: python scripts/bench_viewer.py [SCENE.toml] [--steps 30] [--method M]
(default: the demo scene at 640x480 and its default method). Needs the viewer extra.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time

import cv2

from deltafield.gpu.context import renderer_string
from deltafield.viewer.core import ViewerCore
from deltafield.viewer.document import Placement, SceneDocument, demo_document
from deltafield.viewer.framing import framing, padded
from deltafield.viewer.server import JPEG_QUALITY

CANVAS = (1000, 700)


def drag(core: ViewerCore, steps: int, preview: bool, start: int) -> tuple[list[float], list[float]]:
    """Wall seconds per step and GPU milliseconds per frame of ``steps`` drag steps."""
    pivot = core.document.pivots[0]
    walls, gpu = [], []
    for k in range(start, start + steps):
        angle = 2.0 * math.pi * k / 60.0
        placement = Placement(pivot[0] + 0.1 * math.sin(angle), pivot[2] + 0.1 * (1.0 - math.cos(angle)),
                              yaw_deg=3.0 * k)
        begin = time.perf_counter()
        core.move_object(0, placement)
        frame = core.render(preview=preview)
        image = core.panel_image(frame)
        f = framing(frame.camera, image.shape[1], image.shape[0], *CANVAS)
        ok, _ = cv2.imencode(".jpg", padded(image, f)[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        assert ok
        walls.append(time.perf_counter() - begin)
        gpu.append(sum(frame.stages_ms.values()))
    return walls, gpu


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene", nargs="?", help="TOML scene (default: the demo at 640x480)")
    parser.add_argument("--steps", type=int, default=30, help="drag steps per run (default 30)")
    parser.add_argument("--method", help="the method (default: the scene's)")
    args = parser.parse_args(argv)
    document = SceneDocument.from_file(args.scene) if args.scene else demo_document(640, 480)
    if args.method:
        document.set_settings(method=args.method)
    with tempfile.TemporaryDirectory() as out:
        core = ViewerCore(document, out, preview="always")
        try:
            first = core.render()
            print(f"viewer drag replay: {document.source}, {first.composite.shape[1]}x{first.composite.shape[0]}, "
                  f"method {document.settings.method}, {args.steps} steps; {renderer_string(core.ctx)}")
            print(f"first frame (renderer set-up, programs compiled): {first.update_ms:.0f} ms")
            drag(core, 3, True, 0)  # warm-up: the preview renderer's set-up
            for label, preview in (("preview", True), ("full", False)):
                walls, gpu = drag(core, args.steps, preview, 3)
                step = statistics.median(walls)
                size = core.shown.composite.shape
                print(f"{label:8s} {size[1]}x{size[0]}: {1.0 / step:5.1f} frames/s (median step {step * 1e3:.0f} ms, "
                      f"of which GPU frame {statistics.median(gpu):.0f} ms; slowest {max(walls) * 1e3:.0f} ms)")
            core.move_object(0, Placement(float(document.pivots[0][0]), float(document.pivots[0][2])))
            core.render(preview=True)
            begin = time.perf_counter()
            released = core.render(preview=False)
            print(f"release: the full frame after the drag in {(time.perf_counter() - begin) * 1e3:.0f} ms "
                  f"(GPU frame {sum(released.stages_ms.values()):.0f} ms)")
            begin = time.perf_counter()
            assert core.render() is None
            print(f"idle: nothing changed, nothing rendered ({(time.perf_counter() - begin) * 1e3:.2f} ms)")
        finally:
            core.release()
    return 0


if __name__ == "__main__":
    sys.exit(main())
