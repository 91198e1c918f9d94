"""The desk's fill as a sky: a lat-long HDR of the radiance over the upper hemisphere
(black below the desk), for examples/desk (docs/desk.md, "Fill light").

The radiance is L(d) = L0 (1 + gain max(0, d . toward)) above the horizon, with
``toward`` the direction to the window (the file's sun, reversed): gain 0 is a
uniform sky, a larger gain puts more of the fill on the window's side. L0 is set
per channel so that the sky gives a horizontal desk the irradiance ``--irradiance``
(W/m^2). The defaults make examples/desk/fill_sky.hdr: gain 50 and 35 % of the lit
desk's irradiance (docs/desk.md, "Fill light: the window's sky"). The grid is scene/environment.py's: column c at phi = 2 pi (c + 0.5) / W,
row r at theta = pi (r + 0.5) / H, d = (sin theta sin phi, cos theta, -sin theta cos phi).

Usage: python scripts/desk_fill_sky.py [--gain G] [--irradiance R G B] [--out HDR]   (defaults: the file's sky, examples/desk/fill_sky.hdr)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SIZE = (256, 128)  # scene/environment.py's BIN_SIZE: the bins take the pixels one for one
FILL_W_M2 = (0.405, 0.385, 0.395)  # the crisp fill from above it replaced, 25 % of the lit desk
GAIN = 50.0  # the file's sky
SKY_W_M2 = tuple(round(e * 0.35 / 0.25, 3) for e in FILL_W_M2)  # 35 % of the lit desk: (0.567, 0.539, 0.553)
TOWARD_WINDOW = (0.8627, 0.5, -0.0755)  # minus the sun's travel direction


def sky(gain: float, irradiance_w_m2, size=SIZE, toward=TOWARD_WINDOW) -> np.ndarray:
    """(H, W, 3) float32 radiance W/(m^2 sr) of the sky described above."""
    from deltafield.scene.environment import latlong_directions, latlong_solid_angles

    w, h = size
    d = latlong_directions(w, h)
    toward = np.asarray(toward, np.float64) / np.linalg.norm(toward)
    shape = np.where(d[..., 1] > 0.0, 1.0 + gain * np.maximum(d @ toward, 0.0), 0.0)
    horizontal = float((shape * np.maximum(d[..., 1], 0.0) * latlong_solid_angles(w, h)).sum())
    return (shape[..., None] * np.asarray(irradiance_w_m2, np.float64) / horizontal).astype(np.float32)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gain", type=float, default=GAIN, help="the window side's extra (0: uniform)")
    parser.add_argument("--irradiance", type=float, nargs=3, default=SKY_W_M2, help="on the desk, W/m^2 (rgb)")
    parser.add_argument("--out", type=Path, default=ROOT / "examples" / "desk" / "fill_sky.hdr")
    args = parser.parse_args(argv)
    image = sky(args.gain, args.irradiance)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(args.out), np.ascontiguousarray(image[..., ::-1])):
        print(f"{args.out}: could not write", file=sys.stderr)
        return 1
    from deltafield.scene.environment import load_environment

    desk = load_environment(args.out).total_irradiance_w_m2()
    print(f"{args.out}: gain {args.gain:g}, horizontal irradiance (as read back) "
          + ", ".join(f"{e:.4f}" for e in desk) + " W/m^2")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
