"""Plant, reference and disturbance against independent formulas."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import jaxquad as jq
from jaxquad.model import disturbance, plant, reference


@pytest.mark.parametrize("seed", range(5))
def test_thrust_direction_is_third_column_of_zyx_rotation(seed):
    eta = np.random.default_rng(seed).uniform(-1.2, 1.2, 3)
    expected = Rotation.from_euler("ZYX", eta[::-1]).as_matrix()[:, 2]
    np.testing.assert_allclose(plant.thrust_direction(jnp.asarray(eta)), expected, rtol=0, atol=1e-14)


def test_euler_coupling_matches_equation_1():
    omega = jnp.asarray([0.3, -0.7, 1.1])
    J = jnp.asarray([0.02, 0.03, 0.05])
    p, q, r = omega
    Jx, Jy, Jz = J
    expected = [q * r * (Jy - Jz) / Jx, p * r * (Jz - Jx) / Jy, p * q * (Jx - Jy) / Jz]
    np.testing.assert_allclose(plant.euler_coupling(omega, J), expected, rtol=1e-14)


def _literal_a(t):
    return np.array([0.5 * np.cos(0.5 * t), 0.5 * np.sin(0.5 * t), 2 + 0.1 * t])


def _literal_b(t):
    return reference.R_B @ np.array([1.2 * np.cos(0.6 * t) * np.sin(0.6 * t), 1.2 * np.sin(0.6 * t), 1.2])


@pytest.mark.parametrize(("make", "literal"), [(reference.scenario_a, _literal_a), (reference.scenario_b, _literal_b)])
def test_scenario_references_match_the_printed_formulas(make, literal):
    ref = make()
    for t in np.linspace(0.0, 20.0, 41):
        sample = ref(jnp.asarray(t))
        np.testing.assert_allclose(sample.p, literal(t), atol=1e-14)
        assert float(sample.psi) == pytest.approx(np.pi / 4)
        h = 1e-4  # central differences of the literal formula
        np.testing.assert_allclose(sample.v, (literal(t + h) - literal(t - h)) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(sample.a, (literal(t + h) - 2 * literal(t) + literal(t - h)) / h**2, atol=1e-6)


def test_function_reference_derivatives_by_autodiff_equal_analytic():
    analytic = reference.scenario_b()

    def literal(t):
        shape = jnp.stack([1.2 * jnp.cos(0.6 * t) * jnp.sin(0.6 * t), 1.2 * jnp.sin(0.6 * t), 1.2 * jnp.ones_like(t)])
        return jnp.asarray(reference.R_B) @ shape, jnp.pi / 4 + 0 * t

    user = jq.FunctionReference(literal)
    for t in (0.0, 1.3, 7.7):
        a, b = analytic(jnp.asarray(t)), user(jnp.asarray(t))
        for name in ("p", "v", "a", "psi"):
            np.testing.assert_allclose(getattr(b, name), getattr(a, name), atol=1e-13)


def test_scenario_a_steps_switch_exactly_at_their_onsets():
    d = disturbance.scenario_a()
    before = disturbance.evaluate(d, jnp.asarray(np.nextafter(1.0, 0.0)))
    at = disturbance.evaluate(d, jnp.asarray(1.0))
    np.testing.assert_array_equal(before, np.zeros(6))
    np.testing.assert_array_equal(at, [1, 0, 0, 20, 0, 0])
    np.testing.assert_array_equal(disturbance.evaluate(d, jnp.asarray(5.0)), [1, 1, 8, 20, 20, 30])


def test_scenario_b_disturbance_matches_equation_51():
    d = disturbance.scenario_b()
    for t in np.linspace(0, 20, 11):
        w = 0.1 * np.pi * t
        expected = [1 + 0.1 * np.sin(w), 1 + 0.1 * np.cos(w), 3 + 0.1 * np.cos(w),
                    0.1 * np.sin(w), 0.1 * np.cos(w), 0.1 * np.sin(w)]  # fmt: skip
        np.testing.assert_allclose(disturbance.evaluate(d, jnp.asarray(t)), expected, atol=1e-14)


def test_smooth_step_and_piecewise_constant_parts():
    d = disturbance.make(step_amp=2.0, step_onset=1.0, step_rise=0.5, pwc_values=np.tile([1.0, -1.0, 3.0], (6, 1)),
                         pwc_duration=2.0)  # fmt: skip
    value = jax.jit(disturbance.evaluate)
    np.testing.assert_allclose(value(d, jnp.asarray(0.5)), np.full(6, 1.0))  # before the step, segment 0
    np.testing.assert_allclose(value(d, jnp.asarray(1.25)), np.full(6, 2.0 * 0.5 + 1.0))  # half-way up
    np.testing.assert_allclose(value(d, jnp.asarray(3.0)), np.full(6, 2.0 - 1.0))  # segment 1
    np.testing.assert_allclose(value(d, jnp.asarray(99.0)), np.full(6, 2.0 + 3.0))  # last segment held
    onset_grad = jax.grad(lambda s: disturbance.evaluate(jq.set_path(d, "step_onset", s), jnp.asarray(1.25))[0])
    assert float(onset_grad(d.step_onset)[0, 0]) == pytest.approx(-2.0 * 1.5 / 0.5)  # d/d onset of 2 s^2(3-2s)
