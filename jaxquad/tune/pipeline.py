"""A tuning run from its config to its folder, as ``jaxquad tune`` runs it: the config's
method (the hybrid, :mod:`jaxquad.tune.hybrid`, or Adam alone, :mod:`jaxquad.tune.train`), the
min-max rounds when the config has ``[adversarial]`` (:mod:`jaxquad.tune.adversarial`), the
gradient-free baselines at ``budget_factor`` times the method's rollouts
(:mod:`jaxquad.tune.baselines`), the tuned gains files, the held-out comparison
(:mod:`jaxquad.tune.report`), report.json and the figures."""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from jaxquad import runtime
from jaxquad.io.gains_io import save_gains
from jaxquad.io.out_dir import check_out
from jaxquad.model.params import Gains
from jaxquad.plots import save_figure
from jaxquad.sweep.loading import load_config
from jaxquad.sweep.sampling import check_samples
from jaxquad.tune import adversarial, hybrid, inputs, report
from jaxquad.tune import baselines as gradient_free
from jaxquad.tune.config import TuneConfig
from jaxquad.tune.problem import Problem, make_problem, reference_gains
from jaxquad.tune.train import CHECKPOINT, gradient_tune, read_meta

REPORT_KEYS = ("success_rate", "success_ci95", "pos_rmse_mean", "pos_rmse_p95", "pos_ultimate_mean",
               "pos_ultimate_p95", "sat_fraction_mean", "diverged", "failures")  # fmt: skip


@dataclasses.dataclass(frozen=True)
class Result:
    """A finished tuning run: the training problem, the gain sets compared (``table2``, ``start``
    when tuning began elsewhere, the method's: ``hybrid`` or ``gradient``, ``adversarial`` after
    min-max rounds, and each baseline's best), the method's history,
    each method's best objective against rollouts, the held-out results per
    ``"<distribution>/<scenario>"`` and gain set (:func:`jaxquad.tune.report.evaluate`), and
    what report.json holds."""

    problem: Problem
    gains: dict[str, Gains]
    history: list[dict]
    curves: dict[str, tuple[list[int], list[float]]]
    held_out: dict[str, dict[str, dict]]
    report: dict


def _best_so_far(values: list[float]) -> list[float]:
    return np.minimum.accumulate(np.asarray(values, np.float64)).tolist()


def check_resume(config: TuneConfig, out: Path, resume: bool, overwrite: bool) -> tuple[str, dict[str, str]]:
    """Before any compute: ``out`` can take the run, and a checkpoint there is continued only
    with ``resume`` and only when every input is as it was (else ``ValueError`` naming the
    file that changed); ``overwrite`` removes it. Returns the run's hash and input digests."""
    path = out / CHECKPOINT
    if path.is_file() and not (resume or overwrite):
        raise ValueError(f"{str(path)} exists: pass --resume to continue it or --overwrite to start again")
    check_out(out, replace=resume or overwrite)
    now = inputs.digests(config)
    config_hash = inputs.run_hash(now)
    if path.exists() and overwrite:
        path.unlink()
    elif path.exists():
        meta = read_meta(path)
        if meta.get("config_hash") != config_hash:
            why = inputs.changed(meta.get("inputs", {}), now, config)
            raise ValueError(f"--resume {str(out)!r}: {why} since the checkpoint; resume with the same inputs, "
                             "or pass --overwrite")  # fmt: skip
    return config_hash, now


def check_drawn(config: TuneConfig) -> None:
    """Every sample the run will fly, checked on the host: the training and validation batches
    and the held-out sets of the report (``ValueError`` naming the sweep and the sample)."""
    drawn = {
        f"train sweep {config.train!r}": (load_config(config.resolve(config.train)), config.train_samples),
        f"validation sweep {config.validation!r}": (
            load_config(config.resolve(config.validation)), config.validation_samples),
    }  # fmt: skip
    for (label, scenario), sweep in report.held_out_sets(config).items():
        drawn[f"held-out {label}, scenario {scenario}"] = (sweep, config.report_samples)
    for where, (sweep, count) in drawn.items():
        try:
            check_samples(sweep, count)
        except ValueError as error:
            raise ValueError(f"{where}: {error}") from None


