"""``jaxquad attack CONFIG --out DIR``: the worst disturbance within the config's bounds, by
projected gradient ascent and by random search at the same number of rollouts
(``jaxquad.attack.run``); prints the comparison.

For Table 2 gains (and the ``--gains`` file, when given) it writes into ``DIR/<gains>/``:
``gradient.toml`` and ``random.toml`` (each method's worst case), ``worst.toml`` (the worse of
the two) and its replay in ``worst/`` (metrics.json, trajectory.npz, figures), ``search.png``;
and ``DIR/report.json`` with both methods, rollouts used and wall time. Every ``.toml`` is a
plain disturbance file: ``jaxquad simulate --disturbance FILE`` replays it.
"""

from __future__ import annotations

import argparse

from jaxquad.cli import options


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "config", type=options.shipped("attacks"), help="attack config (TOML) or shipped name, e.g. default"
    )
    options.add_output(parser, "attack")
    parser.add_argument("--scenario", default="A", choices=("A", "B"), help="reference of scenario A (default) or B")
    parser.add_argument("--preset", default="default", choices=("default", "paper"),
                        help="default (the spec's flying preset) or paper")  # fmt: skip
    parser.add_argument("--gains", type=options.shipped("gains"),
                        help="tuned gains (docs/model.md §9) or shipped name, attacked after Table 2")  # fmt: skip
    options.add_horizon(parser)
    parser.add_argument("--dtype", default="float64", choices=options.DTYPES, help="default float64")
    parser.add_argument(
        "--restarts", type=options.positive, help="restarts of the ascent (batch size); default from config"
    )
    parser.add_argument("--steps", type=options.positive, help="gradient evaluations per restart; default from config")
    parser.add_argument("--seed", type=options.non_negative, help="random seed; default from config")
    parser.add_argument("--save-every", type=options.positive, default=10,
                        help="keep every n-th step in the replay's trajectory (default 10)")  # fmt: skip
    options.add_progress(parser)
    options.add_overrides(parser, "override a parameter of the attacked closed loop, e.g. plant.m=2.4 (repeatable)")


def run(args: argparse.Namespace) -> int:
    options.enable_dtype(args.dtype)
    import jaxquad as jq
    from jaxquad import attack, runtime
    from jaxquad.attack import report

    record = attack.run(
        args.config,
        args.out,
        scenario=args.scenario,
        preset=args.preset,
        gains=args.gains,
        horizon=jq.Horizon(args.T, args.dt),
        dtype=args.dtype,
        restarts=args.restarts,
        steps=args.steps,
        seed=args.seed,
        save_every=args.save_every,
        overrides=options.overrides(args.overrides),
        progress=not args.no_progress,
        overwrite=args.overwrite,
    )
    print(report.table(record), end="")
    ran = runtime.describe()
    print(f"on {ran['devices']} {ran['platform']} device(s)")
    print(f"wrote {args.out}/report.json and {', '.join(f'{args.out}/{k}/' for k in record['runs'])}")
    return 0
