"""Bad input gives a ValueError naming the parameter, its value and what is allowed, before
any compute; on the command line, exit code 2 and one line."""

import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq
from jaxquad._pytree import leaf_specs
from jaxquad.io.gains_io import gains_from_dict, gains_to_dict, load_gains, save_gains
from jaxquad.model import validation
from jaxquad.sim import compiled

BASE = jq.make("default", "A")
INFINITE_ALLOWED = {"limits.nu_pos", "limits.nu_att", "thresholds.blowup", "thresholds.pos_diverged"}


@pytest.fixture
def no_compute(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("compute started before validation failed")

    monkeypatch.setattr(compiled, "_metrics", refuse)
    monkeypatch.setattr(compiled, "_trajectory", refuse)


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        ("plant.m", 0.0, "plant.m = 0.0: must be > 0 kg"),
        ("plant.m", -2.0, "plant.m = -2.0: must be > 0 kg"),
        ("plant.J", [0.02, 0.0, 0.04], "plant.J = [0.02, 0.  , 0.04]: must be > 0 kg m^2"),
        ("plant.J", [0.02, -0.02, 0.04], "plant.J = [ 0.02, -0.02,  0.04]: must be > 0 kg m^2"),
        ("nominal.m", -1.0, "nominal.m = -1.0: must be > 0 kg"),
        ("limits.tilt_max", 2.0, "limits.tilt_max = 2.0: must be in (0, pi/2]"),
        ("limits.uz_min", 0.0, "limits.uz_min = 0.0: must be > 0 N"),
        ("limits.tau_max", [-20.0, 10.0, 10.0], "need limits.tau_min < limits.tau_max"),
        ("limits.thrust_max", 0.0, "need limits.thrust_min < limits.thrust_max"),
        ("bounds.ghat_max", 0.5, "ghat(0) = 1/nominal.m = 0.6666666666666666: must lie in"),
        ("switches.do", 2.0, "switches.do = 2.0: must be in [0, 1]"),
    ],
)
def test_out_of_range_parameters_are_named(path, value, message, no_compute):
    p = jq.set_path(BASE, path, jnp.asarray(value))
    with pytest.raises(ValueError, match=None) as error:
        jq.simulate_metrics(p)
    assert message in str(error.value)


@pytest.mark.parametrize(("name", "spec"), list(leaf_specs(jq.Gains).items()))
def test_gains_that_break_the_stability_conditions_are_refused(name, spec, no_compute):
    assert spec.gt in (0.0, 0.5) and spec.why  # each gain's condition, with its equation
    current = jq.get_path(BASE.gains, name)
    p = jq.set_path(BASE, f"gains.{name}", jnp.full_like(current, spec.gt))
    with pytest.raises(ValueError) as error:
        jq.simulate_metrics(p)
    allowed = validation.allowed(spec)
    assert str(error.value).startswith(f"gains.{name} = ") and allowed in str(error.value) and spec.why in allowed


def test_infinity_is_allowed_where_it_means_no_limit():
    assert {path for path, spec in leaf_specs(BASE).items() if spec.infinite} == INFINITE_ALLOWED


@pytest.mark.parametrize("path", [name for name in jq.leaf_paths(BASE) if jq.get_path(BASE, name).size])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nan_or_infinity_in_any_parameter_is_named(path, bad, no_compute):
    leaf = jq.get_path(BASE, path)
    p = jq.set_path(BASE, path, leaf.at[(0,) * leaf.ndim].set(bad))
    if bad == np.inf and path in INFINITE_ALLOWED:
        validation.check_params(p)  # infinity means "no clip" / "no bound" here
        return
    with pytest.raises(ValueError) as error:
        jq.simulate_metrics(p)
    assert str(error.value).startswith(path + " = ")


