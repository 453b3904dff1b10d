"""Run a sweep: chunks of samples x variants through ``jq.simulate_batch``, one chunk at a time.

Each chunk of ``chunk_size`` samples becomes one batch of samples x variants runs (the
variants are switch leaves, so one compiled program evaluates all of them); metrics are
accumulated inside the scan, so memory depends on the chunk, never on ``n_samples`` or the
horizon. The last chunk is padded to the same shape (no recompilation) and its padding dropped.
``jq.simulate_batch`` splits each chunk over the local devices, one single-device program per
device, so a sample's metrics are the same bit for bit whatever the chunk size and the device
count (tests/test_sweep_run.py). Without a ``chunk_size`` in the config, a chunk holds
``RUNS_PER_DEVICE`` runs per device, where the kernel runs at its full speed.

The host's work overlaps the devices': a chunk is sampled and dispatched, and only then is the
previous chunk's result fetched and written, while the devices run the new one.

Ctrl-C: the first stops the sweep after the chunk in flight, which is kept; a second stops it
at once. Every finished chunk is on disk either way; ``--resume`` continues.

Multi-process (``jaxquad sweep --distributed``, one process per host or GPU): every process
runs the chunks ``todo[process_index::process_count]`` on its own devices and writes them into
the shared DIR; process 0 writes the manifest and joins the chunks at the end.
"""

from __future__ import annotations

import math
import signal
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import jax
import numpy as np
from jax.experimental import multihost_utils
from tqdm import tqdm

import jaxquad as jq
from jaxquad.sweep import storage, variants
from jaxquad.sweep.config import SweepConfig
from jaxquad.sweep.sampling import Sampler, make_sampler

RUNS_PER_DEVICE = 2048  # runs (samples x variants) per device in a chunk without a chunk_size: 8 blocks


def default_chunk_size(config: SweepConfig, devices: int) -> int:
    """Samples per chunk when the config gives none: about RUNS_PER_DEVICE runs on each device,
    evened out over the chunks so that the last one is nearly full."""
    target = max(1, math.ceil(devices * RUNS_PER_DEVICE / len(config.variants)))
    chunks = math.ceil(config.n_samples / target)
    return math.ceil(config.n_samples / chunks)


def dispatch(sampler: Sampler, indices: np.ndarray, size: int) -> jq.Metrics:
    """Start the runs of one chunk (its sample indices, padded to ``size`` with the last one) on
    the devices; returns at once, with the metrics still being computed."""
    config = sampler.config
    padded = np.concatenate([indices, np.full(size - len(indices), indices[-1])])
    draws = sampler.draw(padded)
    axes = [0 if b else None for b in sampler.batched]
    leaves, axes = variants.expand(sampler.leaves(draws), axes, sampler.names, config.variants, size)
    params = jax.tree.unflatten(sampler.treedef, leaves)
    in_axes = jax.tree.unflatten(sampler.treedef, axes)
    return jq.simulate_batch(params, in_axes, config.horizon)


def collect(sampler: Sampler, indices: np.ndarray, metrics: jq.Metrics) -> dict[str, np.ndarray]:
    """The result columns of a dispatched chunk (one row per sample and variant, sample-major);
    waits for its metrics."""
    config = sampler.config
    n, n_variants = len(indices), len(config.variants)
    values = storage.metric_columns(jax.device_get(metrics))
    sampled = sampler.columns(sampler.draw(indices))
    columns = {"sample": np.repeat(indices, n_variants), "variant": np.tile(np.asarray(config.variants), n)}
    columns |= {name: np.repeat(v, n_variants) for name, v in sampled.items()}
    return columns | {name: v[: n * n_variants] for name, v in values.items()}


def _barrier(name: str) -> None:
    if jax.process_count() > 1:
        multihost_utils.sync_global_devices(name)


def _remaining(out: Path, count: int) -> list[int]:
    """Chunks still to do, as process 0 sees them (broadcast to every process)."""
    mask = np.ones(count, bool)
    mask[sorted(c for c in storage.done_chunks(out) if c < count)] = False
    if jax.process_count() > 1:
        mask = np.asarray(multihost_utils.broadcast_one_to_all(mask))
    return [int(c) for c in np.flatnonzero(mask)]


class _Stop:
    """SIGINT while the sweep runs: the first sets ``requested`` (the loop stops after the chunk
    in flight), a second raises KeyboardInterrupt at once."""

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum: int, frame: Any) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print("\nstopping after the chunk in flight (Ctrl-C again to stop now)", file=sys.stderr)


