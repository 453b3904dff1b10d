"""Sweeps replay disturbance files: ``disturbance = "FILE"`` (relative to the config) or a
[disturbance] table replaces every scenario's disturbance, sample entries scale it, and a
sweep sample reproduces ``jaxquad simulate --disturbance`` of an attack's saved worst case."""

import jax
import numpy as np
import pytest

import jaxquad as jq
from jaxquad.attack import family
from jaxquad.attack.config import bounds, config_from_dict
from jaxquad.io import toml_io
from jaxquad.io.disturbance_io import load_disturbance, save_disturbance
from jaxquad.sweep import load_config, make_sampler, sample_one

T = 1.0


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A member of the attack family, saved as ``jaxquad attack`` saves its worst case, and a
    sweep config beside it that names the file relatively."""
    folder = tmp_path_factory.mktemp("sweep_disturbance")
    cfg = config_from_dict({"D": [1.0, 1.0, 2.0, 10.0, 10.0, 10.0], "pwc": {"segments": 4}})
    b = bounds(cfg, T, 1e-3)
    dist = family.to_disturbance(family.sample(jax.random.PRNGKey(3), b), b)
    save_disturbance(dist, folder / "worst.toml", header="a member of the attack family")
    text = f'n_samples = 4\ndtype = "float64"\nT = {T}\ndisturbance = "worst.toml"\n'
    (folder / "sweep.toml").write_text(text + '[[sample]]\npath = "scenario"\ndist = "choice"\nvalues = ["A", "B"]\n')
    return folder


def test_the_file_replaces_every_scenario_disturbance(saved, monkeypatch):
    monkeypatch.chdir(saved.parent)  # the path is relative to the config, not to the working folder
    config = load_config(saved / "sweep.toml")
    expected = load_disturbance(saved / "worst.toml")
    assert config.disturbance == toml_io.load(saved / "worst.toml", "disturbance file")  # kept as read
    sampler = make_sampler(config)
    assert set(sampler.draw(np.arange(4)).scenario) == {"A", "B"}
    for i in range(4):
        got = sample_one(config, i).disturbance
        for name in vars(expected):
            np.testing.assert_array_equal(getattr(got, name), getattr(expected, name))
    assert config.config_hash() != load_config({**config.to_dict(), "disturbance": None}).config_hash()


def test_a_sweep_sample_reproduces_simulate_of_the_file(saved):
    config = load_config(saved / "sweep.toml", {"n_samples": 2})
    sampler = make_sampler(config)
    draws = sampler.draw(np.arange(2))
    params, in_axes = sampler.params(draws)
    swept = jq.simulate_batch(params, in_axes, config.horizon)
    dist = load_disturbance(saved / "worst.toml")
    for i, scenario in enumerate(draws.scenario):
        reference = jq.set_path(jq.make("default", str(scenario)), "disturbance", dist)
        expected = jq.simulate_metrics(reference, jq.Horizon(T, 1e-3))
        assert float(expected.pos_rmse) > 1e-3  # the disturbance moves the vehicle
        np.testing.assert_allclose(swept.pos_rmse[i], expected.pos_rmse, rtol=1e-9)
        np.testing.assert_allclose(swept.pos_max[i], expected.pos_max, rtol=1e-9)


def test_a_table_works_and_sample_entries_scale_it():
    table = {"offset": [0.5, 0, 0, 0, 0, 0], "step_amp": [[1.0], [0], [0], [0], [2.0], [0]], "step_onset": [[3.0]] * 6}
    entry = {"path": "disturbance.step_amp", "mode": "scale", "dist": "uniform", "low": 0.5, "high": 1.0}
    config = load_config({"n_samples": 3, "dtype": "float64", "disturbance": table, "sample": [entry]})
    sampler = make_sampler(config)
    draws = sampler.draw(np.arange(3))
    params, _ = sampler.params(draws)
    factor = draws.values[0]
    np.testing.assert_allclose(params.disturbance.step_amp[:, 0, 0], 1.0 * factor)
    np.testing.assert_allclose(params.disturbance.step_amp[:, 4, 0], 2.0 * factor)
    np.testing.assert_array_equal(params.disturbance.offset, [0.5, 0, 0, 0, 0, 0])
    assert np.all(np.asarray(params.disturbance.sin_amp) == 0.0)  # scenario A's sinusoids are gone


@pytest.mark.parametrize(
    ("disturbance", "expected"),
    [
        ("missing.toml", ["disturbance file", "missing.toml", "no such file"]),
        ({"offset": [1.0, 2.0]}, ["sweep config", "disturbance", "offset"]),
        ({"step_amp": [[1.0]] * 6, "step_onset": [[1.0, 2.0]] * 6}, ["sweep config", "same length"]),
        ({"wind": 3.0}, ["sweep config", "disturbance: wind", "not permitted"]),
        (3.0, ["sweep config", "disturbance"]),
    ],
)
def test_bad_disturbances_are_clear_errors(tmp_path, disturbance, expected):
    (tmp_path / "sweep.toml").write_text("n_samples = 2\n")
    source = tmp_path / "sweep.toml" if isinstance(disturbance, str) else {"n_samples": 2}
    overrides = {"disturbance": disturbance}
    with pytest.raises(ValueError) as error:
        load_config(source, overrides)
    for part in expected:
        assert part in str(error.value)
