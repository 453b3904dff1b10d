"""Worst-case disturbance search: projected gradient ascent (optax Adam, restarts in one batch)
and random search at the same number of rollouts.

Objective: a smooth surrogate of pos_ultimate from :class:`jaxquad.sim.metrics.Metrics`
(``pos_ultimate_smooth``, the late-window 8-norm of |e_p|, or ``pos_rmse_late``), differentiated
through the whole rollout (the discrete adjoint of jq.simulate_batch, memory-bounded). Every evaluated member also gives
its exact pos_ultimate, and each method keeps the member with the largest one.

Budget: one gradient evaluation (forward and backward through the rollout, for one restart)
counts as one rollout; R restarts x S steps use R S rollouts, and random search draws R S
members in S batches of R. The measured cost of a gradient against a forward rollout is
reported next to it (:attr:`Result.seconds_per_rollout`).
"""

from __future__ import annotations

import dataclasses
import time
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm.auto import trange

from jaxquad._pytree import replace
from jaxquad.attack.family import Bounds, Coordinates, project, sample, to_disturbance
from jaxquad.model.params import Params
from jaxquad.sim.compiled import replicated, simulate_batch
from jaxquad.sim.metrics import Metrics
from jaxquad.sim.rollout import Horizon


@dataclasses.dataclass(frozen=True)
class Result:
    """The outcome of one search (host-side numbers)."""

    method: str
    best: Coordinates  # the member with the largest pos_ultimate seen (unbatched)
    pos_ultimate: float  # its pos_ultimate (m)
    pos_ultimate_history: np.ndarray  # (S, R) pos_ultimate of every member evaluated, in order
    surrogate_history: np.ndarray  # (S, R) the surrogate of the same members
    rollouts: int
    wall_s: float  # after compilation
    compile_s: float

    @property
    def seconds_per_rollout(self) -> float:
        return self.wall_s / self.rollouts


def batch_metrics(x: Coordinates, params: Params, bounds: Bounds, horizon: Horizon) -> Metrics:
    """Metrics of a batch of members (leading axis R) under ``params`` (``jq.simulate_batch``)."""
    dist = jax.vmap(to_disturbance, in_axes=(0, None))(x, bounds)
    dist = replace(dist, pwc_duration=bounds.pwc_duration)
    shared = jax.tree.map(lambda _: None, params)
    in_axes = replace(shared, disturbance=replace(jax.tree.map(lambda _: 0, dist), pwc_duration=None))
    return simulate_batch(replace(params, disturbance=dist), in_axes, horizon)


_forward = jax.jit(batch_metrics, static_argnames="horizon")


@partial(jax.jit, static_argnames=("horizon", "surrogate"))
def _value_and_grad(
    x: Coordinates, params: Params, bounds: Bounds, horizon: Horizon, surrogate: str
) -> tuple[Metrics, Coordinates]:
    """Metrics of a batch and the gradient of each member's surrogate (non-finite entries 0)."""

    def total(x):
        m = batch_metrics(x, params, bounds, horizon)
        return jnp.sum(getattr(m, surrogate)), m

    grads, m = jax.grad(total, has_aux=True)(x)
    return m, jax.tree.map(lambda g: jnp.where(jnp.isfinite(g), g, 0.0), grads)


@partial(jax.jit, static_argnames="learning_rate")
def _ascent_step(
    x: Coordinates, grads: Coordinates, state: optax.OptState, bounds: Bounds, learning_rate: float
) -> tuple[Coordinates, optax.OptState]:
    """One Adam step uphill, then the projection back into the family."""
    with jax.numpy_dtype_promotion("standard"):  # optax mixes its int32 step count with floats
        updates, state = optax.adam(learning_rate).update(jax.tree.map(jnp.negative, grads), state, x)
    return jax.vmap(project, in_axes=(0, None))(optax.apply_updates(x, updates), bounds), state


_sample = jax.jit(jax.vmap(sample, in_axes=(0, None)))


def _draw(key: jax.Array, size: int, bounds: Bounds) -> Coordinates:
    return _sample(jax.vmap(partial(jax.random.fold_in, key))(jnp.arange(size)), bounds)


def _compile(fn, *args, **static) -> float:
    """Compile ``fn`` for these arguments, so a later call spelled the same way (static arguments
    by keyword) finds it in jit's cache; returns the seconds taken."""
    start = time.perf_counter()
    fn.lower(*args, **static).compile()
    return time.perf_counter() - start


class _Tracker:
    """The member with the largest pos_ultimate seen, and the histories."""

    def __init__(self) -> None:
        self.best, self.value = None, -np.inf
        self.values, self.surrogates = [], []

    def add(self, x: Coordinates, m: Metrics, surrogate: str) -> None:
        values = np.nan_to_num(np.asarray(m.pos_ultimate), nan=-np.inf)
        self.values.append(values)
        self.surrogates.append(np.asarray(getattr(m, surrogate)))
        i = int(np.argmax(values))
        if values[i] > self.value:
            self.value = float(values[i])
            self.best = jax.tree.map(lambda leaf: np.asarray(leaf[i]), x)

    def result(self, method: str, rollouts: int, wall_s: float, compile_s: float) -> Result:
        return Result(method, self.best, self.value, np.stack(self.values), np.stack(self.surrogates),
                      rollouts, wall_s, compile_s)  # fmt: skip


def gradient_ascent(
    params: Params,
    bounds: Bounds,
    horizon: Horizon,
    key: jax.Array,
    restarts: int,
    steps: int,
    learning_rate: float,
    surrogate: str,
    progress: bool = True,
) -> Result:
    """Projected gradient ascent of ``surrogate`` from ``restarts`` random members at once;
    ``steps`` gradient evaluations per restart (the last one is not followed by a step)."""
    x = replicated(_draw(key, restarts, bounds))  # placed as every later iterate: one program
    state = replicated(optax.adam(learning_rate).init(x))
    compile_s = _compile(_value_and_grad, x, params, bounds, horizon=horizon, surrogate=surrogate)
    compile_s += _compile(_ascent_step, x, x, state, bounds, learning_rate=learning_rate)
    tracker = _Tracker()
    start = time.perf_counter()
    bar = trange(steps, desc="gradient ascent", unit="step", disable=not progress, leave=False)
    for step in bar:
        m, grads = _value_and_grad(x, params, bounds, horizon=horizon, surrogate=surrogate)
        tracker.add(x, m, surrogate)
        bar.set_postfix(pos_ultimate=f"{tracker.value:.4g}")
        if step < steps - 1:
            x, state = replicated(_ascent_step(x, grads, state, bounds, learning_rate=learning_rate))
    return tracker.result("gradient", restarts * steps, time.perf_counter() - start, compile_s)


def random_search(
    params: Params,
    bounds: Bounds,
    horizon: Horizon,
    key: jax.Array,
    batch: int,
    batches: int,
    surrogate: str,
    progress: bool = True,
) -> Result:
    """``batches`` batches of ``batch`` random members (uniform in the box, then projected)."""
    keys = jax.random.split(key, batches)
    compile_s = _compile(_forward, _draw(keys[0], batch, bounds), params, bounds, horizon=horizon)
    tracker = _Tracker()
    start = time.perf_counter()
    bar = trange(batches, desc="random search", unit="batch", disable=not progress, leave=False)
    for i in bar:
        x = _draw(keys[i], batch, bounds)
        tracker.add(x, _forward(x, params, bounds, horizon=horizon), surrogate)
        bar.set_postfix(pos_ultimate=f"{tracker.value:.4g}")
    return tracker.result("random", batch * batches, time.perf_counter() - start, compile_s)
