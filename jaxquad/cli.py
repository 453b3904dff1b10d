"""The ``jaxquad`` command line: ``simulate`` and ``reproduce`` here; ``sweep``, ``tune`` and
``attack`` live in their own modules and are imported only when used.

Every error in the input is one line on stderr and exit code 2, before any compute.
"""

from __future__ import annotations

import argparse
import importlib
import json
import re
import sys
import time
from pathlib import Path

# name -> (module, help); each module defines add_arguments(parser) and run(args) -> int
COMMANDS = {
    "simulate": ("jaxquad.cli", "one scenario: metrics.json, trajectory.npz and figures"),
    "reproduce": ("jaxquad.cli", "both scenarios under both presets: the paper's Figures 1-10 and a table"),
    "sweep": ("jaxquad.sweep.cli", "Monte Carlo robustness sweep over plants, disturbances, gains and variants"),
    "tune": ("jaxquad.tune.cli", "gradient-based gain tuning through the rollout, against random search and CMA-ES"),
    "attack": ("jaxquad.attack.cli", "worst-case disturbance within bounds: gradient ascent against random search"),
}

SUMMARY_KEYS = ("pos_rmse", "pos_ultimate", "yaw_ultimate", "pos_max", "sat_fraction", "diverged", "success")
PAPER_FIGURES = {
    "A": {"trajectory_3d": "fig01_3d", "position": "fig02_position", "attitude": "fig03_attitude",
          "inputs": "fig04_inputs", "observer": "fig05_observer"},
    "B": {"trajectory_3d": "fig06_3d", "position": "fig07_position", "attitude": "fig08_attitude",
          "inputs": "fig09_inputs", "observer": "fig10_observer"},
}  # fmt: skip


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def add_run_options(parser: argparse.ArgumentParser, dtype: str = "float64") -> None:
    """Options shared by every command that builds parameters."""
    parser.add_argument("--preset", default="default", help="default (the spec's flying preset) or paper (as printed)")
    parser.add_argument("--gains", type=Path, help="gains file (SPEC Section 9 TOML); default Table 2")
    parser.add_argument("--disturbance", type=Path, help="disturbance file (TOML, see jaxquad.io.disturbance_io)")
    parser.add_argument("--T", type=float, default=20.0, help="horizon in s (default 20)")
    parser.add_argument("--dt", type=float, default=1e-3, help="RK4 step in s (default 1e-3)")
    parser.add_argument("--dtype", default=dtype, choices=("float32", "float64"), help=f"default {dtype}")
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
        help="override a parameter, e.g. plant.m=2.4 or limits.tau_max=[5,5,5] (repeatable)",
    )  # fmt: skip


def enable_dtype(dtype: str) -> None:
    """Turn on 64-bit mode when float64 is asked for (before any array is made)."""
    if dtype == "float64":
        import jax

        jax.config.update("jax_enable_x64", True)


def parse_override(text: str) -> tuple[str, object]:
    """'plant.m=2.4' -> ('plant.m', 2.4); values are JSON (numbers, lists)."""
    path, sep, raw = text.partition("=")
    if not sep or not path:
        raise ValueError(f"--set {text!r}: expected PATH=VALUE, e.g. plant.m=2.4")
    try:
        value = json.loads(re.sub(r"\binf\b", "Infinity", re.sub(r"\bnan\b", "NaN", raw)))
    except json.JSONDecodeError:
        raise ValueError(f"--set {text!r}: value {raw!r} is not a number or a list of numbers") from None
    return path, value


def build_params(args: argparse.Namespace, scenario: str):
    """Parameters from --preset, --gains and --set, validated."""
    import jax.numpy as jnp

    import jaxquad as jq
    from jaxquad.io.disturbance_io import load_disturbance
    from jaxquad.io.gains_io import load_gains

    gains = load_gains(args.gains, dtype=args.dtype) if args.gains else None
    params = jq.make(args.preset, scenario, args.dtype, gains=gains)
    if args.disturbance:
        params = jq.set_path(params, "disturbance", load_disturbance(args.disturbance, dtype=args.dtype))
    for text in args.overrides:
        path, value = parse_override(text)
        try:
            current = jq.get_path(params, path)
        except KeyError as error:
            raise ValueError(f"--set {text!r}: {error.args[0]}") from None
        new = jnp.asarray(value, current.dtype)
        if new.shape != current.shape and new.ndim:
            raise ValueError(f"--set {text!r}: {path} has shape {tuple(current.shape)}, got {tuple(new.shape)}")
        params = jq.set_path(params, path, jnp.broadcast_to(new, current.shape))
    jq.check_params(params)
    return params


