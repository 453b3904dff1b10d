"""Figures of a finished sweep, from its Parquet table (no recomputation), and the worst
samples re-simulated on demand with their full trajectories.

    plots/ecdf_pos_ultimate.png        ECDF of pos_ultimate per variant
    plots/success_vs_parameters.png    success rate against each sampled value (binned, 95 % Wilson bars)
    plots/heatmap_<a>__<b>.png         success rate and median pos_ultimate over two grid entries
    worst/<variant>_sample<i>/         metrics.json, trajectory.npz and the figures of one run
"""

from __future__ import annotations

import json
import math
from functools import partial
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

import jaxquad as jq
from jaxquad import runs
from jaxquad.plots import fixed_margins, save_figure
from jaxquad.sweep import storage
from jaxquad.sweep.columns import MODE_WORDS, channel_name, entry_columns, paths_text, unit
from jaxquad.sweep.loading import load_config
from jaxquad.sweep.sampling import sample_one
from jaxquad.sweep.summary import wilson
from jaxquad.sweep.variants import with_variant

MAX_LEVELS = 12  # a column with at most this many distinct values is plotted per value, else in bins
BINS = 10


def ecdf(data: dict[str, np.ndarray], variants: list[str], threshold: float) -> Figure:
    """Empirical CDF of pos_ultimate per variant (log scale), with the success threshold."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name in variants:
        x = np.sort(data["pos_ultimate"][data["variant"] == name])
        ax.step(np.maximum(x, 1e-6), np.arange(1, x.size + 1) / x.size, where="post", label=f"{name} (n = {x.size})")
    ax.axvline(threshold, color="k", ls=":", lw=1, label=f"success bound {threshold} m")
    ax.set_xscale("log")
    ax.set_xlabel("pos_ultimate (m): max |e_p| over the last 5 s")
    ax.set_ylabel("fraction of samples <=")
    ax.set_ylim(0, 1.01)
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def _binned(x: np.ndarray, success: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str] | None]:
    """Bin centres, success rates and (2, k) Wilson error bars; labels for categorical x."""
    labels = None
    if x.dtype.kind in "OUS":
        labels = sorted(set(x.tolist()))
        keys = np.asarray([labels.index(v) for v in x])
        centres = np.arange(len(labels), dtype=float)
    else:
        levels = np.unique(x)
        if levels.size <= MAX_LEVELS:
            keys, centres = np.searchsorted(levels, x), levels.astype(float)
        else:
            edges = np.linspace(x.min(), x.max(), BINS + 1)
            keys = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, BINS - 1)
            centres = 0.5 * (edges[1:] + edges[:-1])
    rates, bars = [], []
    for k in range(centres.size):
        hits = success[keys == k]
        low, high = wilson(int(hits.sum()), int(hits.size))
        rate = hits.mean() if hits.size else math.nan
        rates.append(rate)
        bars.append((rate - low, high - rate) if hits.size else (0.0, 0.0))
    return centres, np.asarray(rates), np.maximum(np.asarray(bars).T, 0.0), labels


def column_labels(config, columns: list[str]) -> dict[str, tuple[str, str]]:
    """Per result column of a sweep ``config``: (panel title, x-axis label). Per-channel
    columns (``d_scale_x``) are named by their channel, and entries restricted to some scenarios
    say so in the title."""
    known = entry_columns(config)
    labels = {}
    for column in columns:
        if column not in known:
            labels[column] = (column, column)
            continue
        entry, k = known[column]
        only = "" if entry.scenarios is None else f" (scenario {', '.join(entry.scenarios)} only)"
        what = f"{MODE_WORDS[entry.mode]} {paths_text(entry.paths)}"
        units = "" if entry.mode == "scale" else unit(entry.paths[0], k)  # a factor has none
        suffix = f" ({units})" if units else ""
        if k is not None:
            name = channel_name(entry.paths[0], k)
            labels[column] = (f"{entry.column}, channel {name}{only}", f"{what} [{name}]{suffix}")
        else:
            labels[column] = (f"{column}{only}", f"{what}{suffix}")
    return labels


def success_vs_parameters(
    data: dict[str, np.ndarray],
    variants: list[str],
    columns: list[str],
    labels: dict[str, tuple[str, str]] | None = None,
) -> Figure:
    """One panel per sampled column: the success rate per bin and variant, 95 % Wilson bars.
    ``labels`` maps a column to its (panel title, x-axis label) (:func:`column_labels`); a
    column without one is titled by its name."""
    labels = labels or {}
    cols = min(4, len(columns))
    rows = math.ceil(len(columns) / cols)
    # at least 6.5 in wide: the title is as long as that
    fig, axes = plt.subplots(rows, cols, figsize=(max(4 * cols, 6.5), 3.3 * rows), squeeze=False)
    for ax, column in zip(axes.flat, columns, strict=False):
        for j, name in enumerate(variants):
            keep = data["variant"] == name
            x = data[column][keep]
            ok = np.ones(x.shape, bool) if x.dtype.kind in "OUS" else ~np.isnan(x)
            if not ok.any():
                continue
            centres, rates, bars, categories = _binned(x[ok], data["success"][keep][ok])
            shift = (j - (len(variants) - 1) / 2) * (0.08 if categories else 0.0)
            style = {"ls": "none"} if categories else {"lw": 1}
            ax.errorbar(centres + shift, rates, yerr=bars, marker="o", ms=3, capsize=2, label=name, **style)
            if categories:
                ax.set_xticks(np.arange(len(categories)), categories)
        title, xlabel = labels.get(column, (column, column))
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(xlabel, fontsize=8)
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(columns) :]:
        ax.set_visible(False)
    for ax in axes[:, 0]:
        ax.set_ylabel("success rate")
    handles, names = axes[0, 0].get_legend_handles_labels()
    height = fig.get_figheight()
    fig.suptitle("success rate against each sampled value (95 % Wilson intervals)", y=1 - 0.1 / height)
    fig.legend(handles, names, loc="upper center", ncol=len(variants), fontsize=8,
               bbox_to_anchor=(0.5, 1 - 0.4 / height))  # fmt: skip
    fixed_margins(fig, rows, cols, left=0.65, right=0.15, top=0.95, bottom=0.5, across=0.45, down=0.75)
    return fig


def heatmap(data: dict[str, np.ndarray], variants: list[str], a: dict, b: dict) -> Figure:
    """Success rate and median pos_ultimate over the cells of two grid entries, per variant."""
    fig, axes = plt.subplots(2, len(variants), figsize=(3.6 * len(variants) + 1, 6.4), squeeze=False)
    for j, name in enumerate(variants):
        keep = data["variant"] == name
        rate = np.full((len(a["values"]), len(b["values"])), np.nan)
        median = np.full_like(rate, np.nan)
        for r, va in enumerate(a["values"]):
            for c, vb in enumerate(b["values"]):
                cell = keep & (data[a["column"]] == va) & (data[b["column"]] == vb)
                if cell.any():
                    rate[r, c] = data["success"][cell].mean()
                    median[r, c] = np.median(data["pos_ultimate"][cell])
        for row, (grid, label, cmap) in enumerate(
            (
                (rate, "success rate", "RdYlGn"),
                (np.log10(np.maximum(median, 1e-6)), "log10 median pos_ultimate", "magma"),
            )
        ):
            ax = axes[row, j]
            image = ax.imshow(grid, origin="lower", aspect="auto", cmap=cmap, vmin=0 if row == 0 else None,
                              vmax=1 if row == 0 else None)  # fmt: skip
            for (r, c), v in np.ndenumerate(grid):
                shade = "w" if image.norm(v) < 0.35 else "k"
                ax.text(c, r, f"{v:.2f}", ha="center", va="center", fontsize=7, color=shade)
            ax.set_xticks(range(len(b["values"])), [str(v) for v in b["values"]], fontsize=7)
            ax.set_yticks(range(len(a["values"])), [str(v) for v in a["values"]], fontsize=7)
            ax.set_xlabel(b["column"])
            ax.set_ylabel(a["column"])
            ax.set_title(f"{name}: {label}", fontsize=9)
            fig.colorbar(image, ax=ax, shrink=0.8)
    fig.tight_layout()
    return fig


def write_plots(out: str | Path) -> list[Path]:
    """Every sweep figure into out/plots from results.parquet; returns the paths."""
    out = Path(out)
    manifest = storage.read_manifest(out)
    config = load_config(manifest["config"])
    variants = config.variants
    sampled = list(manifest["columns"])
    data = storage.read_columns(out, ["variant", "success", "pos_ultimate", *sampled])
    folder = out / "plots"
    folder.mkdir(exist_ok=True)
    figures = {
        "ecdf_pos_ultimate": ecdf(data, variants, 0.05),
        "success_vs_parameters": success_vs_parameters(data, variants, sampled, column_labels(config, sampled)),
    }
    grid = config.grid_entries
    if len(grid) >= 2:
        a, b = ({"column": "scenario" if e.path == "scenario" else e.column, "values": e.values} for e in grid[:2])
        figures[f"heatmap_{a['column']}__{b['column']}"] = heatmap(data, variants, a, b)
    paths = []
    for name, fig in figures.items():
        path = folder / f"{name}.png"
        storage.atomic_write(path, partial(save_figure, fig))
        paths.append(path)
    return paths


def worst_samples(out: str | Path, k: int, variants: list[str] | None = None) -> dict[str, list[int]]:
    """Per variant (default all), the k samples with the largest pos_ultimate (diverged first)."""
    data = storage.read_columns(Path(out), ["sample", "variant", "pos_ultimate", "diverged"])
    picks = {}
    for name in variants or storage.read_manifest(out)["config"]["variants"]:
        rows = np.flatnonzero(data["variant"] == name)
        order = np.lexsort((-data["pos_ultimate"][rows], ~data["diverged"][rows]))
        picks[name] = [int(data["sample"][rows[i]]) for i in order[:k]]
    return picks


def resimulate_worst(out: str | Path, k: int, variants: list[str] | None = None) -> list[dict]:
    """Re-simulate the k worst samples of each variant (default all) with their trajectories; writes
    out/worst/<variant>_sample<i>/ and out/worst/worst.json (table against re-simulated metrics)."""
    out = Path(out)
    config = load_config(storage.read_manifest(out)["config"])
    table = storage.read_columns(out, ["sample", "variant", "pos_ultimate", "success"])
    n = config.horizon.n_steps
    save_every = next(s for s in (10, 5, 4, 2, 1) if n % s == 0)
    records = []
    for variant, indices in worst_samples(out, k, variants).items():
        for index in indices:
            params = with_variant(sample_one(config, index), variant)
            metrics, traj = jq.simulate(params, config.horizon, save_every)
            folder = out / "worst" / f"{variant}_sample{index}"
            record = runs.save(folder, metrics, traj, params, f"{config.name}: sample {index}, {variant}")
            row = np.flatnonzero((table["sample"] == index) & (table["variant"] == variant))[0]
            records.append({
                "variant": variant, "sample": index, "folder": str(folder.relative_to(out)),
                "pos_ultimate_table": float(table["pos_ultimate"][row]),
                "pos_ultimate_resimulated": record["pos_ultimate"], "success": bool(table["success"][row]),
            })  # fmt: skip
    text = json.dumps(records, indent=2) + "\n"
    (out / "worst").mkdir(exist_ok=True)
    storage.atomic_write(out / "worst" / "worst.json", lambda p: p.write_text(text))
    return records
