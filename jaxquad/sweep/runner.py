"""Run a sweep: chunks of samples x variants through ``jq.simulate_batch``, sharded over devices.

Each chunk of ``chunk_size`` samples becomes one batch of samples x variants runs (the
variants are switch leaves, so one compiled program evaluates all of them); metrics are
accumulated inside the scan, so memory depends on the chunk, never on ``n_samples`` or the
horizon. The last chunk is padded to the same shape (no recompilation) and its padding dropped.

Sharding: a 1-D mesh (axis ``batch``) over ``jax.devices()``; one call evaluates one chunk
per device, its runs sharded over the batch axis (``NamedSharding(mesh, P("batch"))`` for the
batched leaves, replicated shared leaves) and simulated by ``jq.simulate_batch`` on each
device's shard under ``jax.shard_map`` (no communication). Every sample's values come from
(seed, index) alone and every device runs the same program on a chunk-sized batch, so the
sampled values never depend on chunk size or device count, and the metrics do not either, up
to rounding: XLA's code for a batch depends on its shape (float64: ~1e-13 relative between
chunk sizes) and, on CPU, a multi-device executable is optimised slightly differently from a
single-device one (a few values differ in the last bit).

Multi-host: start every host with the same command and ``--distributed`` (it calls
``jax.distributed.initialize()``, configured by the cluster's environment or by
JAX_COORDINATOR_ADDRESS, JAX_NUM_PROCESSES and JAX_PROCESS_ID); ``jax.devices()`` then spans
all hosts, each host builds its own shards (``jax.make_array_from_callback``), process 0
decides which chunks remain (broadcast to all) and is the only one writing to DIR.
"""

from __future__ import annotations

import sys
import time
from functools import partial
from pathlib import Path

import jax
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from tqdm import tqdm

import jaxquad as jq
from jaxquad.sweep import storage, variants
from jaxquad.sweep.config import SweepConfig
from jaxquad.sweep.sampling import Sampler, make_sampler


def _spec(axis: int | None) -> PartitionSpec:
    return PartitionSpec("batch") if axis == 0 else PartitionSpec()


def _put(x: np.ndarray, mesh: Mesh, axis: int | None) -> jax.Array:
    return jax.make_array_from_callback(x.shape, NamedSharding(mesh, _spec(axis)), lambda index: x[index])


@partial(jax.jit, static_argnames=("axes", "horizon", "mesh"))
def _simulate_sharded(params: jq.Params, axes: tuple, horizon: jq.Horizon, mesh: Mesh) -> jq.Metrics:
    """jq.simulate_batch on each device's shard (shard_map): every device compiles the same
    program on its own runs, whatever the number of devices."""
    in_axes = jax.tree.unflatten(jax.tree.structure(params), list(axes))
    specs = jax.tree.unflatten(jax.tree.structure(params), [_spec(a) for a in axes])
    local = partial(jq.simulate_batch, in_axes=in_axes, horizon=horizon)
    return jax.shard_map(local, mesh=mesh, in_specs=(specs,), out_specs=PartitionSpec("batch"), check_vma=False)(params)


def _to_host(tree):
    if jax.process_count() > 1:
        return multihost_utils.process_allgather(tree, tiled=True)
    return jax.device_get(tree)


