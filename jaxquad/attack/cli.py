"""``jaxquad attack CONFIG --out DIR``: the worst disturbance within the config's bounds, by
projected gradient ascent and by random search at the same number of rollouts.

For Table 2 gains (and the ``--gains`` file, when given) it writes into ``DIR/<gains>/``:
``gradient.toml`` and ``random.toml`` (each method's worst case), ``worst.toml`` (the worse of
the two) and its replay in ``worst/`` (metrics.json, trajectory.npz, figures), ``search.png``;
and ``DIR/report.json`` with both methods, rollouts used and wall time. Every ``.toml`` is a
plain disturbance file: ``jaxquad simulate --disturbance FILE`` replays it.
"""

from __future__ import annotations

import argparse
import shlex
import shutil
from pathlib import Path


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", type=Path, help="attack config (TOML), e.g. attacks/default.toml")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--scenario", default="A", help="reference of scenario A (default) or B")
    parser.add_argument("--preset", default="default", help="default (the spec's flying preset) or paper")
    parser.add_argument("--gains", type=Path, help="tuned gains file (SPEC Section 9 TOML), attacked after Table 2")
    parser.add_argument("--T", type=float, default=20.0, help="horizon in s (default 20)")
    parser.add_argument("--dt", type=float, default=1e-3, help="RK4 step in s (default 1e-3)")
    parser.add_argument("--dtype", default="float64", choices=("float32", "float64"), help="default float64")
    parser.add_argument("--restarts", type=_positive, help="restarts of the ascent (batch size); default from config")
    parser.add_argument("--steps", type=_positive, help="gradient evaluations per restart; default from config")
    parser.add_argument("--seed", type=int, help="random seed; default from config")
    parser.add_argument("--save-every", type=int, default=10, help="keep every n-th step in the replay's trajectory")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
        help="override a parameter of the attacked closed loop, e.g. plant.m=2.4 (repeatable)",
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from jaxquad import cli

    cli.enable_dtype(args.dtype)
    import jax

    import jaxquad as jq
    from jaxquad.attack import config as attack_config
    from jaxquad.attack import report, search
    from jaxquad.model.validation import check_horizon

    check_horizon(args.T, args.dt, args.save_every)
    cfg = attack_config.load_config(args.config)
    given = {"restarts": args.restarts, "steps": args.steps, "seed": args.seed}
    settings = cfg.search.model_copy(update={k: v for k, v in given.items() if v is not None})
    bounds = attack_config.bounds(cfg, args.T, args.dt, args.dtype, f"attack config {str(args.config)!r}")
    horizon = jq.Horizon(args.T, args.dt)
    base = argparse.Namespace(preset=args.preset, dtype=args.dtype, overrides=args.overrides, disturbance=None)
    gain_sets = {"table2": cli.build_params(argparse.Namespace(**vars(base), gains=None), args.scenario)}
    if args.gains:
        gain_sets["tuned"] = cli.build_params(argparse.Namespace(**vars(base), gains=args.gains), args.scenario)

    args.out.mkdir(parents=True, exist_ok=True)
    common = f"--scenario {args.scenario} --preset {args.preset} --T {args.T} --dt {args.dt} --dtype {args.dtype}"
    common += "".join(f" --set {shlex.quote(text)}" for text in args.overrides)
    record = {
        "config_file": str(args.config),
        "config": cfg.model_dump(),
        "search": settings.model_dump(),
        "scenario": args.scenario,
        "preset": args.preset,
        "dtype": args.dtype,
        "T": args.T,
        "dt": args.dt,
        "budget": {
            "rollouts": settings.restarts * settings.steps,
            "counting": "one gradient evaluation (forward + backward through the rollout's discrete adjoint) of one "
            "restart = one rollout; random search draws the same number of members, in batches of the same size",
        },
        "runs": {},
    }
    ascent_key, random_key = jax.random.split(jax.random.PRNGKey(settings.seed))
    progress = not args.no_progress
    for label, params in gain_sets.items():
        folder = args.out / label
        folder.mkdir(exist_ok=True)
        gains_name = "Table 2" if label == "table2" else str(args.gains)
        gradient = search.gradient_ascent(
            params, bounds, horizon, ascent_key, settings.restarts, settings.steps,
            settings.learning_rate, settings.surrogate, progress,
        )  # fmt: skip
        random = search.random_search(
            params, bounds, horizon, random_key, settings.restarts, settings.steps, settings.surrogate, progress
        )
        entry = {"gains": gains_name}
        for result in (gradient, random):
            path = folder / f"{result.method}.toml"
            header = (
                f"worst case by {result.method} search ({result.rollouts} rollouts) of {args.config}, "
                f"gains {gains_name}: pos_ultimate = {result.pos_ultimate!r} m\n"
                f"replay: jaxquad simulate {common}{_gains_flag(args, label)} --disturbance {path} --out DIR"
            )
            report.save_member(result, bounds, path, header)
            replayed = report.replay(params, path, horizon, None, "", args.save_every)
            entry[result.method] = report.method_record(result, replayed, settings.surrogate, str(path))
        worst = max((gradient, random), key=lambda r: entry[r.method]["pos_ultimate"])
        shutil.copyfile(folder / f"{worst.method}.toml", folder / "worst.toml")
        title = f"worst case ({worst.method}), scenario {args.scenario}, {gains_name}"
        report.replay(params, folder / "worst.toml", horizon, folder / "worst", title, args.save_every)
        report.curve_figure(gradient, random, folder, f"scenario {args.scenario}, {gains_name}")
        entry["worst"] = worst.method
        entry["ratio"] = entry["gradient"]["pos_ultimate"] / max(entry["random"]["pos_ultimate"], 1e-300)
        entry["replay"] = (
            f"jaxquad simulate {common}{_gains_flag(args, label)} --disturbance {folder / 'worst.toml'} --out DIR"
        )
        record["runs"][label] = entry
        report.write_report(args.out, record)
    print(report.table(record), end="")
    print(f"wrote {args.out}/report.json and {', '.join(f'{args.out}/{k}/' for k in gain_sets)}")
    return 0


def _gains_flag(args: argparse.Namespace, label: str) -> str:
    return f" --gains {args.gains}" if label == "tuned" else ""
