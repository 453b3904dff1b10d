"""Limits always hold; the bounded-tracking (UUB) claims as they actually come out;
float32 against float64."""

import jax
import numpy as np
import pytest
from helpers import float32_metrics_at_xla_defaults

import jaxquad as jq
from jaxquad.sim import metrics

CASES = [(preset, scenario) for preset in jq.PRESETS for scenario in jq.SCENARIOS]


@pytest.fixture(scope="module")
def runs():
    """Every step of both scenarios under both presets (float64, 20 s)."""
    return {
        case: (jq.make(*case), *jq.simulate(jq.make(*case), jq.Horizon(20.0, 1e-3), save_every=1)) for case in CASES
    }


@pytest.mark.parametrize("case", CASES)
def test_inputs_tilt_and_estimates_stay_within_their_limits(case, runs):
    p, _, traj = runs[case]
    out, s = traj.outputs, traj.state
    thrust = np.asarray(out.position.sat.thrust)
    assert thrust.min() >= float(p.limits.thrust_min) and thrust.max() <= float(p.limits.thrust_max)
    torque = np.asarray(out.attitude.u)
    assert np.all(torque >= np.asarray(p.limits.tau_min)) and np.all(torque <= np.asarray(p.limits.tau_max))
    u = np.asarray(out.position.sat.u)
    tilt = np.arccos(u[:, 2] / np.linalg.norm(u, axis=1))  # tilt of the commanded thrust vector
    assert tilt.max() <= float(p.limits.tilt_max) + 1e-12
    ghat, bhat = np.asarray(s.position.ghat), np.asarray(s.attitude.bhat)
    assert ghat.min() >= float(p.bounds.ghat_min) and ghat.max() <= float(p.bounds.ghat_max)
    assert np.all(bhat >= np.asarray(p.bounds.bhat_min)) and np.all(bhat <= np.asarray(p.bounds.bhat_max))
    assert np.all(np.isfinite(np.asarray(s.plant.p)))


@pytest.mark.parametrize("scenario", jq.SCENARIOS)
def test_default_preset_tracks_with_bounded_error(scenario, runs):
    m = runs[("default", scenario)][1]
    assert bool(m.success) and not bool(m.diverged)
    assert float(m.pos_ultimate) <= 0.05 and float(m.yaw_ultimate) <= 0.05


@pytest.mark.parametrize("scenario", jq.SCENARIOS)
def test_paper_preset_diverges_as_spec_md_reports(scenario, runs):
    m = runs[("paper", scenario)][1]
    assert bool(m.diverged) and not bool(m.success)
    assert float(m.pos_rmse) > 10.0
    assert float(m.pos_rmse) == pytest.approx({"A": 115.0, "B": 23.0}[scenario], rel=0.02)


@pytest.mark.parametrize("case", CASES)
def test_lyapunov_bound_check_for_kappa_and_kappa_prime(case, runs):
    """The in-scan check equals a direct check of V(t) <= V(0) e^(-kt) + C/k (1 - e^(-kt)) at
    every step. With nu the largest |du| of the run (tens of N m where torques clip), C is so
    large that the bound holds for both rates in all four runs: true, and uninformative."""
    p, m, traj = runs[case]
    t = np.asarray(traj.t)
    V = np.asarray(traj.V_pos + traj.V_att)
    assert float(m.kappa) == pytest.approx(0.25) and float(m.kappa_prime) == pytest.approx(0.1)
    for key in ("kappa", "kappa_prime"):
        kappa, C = float(getattr(m, key)), float(m.C)
        required = np.max(kappa * (V[1:] - V[0] * np.exp(-kappa * t[1:])) / -np.expm1(-kappa * t[1:]))
        assert float(getattr(m, f"C_required_{key}")) == pytest.approx(required, rel=1e-9)
        direct = bool(np.all(V <= np.asarray(metrics.bound(t, V[0], kappa, C)) * (1 + 1e-12)))
        assert bool(getattr(m, f"bound_holds_{key}")) == direct
        assert direct  # what is actually true here (see the docstring)
    assert float(m.C_required_kappa) > 0  # V does rise above V(0) e^(-kappa t): the C term is needed


@pytest.mark.parametrize("scenario", jq.SCENARIOS)
def test_float32_agrees_with_float64_within_one_percent(scenario, runs):
    """Nominal metrics agree within 1 %; below 1e-5 (yaw errors of micro-radians, where the
    float64 value is ~1e-14) float32 resolution decides and only the absolute floor is checked.
    sat_fraction counts the samples where a limit acts, and in scenario B the torque clip
    chatters, so rounding decides some of them: float32 alone moves it by 1.1 % of its value
    (the reference rollout), the fast path's polynomials by 1.9 %; it gets 0.02 absolute."""
    m64 = runs[("default", scenario)][1]
    m32 = float32_metrics_at_xla_defaults("default")[scenario]  # as a user's float32 run compiles
    for name in ("pos_rmse", "yaw_rmse", "pos_ultimate", "yaw_ultimate", "pos_max", "sat_fraction", "V_max", "C"):
        a, b = m32[name], float(getattr(m64, name))
        assert abs(a - b) <= (0.02 if name == "sat_fraction" else max(0.01 * abs(b), 1e-5)), (name, a, b)
    assert bool(m32["success"]) == bool(m64.success)
    one = jq.simulate_metrics(jq.make("default", scenario, "float32"), jq.Horizon(0.01, 1e-3))
    assert one.pos_rmse.dtype == np.float32 and jax.tree.structure(one) == jax.tree.structure(m64)
