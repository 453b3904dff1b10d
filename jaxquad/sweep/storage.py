"""A sweep on disk: a manifest, one Parquet file per finished chunk, and the joined table.

    DIR/manifest.json          config, its hash, chunk plan, column meanings
    DIR/chunks/chunk_NNNNNN.parquet   rows of one chunk; timing in the file's metadata
    DIR/results.parquet        every chunk in order: one row per (sample, variant); the version,
                               seed, config hash and column units in the file's metadata

Every file is written to a temporary name in the same folder and renamed (``os.replace``),
so a chunk file exists only when complete: a run killed at any point (Ctrl-C, ``kill -9``)
leaves finished chunks and perhaps a temporary file, which a resumed run removes.

A chunk's metadata holds the config hash and its first sample index next to its timing; a
chunk is trusted only when it reads in full, holds the manifest's hash and exactly its planned
samples (every variant of each). Any other file under that name (damaged, truncated, copied
from another chunk or another sweep) is named on stderr, removed and computed again.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from jaxquad import __version__
from jaxquad.sim.metrics import Metrics
from jaxquad.sweep.columns import column_units
from jaxquad.sweep.config import SweepConfig

FORMAT = "jaxquad-sweep/1"
MANIFEST = "manifest.json"
CHUNKS = "chunks"
RESULTS = "results.parquet"
KERNEL = "kernel.json"  # the kernel's figure measured beside the sweep (jaxquad sweep --kernel)
# what a sweep writes into DIR (removed by --overwrite)
OWNED = (MANIFEST, CHUNKS, RESULTS, KERNEL, "summary.json", "summary.md", "plots", "worst")
_META_KEY = b"jaxquad"
_REDO = "redo the sweep with --overwrite"


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Write through ``write(temporary_path)``, flush to disk, then rename onto ``path``."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def chunk_size(config: SweepConfig) -> int:
    """Samples per chunk: the config's chunk_size (settled by ``jaxquad.sweep.runner.plan``), at most n_samples."""
    return min(config.chunk_size, config.n_samples)


def _chunk_path(out: Path, chunk: int) -> Path:
    return out / CHUNKS / f"chunk_{chunk:06d}.parquet"


def read_manifest(out: str | Path) -> dict:
    """The manifest of the sweep in ``out``; a missing, unreadable or incomplete one is a
    ``ValueError`` naming it."""
    path = Path(out) / MANIFEST
    if not path.is_file():
        raise ValueError(f"{str(out)!r}: not a sweep folder (no {MANIFEST})")
    try:
        manifest = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ValueError(f"{str(path)!r}: damaged manifest, not JSON ({error}); {_REDO}") from None
    keys = ("format", "config_hash", "config", "chunk_size", "n_chunks", "columns")
    missing = [k for k in keys if k not in manifest] if isinstance(manifest, dict) else list(keys)
    if missing:
        raise ValueError(f"{str(path)!r}: damaged manifest (no {', '.join(missing)}); {_REDO}")
    if manifest["format"] != FORMAT:
        raise ValueError(f"{str(path)!r}: format {manifest['format']!r}, this jaxquad reads {FORMAT!r}; {_REDO}")
    return manifest


def check_target(out: str | Path, config: SweepConfig, resume: bool, overwrite: bool) -> None:
    """Raise ``ValueError`` unless DIR can take this sweep: new or empty, holding a sweep and
    ``overwrite``, or (``resume``) holding this same config."""
    out = Path(out)
    if (out / MANIFEST).exists():
        if resume:
            old, digest = read_manifest(out)["config_hash"], config.config_hash()
            if old != digest:
                raise ValueError(
                    f"--resume {str(out)!r}: the config changed (hash {old[:12]} in the manifest, "
                    f"{digest[:12]} now); resume with the same config, or use --overwrite or another --out"
                )
        elif not overwrite:
            raise ValueError(
                f"--out {str(out)!r} holds a sweep: pass --resume to continue it or --overwrite to redo it"
            )
    elif resume:
        raise ValueError(f"--resume {str(out)!r}: no sweep there (no {MANIFEST}); run without --resume first")
    elif out.exists() and any(out.iterdir()):
        raise ValueError(f"--out {str(out)!r}: exists and is not empty; choose a new or empty folder")


