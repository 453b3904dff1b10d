"""Validated, compiled entry points: one run, its trajectory, or a batch.

Parameters are call-time arguments, so new values (masses, gains, amplitudes) never
recompile; only the static horizon, ``save_every`` and the pytree structure do.

A batch runs in the batch-minor layout (:mod:`jaxquad.sim.layout`: the batch is the trailing,
contiguous axis of every array, no ``vmap``), which gives the numbers ``vmap`` gives at several
times its speed (benchmarks/RESULTS.md). When JAX sees several devices (on a CPU, start Python
with ``XLA_FLAGS=--xla_force_host_platform_device_count=N`` for N cores), a batch whose size
they divide is split over them, each device running its share on its own core.
"""

from __future__ import annotations

from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxquad.model.params import Params
from jaxquad.model.validation import check_horizon, check_params
from jaxquad.sim import layout
from jaxquad.sim.metrics import Metrics
from jaxquad.sim.rollout import Horizon, Trajectory, metrics_rollout, trajectory_rollout

DEFAULT_HORIZON = Horizon()  # 20 s at dt = 1 ms (SPEC Section 7)

_metrics = jax.jit(metrics_rollout, static_argnames=("horizon", "remat", "unroll"))
_trajectory = jax.jit(trajectory_rollout, static_argnames=("horizon", "save_every"))


@partial(jax.jit, static_argnames=("in_axes", "horizon", "unroll"))
def _batch(params: Params, in_axes: Any, horizon: Horizon, unroll: int) -> Metrics:
    axes = jax.tree.unflatten(jax.tree.structure(params), in_axes)
    return layout.batch_metrics(params, axes, horizon, unroll=unroll)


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
    flat_axes = tuple(layout.axes_leaves(in_axes))
    if unroll < 1:
        raise ValueError(f"unroll = {unroll!r}: must be a positive integer")
    return _batch(_spread(params, flat_axes), flat_axes, horizon, unroll)


def _spread(params: Params, flat_axes: tuple[int | None, ...]) -> Params:
    """Concrete parameters split over the devices along the batch (shared leaves replicated),
    when there are several devices and they divide the batch; anything else as it is."""
    devices = jax.devices()
    leaves = jax.tree.leaves(params)
    batched = [x for x, a in zip(leaves, flat_axes, strict=True) if a is not None]
    if len(devices) < 2 or not batched or any(isinstance(x, jax.core.Tracer) for x in leaves):
        return params
    if any(a not in (None, 0) for a in flat_axes) or batched[0].shape[0] % len(devices):
        return params
    mesh = Mesh(np.asarray(devices), ("batch",))

    def put(x: Any, axis: int | None) -> jax.Array:
        return jax.device_put(
            jnp.asarray(x), NamedSharding(mesh, PartitionSpec() if axis is None else PartitionSpec("batch"))
        )

    return jax.tree.unflatten(jax.tree.structure(params), [put(x, a) for x, a in zip(leaves, flat_axes, strict=True)])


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


def simulate_timed(
    params: Params, horizon: Horizon = DEFAULT_HORIZON, save_every: int = 10
) -> tuple[Metrics, Trajectory, dict[str, float]]:
    """:func:`simulate` with its compile and run times measured apart: (metrics, trajectory,
    {"compile_s", "run_s"}) in s."""
    import time

    check_params(params)
    check_horizon(horizon.T, horizon.dt, save_every)
    start = time.perf_counter()
    compiled = _trajectory.lower(params, horizon=horizon, save_every=save_every).compile()
    compiled_at = time.perf_counter()
    metrics, traj = jax.block_until_ready(compiled(params))
    return metrics, traj, {"compile_s": compiled_at - start, "run_s": time.perf_counter() - compiled_at}