@pytest.mark.parametrize(
    ("T", "dt", "message"),
    [
        (20.0, 0.0, "dt = 0.0: must be a finite number > 0"),
        (20.0, -1e-3, "dt = -0.001: must be a finite number > 0"),
        (0.0, 1e-3, "T = 0.0: must be a finite number > 0"),
        (20.0005, 1e-3, "T = 20.0005: must be a whole number of steps of dt = 0.001"),
        (float("nan"), 1e-3, "T = nan"),
    ],
)
def test_bad_horizons_are_refused(T, dt, message):
    with pytest.raises(ValueError) as error:
        jq.Horizon(T, dt)
    assert message in str(error.value)


def test_unknown_preset_scenario_or_dtype():
    with pytest.raises(ValueError, match="preset = 'fast': must be one of default, paper"):
        jq.make("fast", "A")
    with pytest.raises(ValueError, match="scenario = 'C': must be one of A, B"):
        jq.make("default", "C")
    with pytest.raises(ValueError, match="dtype = 'float16': must be float32 or float64"):
        jq.make("default", "A", "float16")


def test_gains_file_round_trip(tmp_path):
    gains = jq.table2_gains()
    save_gains(gains, tmp_path / "g.toml", header="Table 2")
    loaded = load_gains(tmp_path / "g.toml")
    assert gains_to_dict(loaded) == gains_to_dict(gains)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["position"].pop("alpha"), "position.alpha: Field required"),
        (lambda d: d.pop("filter"), "filter: Field required"),
        (lambda d: d["attitude"].update(extra=1.0), "attitude.extra = 1.0: Extra inputs are not permitted"),
        (lambda d: d["position"].update(lam=[2.0, 2.0]), "position.lam = [2.0, 2.0]: List should have at least 3"),
        (lambda d: d["position"].update(gamma="fast"), "position.gamma = 'fast': Input should be a valid number"),
        (lambda d: d["filter"].update(wn=float("nan")), "filter.wn = nan: Input should be a finite number"),
        (lambda d: d["attitude"].update(h4=[15.0, 0.4, 15.0]), "attitude.h4 = [15. ,  0.4, 15. ]: must be > 1/2"),
    ],
)
def test_malformed_or_incomplete_gains_files_are_refused(edit, message):
    data = gains_to_dict(jq.table2_gains())
    edit(data)
    with pytest.raises(ValueError) as error:
        gains_from_dict(data, where="gains file 'g.toml'")
    assert str(error.value) == f"gains file 'g.toml': {message}" or message in str(error.value)


def test_unreadable_gains_files(tmp_path):
    (tmp_path / "bad.toml").write_text("[position\nlam = 1")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_gains(tmp_path / "bad.toml")
    with pytest.raises(ValueError, match="no such file"):
        load_gains(tmp_path / "missing.toml")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["simulate", "--scenario", "C"], "--scenario: invalid choice: 'C'"),
        (["simulate", "--scenario", "A", "--preset", "fast"], "--preset: invalid choice: 'fast'"),
        (["simulate", "--scenario", "A", "--dt", "0"], "--dt: must be a finite number > 0, got 0"),
        (["simulate", "--scenario", "A", "--T", "1.0005"], "whole number of steps"),
        (["simulate", "--scenario", "A", "--set", "plant.m=-1"], "plant.m = -1.0"),
        (["simulate", "--scenario", "A", "--set", "plant.J=[0.02,nan,0.04]"], "plant.J ="),
        (["simulate", "--scenario", "A", "--set", "plant.mass=2"], "plant.mass: no such parameter"),
        (["simulate", "--scenario", "A", "--gains", "missing.toml"], "no such file"),
        (["simulate", "--scenario", "A", "--dtype", "float16"], "invalid choice"),
        (["simulate"], "required"),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(args, message, tmp_path):
    run = subprocess.run(
        [sys.executable, "-m", "jaxquad", *args, "--out", str(tmp_path / "out")],
        capture_output=True, text=True, cwd=tmp_path, timeout=120,
    )  # fmt: skip
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in run.stderr, run.stderr
    assert message in lines[0]
    assert not (tmp_path / "out").exists()
