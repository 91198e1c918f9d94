"""The evaluation's figures (docs/images/eval_*.png), drawn with matplotlib
(the optional extra ``deltafield[plots]``), from :func:`.experiment.evaluate_scene`'s results:

* :func:`error_vs_ms`: relative delta error against frame milliseconds, one panel per scene;
* :func:`delta_figure`: the deltas of the reference and the methods, a row per scene;
* :func:`parts_figure`: O's own bounce and the bounce O removes or blocks, a row per scene.

Deltas are shown as :func:`delta_tile` colours them: red darker, green
brighter (square root of the mean over RGB / the scene's scale), O grey.
PNG at DPI dots per inch.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError

DPI = 100
# Line colours of the method families (RGB).
COLOURS = {"dr": "#000000", "dir": "#145ac8", "dlpv": "#e67814", "dlpv paper": "#c82828", "dlpv_sm": "#28a028",
           "dlpv_sm paper": "#145a14", "perfect": "#8c8c8c", "dlpv +blocked": "#c828c8",
           "dlpv_sm +blocked": "#8c008c", "dvct": "#00a0a0"}
LEGEND = (("dr", "dr (square)"), ("dir", "dir, VPLs labelled"),
          ("dlpv", "dlpv, O occludes (circle size: 16/32/64^3)"), ("dlpv paper", "dlpv paper (no O occlusion)"),
          ("dlpv_sm", "dlpv_sm (diamond)"), ("dlpv_sm paper", "dlpv_sm paper"),
          ("dlpv +blocked", "dlpv +blocked bounce"), ("dlpv_sm +blocked", "dlpv_sm +blocked bounce"),
          ("dvct", "dvct (triangle: default, then its sweep)"),
          ("perfect", "perfect shadows-only (dashed)"))
MS_TICKS = (1, 3, 10, 30, 100, 300, 1000, 3000, 10000)
DELTA_COLUMNS = ("reference", "perfect dr", "dr", "dir equal frame time", "dir equal gpu time", "dlpv", "dlpv paper",
                 "dlpv_sm", "dvct")
GREY = 0.35  # O's pixels in a delta tile


def _figure_class():
    """matplotlib's Figure, on the Agg backend; an InputError naming the extra without it."""
    try:
        import matplotlib
    except ImportError:
        raise InputError("the evaluation's figures need matplotlib: pip install 'deltafield[plots]'") from None
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    return Figure


def _save(fig, path: str | Path) -> None:
    fig.savefig(str(path), dpi=DPI, format="png")


def family(row: dict) -> str:
    """The curve a result row belongs to (a key of COLOURS)."""
    if row.get("blocked"):
        return f"{row['method']} +blocked"
    if row["method"] in ("dlpv", "dlpv_sm"):
        return row["method"] + ("" if row["occlusion"] else " paper")
    return row["method"]


def error_vs_ms(results: list[dict], path: str | Path) -> None:
    """Relative delta error against frame ms (log), one panel per scene: a
    curve per method family (dlpv: one per volume size, over the steps), the
    equal-time dir runs left out, the perfect shadows-only error dashed."""
    from matplotlib.lines import Line2D
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    Figure = _figure_class()
    all_ms = [r["ms"] for res in results for r in res["rows"]]
    lo, hi = min(all_ms) * 0.8, max(all_ms) * 1.25
    ymax = min(3.0, max(max(r["relative_delta_error"] for r in res["rows"]) for res in results) * 1.08)
    width = max(4.6 * len(results), 7.5)  # room for the legend below
    fig = Figure(figsize=(width, 4.8), dpi=DPI, layout="constrained")
    axes = fig.subplots(1, len(results), squeeze=False)[0]
    for ax, res in zip(axes, results):
        ax.axhline(res["perfect_dr"]["relative_delta_error"], color=COLOURS["perfect"], linestyle="--", linewidth=1)
        groups: dict[tuple, list] = {}
        for r in res["rows"]:
            if not r.get("equal_time"):
                lpv = r.get("lpv") if r["method"] == "dlpv" and not r.get("blocked") else None
                groups.setdefault((family(r), lpv), []).append(r)
        for (fam, _), rows in groups.items():
            colour = COLOURS[fam]
            rows = sorted(rows, key=lambda r: r["ms"])
            ms = [r["ms"] for r in rows]
            err = [min(r["relative_delta_error"], ymax) for r in rows]
            ax.plot(ms, err, color=colour, linewidth=1)
            for r, x, y in zip(rows, ms, err):
                if r["method"] == "dr":
                    ax.plot(x, y, "s", color=colour, markersize=7)
                elif r["method"] == "dir":
                    ax.plot(x, y, "o", color=colour, markersize=6)
                    ax.annotate(str(r["vpls"]), (x, y), xytext=(3, 3), textcoords="offset points", fontsize=7,
                                color=colour)
                elif r["method"] == "dlpv_sm":
                    ax.plot(x, y, "D", color=colour, markersize=6)
                elif r["method"] == "dvct":
                    ax.plot(x, y, "^", color=colour, markersize=8 if r["label"] == "dvct" else 5)
                else:
                    ax.plot(x, y, "o", markerfacecolor="none", markeredgecolor=colour,
                            markersize={16: 5, 32: 8, 64: 11}.get(r.get("lpv"), 8))
        ax.set_xscale("log")
        ax.set_xlim(lo, hi)
        ax.set_ylim(0, ymax)
        ticks = [t for t in MS_TICKS if lo <= t <= hi]
        if ticks:
            ax.set_xticks(ticks)
            ax.xaxis.set_major_formatter(ScalarFormatter())
            ax.xaxis.set_minor_formatter(NullFormatter())
        ax.grid(axis="y", color="0.92")
        ax.set_title(f"{res['scene']}: relative delta error", fontsize=10)
        ax.set_xlabel("frame ms (llvmpipe, log)")
        ax.set_ylabel("relative delta error")
    handles = [Line2D([], [], color=COLOURS[k], linewidth=3 if k != "perfect" else 1,
                      linestyle="--" if k == "perfect" else "-", label=text) for k, text in LEGEND]
    fig.legend(handles=handles, loc="outside lower center", ncol=4 if width >= 12 else 3, fontsize=8, frameon=False)
    _save(fig, path)