@contextmanager
def _interruptible() -> Iterator[_Stop]:
    stop = _Stop()
    try:
        previous = signal.signal(signal.SIGINT, stop)
    except ValueError:  # not the main thread: Ctrl-C is the caller's
        yield stop
        return
    try:
        yield stop
    finally:
        signal.signal(signal.SIGINT, previous)


def plan(config: SweepConfig, out: Path, resume: bool) -> SweepConfig:
    """The config with its chunk size settled: a resumed sweep keeps the one in its manifest,
    a new one takes the config's or :func:`default_chunk_size`."""
    if resume and (out / storage.MANIFEST).exists():
        size = int(storage.read_manifest(out)["chunk_size"])
    else:
        size = min(config.chunk_size or default_chunk_size(config, len(jax.local_devices())), config.n_samples)
    return config.model_copy(update={"chunk_size": size})


def run_sweep(
    config: SweepConfig, out: str | Path, resume: bool = False, overwrite: bool = False, progress: bool = True
) -> Path:
    """Run (or ``resume``) the sweep into ``out``; returns the path of results.parquet.
    Ctrl-C stops after the chunk in flight (kept), and a second Ctrl-C at once; every finished
    chunk is kept (KeyboardInterrupt is raised after either)."""
    out = Path(out)
    config = plan(config, out, resume)
    sampler = make_sampler(config)
    if jax.process_index() == 0:
        storage.prepare(out, config, sampler.describe(), resume, overwrite)
    _barrier("jaxquad-sweep-prepared")
    count = storage.n_chunks(config)
    todo = _remaining(out, count)
    mine = todo[jax.process_index() :: jax.process_count()]
    size, steps, runs_per_sample = storage.chunk_size(config), config.horizon.n_steps, len(config.variants)
    devices = jax.local_devices()
    bar = tqdm(
        total=config.n_samples, initial=config.n_samples - sum(len(storage.chunk_indices(config, c)) for c in todo),
        unit="sample", desc=config.name, disable=not progress or jax.process_index() != 0, dynamic_ncols=True,
        file=sys.stderr,
    )  # fmt: skip
    finished = count - len(todo)
    in_flight: tuple[int, np.ndarray, jq.Metrics, float, float] | None = None
    fetched = 0.0  # when the last chunk's results came back

    def write(chunk: int, indices: np.ndarray, metrics: jq.Metrics, started: float, dispatched: float) -> None:
        """Fetch and write one chunk. Its device time runs from its dispatch, or from the previous
        chunk's end when it queued behind it, to its fetch; the dispatch of the first chunk of a
        process also compiles the program (compile_s)."""
        nonlocal finished, fetched
        columns = collect(sampler, indices, metrics)
        wall = time.perf_counter() - max(dispatched, fetched)
        fetched = time.perf_counter()
        meta = {
            "wall_s": wall, "compile_s": dispatched - started, "first_in_process": finished == count - len(todo),
            "samples": len(indices), "size": size, "runs": len(indices) * runs_per_sample, "steps": steps,
            "devices": len(devices), "platform": devices[0].platform, "process": jax.process_index(),
        }  # fmt: skip
        storage.write_chunk(out, chunk, columns, meta)
        finished += 1
        bar.set_postfix_str(f"{len(indices) * runs_per_sample * steps / wall:.3g} sample-steps/s", refresh=False)
        bar.update(len(indices))

    with _interruptible() as stop:
        try:
            for chunk in mine:
                if stop.requested:
                    break
                indices = storage.chunk_indices(config, chunk)
                started = time.perf_counter()
                metrics = dispatch(sampler, indices, size)
                if in_flight is not None:
                    write(*in_flight)
                in_flight = (chunk, indices, metrics, started, time.perf_counter())
            if in_flight is not None:
                write(*in_flight)
                in_flight = None
        except KeyboardInterrupt:
            stop.requested = True
        finally:
            bar.close()
        if stop.requested:
            if in_flight is not None:
                print("stopped before the chunk in flight finished; it will be redone", file=sys.stderr)
            print(
                f"interrupted: {finished} of {count} chunks are saved in {out}/; continue with --resume",
                file=sys.stderr,
            )
            raise KeyboardInterrupt
    _barrier("jaxquad-sweep-finished")
    return storage.combine(out, count) if jax.process_index() == 0 else out / storage.RESULTS
