"""Shared set-up of the benchmark scripts: the machine, a Monte Carlo-like batch, timing.

Every script builds its command line with :func:`parser` and calls :func:`start` (or
:func:`use_host_devices`) before JAX's first computation, so that a batch is split over the cores
as the ``jaxquad`` command line splits it.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import resource
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any


def parser(doc: str, quick: str, repeats: int = 3, smoke: str = "") -> argparse.ArgumentParser:
    """The options every benchmark has: --quick (what it shrinks: ``quick``), --devices, --repeats;
    and, where ``smoke`` says what it shrinks to, --smoke (a tiny run that checks the script runs:
    tests/test_benchmarks.py runs it; its numbers mean nothing)."""
    p = argparse.ArgumentParser(description=doc.splitlines()[0])
    p.add_argument("--quick", action="store_true", help=quick)
    if smoke:
        p.add_argument("--smoke", action="store_true", help=f"{smoke}; only checks that the script runs")
    p.add_argument("--devices", type=int, default=None, help="JAX CPU devices (default: one per core)")
    p.add_argument("--repeats", type=int, default=repeats)
    return p


SMOKE_T = 0.05  # s: the horizon of every --smoke run
SMOKE_SAMPLES = 2  # training and held-out samples of a --smoke tune config


def smoke_tune_config(path: Path, folder: Path) -> Path:
    """A copy of the tune config ``path`` for --smoke runs, written into ``folder``: its train and
    validation sweeps cut to SMOKE_T seconds, SMOKE_SAMPLES samples everywhere, 2 steps."""
    from jaxquad.io import toml_io
    from jaxquad.sweep import load_config
    from jaxquad.tune import load_tune_config

    config = load_tune_config(path)
    data = toml_io.load(path, "tune config")
    for key in ("train", "validation"):
        sweep = load_config(config.resolve(data[key])).to_dict() | {"T": SMOKE_T}
        (folder / f"{key}.toml").write_text(toml_io.dumps(sweep))
        data[key] = f"{key}.toml"
    if "start" in data:
        data["start"] = str(config.resolve(data["start"]).resolve())
    data |= {"steps": 2, "warmup": 0, "checkpoint_every": 1, "validate_every": 1}
    data |= dict.fromkeys(("train_samples", "validation_samples", "report_samples"), SMOKE_SAMPLES)
    (folder / path.name).write_text(toml_io.dumps(data))
    return folder / path.name


def start(args: argparse.Namespace) -> dict[str, Any]:
    """Ask for ``args.devices`` host devices, turn on float64 and print the machine; returns it."""
    use_host_devices(args.devices)
    import jax

    jax.config.update("jax_enable_x64", True)
    info = machine()
    print_machine(info)
    return info


def use_host_devices(n: int | None = None) -> None:
    """``jaxquad.runtime.configure`` as the command line calls it (one CPU device per core unless
    ``n`` or XLA_FLAGS says otherwise), without the persistent cache: benchmarks time compiles."""
    from jaxquad import runtime

    runtime.configure(n, cache=False)


def machine() -> dict[str, Any]:
    """What the numbers were measured on, and under which load."""
    import jax

    model = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            model = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "cpu": model,
        "cores": os.cpu_count(),
        "load_average": os.getloadavg(),
        "python": sys.version.split()[0],
        "jax": jax.__version__,
        "devices": len(jax.devices()),
        "command": " ".join([os.path.basename(sys.executable), *sys.argv]),
        "XLA_FLAGS": os.environ.get("XLA_FLAGS", ""),
    }


def print_machine(info: dict[str, Any]) -> None:
    load = ", ".join(f"{x:.2f}" for x in info["load_average"])
    print(f"# {info['date']}  {info['cpu']}, {info['cores']} cores, {info['devices']} JAX devices, load {load}")
    print(f"# python {info['python']}, jax {info['jax']}; command: {info['command']}")


def peak_rss_mib() -> float:
    """Peak resident memory of this process so far (MiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def monte_carlo_batch(size: int, dtype: str = "float32", scenario: str = "A", seed: int = 0):
    """:func:`jaxquad.sim.kernel.monte_carlo_batch` (imported when called, after :func:`start`)."""
    from jaxquad.sim import kernel

    return kernel.monte_carlo_batch(size, dtype, scenario, seed)


def timed(fn: Callable[[], Any], repeats: int = 3) -> tuple[float, float, Any]:
    """:func:`jaxquad.sim.kernel.timed`: (first call, best of ``repeats`` later calls, result)."""
    from jaxquad.sim import kernel

    return kernel.timed(fn, repeats)


def print_row(headers: list[str], row: list[Any]) -> None:
    """One row of :func:`table`, printed as soon as it is measured."""
    print(table(headers, [row]).splitlines()[-1], flush=True)


def table(headers: list[str], rows: list[list[Any]]) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(headers) + " |", "|" + " --- |" * len(headers)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


FRESH_SEED_OFFSET = 2000  # fresh held-out samples: the sweeps' seeds + this (the tuner's report uses + 1000)


def fresh_held_out(config, gain_sets: dict, n: int) -> dict[str, dict[str, dict]]:
    """``gain_sets`` on ``n`` fresh samples per scenario of a tune config's train and validation
    sweeps (seeds + FRESH_SEED_OFFSET: no training, guard or report sample among them), by
    ``"<train|validation>/<scenario>"`` and gain set: success, its interval, mean pos_rmse, p95
    pos_ultimate, mean sat_fraction."""
    from jaxquad.sweep.loading import load_config
    from jaxquad.tune import report

    keys = ("success_rate", "success_ci95", "pos_rmse_mean", "pos_ultimate_p95", "sat_fraction_mean")
    out = {}
    for label, sweep_path in (("train", config.train), ("validation", config.validation)):
        sweep = load_config(config.resolve(sweep_path))
        for scenario in ("A", "B"):
            held = report.held_out(sweep, scenario, sweep.seed + FRESH_SEED_OFFSET)
            evaluated = report.evaluate(gain_sets, held, n, config.dtype, False)
            out[f"{label}/{scenario}"] = {name: {k: r[k] for k in keys} for name, r in evaluated.items()}
    return out


def fresh_table(fresh: dict[str, dict[str, dict]]) -> str:
    """:func:`fresh_held_out`'s results as a markdown table."""
    rows = [[key, name, f"{100 * r['success_rate']:.2f} %",
             f"[{100 * r['success_ci95'][0]:.1f}, {100 * r['success_ci95'][1]:.1f}]",
             f"{r['pos_rmse_mean']:.4f}", f"{1e3 * r['pos_ultimate_p95']:.3f}", f"{r['sat_fraction_mean']:.3f}"]
            for key, sets in fresh.items() for name, r in sets.items()]  # fmt: skip
    return table(["held out", "gains", "success", "95% CI", "pos_rmse mean (m)", "pos_ult p95 (mm)", "sat"], rows)
