"""``deltafield compare REFERENCE_DIR CANDIDATE_DIR [--out FILE]``

Scores a render (``deltafield render --out CANDIDATE_DIR``) against a reference
(``deltafield reference --out REFERENCE_DIR``, or an example's ``reference/``):
prints JSON with the relative delta error on real-surface pixels, the shadow and
bleeding agreement, and PSNR over all pixels and over O's pixels. Definitions:
``deltafield.evaluation.metrics`` and docs/evaluation.md.

Both folders need composite.exr, delta.exr and mask.png; the reference also
mu.exr and rho.exr.
"""

from __future__ import annotations

import argparse
import json
import math


HELP = "score a render against a reference (relative delta error, shadow/bleeding agreement, PSNR)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("reference", metavar="REFERENCE_DIR", help="reference folder (composite.exr, delta.exr, "
                        "mask.png, mu.exr, rho.exr)")
    parser.add_argument("candidate", metavar="CANDIDATE_DIR", help="folder written by deltafield render")
    parser.add_argument("--out", metavar="FILE", help="also write the JSON to FILE")


def _jsonable(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    return value


def run(args: argparse.Namespace) -> int:
    from ..errors import InputError
    from ..evaluation.metrics import compare_folders
    from ..imageio import write_files_atomically

    if args.out is not None and not args.out.strip():
        raise InputError("--out: an empty path; give the file to write the scores to")
    scores = _jsonable(compare_folders(args.reference, args.candidate))
    text = json.dumps(scores, indent=2)
    if args.out is not None:
        from pathlib import Path

        out = Path(args.out)
        write_files_atomically(out.parent if str(out.parent) else ".", {out.name: (text + "\n").encode()})
    print(text)
    return 0
