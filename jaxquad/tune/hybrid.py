"""The default tuner: CMA-ES for the global search, guarded gradient steps where they pay.

The tuning objective of this closed loop has narrow basins separated by jumps (a sample falls
into the tilt-cap limit cycle), so a descent from the start stays in the nearest basin, while
CMA-ES, which samples steps of several raw units, finds the better basins but closes in on a
minimum slowly in ~40 dimensions. The hybrid runs CMA-ES (``cma``) and, whenever its best has
not improved for ``patience`` generations, a gradient phase from the best gain set so far:

1. the pathwise gradient g there (:attr:`Problem.value_and_grad`; with the config's
   ``sample_clip`` each sample's relative sensitivity is capped);
2. the direction d = -S^2 g / |S g|, with S the diagonal of CMA-ES's current step sizes: a
   steepest descent in the metric CMA-ES has learned, so a step t moves t of its standard
   deviations;
3. a line search of ``line_steps`` step sizes t0 2^-k, flown as one batch of candidates on the
   training batch and, when one of them lowers its objective, with the best gain set so far
   on a guard batch of held-out samples;
4. the guard (:func:`accept`): the candidate of lowest training objective among those that
   lower it and do not raise the guard batch's objective is taken, and while a step lowers the
   objective by at least ``min_gain`` (relative) the phase goes on from it (next t0 twice the
   step taken, at most ``max_steps`` steps); otherwise the phase ends.

With ``inject`` the best after a phase joins CMA-ES's next population; without, CMA-ES runs
exactly as it would alone and the phases refine the best either has found. A phase that took no step
doubles the patience before the next one, so where the gradient is uninformative (across
jumps, or at a minimum CMA-ES has found) it costs ever less of the run; where it is
informative the phases descend at the cost of a few forward batches per step. No step is
taken that the held-out samples do not confirm.
"""

import json
import math
import os
import pickle
import time
import zipfile
from pathlib import Path
from typing import NamedTuple

import cma
import numpy as np
from tqdm.auto import tqdm

from jaxquad.tune.baselines import evaluate, flat, unflat
from jaxquad.tune.config import HybridModel, TuneConfig
from jaxquad.tune.problem import Problem, Raw, make_problem


def guard_problem(config: TuneConfig) -> Problem:
    """The guard: the training problem's space, base gains and objective on the first
    ``guard_samples`` samples of the validation sweep (by default as many as the training batch,
    so that both run one compiled program)."""
    n = config.hybrid.guard_samples or config.train_samples
    return make_problem(config.model_copy(update={"train": config.validation, "train_samples": n}))


def direction(grad: np.ndarray, stds: np.ndarray) -> np.ndarray:
    """-S^2 g / |S g| for S = diag(stds): the steepest descent of unit length in the metric whose
    unit is one standard deviation of CMA-ES per coordinate (zero for a zero gradient)."""
    scaled = stds * grad
    norm = float(np.linalg.norm(scaled))
    return np.zeros_like(grad) if norm == 0 or not math.isfinite(norm) else -stds * scaled / norm


def accept(train: np.ndarray, guard: np.ndarray, current: float, current_guard: float) -> int:
    """The index of the candidate to take, or -1: among the candidates whose training objective
    ``train`` is below ``current`` and whose guard objective ``guard`` is at most
    ``current_guard`` (both finite), the one of lowest training objective."""
    ok = np.isfinite(train) & np.isfinite(guard) & (train < current) & (guard <= current_guard)
    return int(np.argmin(np.where(ok, train, np.inf))) if ok.any() else -1


class Checkpoint(NamedTuple):
    """Where :func:`tune` saves its state after every gradient phase, and what it was run from
    (the run's hash and input digests, :mod:`jaxquad.tune.inputs`)."""

    path: Path
    config_hash: str
    inputs: dict[str, str]


