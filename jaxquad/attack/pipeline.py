"""A worst-case disturbance search from its config to its folder, as ``jaxquad attack`` runs it:
for Table 2 gains (and a gains file, when given), projected gradient ascent and random search at
the same number of rollouts (:mod:`jaxquad.attack.search`), each method's worst case as a
disturbance file, the worse one replayed with its trajectory and figures, the search curves and
report.json (:mod:`jaxquad.attack.report`)."""

from __future__ import annotations

import json
import shlex
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import jax
import numpy as np

from jaxquad.attack import config as attack_config
from jaxquad.attack import report, search
from jaxquad.attack.config import AttackConfig
from jaxquad.io.gains_io import load_gains
from jaxquad.io.out_dir import check_out
from jaxquad.model.presets import build_params
from jaxquad.model.validation import check_horizon, check_params
from jaxquad.runs import check_memory
from jaxquad.sim.compiled import DEFAULT_HORIZON
from jaxquad.sim.rollout import Horizon


def run(
    config: str | Path | AttackConfig,
    out: str | Path,
    *,
    scenario: str = "A",
    preset: str = "default",
    gains: str | Path | None = None,
    horizon: Horizon = DEFAULT_HORIZON,
    dtype: str = "float64",
    restarts: int | None = None,
    steps: int | None = None,
    seed: int | None = None,
    save_every: int = 10,
    overrides: Mapping[str, Any] | None = None,
    progress: bool = True,
    overwrite: bool = False,
) -> dict:
    """Attack the closed loop of ``scenario`` under ``preset`` (with ``overrides`` by parameter
    path, as :func:`jaxquad.build_params`) within the bounds of ``config`` (an attack config or
    its file), for Table 2 gains and for the ``gains`` file when given, into ``out/<table2|tuned>/``;
    ``restarts``, ``steps`` and ``seed`` replace the config's. Returns the record written as
    ``out/report.json``. Everything is checked before any compute; an ``out`` holding files is
    refused unless ``overwrite``."""
    out = check_out(out, replace=overwrite)
    check_horizon(horizon.T, horizon.dt, save_every)
    source = "the given config" if isinstance(config, AttackConfig) else str(config)
    cfg = config if isinstance(config, AttackConfig) else attack_config.load_config(config)
    given = {"restarts": restarts, "steps": steps, "seed": seed}
    settings = cfg.search.model_copy(update={k: v for k, v in given.items() if v is not None})
    T, dt = horizon.T, horizon.dt
    bounds = attack_config.bounds(cfg, T, dt, dtype, f"attack config {source!r}")
    overrides = dict(overrides or {})
    gain_sets = {"table2": build_params(preset, scenario, dtype, overrides=overrides)}
    if gains is not None:
        gain_sets["tuned"] = build_params(preset, scenario, dtype, gains=load_gains(gains, dtype), overrides=overrides)
    for params in gain_sets.values():
        check_params(params)
        check_memory(params, horizon, save_every)

    out.mkdir(parents=True, exist_ok=True)
    common = f"--scenario {scenario} --preset {preset} --T {T} --dt {dt} --dtype {dtype}"
    common += "".join(f" --set {shlex.quote(f'{path}={_flag_value(value)}')}" for path, value in overrides.items())
    record = {
        "config_file": None if isinstance(config, AttackConfig) else str(config),
        "config": cfg.model_dump(),
        "search": settings.model_dump(),
        "scenario": scenario,
        "preset": preset,
        "dtype": dtype,
        "T": T,
        "dt": dt,
        "budget": {
            "rollouts": settings.restarts * settings.steps,
            "counting": "one gradient evaluation (forward + backward through the rollout's discrete adjoint) of one "
            "restart = one rollout; random search draws the same number of members, in batches of the same size",
        },
        "runs": {},
    }
    ascent_key, random_key = jax.random.split(jax.random.PRNGKey(settings.seed))
    for label, params in gain_sets.items():
        folder = out / label
        folder.mkdir(exist_ok=True)
        gains_name = "Table 2" if label == "table2" else str(gains)
        gains_flag = f" --gains {gains}" if label == "tuned" else ""
        gradient = search.gradient_ascent(
            params, bounds, horizon, ascent_key, settings.restarts, settings.steps,
            settings.learning_rate, settings.surrogate, progress,
        )  # fmt: skip
        random = search.random_search(
            params, bounds, horizon, random_key, settings.restarts, settings.steps, settings.surrogate, progress
        )
        entry = {"gains": gains_name}
        for result in (gradient, random):
            path = folder / f"{result.method}.toml"
            header = (
                f"worst case by {result.method} search ({result.rollouts} rollouts) of {source}, "
                f"gains {gains_name}: pos_ultimate = {result.pos_ultimate!r} m\n"
                f"replay: jaxquad simulate {common}{gains_flag} --disturbance {path} --out DIR"
            )
            report.save_member(result, bounds, path, header)
            replayed = report.replay(params, path, horizon, None, "", save_every)
            entry[result.method] = report.method_record(result, replayed, settings.surrogate, str(path))
        worst = max((gradient, random), key=lambda r: entry[r.method]["pos_ultimate"])
        shutil.copyfile(folder / f"{worst.method}.toml", folder / "worst.toml")
        title = f"worst case ({worst.method}), scenario {scenario}, {gains_name}"
        report.replay(params, folder / "worst.toml", horizon, folder / "worst", title, save_every)
        report.curve_figure(gradient, random, folder, f"scenario {scenario}, {gains_name}")
        entry["worst"] = worst.method
        entry["ratio"] = entry["gradient"]["pos_ultimate"] / max(entry["random"]["pos_ultimate"], 1e-300)
        entry["replay"] = f"jaxquad simulate {common}{gains_flag} --disturbance {folder / 'worst.toml'} --out DIR"
        record["runs"][label] = entry
        report.write_report(out, record)
    return record


def _flag_value(value: Any) -> str:
    """A ``--set`` value as the command line reads it back: JSON, with inf and nan."""
    text = json.dumps(value.tolist() if isinstance(value, np.ndarray | jax.Array) else value)
    return text.replace("-Infinity", "-inf").replace("Infinity", "inf").replace("NaN", "nan")
