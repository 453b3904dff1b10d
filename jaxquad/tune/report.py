"""The tuner's report: gain sets compared on held-out samples, and its figures.

Held-out samples come from sweep configs with their seed changed (``robust.toml`` with a new
seed: the training distribution; a wider config: generalisation), one scenario at a time.
Every failing held-out sample is classified (diverged, or the input limit that holds it in a
limit cycle) and related to its sampled values: which samples fail, and why.
"""

from __future__ import annotations

from functools import partial

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
from tqdm.auto import tqdm  # noqa: E402

from jaxquad.model.params import Gains  # noqa: E402
from jaxquad.sim.metrics import LIMIT_NAMES  # noqa: E402
from jaxquad.sim.rollout import Horizon  # noqa: E402
from jaxquad.sweep import report as sweep_report  # noqa: E402
from jaxquad.sweep.config import SweepConfig  # noqa: E402
from jaxquad.sweep.loading import load_config  # noqa: E402
from jaxquad.sweep.sampling import make_sampler  # noqa: E402
from jaxquad.sweep.summary import wilson  # noqa: E402
from jaxquad.tune.config import TuneConfig  # noqa: E402
from jaxquad.tune.objective import batch_metrics  # noqa: E402

CHUNK = 256
HELD_OUT_SEED_OFFSET = 1000  # held-out samples: the sweep config's seed + this
ACTIVE = 0.1  # a limit holds a failing run when it acts over at least this share of the run
SHOWN = 10  # failing samples listed per gain set, worst pos_ultimate first


def held_out(config: SweepConfig, scenario: str, seed: int) -> SweepConfig:
    """``config`` with the scenario fixed and another seed (samples never seen in training)."""
    data = config.to_dict()
    data["seed"] = seed
    data["sample"] = [e for e in data.get("sample", []) if e["path"] != "scenario"]
    data["sample"].insert(0, {"path": "scenario", "dist": "fixed", "value": scenario})
    return load_config(data)


def held_out_sets(config: TuneConfig) -> dict[tuple[str, str], SweepConfig]:
    """The report's held-out sets of a tune config, per (distribution, scenario): its train and
    validation sweeps with the scenario fixed and the seed + HELD_OUT_SEED_OFFSET."""
    out = {}
    for label, path in (("train_distribution", config.train), ("validation_distribution", config.validation)):
        sweep = load_config(config.resolve(path))
        for scenario in ("A", "B"):
            out[(label, scenario)] = held_out(sweep, scenario, sweep.seed + HELD_OUT_SEED_OFFSET)
    return out


@partial(jax.jit, static_argnames=("horizon", "in_axes_leaves", "treedef"))
def _metrics(gains: Gains, params, horizon: Horizon, in_axes_leaves, treedef):
    in_axes = jax.tree.unflatten(treedef, in_axes_leaves)
    return batch_metrics(gains, params, in_axes, horizon)


def evaluate(gain_sets: dict[str, Gains], config: SweepConfig, n: int, dtype: str, progress: bool = True) -> dict:
    """Per gain set: success rate with its 95 % Wilson interval, mean and p95 of pos_rmse and
    pos_ultimate, mean sat_fraction, diverged count, the failures (:func:`failures`), and per
    sample pos_ultimate, success and the sampled values with their figure labels (shared by
    the gain sets)."""
    sampler = make_sampler(config, dtype)
    axes = sampler.in_axes
    leaves, treedef = jax.tree.flatten(axes, is_leaf=lambda x: x is None)
    keys = ("success", "diverged", "pos_rmse", "pos_ultimate", "sat_fraction",
            *(f"{k}_sat_fraction" for k in LIMIT_NAMES))  # fmt: skip
    columns: dict[str, dict[str, list]] = {name: {} for name in gain_sets}
    drawn: dict[str, list] = {}
    for start in tqdm(range(0, n, CHUNK), desc=f"held-out {config.name}", disable=not progress):
        draws = sampler.draw(np.arange(start, min(n, start + CHUNK)))
        for key, value in sampler.values(draws).items():
            drawn.setdefault(key, []).append(value)
        params, _ = sampler.params(draws)
        for name, gains in gain_sets.items():
            m = _metrics(gains, params, config.horizon, tuple(leaves), treedef)
            for key in keys:
                columns[name].setdefault(key, []).append(np.asarray(getattr(m, key)))
    sampled = {k: np.concatenate(v) for k, v in drawn.items() if k != "scenario"}
    labels = sweep_report.column_labels(config, list(sampled))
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
            "failures": failures(c, sampled),
            "success_values": c["success"].tolist(), "sampled": sampled, "labels": labels,
        }  # fmt: skip
    return out


