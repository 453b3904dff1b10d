"""``jaxquad tune CONFIG --out DIR``: the config's tuner (the hybrid by default), min-max rounds
with ``--adversarial``, the gradient-free baselines at ``budget_factor`` times its rollouts,
tuned gains files, report.json and figures (``jaxquad.tune.run``); prints the held-out
comparison."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from jaxquad.cli import options

if TYPE_CHECKING:
    from jaxquad.tune.config import TuneConfig

SMOKE = {"steps": 1, "train_samples": 2, "validation_samples": 2, "report_samples": 2,
         "hybrid": {"generations": 2, "patience": 1, "population": 4}}  # fmt: skip
SMOKE_ADVERSARIAL = {"rounds": 2, "restarts": 2, "steps": 2, "generations": 2}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "config", type=options.shipped("tuning"), help="tune config (TOML) or shipped name, e.g. robust"
    )
    parser.add_argument("--out", type=Path, required=True, help="output folder (checkpoints, gains, report)")
    parser.add_argument("--resume", action="store_true", help="continue from DIR/checkpoint.npz")
    parser.add_argument("--overwrite", action="store_true", help="start again, replacing the run already in --out")
    parser.add_argument("--method", choices=("hybrid", "adam"), help="override the config's method")
    parser.add_argument("--steps", type=options.positive, help="override the config's number of Adam steps")
    parser.add_argument("--no-baselines", action="store_true", help="skip random search and CMA-ES")
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    parser.add_argument(
        "--adversarial", action="store_true",
        help="then min-max rounds against a growing pool of worst-case disturbances (the config's [adversarial], "
        "or its defaults)",
    )  # fmt: skip
    parser.add_argument("--report-samples", type=options.positive, help="override held-out samples per scenario")
    smoke = ", ".join(f"{k} {v}" for k, v in SMOKE.items())
    parser.add_argument("--smoke", action="store_true", help=f"a tiny run that checks the config runs: {smoke}")
    options.add_progress(parser)


def config_of(args: argparse.Namespace) -> TuneConfig:
    """The config file with the command line's overrides: ``--smoke``'s sizes, then the options
    given (an option left out keeps the smoke size or the file's value)."""
    from jaxquad import tune

    given = {"method": args.method, "steps": args.steps, "report_samples": args.report_samples}
    given = (SMOKE if args.smoke else {}) | {k: v for k, v in given.items() if v is not None}
    config = tune.load_tune_config(args.config, given)
    if args.adversarial or (args.smoke and config.adversarial is not None):
        adversarial = (config.adversarial or tune.AdversarialModel()).model_dump()
        adversarial |= SMOKE_ADVERSARIAL if args.smoke else {}
        config = tune.load_tune_config(args.config, given | {"adversarial": adversarial})
    return config


def run(args: argparse.Namespace) -> int:
    if args.resume and args.overwrite:
        raise ValueError("--resume and --overwrite exclude each other")
    from jaxquad import tune

    config = config_of(args)
    options.enable_dtype(config.dtype)
    flags = dict(resume=args.resume, overwrite=args.overwrite, baselines=not args.no_baselines)
    result = tune.run(config, args.out, **flags, progress=not args.no_progress, figures=not args.no_plots)
    summary = result.report
    for key, results in summary["held_out"].items():
        print(f"\nheld-out {key}:")
        print(f"  {'gains':15s} {'success':>8s} {'95% CI':>17s} {'rmse mean':>10s} {'ult p95':>9s} {'sat':>6s}")
        for name, r in results.items():
            ci = f"[{r['success_ci95'][0]:.3f}, {r['success_ci95'][1]:.3f}]"
            print(f"  {name:15s} {r['success_rate']:8.3f} {ci:>17s} {r['pos_rmse_mean']:10.4f} "
                  f"{r['pos_ultimate_p95']:9.4f} {r['sat_fraction_mean']:6.3f}")  # fmt: skip
        for name, r in results.items():
            print(f"  {name}: {tune.failure_line(r['failures'])}")
    for name, m in summary["methods"].items():
        spent = f"rollouts {m['rollouts']:.0f}, " if "rollouts" in m else f"{len(m['rounds'])} rounds, "
        print(f"{name}: {spent}wall {m['wall_s']:.0f} s, objective {m['objective']:.5g}")
    ran = summary["runtime"]
    print(f"on {ran['devices']} {ran['platform']} device(s)")
    return 0
