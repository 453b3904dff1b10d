"""Sweep configs: the shipped ones load, and every kind of bad input is one clear error
naming the key, before any compute (config validation, then the CLI's exit code 2)."""

import copy
import subprocess
import sys
from pathlib import Path

import pytest

from jaxquad.cli import main
from jaxquad.sweep import load_config

ROOT = Path(__file__).resolve().parents[1]

SWEEPS = Path(__file__).resolve().parents[1] / "sweeps"
BASE = {
    "n_samples": 4,
    "sample": [
        {"path": "scenario", "dist": "choice", "values": ["A", "B"]},
        {"path": "plant.m", "mode": "scale", "dist": "uniform", "low": 0.8, "high": 1.2, "name": "mass_scale"},
    ],
}


def _with(**changes):
    data = copy.deepcopy(BASE)
    for key, value in changes.items():
        if key.startswith("entry_"):
            entry = {**data["sample"][1], key.removeprefix("entry_"): value}
            data["sample"][1] = {k: v for k, v in entry.items() if v is not None}
        else:
            data[key] = value
    return data


@pytest.mark.parametrize("name", ["default", "robust", "ablation", "grid_mass_disturbance"])
def test_shipped_configs_load(name):
    config = load_config(SWEEPS / f"{name}.toml")
    assert config.name == name and config.n_samples >= 200 and config.T == 20.0
    assert set(config.scenarios) == ({"A"} if name == "grid_mass_disturbance" else {"A", "B"})


