"""Every method at several settings against path-traced references (docs/evaluation.md).

Scenes: the demo (320 x 240, its photo replaced by a path-traced mu) and the two
synthetic-real examples (examples/*_synth, made by scripts/make_examples.py).
For each scene:

* references (Mitsuba 3): max_depth 3 (the answer), max_depth 2 (direct light
  only: the delta a *perfect* shadows-only renderer would give) and max_depth 3
  with O black (separates O's own bounce from the light O blocks); cached under
  out/eval/cache (keyed by the scene's content; deltafield.evaluation.references);
* methods: dr; dir with 64/256/1024/4096 VPLs and at the VPL count whose frame
  time equals dlpv's at 32^3/32 steps; dlpv at 16^3/32^3/64^3 x 8/16/32 steps,
  with O's occlusion of the delta (the tree's default) and without it (the
  paper's propagation); dlpv_sm at 32^3/32 steps, both ways. RSMs 512^2
  (deltafield.evaluation.experiment);
* scores: ``deltafield.evaluation.metrics.compare``, plus the error of the
  indirect part alone (method delta - dr delta against ref depth-3 - depth-2);
* time: the least-disturbed of 7 frames (after 2; the median is kept too) of the
  sum of render_frame's stages (GPU timer queries; for dir the RSM read-back
  and VPL sampling by wall clock; deltafield.evaluation.timing);
* flicker: ``deltafield sequence``'s figure, lights orbiting 10 degrees in 11
  frames, for dr, dir (256 and equal-time) and dlpv (32^3/32, both ways).

Writes out/eval/results.json, out/eval/table.md and out/eval/log.txt, and the
figures docs/images/eval_error_vs_ms.png, docs/images/eval_deltas.png and
docs/images/eval_parts.png (with --quick: out/eval/eval_*.png). The figures
need matplotlib (pip install 'deltafield[plots]').

Usage: python scripts/evaluate.py [--quick] [--scenes demo,bunny_corner_synth,...] [--plot-only] [--ray [ADDRESS]]

With ``--ray`` (docs/cluster.md) the references are read (or path traced) here,
the sweeps' runs (every row before the equal-time duel: scene x method x
setting) are Ray tasks, and the rest (the duel, the equal-time runs, flicker,
the delta budget) runs here on their results: the same computation; the runs'
milliseconds are then measured on the workers, beside each other's load.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "out" / "eval"
IMAGES = ROOT / "docs" / "images"
EXAMPLES = ROOT / "examples"
SCENES = ("demo", "bunny_corner_synth", "teapot_desk_synth", "spot_probe_synth")
REF_SPP, EXTRA_SPP = 2048, 1024  # the demo's answer; the depth-2 and black-O references
QUICK_REF_SPP, QUICK_EXTRA_SPP = 256, 128


def plan(quick: bool):
    from deltafield.evaluation.experiment import Plan

    if quick:  # a smoke test, not for the docs
        return Plan(lpv_resolutions=(16, 32), propagation_steps=(8, 32), flicker_frames=5, flicker_spp=128)
    return Plan()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few spp and settings: a smoke test, not for the docs")
    parser.add_argument("--scenes", default=",".join(SCENES), help=f"comma-separated (default: {','.join(SCENES)})")
    parser.add_argument("--plot-only", action="store_true", help="redraw the plot from out/eval/results.json")
    from deltafield.commands.cluster_args import add_ray_arguments
    from deltafield.errors import InputError

    add_ray_arguments(parser, None)
    args = parser.parse_args(argv)
    try:
        return _main(args)
    except InputError as exc:
        print(f"deltafield: error: {exc}", file=sys.stderr)
        return 2


def _main(args) -> int:
    from deltafield.cluster import JobProgress
    from deltafield.commands.cluster_args import check_ray_arguments, connect_args


    from deltafield.evaluation import figures, report
    from deltafield.evaluation.experiment import cluster_sweeps, evaluate_scene, sweep_runs
    from deltafield.evaluation.references import load_eval_scene

    use_ray = check_ray_arguments(args)
    if args.plot_only:
        figures.error_vs_ms(report.read_results(OUT / "results.json")["scenes"], IMAGES / "eval_error_vs_ms.png")
        return 0
    OUT.mkdir(parents=True, exist_ok=True)
    with open(OUT / "log.txt", "w") as log_file:
        def log(text):
            print(text, flush=True)
            log_file.write(text + "\n")

        gl, commit = report.gl_renderer(), report.code_commit(ROOT)
        log(f"GL: {gl}; commit {commit}")
        ref_spp, extra_spp = (QUICK_REF_SPP, QUICK_EXTRA_SPP) if args.quick else (REF_SPP, EXTRA_SPP)
        settings = plan(args.quick)
        results = []
        start = time.perf_counter()
        if use_ray:  # the sweeps' runs as tasks (scene x method x setting), the rest here
            scenes = [load_eval_scene(name, OUT / "cache", EXAMPLES, ref_spp, extra_spp, log=log)
                      for name in args.scenes.split(",")]
            runs_count = len(sweep_runs(settings)) * len(scenes)
            with connect_args(args) as ray, JobProgress(runs_count, "runs", label="evaluate") as progress:
                runs = cluster_sweeps(ray, {ev.name: ev.scene for ev in scenes}, settings, progress)
            for ev in scenes:
                results.append(evaluate_scene(ev, settings, log, runs=runs[ev.name]))
        for name in ([] if use_ray else args.scenes.split(",")):
            ev = load_eval_scene(name, OUT / "cache", EXAMPLES, ref_spp, extra_spp, log=log)
            results.append(evaluate_scene(ev, settings, log))
        log(f"total {time.perf_counter() - start:.0f} s")
        report.write_results(OUT / "results.json", report.results_record(results, gl, commit, args.quick))
        (OUT / "table.md").write_text(report.table(results, settings.flicker_degrees, settings.flicker_frames) + "\n")
        folder = OUT if args.quick else IMAGES
        folder.mkdir(parents=True, exist_ok=True)
        figures.error_vs_ms(results, folder / "eval_error_vs_ms.png")
        figures.delta_figure(results, folder / "eval_deltas.png")
        figures.parts_figure(results, folder / "eval_parts.png")
        log(f"wrote {OUT / 'results.json'}, {OUT / 'table.md'}, figures in {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