def tune(
    problem: Problem,
    guard: Problem,
    settings: HybridModel,
    progress: bool = True,
    wall_s: float | None = None,
    start: Raw | None = None,
    checkpoint: Checkpoint | None = None,
    seed: int | None = None,
) -> tuple[Raw, float, list[dict]]:
    """Run the hybrid from ``problem``'s base gains (``guard``: :func:`guard_problem`) for
    ``settings.generations`` generations (the ``[hybrid]`` of a tune config; ``seed`` replaces
    its seed), or until ``wall_s`` seconds have passed; from ``start`` instead of the base gains
    (the first population holds it). With ``checkpoint`` the state is saved after every gradient
    phase and at the end, and a checkpoint already there is continued exactly (the caller checks
    that it was written from the same inputs). Returns (best raw, its training objective,
    history); each history row is one generation or one gradient step: its kind, the best
    objective so far, evaluations, rollouts (a gradient counted as ``gradient_cost`` rollouts
    per sample), wall time, and for a step its step size, whether it was taken, and the guard
    objective."""
    n, n_guard = problem.n_samples, guard.n_samples
    seed = settings.seed if seed is None else seed
    x0 = flat(problem, problem.space.raw(problem.base) if start is None else start)
    if checkpoint is not None and checkpoint.path.exists():
        s = _load(checkpoint.path)
    else:
        es = cma.CMAEvolutionStrategy(x0, settings.sigma, {"popsize": settings.population, "seed": seed + 1,
                                                            "verbose": -9})  # fmt: skip
        if start is not None:
            es.inject([x0], force=True)
        s = _State(0, es, x0, math.inf, 0, settings.patience, [], 0.0)
    t0 = time.perf_counter() - s.wall_s

    def record(kind: str, evaluations: int, rollouts: float, **extra) -> None:
        last = s.history[-1] if s.history else {"evaluations": 0, "rollouts": 0.0}
        s.history.append({
            "kind": kind, "generation": s.generation, "best_objective": s.best_value,
            "evaluations": last["evaluations"] + evaluations, "rollouts": last["rollouts"] + rollouts,
            "wall_s": time.perf_counter() - t0, **extra,
        })  # fmt: skip

    def out_of_time() -> bool:
        return wall_s is not None and time.perf_counter() - t0 >= wall_s

    bar = tqdm(total=settings.generations, initial=s.generation, desc="hybrid", disable=not progress)
    while s.generation < settings.generations and not out_of_time():
        xs = s.es.ask()
        values = evaluate(problem, xs)
        s.es.tell(xs, np.where(np.isfinite(values), values, 1e30).tolist())
        improved = values.min() < s.best_value
        if improved:
            s = s._replace(best=np.asarray(xs[int(values.argmin())]), best_value=float(values.min()))
        s = s._replace(generation=s.generation + 1, stalled=0 if improved else s.stalled + 1)
        record("generation", len(xs), len(xs) * n)
        bar.update()
        if s.stalled >= s.wait and math.isfinite(s.best_value):  # CMA-ES has stalled: descend while it pays
            taken, step = 0, settings.step
            while taken < settings.max_steps and not out_of_time():
                (value, _), grads = problem.value_and_grad(unflat(problem, s.best), problem.params)
                ts = step * 0.5 ** np.arange(settings.line_steps)
                d = direction(flat(problem, grads), np.asarray(s.es.stds))
                candidates = [s.best + t * d for t in ts]
                train = evaluate(problem, candidates)
                spent = settings.gradient_cost * n + len(candidates) * n
                flown = bool(np.any(train < s.best_value))  # the guard is flown only when a candidate could be taken
                if flown:
                    guarded = evaluate(guard, [s.best, *candidates])
                    k = accept(train, guarded[1:], s.best_value, float(guarded[0]))
                    spent += (len(candidates) + 1) * n_guard
                else:
                    guarded, k = np.full(len(candidates) + 1, np.nan), -1
                gain = (s.best_value - float(train[k])) / s.best_value if k >= 0 else 0.0
                if k >= 0:
                    s = s._replace(best=candidates[k], best_value=float(train[k]))
                    taken, step = taken + 1, 2 * ts[k]
                record("gradient", len(candidates), spent, step=float(ts[k]) if k >= 0 else 0.0, taken=k >= 0,
                       guard_flown=flown, guard_objective=float(guarded[1 + k if k >= 0 else 0]),
                       grad_value=float(value))  # fmt: skip
                if gain < settings.min_gain:  # refused, or too small to be worth another gradient
                    break
            if taken and settings.inject:
                s.es.inject([s.best], force=True)
            # tried again after `patience` more stalled generations if a step was taken, else after twice as many
            s = s._replace(stalled=0, wait=settings.patience if taken else 2 * s.wait)
            if checkpoint is not None:
                _save(checkpoint, s._replace(wall_s=time.perf_counter() - t0))
        bar.set_postfix(objective=f"{s.best_value:.4g}")
    bar.close()
    if checkpoint is not None:
        _save(checkpoint, s._replace(wall_s=time.perf_counter() - t0))
    return unflat(problem, s.best), s.best_value, s.history


class _State(NamedTuple):
    generation: int  # generations finished
    es: cma.CMAEvolutionStrategy
    best: np.ndarray
    best_value: float
    stalled: int  # generations since the best last improved
    wait: int  # stalled generations before the next gradient phase
    history: list[dict]
    wall_s: float


def _save(checkpoint: Checkpoint, state: _State) -> None:
    """The state with numpy's global generator (CMA-ES draws from it), atomically, as a
    checkpoint whose metadata :func:`jaxquad.tune.train.read_meta` reads."""
    meta = json.dumps({"step": state.generation, "config_hash": checkpoint.config_hash, "inputs": checkpoint.inputs,
                       "method": "hybrid"})  # fmt: skip
    blob = pickle.dumps((state, np.random.get_state()))  # noqa: NPY002 (CMA-ES draws from the global generator)
    tmp = checkpoint.path.with_name(checkpoint.path.name + ".tmp.npz")
    np.savez(tmp, meta=np.asarray(meta), state=np.frombuffer(blob, np.uint8))
    os.replace(tmp, checkpoint.path)


def _load(path: Path) -> _State:
    """The state saved by :func:`_save` (numpy's global generator restored). The file is the
    run's own checkpoint in its output folder (pickled: read only files you wrote)."""
    try:
        with np.load(path) as data:
            state, rng = pickle.loads(data["state"].tobytes())
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, pickle.UnpicklingError) as error:
        raise ValueError(f"{str(path)!r}: damaged checkpoint ({error}); pass --overwrite to start again") from None
    np.random.set_state(rng)  # noqa: NPY002
    return state
