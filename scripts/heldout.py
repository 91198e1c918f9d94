"""Held-out scenes: classes of input the evaluation's four scenes do not have, each
path-traced and scored like them (docs/evaluation.md, "Held-out scenes").

The evaluation's scenes (the demo and the three synthetic-real examples) are the ones
the methods were measured and improved on. These are not: nothing was tuned on them, and
they exist to catch what the four hide. Each is a ``gt-scene/1`` JSON (the validation
scenes' format, ../shared/validation/SCHEMA.md) written here, with

* ``point_box_redwall``: a point light, a box (``"type": "box"``) beside a red wall;
* ``two_objects_low_sun``: two synthetic objects under a sun 15 degrees up (long shadows
  past the volume);
* ``floating_cow_spot``: a spot light, the cow 6 cm above the desk (a detached shadow);
* ``big_room_sun_and_sky``: ten times the size (a 1.5 m bunny) under a sun and a dim
  environment together;
* ``*_corner_*``: a teapot in a room's corner lit by one probe alone (Ennis twice, Grace,
  Wells, a uniform sky), one with fx != fy, an off-centre principal point and O cut by the
  frame's edge.

For each: ``deltafield reference`` (Mitsuba, ``--spp``, max depth 3) for mu and rho, their
mu as the photo (a ``gt.npz`` beside the JSON), then ``deltafield render`` with each method
and ``deltafield compare``; prints a Markdown table of the relative delta error.

Usage: python scripts/heldout.py [--out DIR] [--spp N] [--methods dvct,dr,dlpv] [--only NAME ...]
Needs ../shared/data beside the checkout (its meshes and probes).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"


def camera(eye, target, fx=300.0, fy=300.0, cx=159.5, cy=119.5, width=320, height=240) -> dict:
    from deltafield.scene.demo import look_at_world_to_camera

    return {"width": width, "height": height, "fx": fx, "fy": fy, "cx": cx, "cy": cy,
            "world_to_camera": look_at_world_to_camera(eye, target).tolist()}


def placed(scale=1.0, at=(0.0, 0.0, 0.0), turn_deg=0.0) -> list:
    """object_to_world: scale, then a turn about +y, then a move."""
    a = math.radians(turn_deg)
    m = np.array([[math.cos(a), 0, math.sin(a), 0], [0, 1, 0, 0], [-math.sin(a), 0, math.cos(a), 0], [0, 0, 0, 1]])
    m[:3, :3] *= scale
    m[:3, 3] = at
    return m.tolist()


def floor(size, albedo, name="desk") -> dict:
    return {"name": name, "type": "quad", "size": size, "object_to_world": placed(), "albedo": albedo}


def back_wall(z, size, albedo, centre_y) -> dict:
    """A quad facing +z (its local z runs down the wall)."""
    return {"name": "back_wall", "type": "quad", "size": size, "albedo": albedo,
            "object_to_world": [[1, 0, 0, 0], [0, 0, -1, centre_y], [0, 1, 0, z], [0, 0, 0, 1]]}


def side_wall(x, size, albedo, centre_y) -> dict:
    """A quad facing +x (its local x runs down the wall)."""
    return {"name": "side_wall", "type": "quad", "size": size, "albedo": albedo,
            "object_to_world": [[0, 1, 0, x], [-1, 0, 0, centre_y], [0, 0, 1, 0], [0, 0, 0, 1]]}


def travel(elevation_deg, azimuth_deg) -> list:
    """The direction light travels, from its elevation and azimuth (from +z towards +x)."""
    e, a = math.radians(elevation_deg), math.radians(azimuth_deg)
    return [-math.cos(e) * math.sin(a), -math.sin(e), -math.cos(e) * math.cos(a)]


def scenes(models: str, probes: str) -> dict:
    """name -> scene dict; ``models`` and ``probes``: folders relative to each scene's JSON."""
    bunny = f"{models}/stanford-bunny.obj"
    # The bunny's mesh spans x -0.095..0.061, y 0.033..0.187: moves that stand it on y = 0.
    bunny_at = lambda k, x, z: (x + 0.017 * k, -0.033 * k, z)  # noqa: E731
    teapot, cow = f"{models}/teapot.obj", f"{models}/spot.obj"
    corner = {
        "camera": camera([0.35, 0.3, 0.45], [-0.08, 0.06, -0.1], fx=310.0, fy=290.0, cx=140.0, cy=128.0),
        "real": [floor([1.0, 1.0], [0.6, 0.6, 0.6]), back_wall(-0.3, [1.0, 0.8], [0.75, 0.7, 0.6], 0.4),
                 side_wall(-0.3, [0.8, 1.0], [0.7, 0.75, 0.6], 0.4)],
        "synthetic": [{"name": "teapot", "type": "mesh", "file": teapot, "object_to_world": placed(0.03, (-0.17, 0, -0.16), 35),
                       "albedo": [0.1, 0.7, 0.3]}],
    }
    out = {
        "point_box_redwall": {
            "camera": camera([0.25, 0.45, 0.6], [-0.05, 0.05, 0.0]),
            "real": [floor([1.2, 1.0], [0.6, 0.6, 0.6]), side_wall(-0.35, [0.8, 1.0], [0.8, 0.15, 0.1], 0.4),
                     back_wall(-0.45, [1.2, 0.8], [0.7, 0.7, 0.7], 0.4)],
            "synthetic": [{"name": "box", "type": "box", "size": [0.1, 0.16, 0.1],
                           "object_to_world": placed(1.0, (-0.2, 0.08, 0.0), 30), "albedo": [0.85, 0.85, 0.85]}],
            "lights": [{"type": "point", "position": [0.25, 0.6, 0.25], "intensity": [1.2, 1.2, 1.2]}]},
        "two_objects_low_sun": {
            "camera": camera([0.1, 0.35, 0.65], [0.0, 0.04, 0.0], fx=330.0, fy=330.0),
            "real": [floor([1.6, 1.2], [0.55, 0.5, 0.45]), back_wall(-0.45, [1.6, 0.8], [0.75, 0.75, 0.8], 0.4)],
            "synthetic": [{"name": "bunny", "type": "mesh", "file": bunny, "object_to_world": placed(0.9, bunny_at(0.9, -0.1, 0)),
                           "albedo": [0.2, 0.4, 0.85]},
                          {"name": "teapot", "type": "mesh", "file": teapot, "object_to_world": placed(0.025, (0.12, 0, 0.05), -20),
                           "albedo": [0.85, 0.85, 0.2]}],
            "lights": [{"type": "directional", "direction": travel(15, 60), "irradiance": [3.5, 3.3, 3.0]}]},
        "floating_cow_spot": {
            "camera": camera([0.0, 0.4, 0.55], [0.0, 0.08, 0.0]),
            "real": [floor([1.2, 1.0], [0.65, 0.6, 0.55]), back_wall(-0.4, [1.2, 0.8], [0.3, 0.6, 0.35], 0.4)],
            "synthetic": [{"name": "cow", "type": "mesh", "file": cow, "object_to_world": placed(0.08, (0, 0.12, 0), 40),
                           "albedo": [0.9, 0.9, 0.9]}],
            "lights": [{"type": "spot", "position": [0.3, 0.7, 0.3], "direction": [-0.3, -0.7, -0.3], "intensity": [4, 4, 4],
                        "cutoff_angle_deg": 35.0, "falloff_start_deg": 25.0}]},
        "big_room_sun_and_sky": {
            "camera": camera([2.0, 4.0, 6.5], [0.0, 0.4, 0.0]),
            "real": [floor([14.0, 10.0], [0.5, 0.5, 0.5], "ground"), back_wall(-4.0, [14.0, 8.0], [0.7, 0.65, 0.6], 4.0)],
            "synthetic": [{"name": "bunny", "type": "mesh", "file": bunny, "object_to_world": placed(10.0, bunny_at(10, 0, 0), 15),
                           "albedo": [0.8, 0.3, 0.3]}],
            "lights": [{"type": "directional", "direction": travel(40, -30), "irradiance": [2.5, 2.4, 2.2]},
                       {"type": "environment", "file": f"{probes}/wells.hdr", "scale": 0.3, "rotation_deg": 0.0}]},
    }
    for name, probe, rotation, scale in (("ennis_corner_r120", "ennis", 120.0, 1.0), ("ennis_corner_r0", "ennis", 0.0, 1.0),
                                         ("grace_corner_r60", "grace", 60.0, 1.5), ("wells_corner_r200", "wells", 200.0, 1.0),
                                         ("uniform_corner", None, 0.0, 1.0)):
        file = f"{probes}/{probe}.hdr" if probe else "uniform_sky.hdr"
        out[name] = corner | {"lights": [{"type": "environment", "file": file, "scale": scale, "rotation_deg": rotation}]}
    return out


