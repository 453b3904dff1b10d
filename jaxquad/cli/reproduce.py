"""``jaxquad reproduce``: the paper's two scenarios under both presets, their Figures 1-10 and a
comparison table."""

from __future__ import annotations

import argparse
from pathlib import Path

from jaxquad.cli import options


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    options.add_run_options(parser)


def run(args: argparse.Namespace) -> int:
    options.enable_dtype(args.dtype)
    import jaxquad as jq
    from jaxquad import runs

    records = runs.reproduce(args.out, jq.Horizon(args.T, args.dt), args.dtype, **options.run_values(args))
    for name, record in records.items():
        print(f"{name:10s} " + "  ".join(f"{k} {runs.format_value(record[k])}" for k in runs.SUMMARY_KEYS))
    print(f"wrote {args.out}/comparison.md and the figures in {args.out}/<scenario>_<preset>/")
    return 0
