"""``jaxquad sweep``: run a Monte Carlo sweep from a config, or rebuild its report.

    jaxquad sweep CONFIG --out DIR [--resume | --overwrite] [--n N] [--chunk-size C] [--T T | --smoke] [--dt DT]
                  [--dtype float32|float64] [--gains FILE] [--disturbance FILE] [--seed S] [--worst K] [--no-plots]
                  [--kernel]
    jaxquad sweep --report DIR [--worst K]

The first writes DIR/results.parquet (one row per sample and variant), summary.json,
summary.md and the figures in DIR/plots, and prints the summary (``jaxquad.sweep.run``); the
second rebuilds the summary and the figures from DIR's Parquet table without simulating
(``jaxquad.sweep.rebuild``; ``--worst K`` re-simulates the K worst samples of each variant with
their trajectories). ``--kernel`` also measures the kernel (``jaxquad.sim.kernel.rate``: 4,096
Monte Carlo-like samples over 2 s) in the same process right before and right after the sweep,
and the summary gives the sweep's throughput as a share of it (``make demo`` does this).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from jaxquad.cli import options
from jaxquad.io import toml_io
from jaxquad.io.out_dir import check_out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "config", nargs="?", type=options.shipped("sweeps"), help="sweep config (TOML) or shipped name, e.g. default"
    )
    parser.add_argument("--out", type=Path, help="output folder of the sweep")
    parser.add_argument("--report", type=Path, metavar="DIR", help="rebuild summary and figures of the sweep in DIR")
    parser.add_argument("--resume", action="store_true", help="continue an interrupted sweep in --out")
    parser.add_argument("--overwrite", action="store_true", help="replace the sweep already in --out")
    parser.add_argument("--n", type=options.positive, dest="n_samples", help="override n_samples")
    parser.add_argument(
        "--chunk-size", type=options.positive, help="samples per compiled batch (default: from the devices)"
    )
    options.add_horizon(parser, default=None)
    parser.add_argument("--dtype", choices=options.DTYPES, help="override dtype (default in configs: float32)")
    parser.add_argument("--gains", type=options.shipped("gains"), help="override the gains: file or shipped name")
    parser.add_argument("--disturbance", type=options.existing_file, help="override the disturbance (a file)")
    parser.add_argument("--seed", type=options.non_negative, help="override seed")
    parser.add_argument("--worst", type=options.non_negative, default=0, metavar="K",
                        help="re-simulate the K worst samples per variant")  # fmt: skip
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    parser.add_argument(
        "--kernel", action="store_true",
        help="also measure the kernel (4096 samples, T = 2 s) before and after the sweep and print the share",
    )  # fmt: skip
    options.add_progress(parser)
    parser.add_argument(
        "--distributed", action="store_true", help="one of several JAX processes (hosts, GPUs); see README"
    )


def _overrides(args: argparse.Namespace) -> dict:
    keys = {"n_samples": args.n_samples, "chunk_size": args.chunk_size, "dtype": args.dtype, "seed": args.seed,
            "T": args.T, "dt": args.dt}  # fmt: skip
    out = {k: v for k, v in keys.items() if v is not None}
    if args.gains is not None:
        out["gains"] = str(args.gains.resolve())
    if args.disturbance is not None:
        out["disturbance"] = str(args.disturbance.resolve())
    return out


def _check(args: argparse.Namespace) -> None:
    if (args.config is None) == (args.report is None):
        raise ValueError("give either a CONFIG to run or --report DIR to rebuild a report, not both or neither")
    if args.config is not None and args.out is None:
        raise ValueError("--out DIR is required to run a sweep")
    if args.resume and args.overwrite:
        raise ValueError("--resume and --overwrite exclude each other")
    if args.report is not None and (args.resume or args.overwrite or args.kernel or _overrides(args)):
        raise ValueError("--report takes only --worst and --no-plots")


def _initialize_distributed() -> None:
    """``jax.distributed.initialize``: under SLURM and other managed clusters from their
    environment; elsewhere from JAX_COORDINATOR_ADDRESS (host:port of process 0),
    JAX_NUM_PROCESSES and JAX_PROCESS_ID."""
    import os

    import jax

    counts = {}
    for key, name in (("num_processes", "JAX_NUM_PROCESSES"), ("process_id", "JAX_PROCESS_ID")):
        if name in os.environ:
            try:
                counts[key] = int(os.environ[name])
            except ValueError:
                raise ValueError(f"{name}={os.environ[name]!r}: must be an integer") from None
    jax.config.update("jax_cpu_collectives_implementation", "gloo")  # CPU processes talk over gloo
    jax.distributed.initialize(**counts)


def run(args: argparse.Namespace) -> int:
    _check(args)
    if args.distributed:
        _initialize_distributed()
    # 64-bit mode before anything is read: the gains a config names are read in its dtype
    report = dict(figures=not args.no_plots, worst=args.worst)
    if args.report is not None:
        from jaxquad.sweep import storage

        options.enable_dtype(storage.read_manifest(args.report)["config"]["dtype"])
    else:
        check_out(args.out, replace=True)
        overrides = _overrides(args)
        options.enable_dtype(
            overrides.get("dtype") or toml_io.load(args.config, "sweep config").get("dtype", "float32")
        )
    from jaxquad import sweep

    if args.report is not None:
        result = sweep.rebuild(args.report, **report)
    else:
        from jaxquad.sim import kernel

        flags = dict(resume=args.resume, overwrite=args.overwrite, progress=not args.no_progress)
        flags["kernel"] = kernel.BATCH if args.kernel else 0
        result = sweep.run(sweep.load_config(args.config, overrides), args.out, **flags, **report)
    if result is None:  # not process 0 of a multi-host run
        return 0
    print(sweep.format_table(result.summary))
    for r in result.worst:
        print(
            f"  worst {r['variant']} sample {r['sample']}: pos_ultimate {r['pos_ultimate_resimulated']:.4g} m "
            f"re-simulated ({r['pos_ultimate_table']:.4g} in the table) -> {r['folder']}/"
        )
    written = ["summary.json", "summary.md", *(str(p.relative_to(result.out)) for p in result.figures)]
    print(f"wrote {result.out}/: {', '.join(written + (['worst/'] if args.worst else []))}")
    return 0
