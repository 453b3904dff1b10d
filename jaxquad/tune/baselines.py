"""Gradient-free baselines at a given rollout budget, on the same training batch and the same
objective: random search around the base gains and CMA-ES (``cma``, the reference
implementation of N. Hansen) in the raw space of the reparametrisation."""

from __future__ import annotations

import time

import cma
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from jaxquad._pytree import get_path, set_path
from jaxquad.tune.problem import Problem, Raw
from jaxquad.tune.space import broadcast_end


def stack(raws: list[Raw]) -> Raw:
    """Raw gain sets stacked on a leading candidate axis."""
    return {k: jnp.stack([r[k] for r in raws]) for k in raws[0]}


def flat(problem: Problem, raw: Raw) -> np.ndarray:
    """The raw gains as one float64 vector (the space's paths in order)."""
    return np.concatenate([np.ravel(np.asarray(raw[p], np.float64)) for p in problem.space.paths])


def unflat(problem: Problem, x: np.ndarray) -> Raw:
    """The inverse of :func:`flat`, in the base gains' dtypes."""
    out, i = {}, 0
    for path in problem.space.paths:
        leaf = get_path(problem.base, path)
        out[path] = jnp.asarray(np.reshape(x[i : i + leaf.size], leaf.shape), leaf.dtype)
        i += leaf.size
    return out


def evaluate(problem: Problem, xs: list[np.ndarray]) -> np.ndarray:
    """The objectives of the flat raw vectors ``xs`` (one batch of candidates), inf where not finite."""
    values = np.asarray(problem.values(stack([unflat(problem, np.asarray(x)) for x in xs]), problem.params), np.float64)
    return np.where(np.isfinite(values), values, np.inf)


def _record(history: list[dict], values: np.ndarray, n: int, t0: float) -> None:
    best = min([h["best_objective"] for h in history[-1:]] + [float(np.nanmin(values))])
    history.append({
        "evaluations": (history[-1]["evaluations"] if history else 0) + len(values),
        "rollouts": (history[-1]["rollouts"] if history else 0) + n * len(values),
        "best_objective": best, "wall_s": time.perf_counter() - t0,
    })  # fmt: skip


def random_search(
    problem: Problem, budget: int, factor: float, seed: int, batch: int = 8, progress: bool = True,
    wall_s: float | None = None,
):  # fmt: skip
    """Gain sets with every tuned gain times exp(U[-factor, factor]) around the base, clipped
    into the ranges; evaluated ``batch`` at a time until ``budget`` rollouts are spent (or
    ``wall_s`` seconds have passed). Returns (best raw, best objective, history)."""
    rng = np.random.default_rng(seed)
    n = problem.n_samples
    sets = max(1, budget // n)
    history: list[dict] = []
    best, best_value = problem.space.raw(problem.base), np.inf
    t0 = time.perf_counter()
    for start in tqdm(range(0, sets, batch), desc="random search", disable=not progress):
        candidates = []
        for _ in range(min(batch, sets - start)):
            gains = problem.base
            for r in problem.space.ranges:
                leaf = np.asarray(get_path(gains, r.path), np.float64)
                lo, hi = broadcast_end(r.lo, leaf.shape), broadcast_end(r.hi, leaf.shape)
                value = np.clip(leaf * np.exp(rng.uniform(-factor, factor, leaf.shape)), lo, hi)
                gains = set_path(gains, r.path, jnp.asarray(value, get_path(gains, r.path).dtype))
            candidates.append(problem.space.raw(gains))
        values = np.asarray(problem.values(stack(candidates), problem.params), np.float64)
        values = np.where(np.isfinite(values), values, np.inf)
        if values.min() < best_value:
            best, best_value = candidates[int(values.argmin())], float(values.min())
        _record(history, values, n, t0)
        if wall_s is not None and history[-1]["wall_s"] >= wall_s:
            break
    return best, best_value, history


def cma_es(
    problem: Problem, budget: int, sigma: float, population: int, seed: int, progress: bool = True,
    wall_s: float | None = None,
):  # fmt: skip
    """CMA-ES from the base gains' raw values with step ``sigma`` (raw units) until ``budget``
    rollouts are spent (or ``wall_s`` seconds have passed). Returns (best raw, best objective,
    history)."""
    n = problem.n_samples
    x0 = flat(problem, problem.space.raw(problem.base))
    es = cma.CMAEvolutionStrategy(x0, sigma, {"popsize": population, "seed": seed + 1, "verbose": -9})
    history: list[dict] = []
    best, best_value = unflat(problem, x0), np.inf
    t0 = time.perf_counter()
    generations = max(1, budget // (n * population))
    for _ in tqdm(range(generations), desc="CMA-ES", disable=not progress):
        xs = es.ask()
        values = evaluate(problem, xs)
        values = np.where(np.isfinite(values), values, 1e30)
        es.tell(xs, values.tolist())
        if values.min() < best_value:
            best, best_value = unflat(problem, np.asarray(xs[int(values.argmin())])), float(values.min())
        _record(history, values, n, t0)
        if wall_s is not None and history[-1]["wall_s"] >= wall_s:
            break
    return best, best_value, history
