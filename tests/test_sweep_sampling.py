"""The sampler: sample i depends only on (seed, i); only sampled leaves are batched; the
distributions are what they claim (Kolmogorov-Smirnov against scipy); relative forms
(scale, shift, ties, per channel, scenario filters) and grids do what the config says."""

import itertools
from pathlib import Path

import jax
import numpy as np
import pytest
from scipy import stats

import jaxquad as jq
from jaxquad.plots import CHANNELS
from jaxquad.sweep import load_config, make_sampler, sample, sample_one

ROBUST = Path(__file__).resolve().parents[1] / "sweeps" / "robust.toml"


@pytest.fixture(scope="module")
def robust():
    return load_config(ROBUST, {"dtype": "float64"})


def _batched_paths(params, in_axes):
    axes = jax.tree.leaves(in_axes, is_leaf=lambda x: x is None)
    return {p for p, a in zip(jq.leaf_paths(params), axes, strict=True) if a == 0}


def test_sample_i_depends_only_on_seed_and_index(robust):
    sampler = make_sampler(robust)
    whole = sampler.columns(sampler.draw(np.arange(40)))
    picked = sampler.columns(sampler.draw(np.array([31, 2, 17])))
    for name, column in whole.items():
        np.testing.assert_array_equal(picked[name], column[[31, 2, 17]])
    beyond = sampler.columns(sampler.draw(np.array([5001, 5000])))["mass_scale"]  # past n_samples: more samples
    np.testing.assert_array_equal(beyond, sampler.columns(sampler.draw(np.arange(4990, 5002)))["mass_scale"][[11, 10]])
    reseeded = make_sampler(load_config(ROBUST, {"dtype": "float64", "seed": 1}))
    assert not np.allclose(reseeded.columns(reseeded.draw(np.arange(40)))["mass_scale"], whole["mass_scale"])
    f32 = make_sampler(load_config(ROBUST))  # the same draws in float32, rounded
    np.testing.assert_array_equal(f32.columns(f32.draw(np.arange(40)))["d_scale_z"], whole["d_scale_z"])
    p32, _ = f32.params(f32.draw(np.arange(40)))
    p64, _ = sampler.params(sampler.draw(np.arange(40)))
    assert p32.plant.m.dtype == np.float32 and p64.plant.m.dtype == np.float64
    np.testing.assert_allclose(p32.plant.m, p64.plant.m, rtol=1e-7)


def test_only_sampled_leaves_carry_the_batch_axis(robust):
    params, in_axes = sample(robust, np.arange(6))
    scenario_leaves = {
        p for p, a, b in zip(jq.leaf_paths(params), jax.tree.leaves(jq.make("default", "A")),
                             jax.tree.leaves(jq.make("default", "B")), strict=True)
        if not np.array_equal(a, b)
    }  # fmt: skip
    expected = {"plant.m", "plant.J", "disturbance.offset", "disturbance.step_amp", "disturbance.sin_amp",
                "disturbance.step_onset"} | scenario_leaves  # fmt: skip
    assert _batched_paths(params, in_axes) == expected
    assert params.plant.m.shape == (6,) and params.disturbance.step_amp.shape == (6, 6, 1)
    assert params.plant.l.shape == () and params.gains.position.alpha.shape == (3,)
    only_mass = load_config(
        {"n_samples": 3, "sample": [{"path": "plant.m", "dist": "uniform", "low": 1.5, "high": 2.5}]}
    )
    assert _batched_paths(*sample(only_mass, np.arange(3), "float64")) == {"plant.m"}


