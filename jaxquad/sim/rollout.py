"""Rollouts: RK4 ``lax.scan``ned over the integer step index (docs/model.md §7), two modes.

* :func:`metrics_rollout`: metrics only, accumulated inside the scan (memory independent of
  the horizon); its gradient is the discrete adjoint of :mod:`jaxquad.sim.adjoint`.
* :func:`trajectory_rollout`: the same metrics plus the signals every ``save_every`` steps.

Step k runs from t_k = k dt (computed from the integer k) to t_k + dt; the estimates are
clipped after the step. A sample whose state becomes non-finite or exceeds
``thresholds.blowup`` is frozen at its last good state and flagged, so it never produces
NaN and never affects other samples of a batch.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import itertools
import math
import operator
from functools import partial

import jax
import jax.numpy as jnp

from jaxquad import _fastmath
from jaxquad._pytree import pytree_dataclass
from jaxquad.model import closed_loop
from jaxquad.model.closed_loop import Exogenous, Outputs, State
from jaxquad.model.params import Params
from jaxquad.model.validation import check_horizon
from jaxquad.sim import adjoint, metrics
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
        parts = jnp.split(x, list(itertools.accumulate(sizes[:-1])))  # one split: its transpose is one concatenate
        return jax.tree.unflatten(
            self.treedef, [part.reshape(c + self.batch) for part, c in zip(parts, self.components, strict=True)]
        )


_LAYOUTS: dict[tuple, _Flat] = {}  # _flat's answers, by _layout_key


def _flat(params: Params, batch: tuple[int, ...], state: State | None = None) -> _Flat:
    """The flat layout of the state for these parameters and trailing batch axes, computed once
    per program: from ``state`` when given (the initial state, which the caller has traced
    anyway), otherwise from the shapes of ``closed_loop.init``."""
    key = _layout_key(params, batch)
    if key not in _LAYOUTS:
        if state is None:
            treedef, components, _ = key
            shapes = [jax.ShapeDtypeStruct(c + (1,) * len(batch), dtype) for c, dtype in components]
            state = jax.eval_shape(partial(closed_loop.init, batch=batch), jax.tree.unflatten(treedef, shapes))
        leaves, state_def = jax.tree.flatten(state)
        _LAYOUTS[key] = _Flat(state_def, tuple(x.shape[: x.ndim - len(batch)] for x in leaves), batch)
    return _LAYOUTS[key]


def _layout_key(params: Params, batch: tuple[int, ...]) -> tuple:
    """What the layout depends on: the parameters' structure, their components' shapes (the
    batch axes left out: a shared leaf has 1 where a batched one has the batch) and dtypes."""
    leaves, treedef = jax.tree.flatten(params)
    return treedef, tuple((x.shape[: x.ndim - len(batch)], x.dtype) for x in leaves), batch


def _field(state: State, exo: Exogenous, params: Params) -> tuple[State, Outputs]:
    """``closed_loop.field`` as a jitted call: the four RK4 stages, the final sample and the
    adjoint's recomputed step share one trace of it (and one linearisation and transpose), so a
    program traces in about half the time; XLA inlines the calls into the same compiled program."""
    return _jitted_field(state, exo, params, exact=_fastmath.is_exact())


@partial(jax.jit, static_argnames="exact")
def _jitted_field(state: State, exo: Exogenous, params: Params, exact: bool) -> tuple[State, Outputs]:
    with _fastmath.exact() if exact else contextlib.nullcontext():
        return closed_loop.field(state, exo, params)


def _stage_inputs(params: Params, horizon: Horizon, k: jax.Array) -> StageInputs:
    """The reference and disturbance at the RK4 stage times t_k, t_k + dt/2, t_k + dt of step k."""
    t = k.astype(params.plant.m.dtype) * horizon.dt
    return tuple(closed_loop.exogenous(s, params) for s in (t, t + 0.5 * horizon.dt, t + horizon.dt))


def _advance(
    params: Params, horizon: Horizon, x: jax.Array, acc: Accumulator, inputs: StageInputs, k: jax.Array
) -> tuple[jax.Array, Accumulator]:
    """The RK4 step from sample k (estimates clipped after it) and the metrics with sample k added."""
    flat = _flat(params, x.shape[1:])

    def field(exo: Exogenous, y: jax.Array) -> tuple[jax.Array, Outputs]:
        slope, out = _field(flat.unravel(y), exo, params)
        return flat.ravel(slope), out

    new, out = rk4_step_inputs(field, inputs, horizon.dt, x)
    acc = metrics.update(acc, k, flat.unravel(x), out, params, horizon.n_steps, horizon.dt)
    return flat.ravel(closed_loop.clip_estimates(flat.unravel(new), params)), acc


def _step(params: Params, horizon: Horizon, carry: Carry, k: jax.Array) -> Carry:
    """One step of the fast path, freezing a sample whose new state leaves the blow-up bound.

    The stage inputs of step k arrive in the carry and those of step k + 1 leave in it: they
    depend on time only, so they are computed once per step for the whole batch, and the carry
    makes XLA store them rather than fuse (and so repeat) them into every sample's arithmetic."""
    x, acc, frozen, inputs = carry
    new, acc = _advance(params, horizon, x, acc, inputs, k)
    frozen = frozen | ~_within(new, params.thresholds.blowup)
    return jnp.where(frozen, x, new), acc, frozen, _stage_inputs(params, horizon, k + 1)


def _within(x: jax.Array, blowup: jax.Array) -> jax.Array:
    """Per sample: every state finite and at most ``blowup`` in magnitude (|x| <= blowup is false
    for NaN and inf), as elementwise ANDs over the 40 rows, which XLA fuses into one loop."""
    return functools.reduce(operator.and_, jnp.unstack(jnp.abs(x) <= blowup))