def test_the_demo_and_the_robust_config_are_what_the_issue_asks():
    demo, robust = load_config(SWEEPS / "default.toml"), load_config(SWEEPS / "robust.toml")
    assert demo.n_samples >= 1000 and demo.dtype == "float32" and demo.variants == ["full", "pd"]
    assert robust.variants == ["full", "no_do", "no_aux", "no_adapt", "pd"] and robust.n_samples >= 2000
    entries = {e.column: e for e in robust.sample}
    assert {e.paths[0] for e in robust.sample} == {
        "scenario", "plant.m", "plant.J[0]", "plant.J[2]", "disturbance.offset", "disturbance.step_onset"
    }  # fmt: skip
    for name in ("mass_scale", "Jxy_scale", "Jz_scale"):
        assert (entries[name].mode, entries[name].low, entries[name].high) == ("scale", 0.8, 1.2)
    assert entries["Jxy_scale"].paths == ["plant.J[0]", "plant.J[1]"]
    d = entries["d_scale"]
    assert d.per_channel and (d.low, d.high) == (0.5, 1.0)
    assert d.paths == ["disturbance.offset", "disturbance.step_amp", "disturbance.sin_amp"]
    onset = entries["onset_shift"]
    assert (onset.mode, onset.low, onset.high, onset.scenarios) == ("shift", -0.5, 0.5, ["A"])


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        (_with(sampels=[]), ["sampels", "unknown key"]),
        (_with(n_samples="4"), ["n_samples", "'4'", "integer"]),
        (_with(n_samples=0), ["n_samples", "greater than or equal to 1"]),
        (_with(seed=1.5), ["seed", "integer"]),
        (_with(variants=["full", "no_observer"]), ["variants[1]", "no_observer"]),
        (_with(variants=["full", "full"]), ["each variant at most once"]),
        (_with(dtype="float16"), ["dtype", "float16"]),
        (_with(T=20.0005), ["T = 20.0005", "whole number of steps"]),
        (_with(entry_lo=0.5), ["sample[1] (path 'plant.m').lo", "unknown key"]),
        (_with(entry_low="0.8"), ["sample[1] (path 'plant.m').low", "'0.8'", "valid number"]),
        (_with(entry_low=1.3), ["sample[1]", "low = 1.3, high = 1.2", "need low < high"]),
        (_with(entry_low=float("nan")), ["sample[1] (path 'plant.m').low", "finite"]),
        (_with(entry_dist="gaussian"), ["sample[1] (path 'plant.m').dist", "gaussian"]),
        (_with(entry_dist="truncnormal"), ["dist = 'truncnormal' needs 'mean'"]),
        (_with(entry_mean=1.0), ["'mean' is not a key of dist = 'uniform'", "low, high"]),
        (_with(entry_path="plant.mass"), ["sample[1] ('mass_scale')", "'plant.mass'", "not a parameter leaf"]),
        (_with(entry_path="plant"), ["'plant'", "group of leaves", "plant.m"]),
        (_with(entry_path="plant.J[3]"), ["'plant.J[3]'", "index [3] out of range", "(3,)"]),
        (_with(entry_path="switches.do"), ["'switches.do'", "belong to the variants"]),
        (_with(entry_path=["plant.J[0]", "plant.J[1]"], entry_name=None), ["needs at least one path and a 'name'"]),
        (_with(entry_per_channel=True), ["per_channel needs an array target"]),
        (_with(entry_low=-0.5), ["at the low end of its range (scenario A)", "plant.m = [-1.]", "must be > 0 kg"]),
        (_with(entry_mode="set", entry_low=1.0, entry_high=40.0, entry_path="limits.thrust_min"),
         ["at the high end", "limits.thrust_min = [40.]", "need limits.thrust_min < limits.thrust_max"]),
        (_with(entry_dist="loguniform", entry_low=0.0), ["a log-uniform range needs 0 < low"]),
        (_with(entry_dist="choice", entry_low=None, entry_high=None, entry_values=[1.0, 1.1], entry_weights=[1.0]),
         ["weights has 1 entries, values 2"]),
        (_with(entry_dist="grid", entry_values=[0.9, 1.1], entry_low=None, entry_high=None, n_samples=3),
         ["n_samples = 3", "multiple of the grid size 2"]),
        (_with(entry_dist="choice", entry_values=["heavy"], entry_low=None, entry_high=None),
         ["only path = 'scenario' takes strings"]),
        (_with(sample=[{"path": "scenario", "dist": "choice", "values": ["A", "C"]}]), ["'C'", "'A' or 'B'"]),
        (_with(sample=[{"path": "scenario", "dist": "uniform", "low": 0.0, "high": 1.0}]), ["fixed, choice or grid"]),
        (_with(sample=[*BASE["sample"], {**BASE["sample"][1], "name": "again"}]),
         ["'mass_scale' and 'again' both set plant.m"]),
        (_with(sample=[*BASE["sample"], {**BASE["sample"][1], "path": "plant.l"}]), ["['mass_scale']", "taken"]),
        (_with(entry_name="success"), ["['success']", "taken: rename"]),
        (_with(entry_scenarios=[]), ["scenarios", "at least 1 item"]),
        (_with(gains={"position": {}}), ["gains", "position.lam", "Field required"]),
    ],
)  # fmt: skip
def test_bad_config_is_one_clear_error(data, expected):
    with pytest.raises(ValueError) as info:
        load_config(data)
    message = str(info.value)
    assert "\n" not in message
    for part in expected:
        assert part in message, (part, message)


def test_cli_reports_a_bad_config_file_in_one_line_with_exit_code_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('n_samples = 10\n[[sample]]\npath = "plant.m"\ndist = "uniform"\nlow = 2.5\nhigh = 1.5\n')
    assert main(["sweep", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bad.toml" in err and "sample[0]" in err and "need low < high" in err
    assert not (tmp_path / "out").exists()  # nothing computed or written
    (tmp_path / "broken.toml").write_text("n_samples = [\n")
    assert main(["sweep", str(tmp_path / "broken.toml"), "--out", str(tmp_path / "out")]) == 2
    assert "not valid TOML" in capsys.readouterr().err
    assert main(["sweep", "--report", str(tmp_path)]) == 2
    assert "not a sweep folder" in capsys.readouterr().err
    assert main(["sweep", str(bad)]) == 2
    assert "--out DIR is required" in capsys.readouterr().err


def test_loading_gains_without_64_bit_mode_warns_nothing():
    # float32 configs read their gains without x64: no float64-truncation UserWarning
    code = (
        "from jaxquad import sweep; sweep.load_config('sweeps/default.toml', {'gains': '../gains/robust_cma_es.toml'})"
    )
    result = subprocess.run(
        [sys.executable, "-W", "error", "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0 and not result.stderr, result.stderr[-2000:]
