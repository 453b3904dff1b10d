"""The reference rollout: the closed loop exactly as the model defines it, the definition the fast
path (:mod:`jaxquad.sim.rollout`, ``backend="fast"`` of ``jq.simulate_batch``) is held to.

One run is one ``lax.scan`` over the integer step index k of classical RK4
(:func:`jaxquad.sim.integrator.rk4_step`) on the ``State`` pytree, from t_k = k dt to t_k + dt
with stages at t_k, t_k + dt/2 and t_k + dt; every stage evaluates ``closed_loop.derivative``,
reference and disturbance included, with ``jnp``'s own sin, cos and arctan; the metrics take
sample k from the signals at (t_k, x_k) before the step; the projected estimates are clipped
after it; a run whose state becomes non-finite or exceeds ``thresholds.blowup`` keeps its last
good state and is flagged. A batch is ``jax.vmap`` of one run. None of the fast path's layout
work (flat state, stage inputs shared by the batch, batch-minor arrays, polynomial
sin/cos/arctan) is here, so it is several times slower, and it has no adjoint.
"""

from __future__ import annotations

from functools import partial
from typing import Any

import jax
import jax.numpy as jnp

from jaxquad import _fastmath
from jaxquad.model import closed_loop
from jaxquad.model.params import Params
from jaxquad.sim import layout, metrics
from jaxquad.sim.integrator import rk4_step
from jaxquad.sim.metrics import Metrics
from jaxquad.sim.rollout import Horizon


def rollout(params: Params, horizon: Horizon) -> Metrics:
    """Metrics of one run."""
    n, dt = horizon.n_steps, horizon.dt
    dtype = params.plant.m.dtype
    field = partial(closed_loop.derivative, params=params)

    def step(carry, k):
        state, acc, frozen = carry
        new, out = rk4_step(field, k.astype(dtype) * dt, jnp.asarray(dt, dtype), state)
        acc = metrics.update(acc, k, state, out, params, n, dt)
        new = closed_loop.clip_estimates(new, params)
        leaves = jax.tree.leaves(new)
        finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in leaves]))
        largest = jnp.max(jnp.stack([jnp.max(jnp.abs(x)) for x in leaves]))
        frozen = frozen | ~finite | (largest > params.thresholds.blowup)
        return (jax.tree.map(lambda old, x: jnp.where(frozen, old, x), state, new), acc, frozen), None

    with _fastmath.exact():
        carry = (closed_loop.init(params), metrics.empty(dtype), jnp.zeros((), bool))
        state, acc, frozen = jax.lax.scan(step, carry, jnp.arange(n))[0]
        _, out = closed_loop.derivative(jnp.asarray(n, dtype) * dt, state, params)
        acc = metrics.update(acc, jnp.asarray(n), state, out, params, n, dt)
    return metrics.finalize(acc, params, n, frozen)


@partial(jax.jit, static_argnames=("in_axes", "horizon"))
def _batch(params: Params, in_axes: tuple[int | None, ...], horizon: Horizon) -> Metrics:
    axes = jax.tree.unflatten(jax.tree.structure(params), list(in_axes))
    size = layout.batch_size(params, axes)  # 1 when no leaf is batched, as in the fast path
    return jax.vmap(partial(rollout, horizon=horizon), in_axes=(axes,), axis_size=size)(params)


def simulate_batch(params: Params, in_axes: Any, horizon: Horizon) -> Metrics:
    """``jax.vmap`` of :func:`rollout` (``in_axes`` as for ``jq.simulate_batch``)."""
    return _batch(params, tuple(jax.tree.leaves(in_axes, is_leaf=lambda x: x is None)), horizon)
