"""The tuner's report: gain sets compared on held-out samples, and its figures.

Held-out samples come from sweep configs with their seed changed (``robust.toml`` with a new
seed: the training distribution; a wider config: generalisation), one scenario at a time.
"""

from __future__ import annotations

from functools import partial

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from tqdm.auto import tqdm  # noqa: E402

from jaxquad.params import Gains  # noqa: E402
from jaxquad.rollout import Horizon  # noqa: E402
from jaxquad.sweep.config import SweepConfig, load_config  # noqa: E402
from jaxquad.sweep.sampling import make_sampler  # noqa: E402
from jaxquad.sweep.summary import wilson  # noqa: E402
from jaxquad.tune.objective import batch_metrics  # noqa: E402

CHUNK = 256


def held_out(config: SweepConfig, scenario: str, seed: int) -> SweepConfig:
    """``config`` with the scenario fixed and another seed (samples never seen in training)."""
    data = config.to_dict()
    data["seed"] = seed
    data["sample"] = [e for e in data.get("sample", []) if e["path"] != "scenario"]
    data["sample"].insert(0, {"path": "scenario", "dist": "fixed", "value": scenario})
    return load_config(data)


@partial(jax.jit, static_argnames=("horizon", "in_axes_leaves", "treedef"))
def _metrics(gains: Gains, params, horizon: Horizon, in_axes_leaves, treedef):
    in_axes = jax.tree.unflatten(treedef, in_axes_leaves)
    return batch_metrics(gains, params, in_axes, horizon, remat=False)


def evaluate(gain_sets: dict[str, Gains], config: SweepConfig, n: int, dtype: str, progress: bool = True) -> dict:
    """Per gain set: success rate with its 95 % Wilson interval, mean and p95 of pos_rmse and
    pos_ultimate, mean sat_fraction, diverged count, and the raw pos_ultimate values."""
    sampler = make_sampler(config, dtype)
    axes = sampler.in_axes
    leaves, treedef = jax.tree.flatten(axes, is_leaf=lambda x: x is None)
    columns: dict[str, dict[str, list]] = {name: {} for name in gain_sets}
    for start in tqdm(range(0, n, CHUNK), desc=f"held-out {config.name}", disable=not progress):
        params, _ = sampler.params(sampler.draw(np.arange(start, min(n, start + CHUNK))))
        for name, gains in gain_sets.items():
            m = _metrics(gains, params, config.horizon, tuple(leaves), treedef)
            for key in ("success", "diverged", "pos_rmse", "pos_ultimate", "sat_fraction"):
                columns[name].setdefault(key, []).append(np.asarray(getattr(m, key)))
    out = {}
    for name, cols in columns.items():
        c = {k: np.concatenate(v) for k, v in cols.items()}
        k = int(c["success"].sum())
        low, high = wilson(k, n)
        out[name] = {
            "n": n, "success_rate": k / n, "success_ci95": [low, high], "diverged": int(c["diverged"].sum()),
            "pos_rmse_mean": float(np.mean(c["pos_rmse"])), "pos_rmse_p95": float(np.percentile(c["pos_rmse"], 95)),
            "pos_ultimate_mean": float(np.mean(c["pos_ultimate"])),
            "pos_ultimate_p95": float(np.percentile(c["pos_ultimate"], 95)),
            "sat_fraction_mean": float(np.mean(c["sat_fraction"])),
            "pos_ultimate_values": c["pos_ultimate"].tolist(),
        }  # fmt: skip
    return out


def learning_curve(history: list[dict]) -> Figure:
    """Objective, gradient norm and validation success rate against the step."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    steps = [h["step"] for h in history]
    axes[0].semilogy(steps, [h["objective"] for h in history], "C0")
    axes[0].set_ylabel("objective (training batch)")
    axes[1].semilogy(steps, [h["grad_norm"] for h in history], "C1")
    axes[1].set_ylabel("gradient norm")
    rows = [h for h in history if "validation_success" in h]
    axes[2].plot(steps, [h["train_success"] for h in history], "C2", label="training batch")
    axes[2].plot([h["step"] for h in rows], [h["validation_success"] for h in rows], "C3o-", label="validation")
    axes[2].set_ylabel("success rate")
    axes[2].set_xlabel("Adam step")
    axes[2].legend()
    fig.suptitle("gradient tuning")
    return fig


def objective_vs_rollouts(curves: dict[str, tuple[list[int], list[float]]]) -> Figure:
    """Best objective so far against rollouts spent, for each method."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, (rollouts, best) in curves.items():
        ax.semilogy(rollouts, best, label=name, drawstyle="steps-post")
    ax.set_xlabel("rollouts (20 s simulations of one sample)")
    ax.set_ylabel("best objective on the training batch")
    ax.legend()
    ax.grid(alpha=0.3)
    return fig


def ecdf(results: dict[str, dict], title: str, threshold: float = 0.05) -> Figure:
    """ECDF of pos_ultimate per gain set on held-out samples."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, r in results.items():
        x = np.sort(np.asarray(r["pos_ultimate_values"]))
        ax.step(x, np.arange(1, x.size + 1) / x.size, where="post", label=f"{name} ({100 * r['success_rate']:.1f} %)")
    ax.axvline(threshold, color="k", ls=":", lw=1, label="success bound")
    ax.set_xscale("log")
    ax.set_xlabel("pos_ultimate (m)")
    ax.set_ylabel("fraction of samples")
    ax.set_title(title)
    ax.legend(fontsize=8)
    return fig
