"""What several test files share and that is not a fixture: where things are,
the shared-data skip, small scenes, the TOML writer, the command runners.

Fixtures (the GL context, ``ctx``, ``cli``, ``mi``) are in ``conftest.py``; this module is
imported by name (``from helpers import ...``): pytest puts ``tests/`` on the path.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

from deltafield.gpu.camera import resized
from deltafield.scene.model import Camera, Scene, Settings

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

# -- the shared data: ../shared beside the checkout ------------------------------------------

SHARED = ROOT.parent / "shared"
VALIDATION = SHARED / "validation"
DESK_DATA = SHARED / "data" / "desk"
GRACE = SHARED / "data" / "probes" / "grace.hdr"


def needs_shared(*paths: str | Path):
    """Skip unless every path (relative to ../shared, file or folder) is there; the
    reason names the first one missing. A decorator, or a module's ``pytestmark``."""
    missing = [p for p in paths if not (SHARED / p).exists()]
    reason = (f"../shared/{Path(missing[0]).as_posix()} is not beside the checkout ({SHARED})" if missing
              else "../shared is there")
    return pytest.mark.skipif(bool(missing), reason=reason)


# -- small scenes ----------------------------------------------------------------------------

# Settings (overrides of the defaults) for scenes that render in well under a second.
# The paper's method (not the default, dvct) at small settings: most tests were written for its volume.
TINY = {"method": "dlpv", "lpv_resolution": 8, "propagation_steps": 4, "rsm_resolution": 64}
SMALL = {"method": "dlpv", "lpv_resolution": 16, "propagation_steps": 16, "rsm_resolution": 128}


def demo(width: int, height: int, settings: dict = TINY, *, grey: float | None = None, **overrides) -> Scene:
    """The built-in demo scene at ``width`` x ``height`` with ``settings`` (plus
    ``overrides``). ``grey``: a flat photo of that radiance instead of the demo's
    render of its real scene (the composite is clamped at zero, so a shadow needs
    light in the photo to take away)."""
    from deltafield.scene.demo import demo_scene

    scene = demo_scene(width, height, settings_of(settings, **overrides))
    if grey is not None:
        scene.render_background = False
        scene.background_rgb = np.full(scene.background_rgb.shape, grey, np.float32)
    return scene


def settings_of(base: dict, **overrides) -> Settings:
    """Settings from the flat keys of ``base`` that the method (``overrides``' or
    ``base``'s) reads, with ``overrides`` on top (every one must be read: a test
    that gives a setting its method ignores is wrong)."""
    from deltafield.scene.settings import unused_settings

    method = overrides.get("method", base.get("method", Settings().method))
    dropped = set(unused_settings(method, base))
    return Settings.of(**{k: v for k, v in base.items() if k not in dropped} | overrides)


def tiny_demo(**overrides) -> Scene:
    """80x60, TINY settings, grey photo 0.5."""
    return demo(80, 60, TINY, grey=0.5, **overrides)


def small_demo(**overrides) -> Scene:
    """200x150, SMALL settings, grey photo 0.5."""
    return demo(200, 150, SMALL, grey=0.5, **overrides)


def scaled_camera(camera: Camera, width: int, height: int) -> Camera:
    """The same camera at another resolution (deltafield.gpu.camera.resized)."""
    return resized(camera, width, height)


def translation(p) -> np.ndarray:
    """The 4x4 object-to-world matrix that moves by ``p``."""
    m = np.eye(4)
    m[:3, 3] = p
    return m


def render(scene: Scene, ctx):
    """A renderer of the scene's method after one frame, and its images."""
    from deltafield.methods import open_renderer

    renderer = open_renderer(scene, ctx)
    renderer.render_frame()
    return renderer, renderer.images()


def fresh_images(scene: Scene, ctx):
    """The images of one frame of a new renderer of the scene (released after)."""
    from deltafield.methods import open_renderer

    with open_renderer(scene, ctx) as renderer:
        renderer.render_frame()
        return renderer.images()


# -- scene files -----------------------------------------------------------------------------

def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(type(v))


