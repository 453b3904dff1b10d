"""Rollouts: RK4 ``lax.scan``ned over the integer step index (SPEC Section 7), two modes.

* :func:`metrics_rollout`: metrics only, accumulated inside the scan (memory independent of
  the horizon); optional rematerialisation for gradients through long horizons.
* :func:`trajectory_rollout`: the same metrics plus the signals every ``save_every`` steps.

Step k runs from t_k = k dt (computed from the integer k) to t_k + dt; the estimates are
clipped after the step. A sample whose state becomes non-finite or exceeds
``thresholds.blowup`` is frozen at its last good state and flagged, so it never produces
NaN and never affects other samples of a batch.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial

import jax
import jax.numpy as jnp

from jaxquad import closed_loop, metrics
from jaxquad._pytree import pytree_dataclass
from jaxquad.closed_loop import Outputs, State
from jaxquad.integrator import rk4_step
from jaxquad.metrics import Accumulator, Metrics
from jaxquad.params import Params
from jaxquad.validation import check_horizon


@dataclasses.dataclass(frozen=True)
class Horizon:
    """Static run length: horizon T (s) and step dt (s); T must be a whole number of steps."""

    T: float = 20.0
    dt: float = 1e-3

    def __post_init__(self) -> None:
        check_horizon(self.T, self.dt)

    @property
    def n_steps(self) -> int:
        return int(round(self.T / self.dt))


@pytree_dataclass
class Trajectory:
    """Signals at t = 0, s dt, 2 s dt, ..., T for s = save_every (leading time axis)."""

    t: jax.Array
    state: State
    outputs: Outputs
    V_pos: jax.Array
    V_att: jax.Array


Carry = tuple[State, Accumulator, jax.Array]


def _step(params: Params, horizon: Horizon, carry: Carry, k: jax.Array) -> tuple[Carry, None]:
    """One RK4 step from sample k, adding sample k to the metrics."""
    state, acc, frozen = carry
    dtype = acc.pos_sq.dtype
    new, out = rk4_step(partial(closed_loop.derivative, params=params), k.astype(dtype) * horizon.dt, horizon.dt, state)
    acc = metrics.update(acc, k, state, out, params, horizon.n_steps, horizon.dt)
    new = closed_loop.clip_estimates(new, params)
    batch = frozen.ndim  # trailing batch axes (0 inside vmap)

    def per_sample(reduce, x):
        return reduce(x, axis=tuple(range(x.ndim - batch)))

    leaves = jax.tree.leaves(new)
    finite = jnp.all(jnp.stack([per_sample(jnp.all, jnp.isfinite(x)) for x in leaves]), axis=0)
    largest = jnp.max(jnp.stack([per_sample(jnp.max, jnp.abs(x)) for x in leaves]), axis=0)
    frozen = frozen | ~finite | (largest > params.thresholds.blowup)
    new = jax.tree.map(lambda old, x: jnp.where(frozen, old, x), state, new)
    return (new, acc, frozen), None


def _steps(params: Params, horizon: Horizon, carry: Carry, ks: jax.Array, remat: bool, unroll: int) -> Carry:
    body = partial(_step, params, horizon)
    if remat:
        body = jax.checkpoint(body)
    return jax.lax.scan(body, carry, ks, unroll=unroll)[0]


def _chunk_size(n_steps: int) -> int:
    """The divisor of n_steps nearest sqrt(n_steps): two-level checkpointing in O(sqrt N) memory."""
    divisors = [d for d in range(1, n_steps + 1) if n_steps % d == 0]
    return min(divisors, key=lambda d: abs(d - math.sqrt(n_steps)))


def _final_sample(params: Params, horizon: Horizon, carry: Carry) -> tuple[Metrics, State]:
    state, acc, frozen = carry
    n = horizon.n_steps
    dtype = acc.pos_sq.dtype
    _, out = closed_loop.derivative(jnp.asarray(n, dtype) * horizon.dt, state, params)
    acc = metrics.update(acc, jnp.asarray(n), state, out, params, n, horizon.dt)
    return metrics.finalize(acc, params, n, frozen), state


def _initial_carry(params: Params) -> Carry:
    """Initial state, empty metrics and the frozen flags; the batch shape is that of the mass."""
    m = params.plant.m
    return closed_loop.init(params), metrics.empty(m.dtype, m.shape), jnp.zeros(m.shape, bool)


def metrics_rollout(params: Params, horizon: Horizon, remat: bool = False, unroll: int = 1) -> Metrics:
    """Metrics of one run. With ``remat``, steps are rematerialised in two nested levels
    (chunks of about sqrt(N) steps), so a gradient stores O(sqrt N) states."""
    n = horizon.n_steps
    carry = _initial_carry(params)
    if remat:
        size = _chunk_size(n)
        ks = jnp.arange(n).reshape(n // size, size)
        chunk = jax.checkpoint(lambda c, row: (_steps(params, horizon, c, row, True, unroll), None))
        carry = jax.lax.scan(chunk, carry, ks)[0]
    else:
        carry = _steps(params, horizon, carry, jnp.arange(n), False, unroll)
    return _final_sample(params, horizon, carry)[0]


def _record(
    params: Params, horizon: Horizon, k: jax.Array, state: State
) -> tuple[jax.Array, State, Outputs, jax.Array, jax.Array]:
    t = k.astype(params.plant.m.dtype) * horizon.dt
    _, out = closed_loop.derivative(t, state, params)
    v_pos, v_att = metrics.lyapunov(state, out, params)
    return t, state, out, v_pos, v_att


def trajectory_rollout(params: Params, horizon: Horizon, save_every: int = 10) -> tuple[Metrics, Trajectory]:
    """Metrics and the signals every ``save_every`` steps (save_every must divide N)."""
    n = horizon.n_steps
    ks = jnp.arange(n).reshape(n // save_every, save_every)

    def chunk(carry: Carry, row: jax.Array):
        record = _record(params, horizon, row[0], carry[0])
        return _steps(params, horizon, carry, row, False, 1), record

    carry, records = jax.lax.scan(chunk, _initial_carry(params), ks)
    result, final_state = _final_sample(params, horizon, carry)
    last = _record(params, horizon, jnp.asarray(n), final_state)
    joined = jax.tree.map(lambda series, x: jnp.concatenate([series, x[None]]), records, last)
    return result, Trajectory(*joined)
