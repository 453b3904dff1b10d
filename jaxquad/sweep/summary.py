"""Summary of a finished sweep, per variant: success rate with its 95 % Wilson interval,
statistics of the main metrics, divergences and throughput; as a dict, a printed table,
``summary.json`` and ``summary.md``. Built from the Parquet files alone."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from jaxquad.sweep import storage

Z95 = 1.959963984540054  # standard normal quantile of 0.975
STAT_METRICS = ("pos_rmse", "pos_ultimate", "yaw_ultimate", "sat_fraction")
STATS = ("mean", "median", "p95", "p99", "max")


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % for the default z)."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def _rate(success: np.ndarray) -> dict:
    k, n = int(np.sum(success)), int(success.size)
    low, high = wilson(k, n)
    return {"n": n, "successes": k, "success_rate": k / n if n else math.nan, "success_ci95": [low, high]}


def _stats(x: np.ndarray) -> dict:
    x = x[np.isfinite(x)]
    if not x.size:
        return dict.fromkeys(STATS, math.nan)
    p50, p95, p99 = np.percentile(x, [50, 95, 99])
    return {
        "mean": float(np.mean(x)),
        "median": float(p50),
        "p95": float(p95),
        "p99": float(p99),
        "max": float(x.max()),
    }


def throughput(metas: list[dict]) -> dict:
    """Rates over every chunk after each process's first (which compiled), falling back to all
    chunks (and saying so). A partly filled chunk runs at the full chunk's shape, so it counts its
    real runs over its whole time: the padding costs what it costs. The compile time is what the
    first chunks took beyond the steady rate per run flown (padding included)."""
    steady = [m for m in metas if not m["first_in_process"]] or metas
    seconds = sum(m["wall_s"] for m in steady)

    def flown(m: dict) -> float:  # runs on the devices, padding included
        return m.get("size", m["samples"]) * m["runs"] / m["samples"]

    per_run = seconds / sum(flown(m) for m in steady)
    compile_s = sum(m["wall_s"] - per_run * flown(m) for m in metas if m["first_in_process"])
    return {
        "samples_per_s": sum(m["samples"] for m in steady) / seconds,
        "runs_per_s": sum(m["runs"] for m in steady) / seconds,
        "sample_steps_per_s": sum(m["runs"] * m["steps"] for m in steady) / seconds,
        "measured_chunks": len(steady),
        "includes_compile": all(m["first_in_process"] for m in steady),
        "includes_padding": any(m["samples"] < m.get("size", m["samples"]) for m in steady),
        "compile_s": max(compile_s, 0.0) if steady != metas else None,
        "wall_s_all_chunks": sum(m["wall_s"] for m in metas),
        "devices": metas[-1]["devices"],
        "platform": metas[-1]["platform"],
    }


def summarize(out: str | Path) -> dict:
    """The summary of the sweep in ``out`` from its manifest, results.parquet and chunk timings."""
    manifest = storage.read_manifest(out)
    config = manifest["config"]
    wanted = ["variant", "scenario", "success", "diverged", "blowup", *STAT_METRICS]
    columns = storage.read_columns(out, wanted)
    rates, per_variant = throughput(storage.chunk_meta(out)), {}
    for name in config["variants"]:
        rows = columns["variant"] == name
        entry = _rate(columns["success"][rows])
        entry["diverged"] = int(np.sum(columns["diverged"][rows]))
        entry["blowup"] = int(np.sum(columns["blowup"][rows]))
        entry["metrics"] = {m: _stats(columns[m][rows]) for m in STAT_METRICS}
        entry["by_scenario"] = {
            s: _rate(columns["success"][rows & (columns["scenario"] == s)])
            for s in sorted(set(columns["scenario"][rows]))
        }
        per_variant[name] = entry
    return {
        "name": config["name"],
        "config_hash": manifest["config_hash"],
        "n_samples": config["n_samples"],
        "preset": config["preset"],
        "dtype": config["dtype"],
        "T": config["T"],
        "dt": config["dt"],
        "thresholds": "success: not diverged, pos_ultimate <= thresholds.pos_success and yaw_ultimate <= "
        "thresholds.yaw_success over the last thresholds.ultimate_window (preset: 0.05 m, 0.05 rad, 5 s)",
        "variants": per_variant,
        "throughput": rates,
    } | _kernel(out, rates["sample_steps_per_s"])


def _kernel(out: Path, rate: float) -> dict:
    """{"kernel": the figure of kernel.json, "throughput_of_kernel": the sweep's share of it} when
    the sweep measured the kernel beside it (``jaxquad sweep --kernel``), else {}."""
    figure = storage.read_kernel(out)
    return {} if figure is None else {"kernel": figure, "throughput_of_kernel": rate / figure["sample_steps_per_s"]}


def _pct(x: float) -> str:
    return f"{100 * x:.1f}"


def _row(name: str, v: dict) -> list[str]:
    low, high = v["success_ci95"]
    m = v["metrics"]
    return [
        name, str(v["n"]), f"{_pct(v['success_rate'])} %", f"[{_pct(low)}, {_pct(high)}]", str(v["diverged"]),
        f"{m['pos_rmse']['median']:.3g}", f"{m['pos_ultimate']['median']:.3g}", f"{m['pos_ultimate']['p95']:.3g}",
        f"{m['pos_ultimate']['max']:.3g}", f"{m['yaw_ultimate']['p95']:.3g}", f"{m['sat_fraction']['mean']:.3g}",
    ]  # fmt: skip


HEADER = [
    "variant", "n", "success", "95% CI", "diverged", "pos_rmse med", "pos_ult med", "pos_ult p95", "pos_ult max",
    "yaw_ult p95", "sat mean",
]  # fmt: skip


def _throughput_line(s: dict) -> str:
    t = s["throughput"]
    notes = [w for w, flag in (("compile", t["includes_compile"]), ("padding", t["includes_padding"])) if flag]
    note = f" (includes {' and '.join(notes)})" if notes else ""
    return (
        f"throughput{note}: {t['samples_per_s']:.3g} samples/s x {len(s['variants'])} variants = "
        f"{t['runs_per_s']:.3g} runs/s = {t['sample_steps_per_s']:.3g} sample-steps/s "
        f"on {t['devices']} {t['platform']} device(s)"
        + (f", compile {t['compile_s']:.1f} s" if t.get("compile_s") is not None else "")
        + _kernel_line(s)
    )


def _kernel_line(s: dict) -> str:
    """The line under the throughput that gives its share of the kernel's figure, when measured."""
    if "kernel" not in s:
        return ""
    k = s["kernel"]
    return (
        f"\n  = {100 * s['throughput_of_kernel']:.0f} % of the kernel's {k['sample_steps_per_s']:.3g} sample-steps/s "
        f"measured in this run ({k['dtype']}, batch {k['batch']}, T = {k['T']:g} s, on {k['devices']} device(s); "
        f"{k['before']:.3g} before the sweep, {k['after']:.3g} after)"
    )


def format_table(s: dict) -> str:
    """The summary as a plain-text table (what the CLI prints)."""
    rows = [HEADER] + [_row(k, v) for k, v in s["variants"].items()]
    widths = [max(len(r[i]) for r in rows) for i in range(len(HEADER))]
    lines = [f"sweep {s['name']}: {s['n_samples']} samples, {s['dtype']}, T = {s['T']} s, dt = {s['dt']} s"]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    lines.append(_throughput_line(s))
    return "\n".join(lines)


def markdown(s: dict) -> str:
    """summary.md: the table, the per-scenario success rates and every statistic."""
    lines = [
        f"# Sweep `{s['name']}`",
        "",
        f"{s['n_samples']} samples, preset {s['preset']}, {s['dtype']}, T = {s['T']} s, dt = {s['dt']} s, "
        f"config hash `{s['config_hash'][:12]}`. {s['thresholds']}; 95 % Wilson intervals.",
        "",
        "| " + " | ".join(HEADER) + " |",
        "|" + " --- |" * len(HEADER),
    ]
    lines += ["| " + " | ".join(_row(k, v)) + " |" for k, v in s["variants"].items()]
    lines += [
        "",
        _throughput_line(s),
        "",
        "## Success by scenario",
        "",
        "| variant | scenario | n | success | 95% CI |",
    ]
    lines.append("| --- | --- | --- | --- | --- |")
    for name, v in s["variants"].items():
        for scenario, r in v["by_scenario"].items():
            low, high = r["success_ci95"]
            lines.append(
                f"| {name} | {scenario} | {r['n']} | {_pct(r['success_rate'])} % | [{_pct(low)}, {_pct(high)}] |"
            )
    lines += ["", "## Statistics", "", "| variant | metric | " + " | ".join(STATS) + " |"]
    lines.append("| --- | --- |" + " --- |" * len(STATS))
    for name, v in s["variants"].items():
        for metric, stats in v["metrics"].items():
            lines.append(f"| {name} | {metric} | " + " | ".join(f"{stats[k]:.4g}" for k in STATS) + " |")
    return "\n".join(lines) + "\n"


def write_summary(out: str | Path) -> dict:
    """Write summary.json and summary.md into ``out``; returns the summary."""
    out = Path(out)
    s = summarize(out)
    storage.atomic_write(out / "summary.json", lambda p: p.write_text(json.dumps(s, indent=2) + "\n"))
    storage.atomic_write(out / "summary.md", lambda p: p.write_text(markdown(s)))
    return s