def evaluate_chunks(sampler: Sampler, chunks: list[np.ndarray], mesh: Mesh, size: int) -> list[dict[str, np.ndarray]]:
    """Result columns of each chunk of sample indices (one row per sample and variant, sample-major).

    One call of jq.simulate_batch evaluates one chunk per device: every chunk is padded to
    ``size`` samples (the last sample repeated) and the group to one chunk per device (the last
    chunk repeated), so each device always runs the same program on size x variants runs and a
    sample's results depend on its chunk position, never on the device count."""
    config = sampler.config
    n_variants, n_devices = len(config.variants), mesh.devices.size
    padded = [np.concatenate([c, np.full(size - len(c), c[-1])]) for c in chunks]
    padded += [padded[-1]] * (n_devices - len(padded))
    draws = sampler.draw(np.concatenate(padded))
    axes = [0 if b else None for b in sampler.batched]
    leaves, axes = variants.expand(sampler.leaves(draws), axes, sampler.names, config.variants, size * n_devices)
    params = jax.tree.unflatten(sampler.treedef, [_put(x, mesh, a) for x, a in zip(leaves, axes, strict=True)])
    metrics = storage.metric_columns(_to_host(_simulate_sharded(params, tuple(axes), config.horizon, mesh)))
    sampled = sampler.columns(draws)
    out = []
    for k, indices in enumerate(chunks):
        n = len(indices)
        rows = slice(k * size * n_variants, (k * size + n) * n_variants)
        samples = slice(k * size, k * size + n)
        columns = {"sample": np.repeat(indices, n_variants), "variant": np.tile(np.asarray(config.variants), n)}
        columns |= {name: np.repeat(v[samples], n_variants) for name, v in sampled.items()}
        columns |= {name: v[rows] for name, v in metrics.items()}
        out.append(columns)
    return out


def _remaining(out: Path, count: int) -> list[int]:
    """Chunks still to do, as process 0 sees them (broadcast to every process)."""
    mask = np.ones(count, bool)
    mask[sorted(storage.done_chunks(out))] = False
    if jax.process_count() > 1:
        mask = np.asarray(multihost_utils.broadcast_one_to_all(mask))
    return [int(c) for c in np.flatnonzero(mask)]


def run_sweep(
    config: SweepConfig, out: str | Path, resume: bool = False, overwrite: bool = False, progress: bool = True
) -> Path:
    """Run (or ``resume``) the sweep into ``out``; returns the path of results.parquet.
    Ctrl-C stops after the chunk in flight; every finished chunk is kept."""
    out = Path(out)
    sampler = make_sampler(config)
    writer = jax.process_index() == 0
    if writer:
        storage.prepare(out, config, sampler.describe(), resume, overwrite)
    count = storage.n_chunks(config)
    todo = _remaining(out, count)
    devices = jax.devices()
    mesh = Mesh(np.asarray(devices), ("batch",))
    size = storage.chunk_size(config)
    steps = config.horizon.n_steps
    done_samples = config.n_samples - sum(len(storage.chunk_indices(config, c)) for c in todo)
    bar = tqdm(
        total=config.n_samples, initial=done_samples, unit="sample", desc=config.name, disable=not progress,
        dynamic_ncols=True, file=sys.stderr,
    )  # fmt: skip
    finished = count - len(todo)
    try:
        for first in range(0, len(todo), len(devices)):
            group = todo[first : first + len(devices)]
            chunks = [storage.chunk_indices(config, c) for c in group]
            start = time.perf_counter()
            results = evaluate_chunks(sampler, chunks, mesh, size)
            wall = time.perf_counter() - start
            samples = sum(len(c) for c in chunks)
            for chunk, indices, columns in zip(group, chunks, results, strict=True):
                meta = {
                    "wall_s": wall * len(indices) / samples, "first_in_process": first == 0, "samples": len(indices),
                    "size": size, "runs": len(indices) * len(config.variants), "steps": steps, "devices": len(devices),
                    "platform": devices[0].platform,
                }  # fmt: skip
                if writer:
                    storage.write_chunk(out, chunk, columns, meta)
                finished += 1
            bar.set_postfix_str(f"{samples * len(config.variants) * steps / wall:.3g} sample-steps/s", refresh=False)
            bar.update(samples)
    except KeyboardInterrupt:
        bar.close()
        print(
            f"\ninterrupted: {finished} of {count} chunks are saved in {out}/; continue with --resume", file=sys.stderr
        )
        raise
    bar.close()
    return storage.combine(out, count) if writer else out / storage.RESULTS
