"""The fast path (``jq.simulate_batch``: flat state, stage inputs shared by the batch, batch-minor
layout, polynomial sin/cos/arctan, blocks over devices) gives the metrics of the reference rollout
(``backend="reference"``: ``jax.vmap`` of an RK4 scan on the ``State`` pytree with ``jnp``'s
functions), over the full 20 s in both dtypes and both scenarios; and the polynomial functions
are held to ``jnp``'s over their whole input range."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq
from jaxquad import _fastmath

SHORT = jq.Horizon(0.3, 1e-3)
FULL = jq.Horizon(20.0, 1e-3)


def _batch(dtype: str, short: bool):
    """Four runs of each scenario with sampled mass, inertia (+-20 %) and disturbance amplitudes
    (x [0.5, 1]); A and B have the same pytree structure, so they share one batch. With ``short``
    the steps come inside 0.3 s, one run uses the paper preset and one a blow-up bound its states
    cross (so it is frozen within the run)."""
    rng = np.random.default_rng(1)
    samples = []
    for i in range(8):
        scenario = "AB"[i % 2]
        p = jq.make("paper" if short and i == 6 else "default", scenario, dtype)
        p = jq.set_path(p, "plant.m", p.plant.m * rng.uniform(0.8, 1.2))
        p = jq.set_path(p, "plant.J", p.plant.J * jnp.asarray(rng.uniform(0.8, 1.2, 3), dtype))
        factor = jnp.asarray(rng.uniform(0.5, 1.0, (6, 1)), dtype)
        p = jq.set_path(p, "disturbance.step_amp", p.disturbance.step_amp * factor)
        p = jq.set_path(p, "disturbance.sin_amp", p.disturbance.sin_amp * factor)
        if short:
            p = jq.set_path(p, "disturbance.step_onset", p.disturbance.step_onset * 0.05)
            if i == 7:
                p = jq.set_path(p, "thresholds.blowup", jnp.asarray(14.0, dtype))
        samples.append(p)
    return jq.stack(samples)


def _both(dtype: str, horizon: jq.Horizon, short: bool):
    params, axes = _batch(dtype, short)
    return jq.simulate_batch(params, axes, horizon), jq.simulate_batch(params, axes, horizon, backend="reference")


def test_fast_path_equals_reference_float64_with_paper_preset_and_a_frozen_run():
    fast, ref = _both("float64", SHORT, short=True)
    assert bool(fast.blowup[7]) and not bool(jnp.any(fast.blowup[:7]))  # the frozen run is exercised
    for name, a, b in zip(fast.__dataclass_fields__, jax.tree.leaves(fast), jax.tree.leaves(ref), strict=True):
        assert a.shape == b.shape and a.dtype == b.dtype, name
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=0.0, err_msg=name)


@pytest.fixture(scope="module")
def full64():
    """The float64 batch over 20 s through both backends: the float64 test's pair, and the float32
    test's yardstick (its reference run)."""
    return _both("float64", FULL, short=False)


def test_fast_path_equals_reference_float64_over_20_s(full64):
    """Both use jnp's sin and cos; the fast path's arctan (Cephes) is within 2 ulp of jnp's, and its
    sums run in another order. Over 20 s, including runs in the tilt-cap limit cycle, the metrics
    agree to 1.3e-9 relative here (2e-10 on another 16-run batch); 1e-8 leaves a margin of 8."""
    fast, ref = full64
    assert 0 < int(jnp.sum(ref.success)) < 8  # settled runs and limit cycles are both exercised
    for name, a, b in zip(fast.__dataclass_fields__, jax.tree.leaves(fast), jax.tree.leaves(ref), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-8, atol=1e-12, err_msg=name)


