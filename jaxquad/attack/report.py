"""Outputs of ``jaxquad attack`` (host-side): the worst disturbances as plain disturbance files,
their replays (metrics, trajectory, figures), the search curves and ``report.json``."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

import jaxquad as jq
from jaxquad import runs, runtime
from jaxquad.attack.family import Bounds, to_disturbance
from jaxquad.attack.search import Result
from jaxquad.io import run_io
from jaxquad.io.disturbance_io import load_disturbance, save_disturbance
from jaxquad.model.params import Params
from jaxquad.plots import save_figure


def save_member(result: Result, bounds: Bounds, path: Path, header: str) -> None:
    """Write the best member of a search as a disturbance file."""
    best = jax.tree.map(lambda x: jnp.asarray(x, bounds.D.dtype), result.best)
    save_disturbance(to_disturbance(best, bounds), path, header=header)


def replay(params: Params, path: Path, horizon: jq.Horizon, out: Path | None, title: str, save_every: int) -> dict:
    """Run ``params`` under the disturbance file ``path`` as ``jaxquad simulate --disturbance``
    does; with ``out``, also write metrics.json, trajectory.npz and the figures there."""
    dtype = str(params.plant.m.dtype)
    replayed = jq.set_path(params, "disturbance", load_disturbance(path, dtype=dtype))
    if out is None:
        return run_io.metrics_dict(jq.simulate_metrics(replayed, horizon))
    metrics, traj = jq.simulate(replayed, horizon, save_every)
    return runs.save(out, metrics, traj, replayed, title)


def method_record(result: Result, replayed: dict, surrogate: str, file: str) -> dict:
    """report.json entry of one method: the replayed metrics of its worst case and its cost."""
    best_so_far = np.maximum.accumulate(result.pos_ultimate_history.max(axis=1))
    return {
        "pos_ultimate": replayed["pos_ultimate"],
        "pos_ultimate_search": result.pos_ultimate,
        "pos_rmse": replayed["pos_rmse"],
        "pos_max": replayed["pos_max"],
        "sat_fraction": replayed["sat_fraction"],
        "diverged": replayed["diverged"],
        "success": replayed["success"],
        surrogate: replayed[surrogate],
        "rollouts": result.rollouts,
        "wall_s": result.wall_s,
        "compile_s": result.compile_s,
        "seconds_per_rollout": result.seconds_per_rollout,
        "best_so_far": best_so_far.tolist(),
        "surrogate_history": result.surrogate_history.tolist(),
        "file": file,
    }


def search_figure(gradient: Result, random: Result, title: str) -> Figure:
    """Best pos_ultimate found against rollouts used, both methods (whole-number rollout ticks)."""
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    for result in (gradient, random):
        per_batch = result.pos_ultimate_history.max(axis=1)
        used = np.arange(1, len(per_batch) + 1) * result.pos_ultimate_history.shape[1]
        ax.plot(used, np.maximum.accumulate(per_batch), marker=".", label=result.method, drawstyle="steps-post")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("rollouts (simulations of one disturbance)")
    ax.set_ylabel("worst pos_ultimate found (m)")
    ax.set_title(title)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def curve_figure(gradient: Result, random: Result, out: Path, title: str) -> None:
    """Write :func:`search_figure` to ``out/search.png``."""
    save_figure(search_figure(gradient, random, title), out / "search.png")


def write_report(out: Path, report: dict) -> None:
    """report.json, with what ran it (platform, devices, compilation cache)."""
    (out / "report.json").write_text(json.dumps(report | {"runtime": runtime.describe()}, indent=2) + "\n")


def table(report: dict) -> str:
    """The comparison as a Markdown table."""
    lines = [
        "| gains | method | pos_ultimate (m) | rollouts | wall (s) | compile (s) | s / rollout |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for label, run in report["runs"].items():
        for method in ("gradient", "random"):
            r = run[method]
            lines.append(
                f"| {label} | {method} | {r['pos_ultimate']:.4g} | {r['rollouts']} | {r['wall_s']:.1f} "
                f"| {r['compile_s']:.1f} | {r['seconds_per_rollout']:.3g} |"
            )
    ratios = ", ".join(f"{label}: {run['ratio']:.3g}" for label, run in report["runs"].items())
    return "\n".join(lines) + f"\n\ngradient / random worst pos_ultimate: {ratios}\n"
