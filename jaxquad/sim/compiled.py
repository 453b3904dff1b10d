"""Validated, compiled entry points: one run, its trajectory, or a batch.

Parameters are call-time arguments, so new values (masses, gains, amplitudes) never
recompile; only the static horizon, ``save_every`` and the pytree structure do.

A batch runs in the batch-minor layout (:mod:`jaxquad.sim.layout`: the batch is the trailing,
contiguous axis of every array, no ``vmap``), which gives the numbers ``vmap`` gives at several
times its speed (benchmarks/RESULTS.md). It is split over ``jax.devices()`` by ``shard_map``
(on a CPU, one device per core: the ``jaxquad`` command line asks XLA for them) and run on each
device in blocks of at most ``BLOCK`` samples, whose working set stays in the L2 cache. Every
block holds a multiple of ``LANES`` samples (the batch is padded with copies of its last
sample), so each sample runs through the same vectorised code whatever the batch size and
device count, and its results do not depend on them.

``jax.grad`` of :func:`simulate_batch` is the discrete adjoint of :mod:`jaxquad.sim.adjoint`:
memory bounded at any horizon, at a few forward passes.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxquad.model.params import Params
from jaxquad.model.validation import check_horizon, check_params
from jaxquad.sim import adjoint, layout, reference_rollout
from jaxquad.sim.metrics import Metrics
from jaxquad.sim.rollout import Horizon, Trajectory, metrics_rollout, trajectory_rollout

DEFAULT_HORIZON = Horizon()  # 20 s at dt = 1 ms (docs/model.md §7)
BLOCK = 256  # samples per device and block: the rows of one step stay in the L2 cache (RESULTS.md)
LANES = 16  # blocks are multiples of this (the widest float32 vector), so no sample runs in a loop tail

_metrics = jax.jit(metrics_rollout, static_argnames=("horizon", "batch", "unroll", "truncate", "adjoint_memory"))
_trajectory = jax.jit(trajectory_rollout, static_argnames=("horizon", "save_every"))


def simulate(params: Params, horizon: Horizon = DEFAULT_HORIZON, save_every: int = 10) -> tuple[Metrics, Trajectory]:
    """Metrics and the trajectory decimated by ``save_every`` of one run."""
    check_params(params)
    check_horizon(horizon.T, horizon.dt, save_every)
    return _trajectory(params, horizon=horizon, save_every=save_every)


def simulate_metrics(params: Params, horizon: Horizon = DEFAULT_HORIZON) -> Metrics:
    """Metrics of one run, accumulated inside the scan."""
    check_params(params)
    return _metrics(params, horizon=horizon)


def simulate_batch(
    params: Params,
    in_axes: Any,
    horizon: Horizon = DEFAULT_HORIZON,
    *,
    truncate: float = 0.0,
    unroll: int = 1,
    backend: str = "fast",
) -> Metrics:
    """Metrics of a batch, with a leading batch axis: ``in_axes`` mirrors ``params`` (the batch
    axis of a batched leaf, None for a shared one), as for ``jax.vmap``. ``backend="fast"``
    differentiates in every leaf (batched or shared) by the discrete adjoint, ``truncate`` (s) as
    in :func:`jaxquad.sim.rollout.metrics_rollout`; ``backend="reference"`` is the readable
    definition it is tested against (:mod:`jaxquad.sim.reference_rollout`, ``jax.vmap``).

    Called with arrays, each of ``jax.local_devices()`` runs its share of the batch through the
    same single-device program, so every sample's metrics are the same bit for bit whatever the
    batch size and device count; traced (under ``jax.grad``, ``jax.jit``), the batch is split by
    ``jax.shard_map`` inside the caller's program."""
    check_params(params)
    if unroll < 1:
        raise ValueError(f"unroll = {unroll!r}: must be a positive integer")
    if backend == "reference":
        if truncate or unroll != 1:
            raise ValueError("backend='reference' takes neither truncate nor unroll")
        return reference_rollout.simulate_batch(params, in_axes, horizon)
    if backend != "fast":
        raise ValueError(f"backend = {backend!r}: must be 'fast' or 'reference'")
    axes = tuple(layout.axes_leaves(in_axes))
    if any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(params)):
        return _sharded(params, axes, horizon, truncate, unroll)
    return _dispatched(params, axes, horizon, truncate, unroll)


def split(size: int, devices: int) -> tuple[int, int]:
    """(blocks per device, samples per block) for a batch of ``size`` on ``devices``: the fewest
    blocks of at most BLOCK samples, each a multiple of LANES."""
    per_device = math.ceil(size / devices)
    blocks = math.ceil(per_device / BLOCK)
    return blocks, LANES * math.ceil(per_device / (blocks * LANES))


