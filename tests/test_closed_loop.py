"""The closed loop against analytic equilibria, the DO's error dynamics (16), scipy's DOP853
and the RK4 convergence order."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import hover_params, smooth_params
from jax.flatten_util import ravel_pytree
from scipy.integrate import solve_ivp

import jaxquad as jq
from jaxquad.model import closed_loop


def test_hover_with_exact_estimates_commands_mg_and_stays_put():
    p = hover_params()
    state = jq.init(p)
    state_dot, out = jq.derivative(jnp.asarray(0.0), state, p)
    m, g = float(p.plant.m), float(p.plant.g)
    np.testing.assert_allclose(out.position.U, [0.0, 0.0, m * g], rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(out.attitude.U, np.zeros(3), atol=1e-15)
    flat_dot, _ = ravel_pytree(state_dot)
    np.testing.assert_allclose(flat_dot, 0.0, atol=1e-13)
    _, traj = jq.simulate(p, jq.Horizon(5.0, 1e-3), save_every=100)
    start, _ = ravel_pytree(state)
    flat = jax.vmap(lambda s: ravel_pytree(s)[0])(traj.state)
    assert np.max(np.abs(np.asarray(flat) - np.asarray(start)[None])) < 1e-12


@pytest.mark.parametrize("preset", ["default", "paper"])
def test_state_size_is_the_number_of_values_init_gives(preset):
    state = jax.eval_shape(closed_loop.init, jq.make(preset))
    assert sum(x.size for x in jax.tree.leaves(state)) == closed_loop.STATE_SIZE


def test_hover_is_not_an_equilibrium_of_the_leaky_adaptive_law():
    """With adaptation on, the leakage -o ghat moves ghat at rate -gamma o ghat (23)."""
    p = hover_params(adapt=1.0)
    state = jq.init(p)
    state_dot, _ = jq.derivative(jnp.asarray(0.0), state, p)
    gains = p.gains
    assert float(state_dot.position.ghat) == pytest.approx(-float(gains.position.gamma * gains.position.o / p.plant.m))
    np.testing.assert_allclose(state_dot.attitude.bhat, -gains.attitude.gamma * gains.attitude.o * state.attitude.bhat)


def test_disturbance_observer_converges_at_rate_lambda():
    """Exact estimates, constant d: dhat(t) = d (1 - exp(-lambda t)) in z (lam_pos) and psi (lam_att)."""
    d_z, d_psi = 3.0, 5.0
    p = hover_params(d=[0.0, 0.0, d_z, 0.0, 0.0, d_psi])
    metrics, traj = jq.simulate(p, jq.Horizon(2.0, 1e-3), save_every=10)
    assert float(metrics.sat_fraction) == 0.0  # the disturbance is rejected without saturation
    t = np.asarray(traj.t)
    lam_pos, lam_att = float(p.gains.position.lam[2]), float(p.gains.attitude.lam[2])
    np.testing.assert_allclose(traj.outputs.position.dhat[:, 2], d_z * -np.expm1(-lam_pos * t), atol=1e-10)
    np.testing.assert_allclose(traj.outputs.attitude.dhat[:, 2], d_psi * -np.expm1(-lam_att * t), atol=1e-8)
    np.testing.assert_allclose(traj.outputs.position.dhat[:, :2], 0.0, atol=1e-12)


def _rk4_positions(p, T, dt, every):
    _, traj = jq.simulate(p, jq.Horizon(T, dt), save_every=every)
    return np.asarray(traj.t), np.asarray(traj.state.plant.p), traj


def test_rk4_agrees_with_scipy_dop853_where_no_limit_acts():
    p = smooth_params()
    T = 5.0
    t, positions, traj = _rk4_positions(p, T, 1e-3, 100)
    assert not np.any(traj.outputs.position.sat.thrust_clipped | traj.outputs.position.sat.tilt_capped)
    assert not np.any(traj.outputs.position.sat.uz_raised | traj.outputs.attitude.clipped)
    ghat = np.asarray(traj.state.position.ghat)
    assert np.all((ghat > float(p.bounds.ghat_min)) & (ghat < float(p.bounds.ghat_max)))
    y0, unravel = ravel_pytree(jq.init(p))
    rhs = jax.jit(lambda s, y: ravel_pytree(jq.derivative(s, unravel(y), p)[0])[0])
    sol = solve_ivp(lambda s, y: np.asarray(rhs(s, y)), (0.0, T), np.asarray(y0), method="DOP853",
                    rtol=1e-10, atol=1e-12, t_eval=t)  # fmt: skip
    assert sol.success
    reference = jax.vmap(lambda y: unravel(y).plant.p)(jnp.asarray(sol.y.T))
    assert np.max(np.abs(positions - reference)) < 1e-8


def test_rk4_convergence_order_is_four():
    p = smooth_params()
    T = 2.0
    _, fine, _ = _rk4_positions(p, T, 2.5e-4, 400)
    errors = []
    for dt in (4e-3, 2e-3, 1e-3):
        _, coarse, _ = _rk4_positions(p, T, dt, round(0.1 / dt))
        errors.append(np.max(np.abs(coarse - fine)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.8) & (orders < 4.2)), (errors, orders)
