"""Run outputs on disk: ``metrics.json`` (docs/model.md §8 names) and ``trajectory.npz``
(decimated signals plus the constants the figures need). Host-side only."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np

from jaxquad.model.params import Params
from jaxquad.sim.metrics import Metrics
from jaxquad.sim.rollout import Trajectory


def metrics_dict(metrics: Metrics) -> dict:
    """JSON-ready metrics: floats, booleans, and lists for per-axis values."""
    out = {}
    for name, value in vars(metrics).items():
        a = np.asarray(value)
        if a.dtype == bool:
            out[name] = a.tolist()
        else:
            out[name] = a.astype(np.float64).tolist()
    return out


def trajectory_arrays(traj: Trajectory, params: Params) -> dict[str, np.ndarray]:
    """Flat arrays of a trajectory (leading time axis) and the run's limits and true values."""
    s, o = traj.state, traj.outputs
    sat = o.position.sat
    arrays = {
        "t": traj.t,
        "p": s.plant.p, "v": s.plant.v, "eta": s.plant.eta, "omega": s.plant.omega,
        "p_d": o.ref.p, "v_d": o.ref.v, "psi_d": o.ref.psi,
        "U_pos": o.position.U, "u_pos": sat.u, "du_pos": sat.du, "thrust": sat.thrust,
        "thrust_clipped": sat.thrust_clipped, "tilt_capped": sat.tilt_capped, "uz_raised": sat.uz_raised,
        "U_att": o.attitude.U, "u_att": o.attitude.u, "du_att": o.attitude.du, "torque_clipped": o.attitude.clipped,
        "alpha": o.alpha, "xi_d": o.xi_d,
        "dhat_pos": o.position.dhat, "dhat_att": o.attitude.dhat, "d": o.d, "d_lumped": o.d_lumped,
        "sigma_pos": o.position.sigma, "sigma_att": o.attitude.sigma,
        "beta1": s.position.beta1, "beta2": s.position.beta2, "beta3": s.attitude.beta3, "beta4": s.attitude.beta4,
        "ghat": s.position.ghat, "bhat": s.attitude.bhat,
        "V_pos": traj.V_pos, "V_att": traj.V_att, "pos_diverged": params.thresholds.pos_diverged,
        "g_true": 1.0 / params.plant.m, "b_true": params.plant.l / params.plant.J,
        "thrust_min": params.limits.thrust_min, "thrust_max": params.limits.thrust_max,
        "tau_min": params.limits.tau_min, "tau_max": params.limits.tau_max, "tilt_max": params.limits.tilt_max,
        "ghat_min": params.bounds.ghat_min, "ghat_max": params.bounds.ghat_max,
        "bhat_min": params.bounds.bhat_min, "bhat_max": params.bounds.bhat_max,
    }  # fmt: skip
    return {k: np.asarray(jax.device_get(v)) for k, v in arrays.items()}


def write_run(out: str | Path, metrics: Metrics, traj: Trajectory, params: Params, extra: dict | None = None) -> dict:
    """Write ``metrics.json`` and ``trajectory.npz`` into ``out``; returns the metrics dict."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    record = metrics_dict(metrics) | (extra or {})
    (out / "metrics.json").write_text(json.dumps(record, indent=2) + "\n")
    np.savez_compressed(out / "trajectory.npz", **trajectory_arrays(traj, params))
    return record