def delta_tile(delta: np.ndarray, mask: np.ndarray, scale: float) -> np.ndarray:
    """(H, W, 3) float RGB in [0, 1] of a delta: red where it darkens, green
    where it brightens, sqrt(|mean over RGB| / scale); O's pixels grey."""
    d = delta.mean(axis=2) / scale
    tile = np.zeros(d.shape + (3,), np.float32)
    tile[..., 0] = np.sqrt(np.clip(-d, 0, 1))
    tile[..., 1] = np.sqrt(np.clip(d, 0, 1))
    tile[mask] = GREY
    return tile


def _scale(delta: np.ndarray, real: np.ndarray) -> float:
    """The 99.5th percentile of |delta| (mean over RGB) on real pixels; 1 where that is 0."""
    return float(np.percentile(np.abs(delta[real].mean(axis=1)), 99.5)) or 1.0


def _image_grid(rows: list[tuple[str, list[tuple[np.ndarray, str]]]], path: str | Path, caption: str) -> None:
    """Tiles in a grid, a row per (scene, [(RGB tile, title)]), each shown at
    about its pixel size with imshow."""
    Figure = _figure_class()
    h, w = rows[0][1][0][0].shape[:2]
    ncols = max(len(tiles) for _, tiles in rows)
    tile_w = max(w / DPI, 1.6)
    tile_h = tile_w * h / w
    fig = Figure(figsize=(ncols * tile_w, len(rows) * (tile_h + 0.3) + 0.3), dpi=DPI, layout="constrained")
    axes = fig.subplots(len(rows), ncols, squeeze=False)
    for axes_row, (scene, tiles) in zip(axes, rows):
        for i, ax in enumerate(axes_row):
            ax.set_xticks([])
            ax.set_yticks([])
            if i >= len(tiles):
                ax.set_axis_off()
                continue
            tile, title = tiles[i]
            ax.imshow(tile, interpolation="nearest", vmin=0.0, vmax=1.0)
            ax.set_title(title, fontsize=7)
        axes_row[0].set_ylabel(scene, fontsize=9)
    fig.suptitle(caption, fontsize=9)
    _save(fig, path)


def delta_figure(results: list[dict], path: str | Path) -> None:
    """Rows: scenes; columns: the deltas of DELTA_COLUMNS that the results hold
    (one scale per scene: the reference's |delta| at its 99.5th percentile)."""
    rows = []
    for res in results:
        imgs = res["_images"]
        mask = imgs["mask"]
        scale = _scale(imgs["reference"], ~mask)
        tiles = []
        for c in (c for c in DELTA_COLUMNS if c in imgs):
            label = c
            if c.startswith("dir equal"):
                kind = c.split()[2]
                label = f"dir {res['dir_equal_time_vpls'][kind]} (= dlpv {kind} ms)"
            tiles.append((delta_tile(imgs[c], mask, scale), label))
        rows.append((res["scene"], tiles))
    _image_grid(rows, path, "delta: red darker, green brighter (sqrt scale, one per scene); O grey")


def parts_figure(results: list[dict], path: str | Path) -> None:
    """Rows: scenes; columns: O's own bounce (run - run with O black) and the
    bounce O removes or blocks (run with O black - its direct delta), for the
    reference, dlpv_sm, dir and dvct (one scale per scene: the reference's removed
    bounce at its 99.5th percentile)."""
    rows = []
    for res in results:
        mask = res["_images"]["mask"]
        parts = res["_parts"]
        dir_key = next(k for k in parts if k.startswith("dir "))
        scale = _scale(parts["reference"][1], ~mask)
        tiles = [(delta_tile(parts[key][which], mask, scale), f"{key}:\n{what}")
                 for which, what in ((0, "O's own bounce"), (1, "bounce O removes/blocks"))
                 for key in ("reference", "dlpv_sm", dir_key, "dvct") if key in parts]
        rows.append((res["scene"], tiles))
    _image_grid(rows, path, "delta parts: red darker, green brighter (sqrt scale, one per scene); O grey")
