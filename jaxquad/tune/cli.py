"""``jaxquad tune CONFIG --out DIR``: gradient tuning, the gradient-free baselines at
``budget_factor`` times its rollouts, tuned gains files, report.json and figures."""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from pathlib import Path

import numpy as np

from jaxquad.io.gains_io import save_gains

REPORT_KEYS = ("success_rate", "success_ci95", "pos_rmse_mean", "pos_rmse_p95", "pos_ultimate_mean",
               "pos_ultimate_p95", "sat_fraction_mean", "diverged", "failures")  # fmt: skip


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", type=Path, help="tune config (TOML), e.g. tuning/robust.toml")
    parser.add_argument("--out", type=Path, required=True, help="output folder (checkpoints, gains, report)")
    parser.add_argument("--resume", action="store_true", help="continue from DIR/checkpoint.npz")
    parser.add_argument("--steps", type=int, help="override the config's number of Adam steps")
    parser.add_argument("--no-baselines", action="store_true", help="skip random search and CMA-ES")
    parser.add_argument("--report-samples", type=int, help="override held-out samples per scenario")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    from jaxquad.tune.config import load_tune_config

    config = load_tune_config(args.config)
    overrides = {k: v for k, v in (("steps", args.steps), ("report_samples", args.report_samples)) if v is not None}
    for key, value in overrides.items():
        if value < 1:
            raise ValueError(f"--{key.replace('_', '-')} = {value}: must be >= 1")
    config = config.model_copy(update=overrides)
    return tune(config, args.out, args.resume, not args.no_baselines, progress=not args.quiet)


def _best_so_far(values: list[float]) -> list[float]:
    return np.minimum.accumulate(np.asarray(values, np.float64)).tolist()


def tune(config, out: Path, resume: bool, baselines: bool, progress: bool = True) -> int:
    """Run the whole pipeline of a tune config into ``out``."""
    from jaxquad.sweep import load_config
    from jaxquad.tune import baselines as gradient_free
    from jaxquad.tune import report
    from jaxquad.tune.problem import make_problem, reference_gains
    from jaxquad.tune.train import gradient_tune

    out.mkdir(parents=True, exist_ok=True)
    config_hash = hashlib.sha256(config.model_dump_json().encode()).hexdigest()
    problem = make_problem(config)
    train_sweep = load_config(config.resolve(config.train))
    validation_sweep = load_config(config.resolve(config.validation))

    def validate(raw) -> float:
        gains = {"tuned": problem.space.gains(raw, problem.base)}
        return report.evaluate(gains, validation_sweep, config.validation_samples, config.dtype, False)["tuned"][
            "success_rate"
        ]

    start = time.perf_counter()
    raw, final, history = gradient_tune(problem, config, out, config_hash, resume, validate, progress)
    tuned = problem.space.gains(raw, problem.base)
    command = f"jaxquad tune {config.name} ({config.train}, {config.steps} steps)"
    save_gains(tuned, out / "tuned_gains.toml", header=f"gradient-tuned gains: {command}")
    rollouts = [h["rollouts"] for h in history] + [history[-1]["rollouts"] + problem.n_samples]
    curves = {"gradient (Adam)": (rollouts, _best_so_far([h["objective"] for h in history] + [final]))}
    gain_sets = {"table2": reference_gains(train_sweep, config.dtype)}
    if config.start is not None:  # started elsewhere: the reference and the start both in the report
        gain_sets["start"] = problem.base
    gain_sets["gradient"] = tuned
    methods = {"gradient": {"rollouts": history[-1]["rollouts"], "wall_s": history[-1]["wall_s"], "objective": final}}
    if baselines:
        budget = int(config.baselines.budget_factor * history[-1]["rollouts"])
        for name, search in (
            ("random_search", lambda: gradient_free.random_search(problem, budget, config.baselines.random_factor, 0,
                                                                  progress=progress)),
            ("cma_es", lambda: gradient_free.cma_es(problem, budget, config.baselines.cma_sigma,
                                                    config.baselines.cma_population, 0, progress=progress)),
        ):  # fmt: skip
            best_raw, best_value, trace = search()
            gain_sets[name] = problem.space.gains(best_raw, problem.base)
            save_gains(gain_sets[name], out / f"{name}_gains.toml", header=f"best gains of {name}")
            curves[name] = ([h["rollouts"] for h in trace], [h["best_objective"] for h in trace])
            methods[name] = {"rollouts": trace[-1]["rollouts"], "wall_s": trace[-1]["wall_s"], "objective": best_value}
            reached = [r for r, v in zip(*curves["gradient (Adam)"], strict=True) if v <= best_value]
            methods["gradient"][f"rollouts_to_reach_{name}"] = reached[0] if reached else None
    held = {}
    for (label, scenario), sweep in report.held_out_sets(config).items():
        results = report.evaluate(gain_sets, sweep, config.report_samples, config.dtype, progress)
        held[f"{label}/{scenario}"] = results
        fig = report.ecdf(results, f"{label}, scenario {scenario}: held-out pos_ultimate")
        fig.savefig(out / f"ecdf_{label}_{scenario}.png", dpi=110, bbox_inches="tight")
        fig = report.success_by_parameter(results, f"{label}, scenario {scenario}: held-out success")
        if fig is not None:
            fig.savefig(out / f"success_by_parameter_{label}_{scenario}.png", dpi=110, bbox_inches="tight")
    report.learning_curve(history).savefig(out / "learning_curve.png", dpi=110, bbox_inches="tight")
    report.objective_vs_rollouts(curves).savefig(out / "objective_vs_rollouts.png", dpi=110, bbox_inches="tight")
    summary = {
        "config": config.model_dump(mode="json"),
        "methods": methods,
        "held_out": {k: {n: {key: r[key] for key in REPORT_KEYS} for n, r in v.items()} for k, v in held.items()},
        "history": history,
        "curves": {k: {"rollouts": list(map(int, r)), "best_objective": b} for k, (r, b) in curves.items()},
        "wall_s": time.perf_counter() - start,
    }
    (out / "report.json").write_text(json.dumps(summary, indent=2) + "\n")
    _print(summary)
    return 0


def _print(summary: dict) -> None:
    from jaxquad.tune import report

    for key, results in summary["held_out"].items():
        print(f"\nheld-out {key}:")
        print(f"  {'gains':15s} {'success':>8s} {'95% CI':>17s} {'rmse mean':>10s} {'ult p95':>9s} {'sat':>6s}")
        for name, r in results.items():
            ci = f"[{r['success_ci95'][0]:.3f}, {r['success_ci95'][1]:.3f}]"
            print(f"  {name:15s} {r['success_rate']:8.3f} {ci:>17s} {r['pos_rmse_mean']:10.4f} "
                  f"{r['pos_ultimate_p95']:9.4f} {r['sat_fraction_mean']:6.3f}")  # fmt: skip
        for name, r in results.items():
            print(f"  {name}: {report.failure_line(r['failures'])}")
    for name, m in summary["methods"].items():
        print(f"{name}: rollouts {m['rollouts']}, wall {m['wall_s']:.0f} s, objective {m['objective']:.5g}")
