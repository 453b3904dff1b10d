"""``jaxquad simulate``: one scenario into a folder (metrics.json, trajectory.npz, figures), with
the main metrics and the compile and run times printed."""

from __future__ import annotations

import argparse

from jaxquad.cli import options
from jaxquad.io.out_dir import check_out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", required=True, choices=("A", "B"),
                        help="A (constant disturbances) or B (time-varying)")  # fmt: skip
    parser.add_argument("--save-every", type=options.positive, default=10,
                        help="keep every n-th step in trajectory.npz (default 10)")  # fmt: skip
    options.add_output(parser)
    options.add_run_options(parser)


def run(args: argparse.Namespace) -> int:
    check_out(args.out, replace=args.overwrite)
    options.enable_dtype(args.dtype)
    import jaxquad as jq
    from jaxquad import runs

    horizon = jq.Horizon(args.T, args.dt)
    params = jq.build_params(args.preset, args.scenario, args.dtype, **options.run_values(args))
    title = f"scenario {args.scenario}, {args.preset}"
    record = runs.simulate(params, args.out, horizon, args.save_every, title)
    print(f"scenario {args.scenario}, preset {args.preset}, {args.dtype}, T = {args.T} s, dt = {args.dt} s")
    for key in runs.SUMMARY_KEYS:
        print(f"  {key:14s} {runs.format_value(record[key])}")
    print(f"  compile {record['compile_s']:.2f} s, run {record['run_s']:.2f} s; wrote {args.out}/")
    return 0
