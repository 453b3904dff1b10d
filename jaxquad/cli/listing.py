"""``jaxquad list``: the sweep, tuning and attack configs and gain sets that ship with the
package; each command takes such a name in place of a path (``jaxquad sweep default``,
``--gains recommended``). The module is ``listing``, since ``list`` would shadow the builtin."""

from __future__ import annotations

import argparse

from jaxquad import configs

USED_BY = {
    "sweeps": "jaxquad sweep NAME",
    "tuning": "jaxquad tune NAME",
    "attacks": "jaxquad attack NAME",
    "gains": "--gains NAME",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("kind", nargs="?", choices=tuple(configs.KINDS), help="list only this kind")


def _summary(path) -> str:
    """The first comment line of a shipped file."""
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            text = line.lstrip("# ").strip()
            return text if len(text) <= 90 else text[:87] + "..."
    return ""


def run(args: argparse.Namespace) -> int:
    for kind in [args.kind] if args.kind else configs.KINDS:
        print(f"{kind} ({USED_BY[kind]}), in {configs.folder(kind)}:")
        for name in configs.names(kind):
            print(f"  {name:32s} {_summary(configs.resolve(kind, name))}")
    return 0