def _forward(
    params: Params, carry: adjoint.Carry, ks: jax.Array, store: bool, *, horizon: Horizon, unroll: int
) -> tuple[adjoint.Carry, adjoint.Carry | None]:
    """The fast path over the steps ``ks``: the carry after them and, with ``store``, the carry
    (x, acc, frozen) entering each step (stacked)."""

    def body(c: Carry, k: jax.Array) -> tuple[Carry, adjoint.Carry | None]:
        return _step(params, horizon, c, k), (c[:3] if store else None)

    final, stored = jax.lax.scan(body, (*carry, _stage_inputs(params, horizon, ks[0])), ks, unroll=unroll)
    return final[:3], stored


def _adjoint_step(
    params: Params, x: jax.Array, acc: Accumulator, k: jax.Array, *, horizon: Horizon
) -> tuple[jax.Array, Accumulator]:
    """:func:`_step` as the adjoint differentiates it: the stage inputs computed from k, and no
    freezing (the adjoint applies the stored frozen flags)."""
    return _advance(params, horizon, x, acc, _stage_inputs(params, horizon, k), k)


def _final_sample(params: Params, horizon: Horizon, carry: Carry) -> tuple[Metrics, State]:
    x, acc, frozen, inputs = carry
    state = _flat(params, x.shape[1:]).unravel(x)
    n = horizon.n_steps
    _, out = _field(state, inputs[0], params)  # the signals at t_N = N dt
    acc = metrics.update(acc, jnp.asarray(n), state, out, params, n, horizon.dt)
    return metrics.finalize(acc, params, n, frozen), state


def _initial_carry(params: Params, horizon: Horizon, batch: tuple[int, ...]) -> Carry:
    """Initial state, empty metrics, the frozen flags and the stage inputs of step 0, for the
    trailing ``batch`` axes (() for one run)."""
    inputs = _stage_inputs(params, horizon, jnp.asarray(0))
    state = closed_loop.init(params, batch)
    x = _flat(params, batch, state).ravel(state)
    return x, metrics.empty(params.plant.m.dtype, batch), jnp.zeros(batch, bool), inputs


def metrics_rollout(
    params: Params,
    horizon: Horizon,
    batch: tuple[int, ...] = (),
    unroll: int = 1,
    truncate: float = 0.0,
    adjoint_memory: int = adjoint.MEMORY,
) -> Metrics:
    """Metrics of one run, or of a batch in the batch-minor layout with trailing ``batch`` axes
    (jaxquad.sim.layout). Its gradient is the discrete
    adjoint (:mod:`jaxquad.sim.adjoint`): memory bounded by ``adjoint_memory`` bytes of stored
    carries at any horizon, at a few forward passes. With ``truncate`` > 0 (s), gradients do not
    flow through the state across segments of that length (truncated backpropagation: each
    segment's cost sees the parameters' effect within the segment only), which bounds the growth
    of gradients through a chaotic closed loop; values are unchanged."""
    n = horizon.n_steps
    x, acc, frozen, _ = _initial_carry(params, horizon, batch)
    forward = partial(_forward, horizon=horizon, unroll=unroll)
    step = partial(_adjoint_step, horizon=horizon)
    cut = int(round(truncate / horizon.dt)) if truncate > 0 else 0
    x, acc, frozen = adjoint.rollout(params, (x, acc, frozen), n, forward, step, cut, adjoint_memory)
    return _final_sample(params, horizon, (x, acc, frozen, _stage_inputs(params, horizon, jnp.asarray(n))))[0]


def plain_metrics_rollout(params: Params, horizon: Horizon, batch: tuple[int, ...] = ()) -> Metrics:
    """:func:`metrics_rollout` with JAX's own reverse mode through the scan (every step's
    residuals stored: O(N) memory); the reference its adjoint is tested against."""
    n = horizon.n_steps
    carry = _initial_carry(params, horizon, batch)[:3]
    x, acc, frozen = _forward(params, carry, jnp.arange(n), False, horizon=horizon, unroll=1)[0]
    return _final_sample(params, horizon, (x, acc, frozen, _stage_inputs(params, horizon, jnp.asarray(n))))[0]


def _record(
    params: Params, horizon: Horizon, k: jax.Array, state: State
) -> tuple[jax.Array, State, Outputs, jax.Array, jax.Array]:
    t = k.astype(params.plant.m.dtype) * horizon.dt
    _, out = closed_loop.derivative(t, state, params)
    v_pos, v_att = metrics.lyapunov(state, out, params)
    return t, state, out, v_pos, v_att


def trajectory_rollout(params: Params, horizon: Horizon, save_every: int = 10) -> tuple[Metrics, Trajectory]:
    """Metrics and the signals every ``save_every`` steps (save_every must divide N) of one run."""
    n = horizon.n_steps
    ks = jnp.arange(n).reshape(n // save_every, save_every)

    def chunk(carry: Carry, row: jax.Array):
        record = _record(params, horizon, row[0], _flat(params, ()).unravel(carry[0]))
        return jax.lax.scan(lambda c, k: (_step(params, horizon, c, k), None), carry, row)[0], record

    carry, records = jax.lax.scan(chunk, _initial_carry(params, horizon, ()), ks)
    result, final_state = _final_sample(params, horizon, carry)
    last = _record(params, horizon, jnp.asarray(n), final_state)
    joined = jax.tree.map(lambda series, x: jnp.concatenate([series, x[None]]), records, last)
    return result, Trajectory(*joined)