def test_relative_forms_ties_channels_and_scenario_filters(robust):
    sampler = make_sampler(robust)
    draws = sampler.draw(np.arange(64))
    cols = sampler.columns(draws)
    params = jax.tree.map(np.asarray, sampler.params(draws)[0])
    scenario = cols["scenario"]
    assert set(scenario) == {"A", "B"}
    for s in ("A", "B"):
        nominal = jax.tree.map(np.asarray, jq.make("default", s))
        rows = scenario == s
        np.testing.assert_allclose(params.plant.m[rows], 2.0 * cols["mass_scale"][rows], rtol=1e-15)
        np.testing.assert_array_equal(params.plant.J[rows, 0], params.plant.J[rows, 1])  # Jx = Jy tied
        np.testing.assert_allclose(params.plant.J[rows, 0], 0.02 * cols["Jxy_scale"][rows], rtol=1e-15)
        np.testing.assert_allclose(params.plant.J[rows, 2], 0.04 * cols["Jz_scale"][rows], rtol=1e-15)
        factors = np.stack([cols[f"d_scale_{c}"][rows] for c in CHANNELS], axis=1)  # one factor per channel
        dist = params.disturbance
        np.testing.assert_allclose(dist.offset[rows], nominal.disturbance.offset * factors, rtol=1e-15)
        np.testing.assert_allclose(dist.step_amp[rows][..., 0], nominal.disturbance.step_amp[:, 0] * factors)
        np.testing.assert_allclose(dist.sin_amp[rows][..., 0], nominal.disturbance.sin_amp[:, 0] * factors)
        np.testing.assert_array_equal(
            params.reference.amp[rows], np.broadcast_to(nominal.reference.amp, (rows.sum(), 3, 2))
        )
        shifts = np.stack([cols[f"onset_shift_{c}"][rows] for c in CHANNELS], axis=1)
        if s == "A":  # onsets shifted per channel
            np.testing.assert_allclose(dist.step_onset[rows][..., 0], nominal.disturbance.step_onset[:, 0] + shifts)
            assert np.all(np.abs(shifts) <= 0.5) and np.ptp(shifts) > 0.5
        else:  # scenario-A entry: B keeps its nominal onsets, and the column says it was not applied
            np.testing.assert_array_equal(dist.step_onset[rows][..., 0], np.zeros((rows.sum(), 6)))
            assert np.all(np.isnan(shifts))
    assert np.corrcoef(cols["d_scale_x"], cols["d_scale_y"])[0, 1] < 0.5  # independent channels
    # the physical values flown, by parameter path, beside the factors
    np.testing.assert_array_equal(cols["plant.m"], params.plant.m)
    np.testing.assert_array_equal(cols["plant.J[1]"], params.plant.J[:, 1])
    np.testing.assert_array_equal(cols["disturbance.step_amp[2,0]"], params.disturbance.step_amp[:, 2, 0])
    names = list(cols)
    assert names.index("plant.m") == names.index("mass_scale") + 1
    assert set(sampler.values(draws)) == set(sampler.describe()) and "plant.m" not in sampler.describe()
    one = sample_one(robust, 5)
    assert one.plant.m.shape == () and float(one.plant.m) == params.plant.m[5]
    np.testing.assert_array_equal(one.disturbance.step_amp, params.disturbance.step_amp[5])


def _draws(entry, n=4000):
    config = load_config({"n_samples": n, "seed": 7, "sample": [{"path": "plant.m", **entry}]})
    sampler = make_sampler(config, "float64")
    return sampler.columns(sampler.draw(np.arange(n)))["plant.m"]


@pytest.mark.parametrize(
    ("entry", "reference"),
    [
        ({"dist": "uniform", "low": 1.5, "high": 2.5}, stats.uniform(1.5, 1.0)),
        ({"dist": "loguniform", "low": 0.5, "high": 8.0}, stats.loguniform(0.5, 8.0)),
        ({"dist": "truncnormal", "mean": 2.0, "std": 0.3, "low": 1.7, "high": 2.9},
         stats.truncnorm((1.7 - 2.0) / 0.3, (2.9 - 2.0) / 0.3, loc=2.0, scale=0.3)),
    ],
)  # fmt: skip
def test_continuous_distributions_match_scipy(entry, reference):
    x = _draws(entry)
    assert x.min() >= entry["low"] and x.max() <= entry["high"]
    assert stats.kstest(x, reference.cdf).pvalue > 1e-3
    assert abs(x.mean() - reference.mean()) < 4 * reference.std() / np.sqrt(x.size)


def test_choice_frequencies_follow_the_weights_and_fixed_is_fixed():
    x = _draws({"dist": "choice", "values": [1.8, 2.0, 2.4], "weights": [1.0, 2.0, 1.0]})
    counts = np.array([np.sum(x == v) for v in (1.8, 2.0, 2.4)])
    assert counts.sum() == x.size
    assert stats.chisquare(counts, x.size * np.array([0.25, 0.5, 0.25])).pvalue > 1e-3
    np.testing.assert_array_equal(_draws({"dist": "fixed", "value": 2.2}, 10), np.full(10, 2.2))
    fixed = load_config({"n_samples": 2, "sample": [{"path": "plant.m", "dist": "fixed", "value": 2.2}]})
    params, in_axes = sample(fixed, np.arange(2), "float64")
    assert _batched_paths(params, in_axes) == set() and float(params.plant.m) == 2.2  # shared, not batched


def test_grid_is_the_cartesian_product_first_entry_slowest():
    config = load_config({
        "n_samples": 12, "seed": 3,
        "sample": [
            {"path": "scenario", "dist": "grid", "values": ["A", "B"]},
            {"path": "plant.m", "dist": "grid", "values": [1.8, 2.0, 2.2]},
            {"path": "plant.l", "dist": "uniform", "low": 0.18, "high": 0.22},
        ],
    })  # fmt: skip
    sampler = make_sampler(config, "float64")
    cols = sampler.columns(sampler.draw(np.arange(12)))
    cells = list(itertools.product(["A", "B"], [1.8, 2.0, 2.2]))
    assert list(zip(cols["scenario"], cols["plant.m"], strict=True)) == cells + cells
    assert len(set(cols["plant.l"])) == 12  # the random entry varies within and across cells
