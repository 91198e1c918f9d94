"""Soak test of ``deltafield sequence``'s memory: a long light orbit of the demo
scene streamed to disk as the command does it (``render_sequence`` with the
command's frame writer, nothing kept), resident memory sampled every N frames.

    python scripts/soak_sequence.py                      # 10,000 frames at 640x480
    python scripts/soak_sequence.py --frames 2000 --width 160 --height 120 --every 200

Prints the resident set (VmRSS of /proc/self/status) at each sample and, at
the end, its growth from frame 100 to the last frame (the goal: under 50 MiB)
and the peak (VmHWM). The frames go to ``--out`` (default: a temporary folder,
removed after).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

from deltafield.commands.sequence_cmd import FrameWriter
from deltafield.progress import Progress
from deltafield.scene.demo import demo_scene
from deltafield.scene.model import Settings
from deltafield.sequence import render_sequence

BASELINE_FRAME = 100  # growth is measured from here: set-up and first-frame allocations are done by then


def status_mib(field: str) -> float:
    """A memory figure of this process from /proc/self/status (kB there), in MiB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"/proc/self/status has no {field}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=10_000)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--every", type=int, default=500, help="sample memory every N frames (default 500)")
    parser.add_argument("--orbit", type=float, default=360.0, help="degrees the light turns over the run")
    parser.add_argument("--method", default="dlpv")
    parser.add_argument("--lpv-resolution", type=int, default=32)
    parser.add_argument("--rsm-resolution", type=int, default=512)
    parser.add_argument("--propagation-steps", type=int, default=32)
    parser.add_argument("--out", help="keep the frames here (default: a temporary folder, removed after)")
    args = parser.parse_args(argv)
    if args.frames <= BASELINE_FRAME:
        parser.error(f"--frames must exceed {BASELINE_FRAME} (growth is measured from frame {BASELINE_FRAME})")

    from deltafield.methods import get_method

    steps = {"propagation_steps": args.propagation_steps} \
        if "propagation_steps" in get_method(args.method).setting_names else {}
    settings = Settings.of(method=args.method, lpv_resolution=args.lpv_resolution,
                           rsm_resolution=args.rsm_resolution, **steps)
    scene = demo_scene(args.width, args.height, settings)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="soak_sequence_"))
    samples: dict[int, float] = {}
    start = time.perf_counter()
    print(f"{args.frames} frames at {args.width}x{args.height}, {args.method}, lpv {args.lpv_resolution}, "
          f"rsm {args.rsm_resolution}, {args.propagation_steps} steps; frames into {out}", flush=True)
    try:
        with Progress(args.frames, "frames", label="soak") as progress:
            writer = FrameWriter(str(out), args.frames, progress)

            def on_frame(frame) -> None:
                writer(frame)
                done = frame.index + 1
                if done == BASELINE_FRAME or done % args.every == 0 or done == args.frames:
                    samples[done] = status_mib("VmRSS")
                    print(f"frame {done:6d}: RSS {samples[done]:8.1f} MiB, {time.perf_counter() - start:7.0f} s",
                          flush=True)

            render_sequence(scene, args.orbit, args.frames, on_frame=on_frame, keep_frames=False)
    finally:
        if not args.out:
            shutil.rmtree(out, ignore_errors=True)
    growth = samples[args.frames] - samples[BASELINE_FRAME]
    seconds = time.perf_counter() - start
    print(f"RSS growth from frame {BASELINE_FRAME} to {args.frames}: {growth:+.1f} MiB "
          f"({samples[BASELINE_FRAME]:.1f} -> {samples[args.frames]:.1f} MiB); "
          f"peak (VmHWM) {status_mib('VmHWM'):.1f} MiB; "
          f"{seconds:.0f} s, {1e3 * seconds / args.frames:.1f} ms a frame")
    return 0 if growth < 50.0 else 1


if __name__ == "__main__":
    sys.exit(main())
