"""A sweep from its config to its folder, as ``jaxquad sweep`` runs it: the chunked run
(:mod:`jaxquad.sweep.runner`), then the summary, the figures and the worst samples re-simulated;
and that report rebuilt from a finished folder alone.

    result = jaxquad.sweep.run(load_config("sweeps/default.toml"))
    result.table                      # pyarrow Table: one row per sample and variant
    result.summary["variants"]["full"]["success_rate"]
"""

from __future__ import annotations

import dataclasses
import tempfile
from functools import partial
from pathlib import Path

import jax
import numpy as np
import pyarrow as pa

import jaxquad as jq
from jaxquad import runs
from jaxquad.io.out_dir import check_out
from jaxquad.model import closed_loop
from jaxquad.sim import kernel as kernel_rate
from jaxquad.sweep import report, storage, summary
from jaxquad.sweep.config import SweepConfig
from jaxquad.sweep.runner import RUNS_PER_DEVICE, run_sweep
from jaxquad.sweep.sampling import check_samples


@dataclasses.dataclass(frozen=True)
class Result:
    """A finished sweep: its folder, its summary (what summary.json holds), the figures written
    and the re-simulated worst samples (worst/worst.json)."""

    out: Path
    summary: dict
    figures: list[Path]
    worst: list[dict]

    @property
    def table(self) -> pa.Table:
        """results.parquet: one row per sample and variant, every sampled value and every metric."""
        return storage.read_results(self.out)

    @property
    def sampled(self) -> list[str]:
        """The sampled columns (the scenario first)."""
        return list(storage.read_manifest(self.out)["columns"])

    def columns(self, names: list[str]) -> dict[str, np.ndarray]:
        """Some columns of the table as numpy arrays (strings as object arrays)."""
        return storage.read_columns(self.out, names)


# bytes a run of a chunk holds per state value: the state, RK4's four stages, the outputs, the
# metrics accumulator and XLA's temporaries (an upper estimate)
_RUN_BYTES_FACTOR = 64


def check_chunk_memory(config: SweepConfig) -> None:
    """Raise ``ValueError`` when one chunk (chunk_size x variants runs on each device) would not
    fit in ``runs.MEMORY_SHARE`` of the machine's memory (an estimate)."""
    if config.chunk_size is None:  # the runner's default: at most RUNS_PER_DEVICE runs per device
        runs_per_chunk = min(config.n_samples * len(config.variants), len(jax.local_devices()) * RUNS_PER_DEVICE)
    else:
        runs_per_chunk = min(config.chunk_size, config.n_samples) * len(config.variants)
    need = runs_per_chunk * closed_loop.STATE_SIZE * np.dtype(config.dtype).itemsize * _RUN_BYTES_FACTOR
    have = runs.machine_memory()
    if need > runs.MEMORY_SHARE * have:
        raise ValueError(
            f"chunk_size = {config.chunk_size}: {runs_per_chunk} runs per chunk need about {need / 2**30:.3g} GiB, "
            f"more than {runs.MEMORY_SHARE:.0%} of this machine's {have / 2**30:.3g} GiB; lower chunk_size"
        )


def run(
    config: SweepConfig,
    out: str | Path | None = None,
    *,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
    figures: bool = True,
    worst: int = 0,
    kernel: int = 0,
) -> Result | None:
    """Run (or ``resume``) the sweep of ``config`` into ``out`` (a new temporary folder when None),
    then write its summary, its figures (``figures``) and the ``worst`` worst samples of each
    variant re-simulated. Every sample's parameters and the folder are checked first.
    With ``kernel`` (a batch size, e.g. ``jaxquad.sim.kernel.BATCH``), the kernel's figure
    (:func:`jaxquad.sim.kernel.rate` at that batch, the sweep's dtype and dt, T = min(2 s, the
    sweep's T)) is measured in this process right before and right after the sweep's chunks and
    written to kernel.json; the summary then gives the sweep's throughput as a share of it.
    Ctrl-C stops after the chunk in flight (``resume`` continues). Returns
    the :class:`Result`; None on the processes other than 0 of a multi-host run, which write nothing."""
    check_chunk_memory(config)
    check_samples(config)
    out = Path(tempfile.mkdtemp(prefix=f"jaxquad_{config.name}_")) if out is None else Path(out)
    check_out(out, replace=True)
    if jax.process_index() == 0:  # the folder's errors before the kernel's compute (process 0 prepares it)
        storage.check_target(out, config, resume, overwrite)
    measure = bool(kernel) and jax.process_index() == 0  # process 0 writes the figure, so it alone measures
    figure = partial(kernel_rate.rate, kernel, config.dtype, jq.Horizon(min(kernel_rate.T, config.T), config.dt))
    before = figure() if measure else None
    run_sweep(config, out, resume=resume, overwrite=overwrite, progress=progress)
    if jax.process_index() != 0:
        return None
    if before is not None:
        storage.write_kernel(out, before, figure())
    return rebuild(out, figures=figures, worst=worst)


def rebuild(out: str | Path, *, figures: bool = True, worst: int = 0) -> Result:
    """The summary (summary.json, summary.md), the figures (plots/) and the ``worst`` worst samples
    of each variant re-simulated (worst/) of the finished sweep in ``out``, from its folder alone."""
    out = Path(out)
    result = summary.write_summary(out)
    paths = report.write_plots(out) if figures else []
    records = report.resimulate_worst(out, worst) if worst else []
    return Result(out, result, paths, records)
