"""The configs that ship with the package: sweep, tuning and attack configs and gain sets, by
name (``default``, ``robust``, ``recommended``) or by path.

In a wheel they are package data, ``jaxquad/configs/<kind>/``: ``pyproject.toml`` maps the
packages ``jaxquad.configs.sweeps``, ``.tuning``, ``.attacks`` and ``.gains`` to the repository's
top-level folders of those names, which a source checkout or an editable install reads in place."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

KINDS = {"sweeps": "sweep config", "tuning": "tuning config", "attacks": "attack config", "gains": "gains file"}


def folder(kind: str) -> Path:
    """The folder of the shipped ``kind`` (one of :data:`KINDS`)."""
    if kind not in KINDS:
        raise ValueError(f"{kind!r}: not a kind of shipped file ({', '.join(KINDS)})")
    shipped = resources.files(__name__) / kind  # in an installed wheel: jaxquad/configs/<kind>/
    if shipped.is_dir():
        return Path(str(shipped))
    return Path(__file__).resolve().parents[2] / kind  # a source checkout or an editable install


def names(kind: str) -> list[str]:
    """Names of the shipped files of ``kind`` (their file stems)."""
    return sorted(p.stem for p in folder(kind).glob("*.toml"))


def resolve(kind: str, name_or_path: str | Path) -> Path:
    """A path as given when it names an existing file, else the shipped file of that name
    (``default`` -> sweeps/default.toml, ``recommended`` -> gains/recommended.toml)."""
    path = Path(name_or_path)
    if path.exists() or path.suffix or len(path.parts) > 1:
        return path
    shipped = folder(kind) / f"{path}.toml"
    if not shipped.exists():
        raise ValueError(
            f"{name_or_path}: no such file, and no shipped {KINDS[kind]} of that name "
            f"(shipped: {', '.join(names(kind))}; `jaxquad list` shows them)"
        )
    return shipped
