"""The attack's disturbance family: projection (property-based), ranges, and config errors."""

import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from jaxquad.attack import config, family
from jaxquad.model import disturbance

ROOT = Path(__file__).resolve().parents[1]
T, DT = 4.0, 1e-3
COUNTS = {"steps": {"count": 2}, "sinusoids": {"count": 2, "f_max": 3.0}, "pwc": {"segments": 3}}
SHAPES = {"offset": (6,), "step_amp": (6, 2), "step_onset": (6, 2), "sin_amp": (6, 2), "sin_freq": (6, 2),
          "sin_phase": (6, 2), "pwc_values": (6, 3)}  # fmt: skip
TIMES = jnp.linspace(0.0, T, 4001)

_project = jax.jit(family.project)
_total = jax.jit(family.total_bound)
_sample = jax.jit(family.sample)


@jax.jit
def _signal(x: family.Coordinates, b: family.Bounds) -> jax.Array:
    """d(t) of a member on TIMES, (len(TIMES), 6)."""
    dist = family.to_disturbance(x, b)
    return jax.vmap(lambda t: disturbance.evaluate(dist, t))(TIMES)


def _bounds(D, part_max) -> family.Bounds:
    data = {"D": D, **{k: dict(v) for k, v in COUNTS.items()}}
    data["steps"]["amp_max"] = part_max[0]
    data["sinusoids"]["offset_max"], data["sinusoids"]["amp_max"] = part_max[1], part_max[2]
    data["pwc"]["amp_max"] = part_max[3]
    return config.bounds(config.config_from_dict(data), T, DT)


six = st.lists(st.floats(0.0, 5.0), min_size=6, max_size=6)


def _coordinates(values: list[float]) -> family.Coordinates:
    flat = np.asarray(values)
    arrays, start = {}, 0
    for name, shape in SHAPES.items():
        size = int(np.prod(shape))
        arrays[name] = jnp.asarray(flat[start : start + size].reshape(shape))
        start += size
    return family.Coordinates(**arrays)


SIZE = sum(int(np.prod(s)) for s in SHAPES.values())


@settings(max_examples=60, deadline=None)
@given(
    D=six,
    part_max=st.lists(six, min_size=4, max_size=4),
    values=st.lists(st.floats(-4.0, 4.0), min_size=SIZE, max_size=SIZE),
    seed=st.integers(0, 2**31 - 1),
)
# found by Hypothesis: a bound at the smallest normal float made the multiplier's bracket
# overflow (NaN, or a projection that was not the nearest point)
@example(D=[0.0] * 6, part_max=[[0.0] * 5 + [1.0]] * 2 + [[0.0] * 6, [0.0] * 5 + [2.2250738585072014e-308]],
         values=[0.0] * (SIZE - 1) + [4.0], seed=0)  # fmt: skip
@example(D=[0.0] * 6, part_max=[[0.0] * 6] * 3 + [[0.0] * 5 + [2.2250738585072014e-308]],
         values=[0.0] * (SIZE - 2) + [3.0, 0.0], seed=0)  # fmt: skip
@example(D=[0.0] * 6, part_max=[[0.0] * 6] * 2 + [[0.0] * 3 + [2.2250738585072014e-308, 0.0, 0.0], [0.0] * 6],
         values=[0.0] * 36 + [1.0, 1.0] + [0.0] * (SIZE - 38), seed=0)  # fmt: skip
def test_projection_is_feasible_idempotent_and_nearest(D, part_max, values, seed):
    b = _bounds(D, part_max)
    z = _coordinates(values)
    x = _project(z, b)
    # the box
    for name in ("offset", "step_amp", "pwc_values"):
        assert np.all(np.abs(getattr(x, name)) <= 1.0)
    for name in ("step_onset", "sin_amp", "sin_freq"):
        assert np.all((getattr(x, name) >= 0.0) & (getattr(x, name) <= 1.0))
    assert np.all((x.sin_phase >= 0.0) & (x.sin_phase < 1.0))
    # Assumption 1 on the signal itself, and the bound g that guarantees it
    D = np.asarray(D)
    assert np.all(np.asarray(_total(x, b)) <= D * (1 + 1e-12) + 1e-12)
    assert np.all(np.abs(np.asarray(_signal(x, b))) <= D * (1 + 1e-12) + 1e-12)
    # idempotent
    again = _project(x, b)
    for a, c in zip(jax.tree.leaves(x), jax.tree.leaves(again), strict=True):
        np.testing.assert_allclose(a, c, atol=1e-9)
    # nearest point of the convex set (phases wrap, so they are left out):
    # <z - P(z), y - P(z)> <= 0 for every feasible y
    y = _sample(jax.random.PRNGKey(seed), b)
    inner = sum(
        float(jnp.sum((getattr(z, n) - getattr(x, n)) * (getattr(y, n) - getattr(x, n))))
        for n in SHAPES
        if n != "sin_phase"
    )
    assert inner <= 1e-7


