"""The ``jaxquad`` command line: one module per command in this package, each of which parses its
arguments, calls one pipeline function of the package and prints (``simulate`` and ``reproduce``:
:mod:`jaxquad.runs`; ``sweep``, ``tune``, ``attack``: each study's ``run``). A command's module
is imported only when the command line is built; nothing in the package imports this one.

Every error in the input is one line on stderr and exit code 2, before any compute.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from jaxquad import runtime

# name -> help; jaxquad.cli.<name> defines add_arguments(parser) and run(args) -> int
COMMANDS = {
    "simulate": "one scenario: metrics.json, trajectory.npz and figures",
    "reproduce": "both scenarios under both presets: the paper's Figures 1-10 and a table",
    "sweep": "Monte Carlo robustness sweep over plants, disturbances, gains and variants",
    "tune": "gradient-based gain tuning through the rollout, against random search and CMA-ES",
    "attack": "worst-case disturbance within bounds: gradient ascent against random search",
}


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _add_runtime_options(parser: argparse.ArgumentParser) -> None:
    """How JAX runs (jaxquad.runtime): the CPU device count and the compilation cache."""
    group = parser.add_argument_group("runtime")
    group.add_argument("--devices", type=int, metavar="N", help="JAX CPU devices (default: one per core, or XLA_FLAGS)")
    group.add_argument(
        "--no-cache", action="store_true", help=f"no persistent compilation cache (default: {runtime.cache_dir()})"
    )


def main(argv: list[str] | None = None) -> int:
    parser = _Parser(prog="jaxquad", description="a differentiable, vectorised JAX quadrotor simulator")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    modules = {}
    for name, help_text in COMMANDS.items():
        module = importlib.import_module(f"jaxquad.cli.{name}")
        command = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(command)
        _add_runtime_options(command)
        modules[name] = module
    args = parser.parse_args(argv)
    try:
        runtime.configure(args.devices, cache=not args.no_cache)
        return modules[args.command].run(args)
    except ValueError as error:
        print(f"jaxquad {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"jaxquad {args.command}: interrupted", file=sys.stderr)
        return 130
