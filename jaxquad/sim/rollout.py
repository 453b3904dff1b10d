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
import functools
import math
import operator
from functools import partial

import jax
import jax.numpy as jnp

from jaxquad._pytree import pytree_dataclass
from jaxquad.model import closed_loop
from jaxquad.model.closed_loop import Exogenous, Outputs, State
from jaxquad.model.params import Params
from jaxquad.model.validation import check_horizon
from jaxquad.sim import metrics
from jaxquad.sim.integrator import rk4_step_inputs
from jaxquad.sim.metrics import Accumulator, Metrics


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


StageInputs = tuple[Exogenous, Exogenous, Exogenous]
Carry = tuple[jax.Array, Accumulator, jax.Array, StageInputs]  # flat state (see _Flat), metrics, frozen, inputs


@dataclasses.dataclass(frozen=True)
class _Flat:
    """The 40 states as one array of shape (40, *batch), in the order of ``State``'s leaves.

    RK4 works on this array: each stage's slope is one concatenation, which XLA stores once,
    whereas a slope split over 14 leaves is recomputed inside every fusion that reads it."""

    treedef: jax.tree_util.PyTreeDef
    components: tuple[tuple[int, ...], ...]
    batch: tuple[int, ...]

    def ravel(self, state: State) -> jax.Array:
        rows = [
            jnp.broadcast_to(x, c + self.batch).reshape((-1, *self.batch))
            for x, c in zip(jax.tree.leaves(state), self.components, strict=True)
        ]
        return jnp.concatenate(rows)

    def unravel(self, x: jax.Array) -> State:
        sizes = [math.prod(c) for c in self.components]
        starts = [sum(sizes[:i]) for i in range(len(sizes))]
        return jax.tree.unflatten(
            self.treedef,
            [x[a : a + n].reshape(c + self.batch) for a, n, c in zip(starts, sizes, self.components, strict=True)],
        )


def _flat(params: Params) -> _Flat:
    """The flat layout of the state for these parameters (batch shape: that of the mass)."""
    batch = params.plant.m.shape
    leaves, treedef = jax.tree.flatten(jax.eval_shape(closed_loop.init, params))
    return _Flat(treedef, tuple(x.shape[: x.ndim - len(batch)] for x in leaves), batch)


def _stage_inputs(params: Params, horizon: Horizon, k: jax.Array) -> StageInputs:
    """The reference and disturbance at the RK4 stage times t_k, t_k + dt/2, t_k + dt of step k."""
    t = k.astype(params.plant.m.dtype) * horizon.dt
    return tuple(closed_loop.exogenous(s, params) for s in (t, t + 0.5 * horizon.dt, t + horizon.dt))


def _step(params: Params, horizon: Horizon, carry: Carry, k: jax.Array) -> tuple[Carry, None]:
    """One RK4 step from sample k, adding sample k to the metrics.

    The stage inputs of step k arrive in the carry and those of step k + 1 leave in it: they
    depend on time only, so they are computed once per step for the whole batch, and the carry
    makes XLA store them rather than fuse (and so repeat) them into every sample's arithmetic."""
    x, acc, frozen, inputs = carry
    flat = _flat(params)

    def field(exo: Exogenous, y: jax.Array) -> tuple[jax.Array, Outputs]:
        slope, out = closed_loop.field(flat.unravel(y), exo, params)
        return flat.ravel(slope), out

    new, out = rk4_step_inputs(field, inputs, horizon.dt, x)
    acc = metrics.update(acc, k, flat.unravel(x), out, params, horizon.n_steps, horizon.dt)
    new = flat.ravel(closed_loop.clip_estimates(flat.unravel(new), params))
    frozen = frozen | ~_within(new, params.thresholds.blowup)
    return (jnp.where(frozen, x, new), acc, frozen, _stage_inputs(params, horizon, k + 1)), None


def _within(x: jax.Array, blowup: jax.Array) -> jax.Array:
    """Per sample: every state finite and at most ``blowup`` in magnitude (|x| <= blowup is false
    for NaN and inf), as elementwise ANDs over the 40 rows, which XLA fuses into one loop."""
    return functools.reduce(operator.and_, list(jnp.abs(x) <= blowup))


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
    x, acc, frozen, inputs = carry
    state = _flat(params).unravel(x)
    n = horizon.n_steps
    _, out = closed_loop.field(state, inputs[0], params)  # the signals at t_N = N dt
    acc = metrics.update(acc, jnp.asarray(n), state, out, params, n, horizon.dt)
    return metrics.finalize(acc, params, n, frozen), state


def _initial_carry(params: Params, horizon: Horizon) -> Carry:
    """Initial state, empty metrics, the frozen flags and the stage inputs of step 0; the batch
    shape is that of the mass."""
    m = params.plant.m
    inputs = _stage_inputs(params, horizon, jnp.asarray(0))
    x = _flat(params).ravel(closed_loop.init(params))
    return x, metrics.empty(m.dtype, m.shape), jnp.zeros(m.shape, bool), inputs


def metrics_rollout(
    params: Params, horizon: Horizon, remat: bool = False, unroll: int = 1, truncate: float = 0.0
) -> Metrics:
    """Metrics of one run. With ``remat``, steps are rematerialised in two nested levels
    (chunks of about sqrt(N) steps), so a gradient stores O(sqrt N) states. With ``truncate``
    > 0 (s), gradients do not flow through the state across segments of about that length
    (truncated backpropagation: each segment's cost sees the parameters' effect within the
    segment only), which bounds the growth of gradients through a chaotic closed loop; values
    are unchanged."""
    n = horizon.n_steps
    carry = _initial_carry(params, horizon)
    if not remat and truncate <= 0:
        return _final_sample(params, horizon, _steps(params, horizon, carry, jnp.arange(n), False, unroll))[0]
    size = _chunk_size(n)
    ks = jnp.arange(n).reshape(n // size, size)
    every = max(1, round(truncate / (size * horizon.dt))) if truncate > 0 else 0

    def chunk(c: Carry, row: jax.Array) -> tuple[Carry, None]:
        if every:
            cut = (row[0] > 0) & ((row[0] // size) % every == 0)
            c = (jnp.where(cut, jax.lax.stop_gradient(c[0]), c[0]), *c[1:])
        return _steps(params, horizon, c, row, remat, unroll), None

    carry = jax.lax.scan(jax.checkpoint(chunk) if remat else chunk, carry, ks)[0]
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
        record = _record(params, horizon, row[0], _flat(params).unravel(carry[0]))
        return _steps(params, horizon, carry, row, False, 1), record

    carry, records = jax.lax.scan(chunk, _initial_carry(params, horizon), ks)
    result, final_state = _final_sample(params, horizon, carry)
    last = _record(params, horizon, jnp.asarray(n), final_state)
    joined = jax.tree.map(lambda series, x: jnp.concatenate([series, x[None]]), records, last)
    return result, Trajectory(*joined)
