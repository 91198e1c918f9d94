"""The evaluation's records: results.json (:func:`results_record`,
:func:`write_results`, :func:`read_results`) and the markdown tables of
docs/evaluation.md (:func:`table`), from :func:`.experiment.evaluate_scene`'s
results."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path


def code_commit(repo_root: str | Path) -> str:
    """The code evaluated: the commit of a snapshot (a COMMIT file beside the
    package's src/ folder) or the checkout's short HEAD."""
    import deltafield

    package = Path(deltafield.__file__).resolve().parents[1]
    stamp = package.parent / "COMMIT"
    if stamp.is_file():
        return stamp.read_text().strip() + " (snapshot)"
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=repo_root, capture_output=True,
                          text=True).stdout.strip()


def gl_renderer() -> str:
    """The GL renderer and version a fresh context reports."""
    from ..gpu.context import create_context, renderer_string

    ctx = create_context()
    try:
        return renderer_string(ctx)
    finally:
        ctx.release()


def results_record(results: list[dict], gl: str, commit: str, quick: bool) -> dict:
    """results.json's content: the results without their images (keys starting with ``_``)."""
    return {"gl_renderer": gl, "commit": commit, "quick": quick,
            "scenes": [{k: v for k, v in r.items() if not k.startswith("_")} for r in results]}


def write_results(path: str | Path, record: dict) -> None:
    Path(path).write_text(json.dumps(record, indent=1, default=float) + "\n")


def read_results(path: str | Path) -> dict:
    return json.loads(Path(path).read_text())


def fmt(x, digits=3) -> str:
    """``x`` with ``digits`` decimals; "-" for None."""
    return "-" if x is None else f"{x:.{digits}f}"



def _method_column(row: dict) -> str:
    label = row["label"]
    return label.split(" ")[0] if row["method"] != "dlpv" else label.rsplit(" ", 3)[0]


def table(results: list[dict], flicker_degrees: float, flicker_frames: int) -> str:
    """Per scene: the scores table, the flicker table (an orbit of
    ``flicker_degrees`` in ``flicker_frames`` frames), the reference's delta
    parts and the delta budget."""
    lines = []
    for res in results:
        p = res["perfect_dr"]
        lines += [f"### {res['scene']} ({res['size'][0]}x{res['size'][1]})", "",
                  "| method | setting | ms | rel. delta error | indirect error | shadow agr. | bleeding agr. "
                  "| PSNR all | PSNR O |",
                  "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
                  f"| perfect shadows-only (Mitsuba depth 2) | | | {fmt(p['relative_delta_error'])} | 1 | "
                  f"{fmt(p['shadow_agreement'])} | {fmt(p['bleeding_agreement'])} | {fmt(p['psnr_all_db'], 2)} | "
                  f"{fmt(p['psnr_object_db'], 2)} |"]
        for r in res["rows"]:
            ms = f"{r['ms']:.0f}" + (f" ({r['cpu_ms']:.0f} CPU)" if "cpu_ms" in r else "")
            lines.append(f"| {_method_column(r)} | {r['label']} | {ms} | {fmt(r['relative_delta_error'])} | "
                         f"{fmt(r['indirect_error'])} | {fmt(r['shadow_agreement'])} | {fmt(r['bleeding_agreement'])} | "
                         f"{fmt(r['psnr_all_db'], 2)} | {fmt(r['psnr_object_db'], 2)} |")
        lines += ["", f"| flicker ({flicker_degrees:g} deg orbit, {flicker_frames} frames) | against the reference "
                  "| plain | of the indirect part | frame ms |", "| --- | ---: | ---: | ---: | ---: |"]
        for k, v in res["flicker"].items():
            lines.append(f"| {k} | {v['flicker_vs_reference']:.4f} | {v['flicker']:.4f} | "
                         f"{fmt(v.get('indirect_flicker'), 4)} | {v['total_ms']:.0f} |")
        parts = res["reference_parts"]
        lines += ["", "| reference delta part (real pixels, mean RGB) | sum | sum of abs |", "| --- | ---: | ---: |"]
        for k, v in parts.items():
            lines.append(f"| {k} | {v['sum']:.1f} | {v['abs_sum']:.1f} |")
        own = "O's own bounce"
        lines += ["", "| delta budget (sums, real pixels) | direct | bounce O removes or blocks | O's own bounce | total |",
                  "| --- | ---: | ---: | ---: | ---: |",
                  f"| reference | {parts['direct (max_depth 2)']['sum']:.1f} | "
                  f"{parts['blocked and removed bounce']['sum']:.1f} | {parts[own]['sum']:.1f} | "
                  f"{parts['total']['sum']:.1f} |"]
        for k, v in res["budget"].items():
            lines.append(f"| {k} | {v['direct']:.1f} | {v['removed bounce']:.1f} | {v[own]:.1f} | {v['total']:.1f} |")
        lines.append("")
    return "\n".join(lines)