def test_fast_path_float32_differs_from_the_reference_no_more_than_float32_itself(full64):
    """float32 over 20 s: the polynomials differ from the library functions by up to 1.2e-7, XLA
    contracts products into FMAs differently for the two programs, and a run in the tilt-cap
    limit cycle amplifies any rounding, so the right yardstick is float32's own error: for every
    metric, the largest |fast - reference| over the batch is at most 4 times the largest
    |reference in float32 - reference in float64| (measured: at most 1.7 times; 1.2 for
    pos_ultimate, whose 2e-4 m is 0.5 % of the 5 cm success bound)."""
    fast, ref = _both("float32", FULL, short=False)
    ref64 = full64[1]
    np.testing.assert_array_equal(fast.success, ref.success)
    np.testing.assert_array_equal(fast.diverged, ref.diverged)
    for name in fast.__dataclass_fields__:
        if getattr(fast, name).dtype == jnp.bool_:
            continue
        a, b, c = (np.asarray(getattr(m, name), np.float64) for m in (fast, ref, ref64))
        assert np.max(np.abs(a - b)) <= 4 * np.max(np.abs(b - c)) + 1e-7 * np.max(np.abs(c)), name


@pytest.mark.parametrize("scale", [1.0, 30.0, 1e4])
def test_float32_sincos_within_2e7_of_the_exact_values(scale):
    """|x| <= 1e4 covers every angle the closed loop meets (yaw is not wrapped, 20 s at most)."""
    x = np.linspace(-scale, scale, 400_001)
    s, c = jax.jit(_fastmath.sincos)(jnp.asarray(x, jnp.float32))
    x32 = np.asarray(jnp.asarray(x, jnp.float32), np.float64)  # the float32 argument, exactly
    assert np.max(np.abs(np.asarray(s, np.float64) - np.sin(x32))) <= 2e-7
    assert np.max(np.abs(np.asarray(c, np.float64) - np.cos(x32))) <= 2e-7
    np.testing.assert_array_equal(jax.jit(_fastmath.cos)(jnp.asarray(x, jnp.float32)), c)


def test_float32_arctan_within_2e7_of_the_exact_values_on_the_whole_line():
    x = np.concatenate([np.linspace(-10, 10, 400_001), np.geomspace(1e-30, 1e30, 20_001)])
    x = np.concatenate([x, -x, [0.0, np.inf, -np.inf]])
    x32 = jnp.asarray(x, jnp.float32)
    y = np.asarray(jax.jit(_fastmath.arctan)(x32), np.float64)
    assert np.max(np.abs(y - np.arctan(np.asarray(x32, np.float64)))) <= 2e-7


def test_float64_arctan_within_2_ulp_of_numpy():
    x = np.concatenate([np.linspace(-50, 50, 200_001), np.geomspace(1e-300, 1e300, 20_001)])
    x = np.concatenate([x, -x, [0.0, np.inf, -np.inf]])
    y = np.asarray(jax.jit(_fastmath.arctan)(jnp.asarray(x)))
    ref = np.arctan(x)
    assert np.all(np.abs(y - ref) <= 2 * np.spacing(np.abs(ref)))


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_derivatives_are_the_exact_functions_derivatives(dtype):
    x = jnp.asarray(np.linspace(-7, 7, 1001), dtype)
    ds = jax.vmap(jax.grad(lambda v: _fastmath.sincos(v)[0]))(x)
    dc = jax.vmap(jax.grad(lambda v: _fastmath.sincos(v)[1]))(x)
    da = jax.vmap(jax.grad(_fastmath.arctan))(x)
    tol = 3e-7 if dtype == "float32" else 1e-15
    np.testing.assert_allclose(ds, np.cos(np.asarray(x, np.float64)), atol=tol)
    np.testing.assert_allclose(dc, -np.sin(np.asarray(x, np.float64)), atol=tol)
    np.testing.assert_allclose(da, 1 / (1 + np.asarray(x, np.float64) ** 2), rtol=tol)


def test_exact_context_uses_the_library_functions():
    x = jnp.asarray(np.linspace(-3, 3, 101), jnp.float32)
    with _fastmath.exact():
        s, _ = _fastmath.sincos(x)
        a = _fastmath.arctan(x)
    np.testing.assert_array_equal(s, jnp.sin(x))
    np.testing.assert_array_equal(a, jnp.arctan(x))
