"""The ``jaxquad`` command line: one module per command in this package, each of which parses its
arguments, calls one pipeline function of the package and prints (``simulate`` and ``reproduce``:
:mod:`jaxquad.runs`; ``sweep``, ``tune``, ``attack``: each study's ``run``). A command's module
is imported only when the command line is built; nothing in the package imports this one.

Every error in the input is one line on stderr and exit code 2, before any compute; Ctrl-C is
exit code 130; an unexpected error is one line naming a log file that holds its traceback
(exit code 1). No Python traceback reaches the terminal.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
import tempfile
import time
import traceback
from pathlib import Path

# name -> help; jaxquad.cli.<module> defines add_arguments(parser) and run(args) -> int, the module
# named as the command except where that would shadow a builtin in this package
COMMANDS = {
    "simulate": "one scenario: metrics.json, trajectory.npz and figures",
    "reproduce": "both scenarios under both presets: the paper's Figures 1-10 and a table",
    "sweep": "Monte Carlo robustness sweep over plants, disturbances, gains and variants",
    "tune": "gradient-based gain tuning through the rollout, against random search and CMA-ES",
    "attack": "worst-case disturbance within bounds: gradient ascent against random search",
    "list": "the configs and gain sets that ship with the package, by the names the commands take",
}
MODULES = {"list": "listing"}
USER_ERROR, INTERRUPTED, INTERNAL_ERROR = 2, 130, 1
_PACKAGE = Path(__file__).resolve().parents[1]
# what argparse takes for a negative number, a value rather than an option: -1, -.5, -1e-3
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2) and negative numbers in any notation as values."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message: str) -> None:  # type: ignore[override]
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(USER_ERROR)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("jaxquad")
    except PackageNotFoundError:
        return "unknown"


def build_parser() -> tuple[argparse.ArgumentParser, dict]:
    """The parser of every command and the command modules by name."""
    parser = _Parser(prog="jaxquad", description="a differentiable, vectorised JAX quadrotor simulator")
    parser.add_argument("--version", action="version", version=f"jaxquad {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")
    modules = {}
    for name, help_text in COMMANDS.items():
        module = importlib.import_module(f"jaxquad.cli.{MODULES.get(name, name)}")
        command = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(command)
        _add_runtime_options(command)
        modules[name] = module
    return parser, modules


def _add_runtime_options(parser: argparse.ArgumentParser) -> None:
    """How JAX runs (jaxquad.runtime): the CPU device count and the compilation cache."""
    from jaxquad import runtime

    group = parser.add_argument_group("runtime")
    group.add_argument("--devices", type=int, metavar="N", help="JAX CPU devices (default: one per core, or XLA_FLAGS)")
    group.add_argument(
        "--no-cache", action="store_true", help=f"no persistent compilation cache (default: {runtime.cache_dir()})"
    )


def log_path() -> Path:
    """Where the traceback of an unexpected error is written (a new file per error)."""
    folder = Path(os.environ.get("JAXQUAD_LOG_DIR", Path(tempfile.gettempdir()) / "jaxquad-logs"))
    folder.mkdir(parents=True, exist_ok=True)
    return folder / f"error-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.log"


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split()) or type(error).__name__
    return text if len(text) <= 400 else text[:397] + "..."


def main(argv: list[str] | None = None) -> int:
    """Run one command; returns the exit code (0, 2 for a mistake in the input, 130 for Ctrl-C,
    1 for an unexpected error, whose traceback goes to a log file)."""
    prog = "jaxquad"
    try:
        parser, modules = build_parser()
        args = parser.parse_args(argv)
        prog = f"jaxquad {args.command}"
        from jaxquad import runtime

        runtime.configure(args.devices, cache=not args.no_cache)
        return modules[args.command].run(args)
    except SystemExit as stop:
        return stop.code if isinstance(stop.code, int) else USER_ERROR
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return INTERRUPTED
    except (ValueError, OSError) as error:
        if not _users_mistake(error):
            return _unexpected(prog, error, argv)
        print(f"{prog}: error: {_one_line(error)}", file=sys.stderr)
        return USER_ERROR
    except Exception as error:  # noqa: BLE001 - the last resort: a line here, the traceback in a file
        return _unexpected(prog, error, argv)


def _users_mistake(error: BaseException) -> bool:
    """An OSError (a file that cannot be read or written), or a ValueError that jaxquad raised
    (its checks name what is wrong); a ValueError from inside a library is a bug of jaxquad's."""
    if isinstance(error, OSError):
        return True
    tb = error.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    return tb is None or Path(tb.tb_frame.f_code.co_filename).resolve().is_relative_to(_PACKAGE)


def _unexpected(prog: str, error: BaseException, argv: list[str] | None) -> int:
    """One line naming the error and the log file that holds its traceback; exit code 1."""
    try:
        path = log_path()
        text = "".join(traceback.format_exception(error))
        path.write_text(f"jaxquad {' '.join(sys.argv[1:] if argv is None else argv)}\n{text}")
        where = f"traceback in {path}"
    except OSError:
        where = "no log file could be written"
    print(f"{prog}: unexpected error: {type(error).__name__}: {_one_line(error)[:200]} ({where})", file=sys.stderr)
    return INTERNAL_ERROR


def entry() -> None:
    """The ``jaxquad`` console script: :func:`main` with Ctrl-C ending in exit code 130 at any
    moment, and the process ended without the interpreter's shutdown (XLA's threads may still
    be busy after an interrupt)."""
    from jaxquad.cli import interrupt

    command = next((a for a in sys.argv[1:] if a in COMMANDS), "")
    interrupt.install(command)
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
