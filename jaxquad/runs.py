"""Single runs on disk: what ``jaxquad simulate`` writes for one run (metrics.json, trajectory.npz
and seven figures) and the paper's reproduction, both scenarios under both presets
(``jaxquad reproduce``). Host-side, above the pure core."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import jax
import numpy as np

from jaxquad import plots
from jaxquad.io import run_io
from jaxquad.model import closed_loop
from jaxquad.model.disturbance import Disturbance
from jaxquad.model.params import Gains, Params
from jaxquad.model.presets import PRESETS, SCENARIOS, build_params
from jaxquad.model.validation import check_horizon, check_params
from jaxquad.sim.compiled import DEFAULT_HORIZON, simulate_timed
from jaxquad.sim.metrics import Metrics
from jaxquad.sim.rollout import Horizon, Trajectory

SUMMARY_KEYS = ("pos_rmse", "pos_ultimate", "yaw_ultimate", "pos_max", "sat_fraction", "diverged", "success")
COMPARISON_KEYS = SUMMARY_KEYS + ("kappa", "kappa_prime", "C", "bound_holds_kappa", "bound_holds_kappa_prime", "run_s")
PAPER_FIGURES = {
    "A": {"trajectory_3d": "fig01_3d", "position": "fig02_position", "attitude": "fig03_attitude",
          "inputs": "fig04_inputs", "observer": "fig05_observer"},
    "B": {"trajectory_3d": "fig06_3d", "position": "fig07_position", "attitude": "fig08_attitude",
          "inputs": "fig09_inputs", "observer": "fig10_observer"},
}  # fmt: skip


def save(
    out: str | Path,
    metrics: Metrics,
    traj: Trajectory,
    params: Params,
    title: str,
    names: dict[str, str] | None = None,
    extra: dict | None = None,
) -> dict:
    """Write a run's metrics.json (with ``extra``), trajectory.npz and figures (renamed by ``names``)
    into ``out``; returns the metrics record."""
    record = run_io.write_run(out, metrics, traj, params, extra=extra)
    plots.save_run_figures(run_io.trajectory_arrays(traj, params), record, out, title, names)
    return record


# bytes of a saved point per state value: the state, the outputs (about as many values again),
# the Lyapunov functions and XLA's copy of the stacked result on its way to the host
_BYTES_FACTOR = 4
MEMORY_SHARE = 0.8  # of the machine's memory a run's trajectory may take


def machine_memory() -> int:
    """Physical memory of this machine in bytes."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def check_memory(params: Params, horizon: Horizon, save_every: int) -> None:
    """Raise ``ValueError`` when the trajectory kept (every ``save_every``-th of the N + 1
    points) would not fit in ``MEMORY_SHARE`` of the machine's memory (an estimate)."""
    n = check_horizon(horizon.T, horizon.dt, save_every)
    itemsize = np.dtype(jax.tree.leaves(params)[0].dtype).itemsize
    need = (n // save_every + 1) * closed_loop.STATE_SIZE * itemsize * _BYTES_FACTOR
    have = machine_memory()
    if need > MEMORY_SHARE * have:
        raise ValueError(
            f"T = {horizon.T!r} s at dt = {horizon.dt!r} s with save_every = {save_every}: the trajectory needs about "
            f"{need / 2**30:.3g} GiB, more than {MEMORY_SHARE:.0%} of this machine's {have / 2**30:.3g} GiB; "
            "shorten T or raise --save-every"
        )


def simulate(
    params: Params,
    out: str | Path,
    horizon: Horizon = DEFAULT_HORIZON,
    save_every: int = 10,
    title: str = "",
    names: dict[str, str] | None = None,
) -> dict:
    """Check, compile and run ``params`` (timed apart) and :func:`save` the run into ``out``; the
    record holds the metrics, compile_s and run_s."""
    check_params(params)
    check_memory(params, horizon, save_every)
    metrics, traj, timing = simulate_timed(params, horizon, save_every)
    return save(out, metrics, traj, params, title, names, extra=timing)


def reproduce(
    out: str | Path,
    horizon: Horizon = DEFAULT_HORIZON,
    dtype: str = "float64",
    *,
    gains: Gains | None = None,
    disturbance: Disturbance | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> dict[str, dict]:
    """Scenarios A and B under both presets into ``out/<scenario>_<preset>/`` (the paper's Figures
    1-10 as fig01...fig10) and ``out/comparison.md``; returns the records by run name."""
    out = Path(out)
    runs = {}
    for preset in PRESETS:
        for scenario in SCENARIOS:  # every run checked before the first is compiled
            params = build_params(preset, scenario, dtype, gains=gains, disturbance=disturbance, overrides=overrides)
            check_params(params)
            check_memory(params, horizon, 10)
            runs[scenario, preset] = params
    records = {}
    for (scenario, preset), params in runs.items():
        title = f"scenario {scenario}, {preset}"
        records[f"{scenario}_{preset}"] = simulate(params, out / f"{scenario}_{preset}", horizon, 10, title,
                                                   PAPER_FIGURES[scenario])  # fmt: skip
    (out / "comparison.md").write_text(comparison_table(records, dtype, horizon))
    return records


def format_value(value: Any) -> str:
    """A metric as printed: floats to 4 significant digits."""
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def comparison_table(records: dict[str, dict], dtype: str, horizon: Horizon) -> str:
    """comparison.md: one row per run of :func:`reproduce`."""
    keys = COMPARISON_KEYS
    lines = [
        f"# Scenarios A and B under both presets ({dtype}, T = {horizon.T} s, dt = {horizon.dt} s)",
        "",
        "Figures 1-5 of the paper: `A_<preset>/fig01..05_*.png`; Figures 6-10: `B_<preset>/fig06..10_*.png`.",
        "",
        "| run | " + " | ".join(keys) + " |",
        "| --- |" + " --- |" * len(keys),
    ]
    lines += [f"| {name} | " + " | ".join(format_value(r[k]) for k in keys) + " |" for name, r in records.items()]
    return "\n".join(lines) + "\n"
