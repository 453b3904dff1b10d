"""``jaxquad reproduce``: the paper's two scenarios under both presets, their Figures 1-10 and a
comparison table."""

from __future__ import annotations

import argparse

from jaxquad.cli import options
from jaxquad.io.out_dir import check_out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    options.add_output(parser)
    options.add_run_options(parser)


def run(args: argparse.Namespace) -> int:
    check_out(args.out, replace=args.overwrite)
    options.enable_dtype(args.dtype)
    import jaxquad as jq
    from jaxquad import runs

    records = runs.reproduce(args.out, jq.Horizon(args.T, args.dt), args.dtype, **options.run_values(args))
    for name, record in records.items():
        print(f"{name:10s} " + "  ".join(f"{k} {runs.format_value(record[k])}" for k in runs.SUMMARY_KEYS))
    print(f"wrote {args.out}/comparison.md and the figures in {args.out}/<scenario>_<preset>/")
    return 0
