"""Run a sweep: chunks of samples x variants through ``jq.simulate_batch``, one chunk at a time.

Each chunk of ``chunk_size`` samples becomes one batch of samples x variants runs (the
variants are switch leaves, so one compiled program evaluates all of them). When the scenario
is sampled, each chunk holds samples of one scenario (:func:`chunks`; the table's rows come
scenario by scenario, each in sample order), so the values only the scenario sets are shared
leaves, which runs about 1.5 times faster than a batch that mixes scenarios; metrics are
accumulated inside the scan, so memory depends on the chunk, never on ``n_samples`` or the
horizon. The last chunk is padded to the same shape (no recompilation) and its padding dropped.
``jq.simulate_batch`` splits each chunk over the local devices, one single-device program per
device, so a sample's metrics are the same bit for bit whatever the chunk size and the device
count (tests/test_sweep_cli.py). Without a ``chunk_size`` in the config, the chunk size comes
from the device count (:func:`default_chunk_size`).

The host's work overlaps the devices': while a worker thread runs one chunk on the devices, the
main thread samples the next one and writes the last one. A chunk's ``wall_s`` is its time on
the devices, the first chunk of a process with the compile.

Ctrl-C: the first stops the sweep after the chunk in flight, which is kept; a second stops it
at once. Every finished chunk is on disk either way; ``--resume`` continues.

Multi-process (``jaxquad sweep --distributed``, one process per host or GPU): every process
runs the chunks ``todo[process_index::process_count]`` on its own devices and writes them into
the shared DIR; process 0 writes the manifest and joins the chunks at the end.
"""

from __future__ import annotations

import dataclasses
import math
import signal
import sys
import time
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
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
from jaxquad.sweep.sampling import Draws, Sampler, make_sampler

RUNS_PER_DEVICE = 2048  # most runs (samples x variants) per device in a chunk without a chunk_size: 8 blocks
MIN_CHUNKS = 4  # fewest chunks without a chunk_size (when there are that many samples)


def chunks(sampler: Sampler, size: int) -> list[np.ndarray]:
    """The sample indices of every chunk: consecutive runs of ``size``, or, when the scenario is
    sampled, of each scenario's samples in turn (a chunk then holds one scenario, whose values
    are shared leaves: see ``Sampler.scenario_leaves``)."""
    n = sampler.config.n_samples
    if not any(sampler.by_scenario):
        return [np.arange(start, min(start + size, n)) for start in range(0, n, size)]
    scenario = sampler.draw(np.arange(n)).scenario
    out = []
    for name in sampler.config.scenarios:
        group = np.flatnonzero(scenario == name)
        out += [group[start : start + size] for start in range(0, len(group), size)]
    return out


