"""``deltafield view [SCENE.toml] [--port N] [--host H] [--out DIR]``: the live
viewer (docs/viewer.md): a page that shows the composite in the photo's camera,
with O's gizmo, the lights and the settings, rendered here on the headless GL
context; the browser may be anywhere that reaches the port."""

from __future__ import annotations

import argparse
import sys
import threading

from ..errors import InputError

HELP = "the live viewer in the browser: place O, turn the lights, change settings"

LOOPBACK = ("127.0.0.1", "localhost", "::1")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scene", nargs="?", help="TOML scene file (default: the demo scene at 640x480)")
    parser.add_argument("--port", type=int, default=8080, help="port to serve on (default 8080; 0: any free one)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to listen on (default 127.0.0.1, this machine only)")
    parser.add_argument("--out", default="out/view",
                        help="folder the page's 'save scene' and 'screenshot' write into (default out/view)")


def run(args: argparse.Namespace) -> int:
    try:
        import viser  # noqa: F401  (checked before the scene is loaded and rendered)
    except ImportError:
        raise InputError("the viewer needs viser: pip install 'deltafield[viewer]'") from None
    from ..viewer.core import ViewerCore
    from ..viewer.document import SceneDocument, demo_document
    from ..viewer.server import ViewerServer

    if not 0 <= args.port <= 65535:
        raise InputError(f"--port: {args.port} is not a port (0..65535)")
    if args.host not in LOOPBACK:
        print(f"deltafield view: listening on {args.host}, not this machine only: whoever reaches it can drive "
              "the viewer and write into the output folder", file=sys.stderr)
    document = demo_document() if args.scene is None else SceneDocument.from_file(args.scene)
    server = ViewerServer(ViewerCore(document, args.out), args.host, args.port)
    try:
        server.start()
        print(f"deltafield view: {document.source} at {server.url} (Ctrl-C to stop)", flush=True)
        threading.Event().wait()  # until Ctrl-C or SIGTERM (cli.py raises KeyboardInterrupt for both)
    except KeyboardInterrupt:
        if server.viser is None:
            raise  # interrupted before serving: the CLI's line
    finally:
        server.stop()
    print("deltafield view: stopped", file=sys.stderr)
    return 0