def run_one(params, horizon, save_every: int, out: Path, title: str, names: dict | None = None) -> dict:
    """Compile, run, and write metrics, trajectory and figures of one run; returns the metrics."""
    import jax

    from jaxquad import plots
    from jaxquad.io import run_io
    from jaxquad.sim.compiled import _trajectory

    start = time.perf_counter()
    compiled = _trajectory.lower(params, horizon=horizon, save_every=save_every).compile()
    compiled_at = time.perf_counter()
    result, traj = jax.block_until_ready(compiled(params))
    ran_at = time.perf_counter()
    timing = {"compile_s": compiled_at - start, "run_s": ran_at - compiled_at}
    record = run_io.write_run(out, result, traj, params, extra=timing)
    plots.save_run_figures(run_io.trajectory_arrays(traj, params), record, out, title, names)
    return record


def _format(value) -> str:
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    if parser.prog.endswith("simulate"):
        parser.add_argument("--scenario", required=True, help="A (constant disturbances) or B (time-varying)")
        parser.add_argument("--save-every", type=int, default=10, help="keep every n-th step in trajectory.npz")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    add_run_options(parser)


def run(args: argparse.Namespace) -> int:
    return _simulate(args) if args.command == "simulate" else _reproduce(args)


def _simulate(args: argparse.Namespace) -> int:
    enable_dtype(args.dtype)
    import jaxquad as jq
    from jaxquad.model.validation import check_horizon

    check_horizon(args.T, args.dt, args.save_every)
    params = build_params(args, args.scenario)
    record = run_one(
        params, jq.Horizon(args.T, args.dt), args.save_every, args.out, f"scenario {args.scenario}, {args.preset}"
    )
    print(f"scenario {args.scenario}, preset {args.preset}, {args.dtype}, T = {args.T} s, dt = {args.dt} s")
    for key in SUMMARY_KEYS:
        print(f"  {key:14s} {_format(record[key])}")
    print(f"  compile {record['compile_s']:.2f} s, run {record['run_s']:.2f} s; wrote {args.out}/")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    enable_dtype(args.dtype)
    import jaxquad as jq
    from jaxquad.model.validation import check_horizon

    check_horizon(args.T, args.dt, 10)
    horizon = jq.Horizon(args.T, args.dt)
    presets = ("default", "paper")
    rows = []
    for preset in presets:
        for scenario in jq.SCENARIOS:
            args.preset = preset
            params = build_params(args, scenario)
            name = f"{scenario}_{preset}"
            record = run_one(
                params, horizon, 10, args.out / name, f"scenario {scenario}, {preset}", PAPER_FIGURES[scenario]
            )
            rows.append((name, record))
            print(f"{name:10s} " + "  ".join(f"{k} {_format(record[k])}" for k in SUMMARY_KEYS))
    table = _comparison_table(rows, args)
    (args.out / "comparison.md").write_text(table)
    print(f"wrote {args.out}/comparison.md and the figures in {args.out}/<scenario>_<preset>/")
    return 0


def _comparison_table(rows: list[tuple[str, dict]], args: argparse.Namespace) -> str:
    keys = SUMMARY_KEYS + ("kappa", "kappa_prime", "C", "bound_holds_kappa", "bound_holds_kappa_prime", "run_s")
    lines = [
        f"# Scenarios A and B under both presets ({args.dtype}, T = {args.T} s, dt = {args.dt} s)",
        "",
        "Figures 1-5 of the paper: `A_<preset>/fig01..05_*.png`; Figures 6-10: `B_<preset>/fig06..10_*.png`.",
        "",
        "| run | " + " | ".join(keys) + " |",
        "| --- |" + " --- |" * len(keys),
    ]
    lines += [f"| {name} | " + " | ".join(_format(r[k]) for k in keys) + " |" for name, r in rows]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = _Parser(prog="jaxquad", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    modules = {}
    for name, (module_name, help_text) in COMMANDS.items():
        module = importlib.import_module(module_name)
        module.add_arguments(sub.add_parser(name, help=help_text, description=help_text))
        modules[name] = module
    args = parser.parse_args(argv)
    try:
        return modules[args.command].run(args)
    except ValueError as error:
        print(f"jaxquad {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"jaxquad {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