def to_toml(doc: dict) -> str:
    """A small TOML writer (tomllib reads only). Top-level keys, then one ``[table]``
    per dict, one ``[[table]]`` per list of dicts. Dicts inside a table are written
    inline. One key per line."""
    lines: list[str] = []
    tables, arrays = {}, {}
    for key, value in doc.items():
        if isinstance(value, dict):
            tables[key] = value
        elif isinstance(value, list) and value and all(isinstance(x, dict) for x in value):
            arrays[key] = value
        else:
            lines.append(f"{key} = {_toml_value(value)}")
    for key, table in tables.items():
        lines += ["", f"[{key}]"] + [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    for key, items in arrays.items():
        for item in items:
            lines += ["", f"[[{key}]]"] + [f"{k} = {_toml_value(v)}" for k, v in item.items()]
    return "\n".join(lines) + "\n"


def write_toml(folder: Path, doc: dict | str, name: str = "scene.toml") -> Path:
    """``folder / name`` holding ``doc`` (a dict, through :func:`to_toml`, or the text itself)."""
    path = folder / name
    path.write_text(doc if isinstance(doc, str) else to_toml(doc), encoding="utf-8")
    return path


IDENTITY = np.eye(4).tolist()


def camera_json(width, height, fx, fy, cx, cy, w2c=None) -> dict:
    """A gt-scene/1 camera; by default looking from (0, 0.8, 0.8) at the origin."""
    if w2c is None:
        from deltafield.scene.demo import look_at_world_to_camera

        w2c = look_at_world_to_camera([0.0, 0.8, 0.8], [0.0, 0.0, 0.0])
    return {"width": width, "height": height, "fx": fx, "fy": fy, "cx": cx, "cy": cy,
            "world_to_camera": np.asarray(w2c).tolist()}


def write_json_scene(folder: Path, **overrides) -> Path:
    """A tiny gt-scene/1 file (``folder/scene.json``): a floor quad, a synthetic box
    on it, one directional light; ``overrides`` replace top-level entries."""
    box_to_world = np.eye(4)
    box_to_world[:3, 3] = [0.0, 0.05, 0.0]
    doc = {
        "units": "meters",
        "camera": camera_json(32, 24, 30.0, 30.0, 15.5, 11.5),
        "real": [{"name": "floor", "type": "quad", "size": [1.0, 1.0], "object_to_world": IDENTITY,
                  "albedo": [0.7, 0.6, 0.5]}],
        "synthetic": [{"name": "cube", "type": "box", "size": [0.1, 0.1, 0.1],
                       "object_to_world": box_to_world.tolist(), "albedo": [0.2, 0.4, 0.9]}],
        "lights": [{"type": "directional", "direction": [0.3, -1.0, 0.2], "irradiance": [3.0, 3.0, 3.0]}],
    }
    doc.update(overrides)
    path = folder / "scene.json"
    path.write_text(json.dumps(doc))
    return path


# The files ``render`` and ``demo`` write (docs/scene-format.md).
OUTPUT_FILES = frozenset({"composite.png", "composite.exr", "delta.exr", "layers.exr", "mask.png", "no_illumination.png",
                          "relit.png", "delta_only.png", "volume.png", "timings.json"})


# -- running commands ------------------------------------------------------------------------

@dataclasses.dataclass
class CliRun:
    """What one ``deltafield`` command line did: its return code and output."""

    rc: int
    out: str
    err: str

    @property
    def err_lines(self) -> list[str]:
        return self.err.strip().splitlines()


class Cli:
    """``deltafield ...`` through :func:`deltafield.cli.main`, as a user runs it
    (errors are a line on stderr and return code 2). The ``cli`` fixture."""

    def __init__(self, capsys):
        self._capsys = capsys

    def __call__(self, *argv) -> CliRun:
        """In this process: stdout and stderr are those of this call alone."""
        from deltafield.cli import main

        self._capsys.readouterr()  # drop anything captured so far
        rc = main([str(a) for a in argv])
        captured = self._capsys.readouterr()
        return CliRun(rc, captured.out, captured.err)

    @staticmethod
    def in_fresh_process(*argv, timeout: float = 120, **env: str) -> CliRun:
        """In a child process with ``env`` added to the environment: GL drivers read
        their environment once per process."""
        import os
        import subprocess
        import sys

        done = subprocess.run([sys.executable, "-m", "deltafield.cli", *map(str, argv)], env=os.environ | env,
                              capture_output=True, text=True, timeout=timeout)
        return CliRun(done.returncode, done.stdout, done.stderr)


def run_command(name: str, *argv) -> int:
    """One command's module (``deltafield.commands.<name>_cmd``) on parsed
    arguments, without the CLI's error handling: bad input raises InputError."""
    module = importlib.import_module(f"deltafield.commands.{name}_cmd")
    parser = argparse.ArgumentParser(prog=f"deltafield {name}")
    module.add_arguments(parser)
    return module.run(parser.parse_args([str(a) for a in argv]))
