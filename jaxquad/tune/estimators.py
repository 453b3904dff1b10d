"""Estimators of the tuning objective's gradient that see the jumps a pathwise gradient misses,
next to the pathwise one, and :func:`descend`, which runs any of them with the tuner's step
(:func:`jaxquad.tune.train.tuner`). Each maps (raw, rng, sigma) to an :class:`Estimate`:

* pathwise: the tuner's own gradient (``Problem.value_and_grad``); diagnostic: its norm;
* zeroth order: sample i flies raw +- sigma eps_i (antithetic, eps_i ~ N(0, 1) per step),
  g = mean_i (J_i(+) - J_i(-)) / (2 sigma) eps_i; 3 rollouts per sample and step (the third
  gives the objective at the iterate); diagnostic: the smoothed objective mean_i (J_i(+) + J_i(-)) / 2;
* mixed first/zeroth order (after Suh et al. 2022): sample i's pathwise gradient g_i where it
  predicts the finite difference to raw + sigma eps_i within ``tol`` (relative), else the
  zeroth-order term (J_i(+) - J_i) / sigma eps_i; 2 rollouts per sample and step (one with a
  reverse pass, which also gives the objective); diagnostic: how many g_i were trusted.
"""

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxquad.tune.problem import Problem, Raw
from jaxquad.tune.train import tuner


class Estimate(NamedTuple):
    """Per-sample costs at the iterate, the gradient estimate, the rollouts it cost, a diagnostic."""

    costs: np.ndarray
    grads: Raw
    rollouts: int
    info: float


Estimator = Callable[[Raw, np.random.Generator, float], Estimate]


class Estimators(NamedTuple):
    pathwise: Estimator
    zeroth_order: Estimator
    mixed: Estimator


def estimators(problem: Problem, tol: float = 0.5) -> Estimators:
    """The three estimators of ``problem``'s objective, sharing their compiled rollouts."""
    n = problem.n_samples
    forward = jax.jit(lambda copies: problem.sample_costs(copies)[0])

    def total(copies: Raw):  # (sum_i J_i, J_i): its gradient is every sample's own g_i
        costs = problem.sample_costs(copies)[0]
        return jnp.sum(costs), costs

    per_sample_grad = jax.jit(jax.value_and_grad(total, has_aux=True))

    def noise(raw: Raw, rng: np.random.Generator) -> dict[str, np.ndarray]:
        return {k: rng.standard_normal((n, *v.shape)) for k, v in raw.items()}

    def pathwise(raw: Raw, rng: np.random.Generator, sigma: float) -> Estimate:
        (value, _), grads = problem.value_and_grad(raw, problem.params)
        return Estimate(np.full(n, float(value)), grads, n, float(optax.tree.norm(grads)))

    def zeroth_order(raw: Raw, rng: np.random.Generator, sigma: float) -> Estimate:
        eps = noise(raw, rng)
        plus, minus = ({k: raw[k] + jnp.asarray(s * sigma * e, raw[k].dtype) for k, e in eps.items()} for s in (1, -1))
        c0 = np.asarray(forward(problem.copies(raw)), np.float64)
        cp, cm = np.asarray(forward(plus), np.float64), np.asarray(forward(minus), np.float64)
        grads = {k: np.tensordot((cp - cm) / (2 * sigma), e, axes=1) / n for k, e in eps.items()}
        return Estimate(c0, grads, 3 * n, float(np.mean(cp + cm) / 2))

    def mixed(raw: Raw, rng: np.random.Generator, sigma: float) -> Estimate:
        (_, c0), g = per_sample_grad(problem.copies(raw))
        c0 = np.asarray(c0, np.float64)
        eps = noise(raw, rng)
        c1 = np.asarray(forward({k: raw[k] + jnp.asarray(sigma * e, raw[k].dtype) for k, e in eps.items()}), np.float64)
        predicted = sigma * sum(np.sum(np.asarray(g[k], np.float64).reshape(n, -1) * e.reshape(n, -1), 1)
                                for k, e in eps.items())  # fmt: skip
        actual = c1 - c0
        trusted = np.abs(predicted - actual) <= tol * np.abs(actual) + 1e-3 * c0
        zo = np.where(trusted, 0.0, actual / sigma)
        grads = {k: (np.tensordot(trusted.astype(float), np.asarray(g[k], np.float64), 1) + np.tensordot(zo, e, 1)) / n
                 for k, e in eps.items()}  # fmt: skip
        return Estimate(c0, grads, 2 * n, int(trusted.sum()))

    return Estimators(pathwise, zeroth_order, mixed)


def descend(
    estimator: Estimator, opt: optax.GradientTransformation, raw: Raw, steps: int, sigma: float, seed: int = 0
) -> list[tuple[int, float, float]]:
    """``steps`` steps of the tuner around ``opt`` (no backtracking) on ``estimator`` from ``raw``;
    per step (rollouts so far, objective at the iterate, the estimator's diagnostic)."""
    rng, spent, rows = np.random.default_rng(seed), 0, []
    step = tuner(opt)
    state = step.init(raw)
    for _ in range(steps):
        estimate = estimator(state.raw, rng, sigma)
        spent += estimate.rollouts
        value = float(estimate.costs.mean())
        rows.append((spent, value, estimate.info))
        state, _ = step.update(state, value, {k: jnp.asarray(g, raw[k].dtype) for k, g in estimate.grads.items()})
    return rows