def default_chunk_size(sampler: Sampler, devices: int) -> int:
    """Samples per chunk when the config gives none: at most RUNS_PER_DEVICE runs on each device
    and at least MIN_CHUNKS chunks (a progress bar that moves, and chunks after the compiling
    first one to time), evened out so that each scenario's last chunk is nearly full."""
    config = sampler.config
    n = config.n_samples
    target = max(1, devices * RUNS_PER_DEVICE // len(config.variants))
    total = min(n, max(MIN_CHUNKS, math.ceil(n / target)))
    groups = [len(c) for c in chunks(sampler, n)] if any(sampler.by_scenario) else [n]
    return max(math.ceil(g / max(1, round(total * g / n))) for g in groups)


def plan(config: SweepConfig, out: Path, resume: bool) -> tuple[Sampler, list[np.ndarray]]:
    """The sampler of ``config`` with its chunk size settled (a resumed sweep keeps the one in its
    manifest, a new one takes the config's or :func:`default_chunk_size`) and its chunks."""
    sampler = make_sampler(config)
    if resume and (out / storage.MANIFEST).exists():
        size = int(storage.read_manifest(out)["chunk_size"])
    else:
        size = config.chunk_size or default_chunk_size(sampler, len(jax.local_devices()))
    sampler = dataclasses.replace(sampler, config=config.model_copy(update={"chunk_size": min(size, config.n_samples)}))
    return sampler, chunks(sampler, storage.chunk_size(sampler.config))


def batch(sampler: Sampler, indices: np.ndarray, size: int) -> tuple[jq.Params, jq.Params, Draws]:
    """(params, in_axes, draws) of one chunk's runs: its sample indices, padded to ``size`` with the
    last one, times the variants (sample-major), on the host; ``draws`` are the padded samples'."""
    config = sampler.config
    draws = sampler.draw(np.concatenate([indices, np.full(size - len(indices), indices[-1])]))
    leaves, batched = (
        sampler.scenario_leaves(draws) if any(sampler.by_scenario) else (sampler.leaves(draws), sampler.batched)
    )
    axes = [0 if b else None for b in batched]
    leaves, axes = variants.expand(leaves, axes, sampler.names, config.variants, size)
    return jax.tree.unflatten(sampler.treedef, leaves), jax.tree.unflatten(sampler.treedef, axes), draws


def evaluate(params: jq.Params, in_axes: jq.Params, horizon: jq.Horizon) -> tuple[dict[str, np.ndarray], float]:
    """The metric columns of one chunk's runs and the seconds they took (with the compile, the
    first time)."""
    start = time.perf_counter()
    values = storage.metric_columns(jax.device_get(jq.simulate_batch(params, in_axes, horizon)))
    return values, time.perf_counter() - start


def columns(
    sampler: Sampler, indices: np.ndarray, draws: Draws, values: dict[str, np.ndarray]
) -> dict[str, np.ndarray]:
    """The result columns of one chunk (its ``draws`` from :func:`batch`, padding included): one
    row per sample and variant, sample-major."""
    n, n_variants = len(indices), len(sampler.config.variants)
    out = {"sample": np.repeat(indices, n_variants), "variant": np.tile(np.asarray(sampler.config.variants), n)}
    out |= {name: np.repeat(v[:n], n_variants) for name, v in sampler.columns(draws).items()}
    return out | {name: v[: n * n_variants] for name, v in values.items()}


def _barrier(name: str) -> None:
    if jax.process_count() > 1:
        multihost_utils.sync_global_devices(name)


def _remaining(out: Path, planned: list[np.ndarray]) -> list[int]:
    """Chunks still to do, as process 0 finds them (each finished chunk checked against the plan,
    a damaged or foreign one removed), broadcast to every process."""
    mask = np.ones(len(planned), bool)
    if jax.process_index() == 0:
        mask[sorted(storage.done_chunks(out, planned))] = False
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


def run_sweep(
    config: SweepConfig, out: str | Path, resume: bool = False, overwrite: bool = False, progress: bool = True
) -> Path:
    """Run (or ``resume``) the sweep into ``out``; returns the path of results.parquet.
    Ctrl-C stops after the chunk in flight (kept), and a second Ctrl-C at once; every finished
    chunk is kept (KeyboardInterrupt is raised after either)."""
    out = Path(out)
    sampler, planned = plan(config, out, resume)
    config, count = sampler.config, len(planned)
    if jax.process_index() == 0:
        storage.prepare(out, config, sampler.describe(), resume, overwrite, count)
    _barrier("jaxquad-sweep-prepared")
    todo = _remaining(out, planned)
    mine = todo[jax.process_index() :: jax.process_count()]
    size, steps, runs_per_sample = storage.chunk_size(config), config.horizon.n_steps, len(config.variants)
    devices = jax.local_devices()
    bar = tqdm(
        total=config.n_samples, initial=config.n_samples - sum(len(planned[c]) for c in todo),
        unit="sample", desc=config.name, disable=not progress or jax.process_index() != 0, dynamic_ncols=True,
        file=sys.stderr,
    )  # fmt: skip
    finished = count - len(todo)
    in_flight: tuple[int, np.ndarray, Draws, Future] | None = None

    def write(chunk: int, indices: np.ndarray, draws: Draws, future: Future) -> None:
        nonlocal finished
        values, wall = future.result()
        meta = {
            "wall_s": wall, "first_in_process": finished == count - len(todo), "samples": len(indices), "size": size,
            "runs": len(indices) * runs_per_sample, "steps": steps, "devices": len(devices),
            "platform": devices[0].platform, "process": jax.process_index(),
        }  # fmt: skip
        storage.write_chunk(out, chunk, columns(sampler, indices, draws, values), meta)
        finished += 1
        bar.set_postfix_str(f"{size * runs_per_sample * steps / wall:.3g} sample-steps/s", refresh=False)
        bar.update(len(indices))

    # the devices work on one chunk (in the worker thread) while this thread samples the next and
    # writes the last one
    with _interruptible() as stop, ThreadPoolExecutor(1, thread_name_prefix="jaxquad-devices") as worker:
        try:
            for chunk in mine:
                if stop.requested:
                    break
                indices = planned[chunk]
                params, in_axes, draws = batch(sampler, indices, size)
                future = worker.submit(evaluate, params, in_axes, config.horizon)
                if in_flight is not None:
                    write(*in_flight)
                in_flight = (chunk, indices, draws, future)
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
