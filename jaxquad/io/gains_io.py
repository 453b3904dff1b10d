"""Gains files (docs/model.md §9): TOML with [position], [attitude] and [filter] tables, one key per
field of :class:`PositionGains`, :class:`AttitudeGains` and :class:`FilterGains` (3 numbers for a
per-axis gain, one for a scalar).

The file schema is derived from those fields' specs, so it cannot drift from them: loading is
strict (pydantic), and an unknown or missing key, a wrong type or length, or a gain set that
breaks docs/model.md §6's stability conditions is a ``ValueError`` naming the key.
"""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path
from typing import Annotated

import jax.numpy as jnp
import numpy as np
import pydantic

from jaxquad import configs
from jaxquad.io import toml_io
from jaxquad.model.params import Gains
from jaxquad.model.presets import resolve_dtype
from jaxquad.model.validation import allowed, check_gains

Finite = Annotated[float, pydantic.Field(strict=False, allow_inf_nan=False)]
Three = Annotated[list[Finite], pydantic.Field(min_length=3, max_length=3)]
_STRICT = pydantic.ConfigDict(extra="forbid")
_GROUPS = typing.get_type_hints(Gains)  # table name -> PositionGains, AttitudeGains, FilterGains


def _table(group: type) -> type[pydantic.BaseModel]:
    """The schema of one table: a key per field, a list of 3 numbers for per-axis gains."""
    fields = {}
    for f in dataclasses.fields(group):
        spec = f.metadata["spec"]
        where = f"; {spec.equation}" if spec.equation else ""
        fields[f.name] = (Three if spec.shape == (3,) else Finite, pydantic.Field(description=allowed(spec) + where))
    return pydantic.create_model(group.__name__, __config__=_STRICT, **fields)


_GainsFile = pydantic.create_model(
    "GainsFile",
    __config__=_STRICT,
    **{name: (_table(group), ...) for name, group in _GROUPS.items()},
)


def pydantic_message(error: pydantic.ValidationError, where: str) -> str:
    """One line naming the first offending key of a pydantic error."""
    first = error.errors()[0]
    key = ".".join(str(part) for part in first["loc"]) or "(top level)"
    value = first.get("input")
    shown = "" if first["type"] == "missing" or isinstance(value, dict) else f" = {value!r}"
    return f"{where}: {key}{shown}: {first['msg']}"


def gains_from_dict(data: dict, where: str = "gains", dtype: str | None = None) -> Gains:
    """Validate a mapping in the gains-file layout and build :class:`Gains` in ``dtype`` (by
    default float64 in JAX's 64-bit mode, else float32)."""
    dtype = resolve_dtype(dtype)
    try:
        parsed = _GainsFile.model_validate(data)
    except pydantic.ValidationError as error:
        raise ValueError(pydantic_message(error, where)) from None

    def arrays(model: pydantic.BaseModel) -> dict[str, jnp.ndarray]:
        return {k: jnp.asarray(np.asarray(v, np.float64), dtype) for k, v in model.model_dump().items()}

    gains = Gains(**{name: group(**arrays(getattr(parsed, name))) for name, group in _GROUPS.items()})
    try:
        check_gains(gains, prefix="")
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None
    return gains


def gains_to_dict(gains: Gains) -> dict:
    """The gains-file mapping of :class:`Gains` (plain Python floats and lists)."""

    def plain(obj) -> dict:
        return {k: np.asarray(v, np.float64).tolist() for k, v in vars(obj).items()}

    return {name: plain(group) for name, group in vars(gains).items()}


def load_gains(path: str | Path, dtype: str | None = None) -> Gains:
    """Read and validate a gains file, or the shipped gain set of that name (``recommended``;
    ``jaxquad list gains``); ``dtype`` as :func:`gains_from_dict`."""
    path = configs.resolve("gains", path)
    data = toml_io.load(path, "gains file")
    return gains_from_dict(data, where=f"gains file {str(path)!r}", dtype=dtype)


def save_gains(gains: Gains, path: str | Path, header: str = "") -> None:
    """Write a gains file (validated first); ``header`` becomes leading comment lines."""
    check_gains(gains)
    text = "".join(f"# {line}\n" for line in header.splitlines()) + toml_io.dumps(gains_to_dict(gains))
    Path(path).write_text(text)
