"""What the commands share: the options that build parameters and their values, 64-bit mode,
and argument types."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import Any


def add_run_options(parser: argparse.ArgumentParser, dtype: str = "float64") -> None:
    """Options shared by every command that builds parameters."""
    parser.add_argument("--preset", default="default", help="default (the spec's flying preset) or paper (as printed)")
    parser.add_argument("--gains", type=Path, help="gains file (TOML, docs/model.md §9); default Table 2")
    parser.add_argument("--disturbance", type=Path, help="disturbance file (TOML, see jaxquad.io.disturbance_io)")
    parser.add_argument("--T", type=float, default=20.0, help="horizon in s (default 20)")
    parser.add_argument("--dt", type=float, default=1e-3, help="RK4 step in s (default 1e-3)")
    parser.add_argument("--dtype", default=dtype, choices=("float32", "float64"), help=f"default {dtype}")
    add_overrides(parser, "override a parameter, e.g. plant.m=2.4 or limits.tau_max=[5,5,5] (repeatable)")


def add_overrides(parser: argparse.ArgumentParser, help_text: str) -> None:
    """The repeatable ``--set PATH=VALUE``."""
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE", help=help_text)


def enable_dtype(dtype: str) -> None:
    """Turn on 64-bit mode when float64 is asked for (before any float64 array is made)."""
    if dtype == "float64":
        import jax

        jax.config.update("jax_enable_x64", True)


def parse_override(text: str) -> tuple[str, Any]:
    """'plant.m=2.4' -> ('plant.m', 2.4); values are JSON (numbers, lists; inf and nan allowed)."""
    path, sep, raw = text.partition("=")
    if not sep or not path:
        raise ValueError(f"--set {text!r}: expected PATH=VALUE, e.g. plant.m=2.4")
    try:
        value = json.loads(re.sub(r"\binf\b", "Infinity", re.sub(r"\bnan\b", "NaN", raw)))
    except json.JSONDecodeError:
        raise ValueError(f"--set {text!r}: value {raw!r} is not a number or a list of numbers") from None
    return path, value


def overrides(texts: list[str]) -> dict[str, Any]:
    """The values of the ``--set`` options by path (a later one wins)."""
    return dict(parse_override(text) for text in texts)


def run_values(args: argparse.Namespace) -> dict[str, Any]:
    """``jq.build_params``'s gains, disturbance and overrides from --gains, --disturbance and --set."""
    from jaxquad.io.disturbance_io import load_disturbance
    from jaxquad.io.gains_io import load_gains

    return {
        "gains": load_gains(args.gains, dtype=args.dtype) if args.gains else None,
        "disturbance": load_disturbance(args.disturbance, dtype=args.dtype) if args.disturbance else None,
        "overrides": overrides(args.overrides),
    }


def positive(text: str) -> int:
    """An argparse type: a positive integer."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value
