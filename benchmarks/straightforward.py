"""The straightforward closed loop, the reference of the fast path.

One run is one ``lax.scan`` of RK4 steps (``jaxquad.sim.integrator.rk4_step``) on the ``State``
pytree, with ``jq.derivative`` (reference and disturbance evaluated inside every stage),
metrics accumulated per step and a sample frozen once a state is non-finite or above
``thresholds.blowup``; a batch is ``jax.vmap`` of it. This is SPEC Section 7 as written, with
none of the fast path's layout work (jaxquad/rollout.py, jaxquad/layout.py): the float64
metrics of ``jq.simulate_batch`` must equal these (tests/test_fast_path.py), and
benchmarks/compare.py times it as the "naive vmap" entry.
"""

from __future__ import annotations

from functools import partial
from typing import Any

import jax
import jax.numpy as jnp

from jaxquad.model import closed_loop
from jaxquad.model.params import Params
from jaxquad.sim import metrics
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
        new, out = rk4_step(field, k.astype(dtype) * dt, dt, state)
        acc = metrics.update(acc, k, state, out, params, n, dt)
        new = closed_loop.clip_estimates(new, params)
        leaves = jax.tree.leaves(new)
        finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in leaves]))
        largest = jnp.max(jnp.stack([jnp.max(jnp.abs(x)) for x in leaves]))
        frozen = frozen | ~finite | (largest > params.thresholds.blowup)
        return (jax.tree.map(lambda old, x: jnp.where(frozen, old, x), state, new), acc, frozen), None

    carry = (closed_loop.init(params), metrics.empty(dtype), jnp.zeros((), bool))
    state, acc, frozen = jax.lax.scan(step, carry, jnp.arange(n))[0]
    _, out = closed_loop.derivative(jnp.asarray(n, dtype) * dt, state, params)
    acc = metrics.update(acc, jnp.asarray(n), state, out, params, n, dt)
    return metrics.finalize(acc, params, n, frozen)


@partial(jax.jit, static_argnames=("in_axes", "horizon"))
def simulate_batch(params: Params, in_axes: Any, horizon: Horizon) -> Metrics:
    """``jax.vmap`` of :func:`rollout` (``in_axes`` as for ``jq.simulate_batch``)."""
    return jax.vmap(partial(rollout, horizon=horizon), in_axes=(in_axes,))(params)
