"""Validated, compiled entry points: one run, its trajectory, or a batch through ``vmap``.

Parameters are call-time arguments, so new values (masses, gains, amplitudes) never
recompile; only the static horizon, ``save_every`` and the pytree structure do.
"""

from __future__ import annotations

from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad.metrics import Metrics
from jaxquad.params import Params
from jaxquad.rollout import Horizon, Trajectory, metrics_rollout, trajectory_rollout
from jaxquad.validation import check_horizon, check_params

DEFAULT_HORIZON = Horizon()  # 20 s at dt = 1 ms (SPEC Section 7)

_metrics = jax.jit(metrics_rollout, static_argnames=("horizon", "remat", "unroll"))
_trajectory = jax.jit(trajectory_rollout, static_argnames=("horizon", "save_every"))


@partial(jax.jit, static_argnames=("in_axes", "horizon", "remat", "unroll"))
def _batch(params: Params, in_axes: Any, horizon: Horizon, remat: bool, unroll: int) -> Metrics:
    axes = jax.tree.unflatten(jax.tree.structure(params), in_axes)
    return jax.vmap(partial(metrics_rollout, horizon=horizon, remat=remat, unroll=unroll), in_axes=(axes,))(params)


def simulate(params: Params, horizon: Horizon = DEFAULT_HORIZON, save_every: int = 10) -> tuple[Metrics, Trajectory]:
    """Metrics and the trajectory decimated by ``save_every`` of one run."""
    check_params(params)
    check_horizon(horizon.T, horizon.dt, save_every)
    return _trajectory(params, horizon=horizon, save_every=save_every)


def simulate_metrics(params: Params, horizon: Horizon = DEFAULT_HORIZON) -> Metrics:
    """Metrics of one run, accumulated inside the scan."""
    check_params(params)
    return _metrics(params, horizon=horizon)


def simulate_batch(params: Params, in_axes: Any, horizon: Horizon = DEFAULT_HORIZON, unroll: int = 1) -> Metrics:
    """Metrics of a batch: ``in_axes`` mirrors ``params`` (0 for batched leaves, None for shared)."""
    check_params(params)
    flat_axes = tuple(jax.tree.leaves(in_axes, is_leaf=lambda x: x is None))
    return _batch(params, flat_axes, horizon, False, unroll)


def stack(samples: list[Params]) -> tuple[Params, Params]:
    """Stack runs into one batch: leaves that differ get a leading axis, equal ones stay shared.
    Returns (params, in_axes) for :func:`simulate_batch` or ``jax.vmap``."""
    structure = jax.tree.structure(samples[0])
    columns = zip(*(jax.tree.leaves(s) for s in samples), strict=True)
    leaves, axes = [], []
    for column in columns:
        first = np.asarray(column[0])
        if all(np.array_equal(first, np.asarray(c)) for c in column[1:]):
            leaves.append(column[0])
            axes.append(None)
        else:
            leaves.append(jnp.stack(column))
            axes.append(0)
    return jax.tree.unflatten(structure, leaves), jax.tree.unflatten(structure, axes)