def _local(
    leaves: list[jax.Array],
    treedef: Any,
    axes: tuple[int | None, ...],
    horizon: Horizon,
    truncate: float,
    unroll: int,
    blocks: int,
    memory: int,
) -> Metrics:
    """One device's share (batch axis first, ``blocks`` x block samples): its blocks one after another."""
    in_axes = jax.tree.unflatten(treedef, [None if a is None else 0 for a in axes])

    def run(block_leaves: list[jax.Array]) -> Metrics:
        p = jax.tree.unflatten(treedef, block_leaves)
        return layout.batch_metrics(p, in_axes, horizon, unroll=unroll, truncate=truncate, adjoint_memory=memory)

    if blocks == 1:
        return run(list(leaves))
    size = next(x.shape[0] for x, a in zip(leaves, axes, strict=True) if a is not None)
    shaped = [
        x if a is None else x.reshape(blocks, size // blocks, *x.shape[1:]) for x, a in zip(leaves, axes, strict=True)
    ]
    batched = [i for i, a in enumerate(axes) if a is not None]

    def one(xs: list[jax.Array]) -> Metrics:
        merged = list(shaped)
        for i, x in zip(batched, xs, strict=True):
            merged[i] = x
        return run(merged)

    out = jax.lax.map(one, [shaped[i] for i in batched])
    return jax.tree.map(lambda x: x.reshape(size, *x.shape[2:]), out)


_local_jit = jax.jit(_local, static_argnames=("treedef", "axes", "horizon", "truncate", "unroll", "blocks", "memory"))


def _batch_first(params: Params, axes: tuple[int | None, ...]) -> tuple[list[Any], Any, int]:
    """(leaves with the batch axis first, treedef, batch size)."""
    treedef = jax.tree.structure(params)
    leaves = [x if a is None else (np if isinstance(x, np.ndarray) else jnp).moveaxis(x, a, 0)
              for x, a in zip(jax.tree.leaves(params), axes, strict=True)]  # fmt: skip
    return (
        leaves,
        treedef,
        layout.batch_size(jax.tree.unflatten(treedef, leaves), jax.tree.unflatten(treedef, list(axes))),
    )


def _dispatched(
    params: Params, axes: tuple[int | None, ...], horizon: Horizon, truncate: float, unroll: int
) -> Metrics:
    """Each local device's share of the batch (the last sample repeated to fill it) through one
    single-device program, dispatched from a thread per device so that their first (compiling)
    calls run side by side; the shares are joined into one array sharded over the devices."""
    devices = jax.local_devices()
    leaves, treedef, size = _batch_first(params, axes)
    blocks, block = split(size, len(devices))
    per = blocks * block
    static = {"treedef": treedef, "axes": axes, "horizon": horizon, "truncate": truncate, "unroll": unroll,
              "blocks": blocks, "memory": adjoint.MEMORY // blocks}  # fmt: skip

    def placed(k: int) -> list[jax.Array]:
        rows = np.minimum(np.arange(k * per, (k + 1) * per), size - 1)
        return [jax.device_put(x if a is None else x[rows], devices[k]) for x, a in zip(leaves, axes, strict=True)]

    local = [placed(k) for k in range(len(devices))]
    if len(devices) == 1:
        return jax.tree.map(lambda x: x[:size], _local_jit(local[0], **static))
    # Trace here, once (1 ms when already traced): threads that miss JAX's trace cache together
    # would each trace the program, one after another under the GIL, before compiling side by side.
    _local_jit.trace(local[0], **static)
    with ThreadPoolExecutor(len(devices)) as pool:
        shares = list(pool.map(partial(_local_jit, **static), local))
    mesh = _mesh(devices)

    def join(*parts: jax.Array) -> jax.Array:
        shape = (per * len(devices), *parts[0].shape[1:])
        sharding = NamedSharding(mesh, PartitionSpec("batch"))
        return jax.make_array_from_single_device_arrays(shape, sharding, list(parts))[:size]

    return jax.tree.map(join, *shares)


@partial(jax.jit, static_argnames=("axes", "horizon", "truncate", "unroll"))
def _sharded(params: Params, axes: tuple[int | None, ...], horizon: Horizon, truncate: float, unroll: int) -> Metrics:
    """The batch split over the local devices by ``shard_map`` inside a traced program (or, inside
    the caller's own ``shard_map``, this device's batch as it is)."""
    leaves, treedef, size = _batch_first(params, axes)
    if not jax.sharding.get_abstract_mesh().empty:
        blocks, block = split(size, 1)
        leaves = [x if a is None else pad_leading(x, blocks * block) for x, a in zip(leaves, axes, strict=True)]
        metrics = _local(leaves, treedef, axes, horizon, truncate, unroll, blocks, adjoint.MEMORY // blocks)
        return jax.tree.map(lambda x: x[:size], metrics)
    devices = jax.local_devices()
    blocks, block = split(size, len(devices))
    total = len(devices) * blocks * block
    leaves = [x if a is None else pad_leading(x, total) for x, a in zip(leaves, axes, strict=True)]
    memory = adjoint.MEMORY // (len(devices) * blocks)

    def local(*leaves: jax.Array) -> Metrics:
        return _local(list(leaves), treedef, axes, horizon, truncate, unroll, blocks, memory)

    mesh = _mesh(devices)
    specs = tuple(PartitionSpec() if a is None else PartitionSpec("batch") for a in axes)
    metrics = jax.shard_map(local, mesh=mesh, in_specs=specs, out_specs=PartitionSpec("batch"), check_vma=False)(
        *leaves
    )
    return jax.tree.map(lambda x: x[:size], metrics)


def replicated(tree: Any) -> Any:
    """``tree`` placed whole on every local device, where a traced batch's shared results (a
    gradient of shared parameters) live. A jitted program's signature includes where its
    arguments are, so an optimiser's iterates fed back into one keep a single program only when
    every iterate, the first (host arrays) included, is placed the same way."""
    return jax.device_put(tree, NamedSharding(_mesh(jax.local_devices()), PartitionSpec()))


def _mesh(devices: list[Any]) -> Mesh:
    """The one-axis ("batch") mesh of ``devices`` that batches are split over."""
    return Mesh(np.asarray(devices), ("batch",))


def pad_leading(x: jax.Array, total: int) -> jax.Array:
    """``x`` with its leading (batch) axis extended to ``total`` by copies of its last entry."""
    return (
        jnp.concatenate([x, jnp.broadcast_to(x[-1:], (total - x.shape[0], *x.shape[1:]))]) if total > x.shape[0] else x
    )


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