def run(
    config: TuneConfig,
    out: str | Path,
    *,
    resume: bool = False,
    overwrite: bool = False,
    baselines: bool = True,
    progress: bool = True,
    figures: bool = True,
) -> Result:
    """Tune ``config`` into ``out``: checkpoints (``resume`` continues them exactly, ``overwrite``
    starts again), tuned_gains.toml (adversarial_gains.toml with ``[adversarial]``;
    random_search_gains.toml, cma_es_gains.toml with ``baselines``), report.json and, with
    ``figures``, the figures as PNG (closed once written, so a notebook shows only what it draws).
    Every input is checked before any compute."""
    out = Path(out)
    config_hash, digests = check_resume(config, out, resume, overwrite)
    problem = make_problem(config)  # checks the ranges; compiles nothing yet
    check_drawn(config)
    out.mkdir(parents=True, exist_ok=True)
    train_sweep = load_config(config.resolve(config.train))
    validation_sweep = load_config(config.resolve(config.validation))

    def validate(raw) -> float:
        gains = {"tuned": problem.space.gains(raw, problem.base)}
        return report.evaluate(gains, validation_sweep, config.validation_samples, config.dtype, False)["tuned"][
            "success_rate"
        ]

    start = time.perf_counter()
    gain_sets = {"table2": reference_gains(train_sweep, config.dtype)}
    if config.start is not None:  # started elsewhere: the reference and the start both in the report
        gain_sets["start"] = problem.base
    # the guard batch of the hybrid and of the min-max rounds: one problem, one set of programs
    guard = hybrid.guard_problem(config) if config.method == "hybrid" or config.adversarial is not None else None
    if config.method == "hybrid":
        name, label = "hybrid", "hybrid (CMA-ES + guarded gradient)"
        checkpoint = hybrid.Checkpoint(out / CHECKPOINT, config_hash, digests)
        raw, final, history = hybrid.tune(problem, guard, config.hybrid, progress, checkpoint=checkpoint)
        curves = {label: ([h["rollouts"] for h in history], [h["best_objective"] for h in history])}
        taken = [h["taken"] for h in history if h["kind"] == "gradient"]
        extra = {"gradient_steps": len(taken), "gradient_steps_taken": sum(taken)}
        command = f"jaxquad tune {config.name} ({config.train}, hybrid, {config.hybrid.generations} generations)"
    else:
        name, label = "gradient", "gradient (Adam)"
        raw, final, history = gradient_tune(problem, config, out, config_hash, resume, validate, progress, digests)
        rollouts = [h["rollouts"] for h in history] + [history[-1]["rollouts"] + problem.n_samples]
        curves = {label: (rollouts, _best_so_far([h["objective"] for h in history] + [final]))}
        extra = {}
        command = f"jaxquad tune {config.name} ({config.train}, {config.steps} Adam steps)"
    tuned = problem.space.gains(raw, problem.base)
    save_gains(tuned, out / "tuned_gains.toml", header=f"tuned gains: {command}")
    gain_sets[name] = tuned
    methods = {name: {"rollouts": history[-1]["rollouts"], "wall_s": history[-1]["wall_s"], "objective": final}
               | extra}  # fmt: skip
    if config.adversarial is not None:
        adv_raw, adv_value, rounds, pool = adversarial.tune(problem, guard, config, raw, progress)
        gain_sets["adversarial"] = problem.space.gains(adv_raw, problem.base)
        header = f"min-max tuned gains: {command}, then {config.adversarial.rounds} attack rounds"
        save_gains(gain_sets["adversarial"], out / "adversarial_gains.toml", header=header)
        methods["adversarial"] = {"rounds": rounds, "objective": adv_value, "wall_s": rounds[-1]["wall_s"],
                                  "pool": [adversarial.member_record(x) for x in pool]}  # fmt: skip
    if baselines:
        budget = int(config.baselines.budget_factor * history[-1]["rollouts"])
        for baseline, search in (
            ("random_search", lambda: gradient_free.random_search(problem, budget, config.baselines.random_factor, 0,
                                                                  progress=progress)),
            ("cma_es", lambda: gradient_free.cma_es(problem, budget, config.baselines.cma_sigma,
                                                    config.baselines.cma_population, 0, progress=progress)),
        ):  # fmt: skip
            best_raw, best_value, trace = search()
            gain_sets[baseline] = problem.space.gains(best_raw, problem.base)
            save_gains(gain_sets[baseline], out / f"{baseline}_gains.toml", header=f"best gains of {baseline}")
            curves[baseline] = ([h["rollouts"] for h in trace], [h["best_objective"] for h in trace])
            methods[baseline] = {"rollouts": trace[-1]["rollouts"], "wall_s": trace[-1]["wall_s"],
                                 "objective": best_value}  # fmt: skip
            reached = [r for r, v in zip(*curves[label], strict=True) if v <= best_value]
            methods[name][f"rollouts_to_reach_{baseline}"] = reached[0] if reached else None
    held = {}
    for (label, scenario), sweep in report.held_out_sets(config).items():
        results = report.evaluate(gain_sets, sweep, config.report_samples, config.dtype, progress)
        held[f"{label}/{scenario}"] = results
        if figures:
            save_figure(report.ecdf(results, f"{label}, scenario {scenario}: held-out pos_ultimate"),
                        out / f"ecdf_{label}_{scenario}.png")  # fmt: skip
            save_figure(report.success_by_parameter(results, f"{label}, scenario {scenario}: held-out success"),
                        out / f"success_by_parameter_{label}_{scenario}.png")  # fmt: skip
    if figures:
        save_figure(report.hybrid_curve(history) if name == "hybrid" else report.learning_curve(history),
                    out / "learning_curve.png")  # fmt: skip
        save_figure(report.objective_vs_rollouts(curves), out / "objective_vs_rollouts.png")
    summary = {
        "config": config.model_dump(mode="json"),
        "methods": methods,
        "held_out": {k: {n: {key: r[key] for key in REPORT_KEYS} for n, r in v.items()} for k, v in held.items()},
        "history": history,
        "curves": {k: {"rollouts": list(map(int, r)), "best_objective": b} for k, (r, b) in curves.items()},
        "wall_s": time.perf_counter() - start,
        "runtime": runtime.describe(),
    }
    (out / "report.json").write_text(json.dumps(summary, indent=2) + "\n")
    return Result(problem, gain_sets, history, curves, held, summary)
