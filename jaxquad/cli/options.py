"""What the commands share: the options that build parameters and their values, 64-bit mode,
and argument types that refuse a bad value with a one-line message naming it."""

from __future__ import annotations

import argparse
import json
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

DTYPES = ("float32", "float64")


def add_output(parser: argparse.ArgumentParser, what: str = "run") -> None:
    """``--out DIR`` (required) and ``--overwrite`` (replace an earlier ``what`` there)."""
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--overwrite", action="store_true", help=f"replace the files of an earlier {what} in --out")


def add_run_options(parser: argparse.ArgumentParser, dtype: str = "float64") -> None:
    """Options shared by every command that builds parameters."""
    parser.add_argument("--preset", default="default", choices=("default", "paper"),
                        help="default (the spec's flying preset) or paper (as printed)")  # fmt: skip
    parser.add_argument(
        "--gains", type=shipped("gains"), help="gains file (TOML, docs/model.md §9) or shipped name; default Table 2"
    )
    parser.add_argument("--disturbance", type=existing_file, help="disturbance file (TOML, jaxquad.io.disturbance_io)")
    add_horizon(parser)
    parser.add_argument("--dtype", default=dtype, choices=DTYPES, help=f"default {dtype}")
    add_overrides(parser, "override a parameter, e.g. plant.m=2.4 or limits.tau_max=[5,5,5] (repeatable)")


SMOKE_T = 0.05  # s: the horizon of --smoke
WINDOW_RULE = "a T shorter than thresholds.ultimate_window (preset 5 s) makes the whole run that window"


def add_horizon(parser: argparse.ArgumentParser, default: float | None = 20.0) -> None:
    """--T and --dt (positive, finite) and --smoke (T = SMOKE_T); ``default`` None: the config's."""
    given = default is not None
    shown = (f"default {default:g}", "default 1e-3") if given else ("default from the config",) * 2
    parser.add_argument("--T", type=positive_float, default=default, help=f"horizon in s ({shown[0]}); {WINDOW_RULE}")
    parser.add_argument("--dt", type=positive_float, default=1e-3 if given else None,
                        help=f"RK4 step in s ({shown[1]})")  # fmt: skip
    parser.add_argument("--smoke", dest="T", action="store_const", const=SMOKE_T,
                        help=f"a tiny run that checks inputs and pipeline: T = {SMOKE_T} s")  # fmt: skip


def add_progress(parser: argparse.ArgumentParser) -> None:
    """--no-progress (alias --quiet): no progress bars."""
    parser.add_argument("--no-progress", "--quiet", dest="no_progress", action="store_true", help="no progress bars")


def add_overrides(parser: argparse.ArgumentParser, help_text: str) -> None:
    """The repeatable ``--set PATH=VALUE``."""
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE", help=help_text)


def enable_dtype(dtype: str) -> None:
    """Turn on 64-bit mode when float64 is asked for (before any float64 array is made)."""
    if dtype == "float64":
        import jax

        jax.config.update("jax_enable_x64", True)


def _numeric(value: Any) -> bool:
    """A number or a rectangular (nested) list of numbers, booleans excluded."""
    if isinstance(value, bool):
        return False
    if isinstance(value, int | float):
        return True
    if not isinstance(value, list) or not value or not all(_numeric(v) for v in value):
        return False
    try:
        return np.asarray(value, np.float64).dtype == np.float64
    except ValueError:  # ragged
        return False


def parse_override(text: str) -> tuple[str, Any]:
    """'plant.m=2.4' -> ('plant.m', 2.4); values are JSON numbers or rectangular lists of them
    (inf and nan allowed)."""
    path, sep, raw = text.partition("=")
    if not sep or not path.strip():
        raise ValueError(f"--set {text!r}: expected PATH=VALUE, e.g. plant.m=2.4")
    try:
        value = json.loads(re.sub(r"\binf\b", "Infinity", re.sub(r"\bnan\b", "NaN", raw)))
    except json.JSONDecodeError:
        value = None
    if not _numeric(value):
        raise ValueError(f"--set {text!r}: value {raw!r} of {path} is not a number or a rectangular list of numbers")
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


def _integer(minimum: int, words: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < minimum:
            raise argparse.ArgumentTypeError(f"must be {words}, got {text!r}")
        return value

    parse.__doc__ = f"An argparse type: {words}."
    return parse


positive = _integer(1, "a positive integer")
non_negative = _integer(0, "an integer >= 0")


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def shipped(kind: str) -> Callable[[str], Path]:
    """An argparse type: the path of an existing file, or the shipped file of ``kind`` of that
    name (``jaxquad list``: e.g. ``default``, ``recommended``)."""
    from jaxquad import configs

    def convert(text: str) -> Path:
        try:
            return existing_file(str(configs.resolve(kind, text)))
        except ValueError as error:
            raise argparse.ArgumentTypeError(str(error)) from None

    convert.__name__ = configs.KINDS[kind]  # what argparse names in its message
    return convert


def existing_file(text: str) -> Path:
    """An argparse type: the path of an existing file (not a folder)."""
    path = Path(text)
    if not path.exists():
        raise argparse.ArgumentTypeError(f"{text!r}: no such file")
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"{text!r}: is a folder, not a file")
    return path