def write_kernel(out: str | Path, before: dict, after: dict) -> None:
    """kernel.json: the kernel's figure measured before the sweep (``jaxquad.sim.kernel.rate``),
    with both rates (``before``, ``after``) and their mean as its ``sample_steps_per_s``."""
    rates = {"before": before["sample_steps_per_s"], "after": after["sample_steps_per_s"]}
    figure = {**before, **rates, "sample_steps_per_s": (rates["before"] + rates["after"]) / 2}
    atomic_write(Path(out) / KERNEL, lambda p: p.write_text(json.dumps(figure, indent=2) + "\n"))


def read_kernel(out: str | Path) -> dict | None:
    """kernel.json of DIR (:func:`write_kernel`), or None when the sweep did not measure the kernel."""
    path = Path(out) / KERNEL
    return json.loads(path.read_text()) if path.exists() else None


def prepare(
    out: str | Path, config: SweepConfig, columns: dict[str, str], resume: bool, overwrite: bool, count: int
) -> dict:
    """Create DIR with a new manifest (``count`` chunks), or (``resume``) check that DIR holds this
    same config and remove temporary files of an interrupted run and the earlier run's kernel
    figure (not this run's). Returns the manifest."""
    out = Path(out)
    check_target(out, config, resume, overwrite)
    if (out / MANIFEST).exists():
        if resume:
            for tmp in out.rglob(".*.tmp"):
                tmp.unlink()
            (out / KERNEL).unlink(missing_ok=True)
            return read_manifest(out)
        for name in OWNED:
            target = out / name
            shutil.rmtree(target) if target.is_dir() else target.unlink(missing_ok=True)
    (out / CHUNKS).mkdir(parents=True, exist_ok=True)
    manifest = {
        "format": FORMAT,
        "config_hash": config.config_hash(),
        "config": config.to_dict(),
        "chunk_size": chunk_size(config),
        "n_chunks": count,
        "columns": columns,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    atomic_write(out / MANIFEST, lambda p: p.write_text(json.dumps(manifest, indent=2) + "\n"))
    return manifest


def _chunk_problem(path: Path, chunk: int, manifest: dict, indices: np.ndarray | None) -> str | None:
    """Why the file of ``chunk`` cannot be trusted, or None when it holds that chunk of this sweep
    (its planned sample ``indices``, when given, each once per variant)."""
    variants = len(manifest["config"]["variants"])
    if not 0 <= chunk < manifest["n_chunks"]:
        return f"chunk {chunk} is not in the plan of {manifest['n_chunks']} chunks"
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as error:
        return f"unreadable ({' '.join(str(error).split())})"
    meta = json.loads((table.schema.metadata or {}).get(_META_KEY, b"{}"))
    if meta.get("config_hash") != manifest["config_hash"]:
        return "written by another config (its hash differs from the manifest's)"
    if "sample" not in table.column_names or table.num_rows % variants:
        return "does not hold whole samples of this sweep"
    if indices is not None and not np.array_equal(table["sample"].to_numpy(), np.repeat(indices, variants)):
        return f"does not hold its planned samples {_span(indices)}"
    return None


def _span(indices: np.ndarray) -> str:
    return (
        f"{indices[0]}..{indices[-1]}"
        if np.array_equal(indices, np.arange(indices[0], indices[-1] + 1))
        else (f"({len(indices)} samples from {indices[0]})")
    )


def done_chunks(out: str | Path, plan: list[np.ndarray] | None = None) -> set[int]:
    """Indices of the finished chunks: the files that read in full and hold chunks of this sweep
    (with ``plan``, the sample indices of every chunk: exactly their planned samples). Any other
    chunk file is named on stderr and removed (to be computed again)."""
    out = Path(out)
    manifest = read_manifest(out)
    done = set()
    for path in sorted((out / CHUNKS).glob("chunk_*.parquet")):
        try:
            chunk = int(path.stem.removeprefix("chunk_"))
        except ValueError:
            problem = "not a chunk name"
        else:
            planned = plan[chunk] if plan is not None and 0 <= chunk < len(plan) else None
            problem = _chunk_problem(path, chunk, manifest, planned)
        if problem is None:
            done.add(chunk)
        else:
            print(f"jaxquad sweep: {path}: {problem}; removed, computed again", file=sys.stderr)
            path.unlink()
    return done


def metric_columns(metrics: Metrics) -> dict[str, np.ndarray]:
    """Every docs/model.md §8 metric as a column (float64 or bool); nu_att as nu_att[0..2]."""
    out = {}
    for field in dataclasses.fields(Metrics):
        value = np.asarray(getattr(metrics, field.name))
        value = value if value.dtype == bool else value.astype(np.float64)
        if value.ndim == 2:
            out |= {f"{field.name}[{k}]": value[:, k] for k in range(value.shape[1])}
        else:
            out[field.name] = value
    return _judged(out)


def _judged(columns: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The UUB bound check is not judged on a diverged run: ``bound_holds_*`` is False there
    (the ``diverged`` column says why)."""
    for name in ("bound_holds_kappa", "bound_holds_kappa_prime"):
        columns[name] = columns[name].astype(bool) & ~columns["diverged"].astype(bool)
    return columns


def results_metadata(out: str | Path, columns: list[str]) -> dict[bytes, bytes]:
    """results.parquet's file metadata under the key ``jaxquad``: the package version, the
    config's seed and hash (as in the manifest), the config itself and every column's unit."""
    manifest = read_manifest(out)
    config = SweepConfig.model_validate(manifest["config"])
    meta = {
        "format": FORMAT, "jaxquad_version": __version__, "seed": config.seed,
        "config_hash": manifest["config_hash"], "config": manifest["config"], "units": column_units(config, columns),
    }  # fmt: skip
    return {_META_KEY: json.dumps(meta).encode()}


def write_chunk(out: str | Path, chunk: int, columns: dict[str, np.ndarray], meta: dict) -> None:
    """Write one chunk's rows atomically, with ``meta`` (timing), the config hash and the first
    sample index in the file's metadata."""
    manifest = read_manifest(out)
    meta = meta | {"config_hash": manifest["config_hash"], "first_sample": int(columns["sample"][0])}
    table = pa.table(columns).replace_schema_metadata({_META_KEY: json.dumps(meta).encode()})
    atomic_write(_chunk_path(Path(out), chunk), lambda p: pq.write_table(table, p))


def chunk_meta(out: str | Path) -> list[dict]:
    """The metadata of every chunk file, in chunk order (only the footers are read)."""
    out = Path(out)
    metas = []
    for path in sorted((out / CHUNKS).glob("chunk_*.parquet")):  # verified when the run began (done_chunks)
        metadata = pq.read_schema(path).metadata or {}
        metas.append(json.loads(metadata.get(_META_KEY, b"{}")))
    return metas


def combine(out: str | Path, count: int) -> Path:
    """Join chunks 0..count-1 into results.parquet, streaming one chunk at a time."""
    out = Path(out)
    missing = sorted(set(range(count)) - done_chunks(out))
    if missing:
        raise ValueError(f"{str(out)!r}: chunks {missing[:5]} are not finished; resume the sweep first")

    def write(path: Path) -> None:
        writer = None
        for chunk in range(count):
            try:
                table = pq.read_table(_chunk_path(out, chunk)).replace_schema_metadata(None)
            except (OSError, pa.ArrowException) as error:
                raise ValueError(f"{str(_chunk_path(out, chunk))!r}: unreadable ({error}); resume the sweep") from None
            if writer is None:
                schema = table.schema.with_metadata(results_metadata(out, table.column_names))
                writer = pq.ParquetWriter(path, schema)
            writer.write_table(table)
        writer.close()

    atomic_write(out / RESULTS, write)
    return out / RESULTS


def read_results(out: str | Path, columns: list[str] | None = None) -> pa.Table:
    path = Path(out) / RESULTS
    if not path.exists():
        raise ValueError(f"{str(out)!r}: no {RESULTS} (the sweep has not finished; resume it)")
    try:
        return pq.read_table(path, columns=columns)
    except (OSError, pa.ArrowException) as error:
        message = " ".join(str(error).split())
        raise ValueError(f"{str(path)!r}: unreadable ({message}); resume the sweep to rebuild it") from None


def read_columns(out: str | Path, columns: list[str]) -> dict[str, np.ndarray]:
    """Some columns of results.parquet as numpy arrays (strings as object arrays)."""
    table = read_results(out, columns)
    return {name: table[name].to_numpy(zero_copy_only=False) for name in columns}
