"""Gains files (SPEC Section 9): TOML with [position], [attitude] and [filter] tables.

    [position]   lam, alpha, c, h1, h2 (3 each); gamma, o (scalars)
    [attitude]   lam, alpha, c, h3, h4, gamma, o (3 each)
    [filter]     wn, zeta

Loading is strict (pydantic): an unknown or missing key, a wrong type or length, or a gain
set that breaks SPEC Section 6's stability conditions is a ``ValueError`` naming the key.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import jax.numpy as jnp
import numpy as np
import pydantic

from jaxquad.io import toml_io
from jaxquad.model.attitude_loop import AttitudeGains
from jaxquad.model.command_filter import FilterGains
from jaxquad.model.params import Gains
from jaxquad.model.position_loop import PositionGains
from jaxquad.model.validation import check_gains

Finite = Annotated[float, pydantic.Field(strict=False, allow_inf_nan=False)]
Three = Annotated[list[Finite], pydantic.Field(min_length=3, max_length=3)]


class _Strict(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid")


class _Position(_Strict):
    lam: Three
    alpha: Three
    c: Three
    h1: Three
    h2: Three
    gamma: Finite
    o: Finite


class _Attitude(_Strict):
    lam: Three
    alpha: Three
    c: Three
    h3: Three
    h4: Three
    gamma: Three
    o: Three


class _Filter(_Strict):
    wn: Finite
    zeta: Finite


class _GainsFile(_Strict):
    position: _Position
    attitude: _Attitude
    filter: _Filter


def pydantic_message(error: pydantic.ValidationError, where: str) -> str:
    """One line naming the first offending key of a pydantic error."""
    first = error.errors()[0]
    key = ".".join(str(part) for part in first["loc"]) or "(top level)"
    value = first.get("input")
    shown = "" if first["type"] == "missing" or isinstance(value, dict) else f" = {value!r}"
    return f"{where}: {key}{shown}: {first['msg']}"


def gains_from_dict(data: dict, where: str = "gains", dtype: str = "float64") -> Gains:
    """Validate a mapping in the gains-file layout and build :class:`Gains`."""
    try:
        parsed = _GainsFile.model_validate(data)
    except pydantic.ValidationError as error:
        raise ValueError(pydantic_message(error, where)) from None

    def arrays(model: pydantic.BaseModel) -> dict[str, jnp.ndarray]:
        return {k: jnp.asarray(np.asarray(v, np.float64), dtype) for k, v in model.model_dump().items()}

    gains = Gains(
        position=PositionGains(**arrays(parsed.position)),
        attitude=AttitudeGains(**arrays(parsed.attitude)),
        filter=FilterGains(**arrays(parsed.filter)),
    )
    try:
        check_gains(gains, prefix="")
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None
    return gains


def gains_to_dict(gains: Gains) -> dict:
    """The gains-file mapping of :class:`Gains` (plain Python floats and lists)."""

    def plain(obj) -> dict:
        return {k: np.asarray(v, np.float64).tolist() for k, v in vars(obj).items()}

    return {"position": plain(gains.position), "attitude": plain(gains.attitude), "filter": plain(gains.filter)}


def load_gains(path: str | Path, dtype: str = "float64") -> Gains:
    """Read and validate a gains file."""
    data = toml_io.load(path, "gains file")
    return gains_from_dict(data, where=f"gains file {str(path)!r}", dtype=dtype)


def save_gains(gains: Gains, path: str | Path, header: str = "") -> None:
    """Write a gains file (validated first); ``header`` becomes leading comment lines."""
    check_gains(gains)
    text = "".join(f"# {line}\n" for line in header.splitlines()) + toml_io.dumps(gains_to_dict(gains))
    Path(path).write_text(text)