def run(cmd: list[str]) -> subprocess.CompletedProcess:
    result = subprocess.run(cmd, capture_output=True, text=True)
    if result.returncode:
        sys.exit(f"heldout: {' '.join(cmd)} failed: {result.stderr.strip().splitlines()[-1:]}")
    return result


def write_gt(folder: Path) -> None:
    """gt.npz beside the JSON: the path-traced mu as the photo (what `render` composites onto)."""
    import cv2

    from deltafield.imageio import read_exr

    mask = cv2.imread(str(folder / "ref" / "mask.png"), cv2.IMREAD_GRAYSCALE) > 0
    np.savez(folder / "gt.npz", mu=read_exr(folder / "ref" / "mu.exr")[..., :3].astype(np.float32),
             rho=read_exr(folder / "ref" / "rho.exr")[..., :3].astype(np.float32), mask=mask.astype(np.uint8))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "heldout")
    parser.add_argument("--spp", type=int, default=1024)
    parser.add_argument("--methods", default="dvct,dr,dlpv")
    parser.add_argument("--only", nargs="*", default=None)
    args = parser.parse_args(argv)
    import cv2

    methods = args.methods.split(",")
    rows = []
    for name, scene in scenes("MODELS", "PROBES").items():
        if args.only and name not in args.only:
            continue
        folder = args.out / name
        folder.mkdir(parents=True, exist_ok=True)
        text = json.dumps({"name": name, "units": "meters", **scene}, indent=1)
        text = text.replace("MODELS", os.path.relpath(DATA / "models", folder))
        text = text.replace("PROBES", os.path.relpath(DATA / "probes", folder))
        (folder / "scene.json").write_text(text)
        if "uniform_sky.hdr" in text:
            cv2.imwrite(str(folder / "uniform_sky.hdr"), np.ones((64, 128, 3), np.float32))
        if not (folder / "ref" / "rho.exr").is_file():
            run(["deltafield", "reference", str(folder / "scene.json"), "--spp", str(args.spp), "--background-from-mu",
                 "--out", str(folder / "ref")])
        write_gt(folder)
        errors = []
        for method in methods:
            run(["deltafield", "render", str(folder / "scene.json"), "--method", method, "--out", str(folder / method)])
            score = json.loads(run(["deltafield", "compare", str(folder / "ref"), str(folder / method)]).stdout)
            errors.append(score["relative_delta_error"])
        rows.append((name, errors))
        print(f"{name}: " + ", ".join(f"{m} {e:.3f}" for m, e in zip(methods, errors)), flush=True)
    print("\n| scene | " + " | ".join(f"`{m}`" for m in methods) + " |")
    print("| --- |" + " ---: |" * len(methods))
    for name, errors in rows:
        best = min(errors)
        print(f"| {name} | " + " | ".join(f"**{e:.3f}**" if e == best else f"{e:.3f}" for e in errors) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
