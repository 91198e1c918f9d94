"""O's silhouette against a supersampled render of the same frame (docs/evaluation.md, "O's edges").

The demo with a flat grey photo is rendered at W x H with each ``coverage_samples``
and at 4W x 4H with one sample, box-filtered 4 x 4 (16 samples a pixel): the
reference. On the pixels of O's silhouette (those whose 16 reference samples are
partly O, partly not) the mean absolute difference of the composite (linear,
mean of RGB) is printed for each sample count, and its ratio to one sample's.

    python scripts/edge_error.py [--width 320 --height 240 --method dvct]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

SUPERSAMPLE = 4  # per axis: 16 samples a pixel


def silhouette_errors(width: int, height: int, method: str, samples: list[int], grey: float = 0.5,
                      ctx=None, supersample: int = SUPERSAMPLE) -> dict:
    """{samples: mean |composite - 16-spp reference| on O's silhouette}, and the band's size."""
    from helpers import demo

    from deltafield.methods import open_renderer

    def render(w, h, count):
        scene = demo(w, h, {"method": method, "rsm_resolution": 512, "lpv_resolution": 16}, grey=grey,
                     coverage_samples=count)
        with open_renderer(scene, ctx) as renderer:
            renderer.render_frame()
            images = renderer.images()
        return images.composite, images.mask

    s = supersample
    big, big_mask = render(s * width, s * height, 1)
    reference = big.reshape(height, s, width, s, 3).mean(axis=(1, 3))
    share = big_mask.reshape(height, s, width, s).mean(axis=(1, 3))
    band = (share > 0.0) & (share < 1.0)
    errors = {}
    for count in samples:
        composite, _ = render(width, height, count)
        errors[count] = float(np.abs(composite - reference).mean(axis=2)[band].mean())
    return {"errors": errors, "band_pixels": int(band.sum())}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--method", default="dvct")
    parser.add_argument("--samples", type=int, nargs="+", default=[1, 4, 16])
    parser.add_argument("--supersample", type=int, default=SUPERSAMPLE,
                        help="the reference's samples per side of a pixel (4: 16 a pixel, the grid coverage_samples 16 "
                             "draws on llvmpipe; 8: 64, a grid that does not coincide with it)")
    args = parser.parse_args(argv)
    result = silhouette_errors(args.width, args.height, args.method, args.samples, supersample=args.supersample)
    one = result["errors"][min(result["errors"])]
    print(f"{args.method} {args.width}x{args.height}, reference {args.supersample ** 2} samples a pixel, "
          f"{result['band_pixels']} silhouette pixels:")
    for count, error in result["errors"].items():
        print(f"  coverage_samples {count:2d}: mean |difference| {error:.5f} W/(m^2 sr), {error / one:.3f} of one sample's")
    return 0


if __name__ == "__main__":
    sys.exit(main())