def failure_modes(m: dict[str, np.ndarray]) -> np.ndarray:
    """Per sample: "" where it succeeded, else why it failed: "diverged", or the input limit
    that acts longest over the run (one of LIMIT_NAMES; a tie goes to the first) where that
    share is at least ACTIVE (a limit cycle held at that limit), else "no limit"."""
    shares = np.stack([np.asarray(m[f"{k}_sat_fraction"], np.float64) for k in LIMIT_NAMES])
    longest = np.asarray(LIMIT_NAMES)[np.argmax(shares, axis=0)]
    mode = np.where(shares.max(axis=0) >= ACTIVE, longest, "no limit")
    mode = np.where(np.asarray(m["diverged"], bool), "diverged", mode)
    return np.where(np.asarray(m["success"], bool), "", mode)


def failures(m: dict[str, np.ndarray], sampled: dict[str, np.ndarray]) -> dict:
    """The failing samples of one gain set: counts per failure mode; per sampled column the
    failure rate in the lower, middle and upper third of its values; and the SHOWN worst
    (held-out index, pos_ultimate, mode, limit shares, sampled values)."""
    mode = failure_modes(m)
    failed = mode != ""
    terciles = {}
    for column, x in sampled.items():
        ok = np.isfinite(x)
        if not ok.any():
            continue
        edges = np.quantile(x[ok], [1 / 3, 2 / 3])
        third = np.searchsorted(edges, x[ok], side="right")
        terciles[column] = [float(np.mean(failed[ok][third == k])) if np.any(third == k) else None for k in range(3)]
    score = np.where(failed, np.nan_to_num(np.asarray(m["pos_ultimate"], np.float64), nan=np.inf), -np.inf)
    worst = np.argsort(-score)[: min(SHOWN, int(failed.sum()))]
    shown = [
        {"index": int(i), "pos_ultimate": float(m["pos_ultimate"][i]), "mode": str(mode[i]),
         "limit_shares": {k: float(m[f"{k}_sat_fraction"][i]) for k in LIMIT_NAMES},
         "sampled": {c: float(x[i]) for c, x in sampled.items() if np.isfinite(x[i])}}
        for i in worst
    ]  # fmt: skip
    modes, counts = np.unique(mode[failed], return_counts=True)
    return {"count": int(failed.sum()), "by_mode": dict(zip(modes.tolist(), counts.tolist(), strict=True)),
            "failure_rate_by_third": terciles, "worst": shown}  # fmt: skip


def failure_line(f: dict) -> str:
    """One line of :func:`failures`: the count by mode and the sampled column whose upper and
    lower thirds differ most in failure rate."""
    if f["count"] == 0:
        return "no failures"
    modes = ", ".join(f"{k} {v}" for k, v in sorted(f["by_mode"].items(), key=lambda kv: -kv[1]))
    line = f"{f['count']} failure{'s' if f['count'] > 1 else ''} ({modes})"
    spread = {c: r[2] - r[0] for c, r in f["failure_rate_by_third"].items() if None not in r}
    if spread:
        column = max(spread, key=lambda c: abs(spread[c]))
        low, mid, high = f["failure_rate_by_third"][column]
        line += f"; by thirds of {column}: {100 * low:.1f} / {100 * mid:.1f} / {100 * high:.1f} % fail"
    return line