def test_projection_keeps_feasible_members_and_meets_the_bound_when_it_cuts():
    b = _bounds([1.0, 2.0, 0.0, 4.0, 5.0, 6.0], [[3.0] * 6] * 4)
    inside = _sample(jax.random.PRNGKey(3), b)
    for a, c in zip(jax.tree.leaves(inside), jax.tree.leaves(_project(inside, b)), strict=True):
        np.testing.assert_allclose(a, c, atol=1e-12)
    far = jax.tree.map(lambda v: 10.0 * jnp.ones_like(v), inside)
    g = np.asarray(_total(_project(far, b), b))
    np.testing.assert_allclose(g, [1.0, 2.0, 0.0, 4.0, 5.0, 6.0], atol=1e-9)


def test_members_map_to_the_declared_ranges():
    cfg = config.config_from_dict(
        {"D": [1.0] * 6, "steps": {"count": 2, "onset_min": 1.0, "onset_max": 3.0, "rise": 0.2},
         "sinusoids": {"count": 2, "f_min": 0.5, "f_max": 2.0}, "pwc": {"segments": 4}}
    )  # fmt: skip
    b = config.bounds(cfg, T, DT)
    x = jax.vmap(family.sample, in_axes=(0, None))(jax.random.split(jax.random.PRNGKey(0), 64), b)
    d = jax.vmap(family.to_disturbance, in_axes=(0, None))(x, b)
    assert np.all((d.step_onset >= 1.0) & (d.step_onset <= 3.0))
    np.testing.assert_array_equal(d.step_rise, 0.2)
    assert np.all((d.sin_omega >= 2 * np.pi * 0.5 - 1e-12) & (d.sin_omega <= 2 * np.pi * 2.0 + 1e-12))
    assert np.all(d.sin_amp >= 0.0)
    np.testing.assert_array_equal(d.pwc_duration, T / 4)
    assert d.pwc_values.shape == (64, 6, 4)


BAD = [
    ({"D": [1, 1, -1, 1, 1, 1]}, "D.2 = -1"),
    ({"D": [1, 1, 1]}, "D = [1, 1, 1]"),
    ({"D": [1] * 6, "steps": {"amp_max": [1, 1, 1, 1, -2, 1]}}, "steps.amp_max.4 = -2"),
    ({"D": [1] * 6, "steps": {"onset_min": 5.0, "onset_max": 2.0}}, "onset_min = 5.0 must be <= onset_max = 2.0"),
    ({"D": [1] * 6, "sinusoids": {"f_max": 0.0}}, "sinusoids.f_max = 0.0"),
    ({"D": [1] * 6, "sinusoids": {"f_max": -1.0}}, "sinusoids.f_max = -1.0"),
    ({"D": [1] * 6, "sinusoids": {"f_min": 2.0, "f_max": 1.0}}, "f_min = 2.0 must be <= f_max = 1.0"),
    ({"D": [1] * 6, "pwc": {"segmnets": 3}}, "pwc.segmnets"),
    ({"D": [1] * 6, "search": {"surrogate": "pos_rmse"}}, "search.surrogate = 'pos_rmse'"),
    ({"D": [1] * 6, "steps": {"onset_max": 30.0}}, "steps.onset_max = 30.0: must be <= T = 4.0"),
    ({"D": [1] * 6, "sinusoids": {"f_max": 60.0}}, "sinusoids.f_max = 60.0 Hz: must be <= 1/(20 dt) = 50 Hz"),
]


@pytest.mark.parametrize(("data", "message"), BAD, ids=[m.split(" ")[0] for _, m in BAD])
def test_bad_bounds_give_errors_naming_the_key(data, message):
    with pytest.raises(ValueError, match="attack config") as error:
        config.bounds(config.config_from_dict(data), T, DT)
    assert message in str(error.value)


def test_shipped_configs_load():
    for path in sorted((ROOT / "attacks").glob("*.toml")):
        config.bounds(config.load_config(path), 20.0, 1e-3)


def test_cli_bad_bounds_exit_code_2_with_one_line(tmp_path):
    (tmp_path / "bad.toml").write_text(
        "D = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n[steps]\nonset_min = 9.0\nonset_max = 3.0\n"
    )
    run = subprocess.run(
        [sys.executable, "-m", "jaxquad", "attack", "bad.toml", "--out", "out"],
        capture_output=True, text=True, cwd=tmp_path, timeout=300,
    )  # fmt: skip
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "onset_min = 9.0 must be <= onset_max = 3.0" in lines[0]
    assert not (tmp_path / "out").exists()
