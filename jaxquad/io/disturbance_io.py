"""Disturbance files: a :class:`~jaxquad.model.disturbance.Disturbance` as TOML, replayable by
``jaxquad simulate --disturbance FILE`` and by sweeps.

Keys are the fields of ``Disturbance``: ``offset`` (6 numbers), ``step_amp``, ``step_onset``,
``step_rise``, ``sin_amp``, ``sin_omega``, ``sin_phase`` and ``pwc_values`` (6 rows each, one
per channel x, y, z, phi, theta, psi, of equal length within the steps, the sinusoids and the
piecewise-constant part) and ``pwc_duration`` (s). Missing parts are zero.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import pydantic

from jaxquad.io import toml_io
from jaxquad.io.gains_io import pydantic_message
from jaxquad.model import disturbance
from jaxquad.model.disturbance import Disturbance
from jaxquad.model.presets import resolve_dtype

Finite = Annotated[float, pydantic.Field(allow_inf_nan=False)]
Rows = Annotated[list[list[Finite]], pydantic.Field(min_length=6, max_length=6)]


class _DisturbanceFile(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid")

    offset: Annotated[list[Finite], pydantic.Field(min_length=6, max_length=6)] = [0.0] * 6
    step_amp: Rows | None = None
    step_onset: Rows | None = None
    step_rise: Rows | None = None
    sin_amp: Rows | None = None
    sin_omega: Rows | None = None
    sin_phase: Rows | None = None
    pwc_values: Rows | None = None
    pwc_duration: Finite = 1.0
    description: str = ""

    @pydantic.model_validator(mode="after")
    def _equal_lengths(self) -> _DisturbanceFile:
        for group in (("step_amp", "step_onset", "step_rise"), ("sin_amp", "sin_omega", "sin_phase"), ("pwc_values",)):
            lengths = {len(row) for name in group if getattr(self, name) is not None for row in getattr(self, name)}
            if len(lengths) > 1:
                raise ValueError(f"rows of {', '.join(group)} must all have the same length, got {sorted(lengths)}")
        return self


def disturbance_from_dict(data: dict, where: str = "disturbance", dtype: str | None = None) -> Disturbance:
    """Validate a mapping in the disturbance-file layout and build a :class:`Disturbance` in
    ``dtype`` (by default float64 in JAX's 64-bit mode, else float32)."""
    try:
        parsed = _DisturbanceFile.model_validate(data)
    except pydantic.ValidationError as error:
        raise ValueError(pydantic_message(error, where)) from None
    fields = parsed.model_dump(exclude={"description"})
    kwargs = {k: (0.0 if v is None else v) for k, v in fields.items() if k != "pwc_values"}
    return disturbance.make(**kwargs, pwc_values=fields["pwc_values"], dtype=resolve_dtype(dtype))


def disturbance_to_dict(dist: Disturbance) -> dict:
    """The file mapping of a (single, unbatched) disturbance."""
    return {name: np.asarray(value, np.float64).tolist() for name, value in vars(dist).items()}


def load_disturbance(path: str | Path, dtype: str | None = None) -> Disturbance:
    """Read and validate a disturbance file (``dtype`` as :func:`disturbance_from_dict`)."""
    data = toml_io.load(path, "disturbance file")
    return disturbance_from_dict(data, where=f"disturbance file {str(path)!r}", dtype=dtype)


def save_disturbance(dist: Disturbance, path: str | Path, header: str = "") -> None:
    """Write a disturbance file; ``header`` becomes leading comment lines."""
    text = "".join(f"# {line}\n" for line in header.splitlines()) + toml_io.dumps(disturbance_to_dict(dist))
    Path(path).write_text(text)