def _integer_axis(axis) -> None:
    """Ticks at whole numbers only (steps, rollouts)."""
    axis.set_major_locator(MaxNLocator(integer=True))


def learning_curve(history: list[dict]) -> Figure:
    """Objective, gradient norm and validation success rate against the step."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    steps = [h["step"] for h in history]
    axes[0].semilogy(steps, [h["objective"] for h in history], "C0", marker=".")
    axes[0].set_ylabel("objective (training batch)")
    axes[1].semilogy(steps, [h["grad_norm"] for h in history], "C1", marker=".")
    axes[1].set_ylabel("gradient norm")
    rows = [h for h in history if "validation_success" in h]
    axes[2].plot(steps, [h["train_success"] for h in history], "C2", label="training batch")
    axes[2].plot([h["step"] for h in rows], [h["validation_success"] for h in rows], "C3o-", label="validation")
    axes[2].set_ylabel("success rate")
    axes[2].set_ylim(-0.03, 1.03)
    axes[2].set_xlabel("Adam step")
    axes[2].legend()
    _integer_axis(axes[2].xaxis)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle("gradient tuning")
    return fig


def hybrid_curve(history: list[dict]) -> Figure:
    """The hybrid's best training objective against the generation, each gradient step marked
    as taken (filled) or refused by the guard (open), and its step size."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    gens = [h for h in history if h["kind"] == "generation"]
    steps = [h for h in history if h["kind"] == "gradient"]
    axes[0].semilogy([h["generation"] for h in gens], [h["best_objective"] for h in gens], "C0", drawstyle="steps-post",
                     label="best so far")  # fmt: skip
    for taken, style in ((True, "C3o"), (False, "C3x")):
        rows = [h for h in steps if h["taken"] == taken]
        axes[0].semilogy([h["generation"] for h in rows], [h["best_objective"] for h in rows], style, linestyle="none",
                         label="gradient step " + ("taken" if taken else "refused"))  # fmt: skip
    axes[0].set_ylabel("objective (training batch)")
    axes[0].legend()
    rows = [h for h in steps if h["taken"]]
    axes[1].semilogy([h["generation"] for h in rows], [h["step"] for h in rows], "C3o")
    axes[1].set_ylabel("step taken (CMA-ES std. devs)")
    axes[1].set_xlabel("CMA-ES generation")
    _integer_axis(axes[1].xaxis)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle("hybrid tuning: CMA-ES with guarded gradient steps")
    return fig


def objective_vs_rollouts(curves: dict[str, tuple[list[int], list[float]]]) -> Figure:
    """Best objective so far against rollouts spent, for each method."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, (rollouts, best) in curves.items():
        ax.semilogy(rollouts, best, label=name, drawstyle="steps-post")
    ax.set_xlabel("rollouts (simulations of one training sample over the whole horizon)")
    ax.set_ylabel("best objective on the training batch")
    _integer_axis(ax.xaxis)
    ax.legend()
    ax.grid(alpha=0.3)
    return fig


def success_by_parameter(results: dict[str, dict], title: str) -> Figure | None:
    """Success rate of each gain set against each sampled value of the held-out samples (None
    when nothing but the scenario is sampled)."""
    names = list(results)
    sampled = results[names[0]]["sampled"]
    if not sampled:
        return None
    data = {"variant": np.repeat(names, len(results[names[0]]["success_values"])),
            "success": np.concatenate([np.asarray(results[k]["success_values"], bool) for k in names])}  # fmt: skip
    data |= {c: np.tile(x, len(names)) for c, x in sampled.items()}
    labels = results[names[0]].get("labels")
    fig = sweep_report.success_vs_parameters(data, names, list(sampled), labels)
    fig.suptitle(title)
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
