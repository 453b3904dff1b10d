"""Reading a sweep config: the TOML file, its gains and disturbance files, the schema
(:mod:`jaxquad.sweep.config`) and the check of every sampled range against the parameter pytree
(:func:`jaxquad.sweep.sampling.check_config`); every failure is one line naming the key."""

from __future__ import annotations

from pathlib import Path

import pydantic

from jaxquad import configs
from jaxquad.io import toml_io
from jaxquad.io.disturbance_io import disturbance_from_dict
from jaxquad.io.gains_io import gains_from_dict, gains_to_dict, load_gains
from jaxquad.sim.rollout import Horizon
from jaxquad.sweep.config import SweepConfig
from jaxquad.sweep.sampling import check_config


def _location(error: dict, data: dict) -> str:
    loc = list(error["loc"])
    parts = []
    for i, part in enumerate(loc):
        if isinstance(part, int):
            parts[-1] += f"[{part}]"
            if loc[:i] == ["sample"] and isinstance(data.get("sample"), list) and part < len(data["sample"]):
                entry = data["sample"][part]
                if isinstance(entry, dict) and "path" in entry:
                    parts[-1] += f" (path {entry['path']!r})"
        else:
            parts.append(str(part))
    return ".".join(parts) or "(top level)"


def _message(error: pydantic.ValidationError, where: str, data: dict) -> str:
    errors = sorted(error.errors(), key=lambda e: e["type"] != "extra_forbidden")
    first = errors[0]
    where_key = _location(first, data)
    if first["type"] == "extra_forbidden":
        return f"{where}: {where_key}: unknown key"
    value = first.get("input")
    shown = "" if first["type"] == "missing" or isinstance(value, dict) else f" = {value!r}"
    msg = first["msg"].removeprefix("Value error, ")
    return f"{where}: {where_key}{shown}: {msg}"


def load_config(source: str | Path | dict, overrides: dict | None = None) -> SweepConfig:
    """Read and validate a sweep config from a TOML file, a shipped name (``default``; ``jaxquad
    list``) or a mapping; ``overrides`` replace top-level keys (e.g. {"n_samples": 100}). A
    ``gains`` or ``disturbance`` path is relative to the file."""
    if isinstance(source, dict):
        data, where, folder = dict(source), "sweep config", Path.cwd()
    else:
        path = configs.resolve("sweeps", source)
        data = toml_io.load(path, "sweep config")
        data.setdefault("name", path.stem)
        where, folder = f"sweep config {str(path)!r}", path.parent
    data.update(overrides or {})
    if isinstance(data.get("gains"), str | Path):
        gains_path = folder / data["gains"]
        data["gains"] = gains_to_dict(load_gains(gains_path))
    elif isinstance(data.get("gains"), dict):
        try:
            data["gains"] = gains_to_dict(gains_from_dict(data["gains"], where="gains"))
        except ValueError as error:
            raise ValueError(f"{where}: {error}") from None
    if isinstance(data.get("disturbance"), str | Path):  # kept as read; checked (float32: no x64 needed) here
        path = folder / data["disturbance"]
        data["disturbance"] = toml_io.load(path, "disturbance file")
        disturbance_from_dict(data["disturbance"], where=f"disturbance file {str(path)!r}", dtype="float32")
    elif isinstance(data.get("disturbance"), dict):
        try:
            disturbance_from_dict(data["disturbance"], where="disturbance", dtype="float32")
        except ValueError as error:
            raise ValueError(f"{where}: {error}") from None
    try:
        config = SweepConfig.model_validate(data)
    except pydantic.ValidationError as error:
        raise ValueError(_message(error, where, data)) from None
    try:
        Horizon(config.T, config.dt)
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None
    try:
        check_config(config)
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None
    return config
