"""Independent NumPy (float64) reference implementation of the closed loop of SPEC.md.

Written from SPEC.md alone, to be compared with `jaxquad`; "SPEC n" cites its
sections and (n) the paper's equations. Everything is vectorised over a batch
of B samples. State, shape (B, 40):

    p 0:3, v 3:6, eta = (phi, theta, psi) 6:9, omega 9:12,
    z_pos 12:15, beta1 15:18, beta2 18:21, ghat 21,
    h1f 22:25, h2f 25:28, z_att 28:31, beta3 31:34, beta4 34:37, bhat 37:40.

Parameters are a dict. Scalar entries are floats, per-axis entries arrays of
shape (3,), per-disturbance-channel entries (6,); any of them may instead
carry a leading batch axis, (B,), (B, 3) or (B, 6). `uz_min` must be > 0.

    python tests/numpy_spec.py --scenario A --preset default [--T 20] [--dt 1e-3] [--batch 1]
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

Params = dict[str, Any]
Array = np.ndarray

N_STATE = 40
POS, VEL, ETA, OMEGA = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)
Z_POS, BETA1, BETA2, GHAT = slice(12, 15), slice(15, 18), slice(18, 21), slice(21, 22)
H1F, H2F, Z_ATT = slice(22, 25), slice(25, 28), slice(28, 31)
BETA3, BETA4, BHAT = slice(31, 34), slice(34, 37), slice(37, 40)

METRICS = ("pos_rmse", "yaw_rmse", "pos_ultimate", "yaw_ultimate", "pos_max", "sat_fraction", "diverged", "success")


# --------------------------------------------------------------------------- parameters


def _diag3(value: float) -> Array:
    """A per-axis entry of a diagonal gain or limit, the same on all three axes."""
    return np.full(3, float(value))


def _scalar(P: Params, key: str) -> Array:
    """A scalar parameter, shape () or, when batched (B,), a (B, 1) column."""
    value = np.asarray(P[key], dtype=float)
    return value[:, None] if value.ndim == 1 else value


def _vector(P: Params, key: str) -> Array:
    """A per-axis (3,) / per-channel (6,) parameter, optionally batched (B, 3) / (B, 6)."""
    return np.asarray(P[key], dtype=float)


def _columns(B: int, *cols: Array | float) -> Array:
    """Broadcast each entry to a (B, 1) column and stack them side by side."""
    return np.concatenate([np.broadcast_to(c, (B, 1)) for c in cols], axis=1)


def params(preset: str = "default", scenario: str = "A") -> Params:
    """Every parameter of SPEC 1-3 and 6: Tables 1-2, limits, nominal model, filter, scenario."""
    m0, l0, J0 = 1.5, 0.2, np.array([0.015, 0.015, 0.03])
    ghat0, bhat0 = 1.0 / m0, l0 / J0
    P: Params = {
        "scenario": scenario,
        # Table 1, plant (1)
        "m": 2.0,
        "Jx": 0.02,
        "Jy": 0.02,
        "Jz": 0.04,
        "l": 0.2,
        "g": 9.8,
        # thrust limits (Section 4 of the paper)
        "thrust_min": 0.0,
        "thrust_max": 30.0,
        # Table 2, position loop (13)-(24)
        "lam_pos": _diag3(2),
        "alpha_pos": _diag3(20),
        "c_pos": _diag3(2),
        "h1": _diag3(10),
        "h2": _diag3(15),
        "gamma1": 0.2,
        "o1": 0.5,
        # Table 2, attitude loop (31)-(41)
        "lam_att": _diag3(18),
        "alpha_att": _diag3(30),
        "c_att": _diag3(5),
        "h3": _diag3(10),
        "h4": _diag3(15),
        "gamma_att": _diag3(0.2),
        "o_att": _diag3(0.5),
        # nominal model of the controller (SPEC 6), command filter (12)
        "m0": m0,
        "J0": J0,
        "l0": l0,
        "wn": 50.0,
        "zeta": 0.9,
        # metric thresholds (SPEC 8)
        "ultimate_window": 5.0,
        "diverge_pos": 10.0,
        "success_pos": 0.05,
        "success_yaw": 0.05,
    }
    if preset == "default":
        P.update(
            tau_min=_diag3(-10),
            tau_max=_diag3(10),
            tilt_max=np.pi / 4,
            uz_min=2.0,
            ghat_min=0.5 * ghat0,
            ghat_max=2.0 * ghat0,
            bhat_min=0.5 * bhat0,
            bhat_max=2.0 * bhat0,
            nu_pos=5.0,
            nu_att=_diag3(np.inf),
        )
    elif preset == "paper":
        P.update(
            tau_min=_diag3(-10),
            tau_max=_diag3(2),
            tilt_max=np.pi / 2,
            uz_min=1e-3,
            ghat_min=0.1,
            ghat_max=2.0,
            bhat_min=_diag3(1),
            bhat_max=_diag3(100),
            nu_pos=np.inf,
            nu_att=_diag3(np.inf),
        )
    else:
        raise ValueError(f"unknown preset {preset!r}")
    # Disturbance (SPEC 3), per channel (x, y, z, phi, theta, psi):
    #   d(t) = step * [t >= onset] + offset + amp * sin(freq t + phase)
    zeros = np.zeros(6)
    if scenario == "A":
        P.update(
            ref_radius=0.5,
            ref_omega=0.5,
            ref_z0=2.0,
            ref_climb=0.1,
            psi_d=np.pi / 4,
            dist_step=np.array([1.0, 1.0, 8.0, 20.0, 20.0, 30.0]),
            dist_onset=np.array([1.0, 3.0, 5.0, 1.0, 3.0, 5.0]),
            dist_offset=zeros,
            dist_amp=zeros,
            dist_freq=zeros,
            dist_phase=zeros,
        )
    elif scenario == "B":
        sin, cos = 0.0, np.pi / 2  # phases: cos(w t) = sin(w t + pi/2), (51)
        P.update(
            ref_amp=1.2,
            ref_omega=0.6,
            ref_tilt=np.pi / 20,
            psi_d=np.pi / 4,
            dist_step=zeros,
            dist_onset=zeros,
            dist_offset=np.array([1.0, 1.0, 3.0, 0.0, 0.0, 0.0]),
            dist_amp=np.full(6, 0.1),
            dist_freq=np.full(6, 0.1 * np.pi),
            dist_phase=np.array([sin, cos, cos, sin, cos, sin]),
        )
    else:
        raise ValueError(f"unknown scenario {scenario!r}")
    return P


# --------------------------------------------------------------------------- reference, disturbance


def reference(t: float, P: Params, B: int) -> tuple[Array, Array, Array, Array]:
    """SPEC 2: p_d, p_d_dot, p_d_ddot (B, 3) analytically, and psi_d (B, 1)."""
    w = _scalar(P, "ref_omega")
    c, s = np.cos(w * t), np.sin(w * t)
    if P["scenario"] == "A":
        r, z0, climb = _scalar(P, "ref_radius"), _scalar(P, "ref_z0"), _scalar(P, "ref_climb")
        p_d = _columns(B, r * c, r * s, z0 + climb * t)
        p_d_dot = _columns(B, -r * w * s, r * w * c, climb)
        p_d_ddot = _columns(B, -r * w**2 * c, -r * w**2 * s, 0.0)
    elif P["scenario"] == "B":  # (49)-(50): p_d = R_b q, R_b as printed
        a, tilt = _scalar(P, "ref_amp"), _scalar(P, "ref_tilt")
        rs, rc = np.sin(tilt), np.cos(tilt)
        c2, s2 = np.cos(2 * w * t), np.sin(2 * w * t)
        q = (a * c * s, a * s, a)
        q_dot = (a * w * c2, a * w * c, 0.0)
        q_ddot = (-2 * a * w**2 * s2, -a * w**2 * s, 0.0)
        p_d, p_d_dot, p_d_ddot = (
            _columns(B, u[0], rs * u[1] + rc * u[2], -rc * u[1] + rs * u[2]) for u in (q, q_dot, q_ddot)
        )
    else:
        raise ValueError(f"unknown scenario {P['scenario']!r}")
    return p_d, p_d_dot, p_d_ddot, _columns(B, _scalar(P, "psi_d"))


def disturbance(t: float, P: Params, B: int) -> Array:
    """SPEC 3: d(t) (B, 6) = steps (on for t >= onset) + offset + sinusoid, as accelerations."""
    d = (
        _vector(P, "dist_step") * (t >= _vector(P, "dist_onset"))
        + _vector(P, "dist_offset")
        + _vector(P, "dist_amp") * np.sin(_vector(P, "dist_freq") * t + _vector(P, "dist_phase"))
    )
    return np.broadcast_to(d, (B, 6))


# --------------------------------------------------------------------------- controller


def _project(value: Array, a: Array, gamma: Array, lo: Array, hi: Array) -> Array:
    """Projection (24)/(41): gamma a, but 0 when (value >= hi and a > 0) or (value <= lo and a < 0)."""
    frozen = ((value >= hi) & (a > 0)) | ((value <= lo) & (a < 0))
    return np.where(frozen, 0.0, gamma * a)


def _position_loop(x: Array, ref: tuple[Array, ...], f_pos: Array, P: Params) -> dict[str, Array]:
    """SPEC 4: DO (13)-(15), auxiliary system (17), surface (18), law (21) with -f_pos,
    saturation of the virtual input (tilt cap, U_z floor, thrust clip, nu clip), (23)-(24)."""
    p, v, z, beta1, beta2, ghat = (x[:, s] for s in (POS, VEL, Z_POS, BETA1, BETA2, GHAT))
    p_d, p_d_dot, p_d_ddot, _ = ref
    lam, alpha, c = _vector(P, "lam_pos"), _vector(P, "alpha_pos"), _vector(P, "c_pos")
    h1, h2 = _vector(P, "h1"), _vector(P, "h2")

    p_pos = lam * v  # (13)
    dhat = z + p_pos  # (15)
    beta1_dot = -h1 * beta1 + beta2  # (17)
    e = p - p_d - beta1
    e_dot = v - p_d_dot - beta1_dot
    sigma = c * e + e_dot  # (18)
    U = (
        -c * e_dot - f_pos + p_d_ddot - alpha * sigma - dhat - h2 * beta2 - beta1 - h1 * beta1_dot
    ) / ghat  # (21), sign of f_pos fixed

    uz_min, tilt = _scalar(P, "uz_min"), _scalar(P, "tilt_max")
    t_min, t_max = _scalar(P, "thrust_min"), _scalar(P, "thrust_max")
    Uz = U[:, 2:3]
    Uz_bar = np.maximum(Uz, uz_min)
    Uh = U[:, :2]
    norm_h = np.sqrt(np.sum(Uh**2, axis=1, keepdims=True))
    h_max = np.where(tilt >= np.pi / 2, np.inf, np.tan(tilt)) * Uz_bar  # tilt_max = pi/2: no cap
    capped = norm_h > h_max
    scale = np.where(capped, h_max / np.where(norm_h > 0, norm_h, 1.0), 1.0)  # zero-norm guard
    Ubar = np.concatenate([Uh * scale, Uz_bar], axis=1)
    U1 = np.sqrt(np.sum(Ubar**2, axis=1, keepdims=True))  # (30), U1 > 0 as uz_min > 0
    thrust = np.clip(U1, t_min, t_max)
    u = thrust / U1 * Ubar  # saturated virtual input
    nu = _scalar(P, "nu_pos")
    du = np.clip(u - U, -nu, nu)  # (17), |du| <= nu

    z_dot = -lam * (z + p_pos + f_pos + ghat * u)  # (15)
    beta2_dot = -h2 * beta2 - beta1 + ghat * du  # (17)
    a = (
        np.sum(sigma * u, axis=1, keepdims=True) - np.sum(beta2 * du, axis=1, keepdims=True) - _scalar(P, "o1") * ghat
    )  # (23)
    ghat_dot = _project(ghat, a, _scalar(P, "gamma1"), _scalar(P, "ghat_min"), _scalar(P, "ghat_max"))
    sat = capped | (Uz < uz_min) | (U1 < t_min) | (U1 > t_max)
    return dict(
        U_pos=U,
        u_pos=u,
        du_pos=du,
        thrust=thrust,
        dhat_pos=dhat,
        sat=sat,
        z_pos_dot=z_dot,
        beta1_dot=beta1_dot,
        beta2_dot=beta2_dot,
        ghat_dot=ghat_dot,
    )


def _attitude_command(u: Array, psi_d: Array) -> Array:
    """(30): alpha = (phi_c, theta_c, psi_d) (B, 3) from the saturated virtual input u (B, 3)."""
    ux, uy, uz = u[:, 0:1], u[:, 1:2], u[:, 2:3]
    cpsi, spsi = np.cos(psi_d), np.sin(psi_d)
    theta_c = np.arctan((ux * cpsi + uy * spsi) / uz)
    phi_c = np.arctan(np.cos(theta_c) * (ux * spsi - uy * cpsi) / uz)
    return np.concatenate([phi_c, theta_c, psi_d], axis=1)


def _command_filter(x: Array, alpha: Array, P: Params) -> tuple[Array, Array, Array, Array, Array]:
    """(12), SPEC 5: h1f_dot, h2f_dot and xi_d = h1f, xi_d_dot = wn h2f, xi_d_ddot = wn h2f_dot."""
    h1f, h2f = x[:, H1F], x[:, H2F]
    wn, zeta = _scalar(P, "wn"), _scalar(P, "zeta")
    h1f_dot = wn * h2f
    h2f_dot = -2 * zeta * wn * h2f - wn * (h1f - alpha)
    return h1f_dot, h2f_dot, h1f, wn * h2f, wn * h2f_dot


def _attitude_loop(x: Array, xi_d: Array, xi_d_dot: Array, xi_d_ddot: Array, P: Params) -> dict[str, Array]:
    """SPEC 5: DO (31)-(33) with nominal a_i, auxiliary system (35), surface (36),
    law (38), torque clip, nu clip, adaptive law (40)-(41) for bhat ~ b = l/J."""
    eta, omega, z, beta3, beta4, bhat = (x[:, s] for s in (ETA, OMEGA, Z_ATT, BETA3, BETA4, BHAT))
    lam, alpha, c = _vector(P, "lam_att"), _vector(P, "alpha_att"), _vector(P, "c_att")
    h3, h4 = _vector(P, "h3"), _vector(P, "h4")
    J0 = _vector(P, "J0")
    a_nom = np.stack(
        [
            (J0[..., 1] - J0[..., 2]) / J0[..., 0],
            (J0[..., 2] - J0[..., 0]) / J0[..., 1],
            (J0[..., 0] - J0[..., 1]) / J0[..., 2],
        ],
        axis=-1,
    )
    f_att = (
        np.concatenate(
            [omega[:, 1:2] * omega[:, 2:3], omega[:, 0:1] * omega[:, 2:3], omega[:, 0:1] * omega[:, 1:2]], axis=1
        )
        * a_nom
    )  # (5)

    p_att = lam * omega  # (31)
    dhat = z + p_att  # (33)
    beta3_dot = -h3 * beta3 + beta4  # (35)
    e = eta - xi_d - beta3
    e_dot = omega - xi_d_dot - beta3_dot
    sigma = c * e + e_dot  # (36)
    U = (-c * e_dot - f_att + xi_d_ddot - alpha * sigma - dhat - h4 * beta4 - beta3 - h3 * beta3_dot) / bhat  # (38)
    tau_min, tau_max, nu = _vector(P, "tau_min"), _vector(P, "tau_max"), _vector(P, "nu_att")
    u = np.clip(U, tau_min, tau_max)
    du = np.clip(u - U, -nu, nu)

    z_dot = -lam * (z + p_att + f_att + bhat * u)  # (33)
    beta4_dot = -h4 * beta4 - beta3 + bhat * du  # (35)
    a = sigma * u - beta4 * du - _vector(P, "o_att") * bhat  # (40)
    bhat_dot = _project(bhat, a, _vector(P, "gamma_att"), _vector(P, "bhat_min"), _vector(P, "bhat_max"))
    sat = np.any((U < tau_min) | (U > tau_max), axis=1, keepdims=True)
    return dict(
        U_att=U,
        u_att=u,
        du_att=du,
        dhat_att=dhat,
        sat=sat,
        z_att_dot=z_dot,
        beta3_dot=beta3_dot,
        beta4_dot=beta4_dot,
        bhat_dot=bhat_dot,
    )


# --------------------------------------------------------------------------- closed loop


def _plant(x: Array, thrust: Array, torque: Array, d: Array, f_pos: Array, P: Params) -> tuple[Array, Array]:
    """(1), SPEC 1: v_dot and omega_dot with the true m, J, l and the applied (clipped) inputs."""
    phi, theta, psi = x[:, 6:7], x[:, 7:8], x[:, 8:9]
    dphi, dtheta, dpsi = x[:, 9:10], x[:, 10:11], x[:, 11:12]
    cf, sf, ct, st, cp, sp = (np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi))
    Re3 = np.concatenate([cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct], axis=1)
    v_dot = f_pos + thrust / _scalar(P, "m") * Re3 + d[:, :3]
    Jx, Jy, Jz, l = (_scalar(P, k) for k in ("Jx", "Jy", "Jz", "l"))
    omega_dot = (
        np.concatenate(
            [
                dtheta * dpsi * (Jy - Jz) / Jx + l * torque[:, 0:1] / Jx,
                dphi * dpsi * (Jz - Jx) / Jy + l * torque[:, 1:2] / Jy,
                dphi * dtheta * (Jx - Jy) / Jz + l * torque[:, 2:3] / Jz,
            ],
            axis=1,
        )
        + d[:, 3:]
    )
    return v_dot, omega_dot


def derivative(t: float, x: Array, P: Params) -> tuple[Array, dict[str, Array]]:
    """SPEC 1-5: closed-loop time derivative (B, 40) and the controller outputs at (t, x)."""
    B = x.shape[0]
    ref = reference(t, P, B)
    psi_d = ref[3]
    f_pos = _columns(B, 0.0, 0.0, -_scalar(P, "g"))
    pos = _position_loop(x, ref, f_pos, P)
    alpha = _attitude_command(pos["u_pos"], psi_d)
    h1f_dot, h2f_dot, xi_d, xi_d_dot, xi_d_ddot = _command_filter(x, alpha, P)
    att = _attitude_loop(x, xi_d, xi_d_dot, xi_d_ddot, P)
    v_dot, omega_dot = _plant(x, pos["thrust"], att["u_att"], disturbance(t, P, B), f_pos, P)
    dx = np.concatenate(
        [
            x[:, VEL],
            v_dot,
            x[:, OMEGA],
            omega_dot,
            pos["z_pos_dot"],
            pos["beta1_dot"],
            pos["beta2_dot"],
            pos["ghat_dot"],
            h1f_dot,
            h2f_dot,
            att["z_att_dot"],
            att["beta3_dot"],
            att["beta4_dot"],
            att["bhat_dot"],
        ],
        axis=1,
    )
    out = dict(
        U_pos=pos["U_pos"],
        u_pos=pos["u_pos"],
        du_pos=pos["du_pos"],
        thrust=pos["thrust"][:, 0],
        U_att=att["U_att"],
        u_att=att["u_att"],
        du_att=att["du_att"],
        alpha=alpha,
        dhat_pos=pos["dhat_pos"],
        dhat_att=att["dhat_att"],
        sat=(pos["sat"] | att["sat"])[:, 0],
        p_d=ref[0],
        psi_d=psi_d[:, 0],
    )
    return dx, out


def initial_state(P: Params, B: int) -> Array:
    """SPEC 7: plant at rest at the origin, z = -lam * velocity = 0 (dhat(0) = 0), beta = 0,
    ghat(0) = 1/m0, bhat(0) = l0/J0, h2f(0) = 0 and h1f(0) = alpha(0) from the output at t = 0."""
    x = np.zeros((B, N_STATE))
    x[:, GHAT] = 1.0 / _columns(B, _scalar(P, "m0"))
    x[:, BHAT] = _scalar(P, "l0") / _vector(P, "J0")
    x[:, H1F] = derivative(0.0, x, P)[1]["alpha"]  # alpha does not depend on the filter state
    return x


def _clip_estimates(x: Array, P: Params) -> Array:
    """SPEC 4: after each step every projected estimate is clipped to its interval (in place)."""
    x[:, GHAT] = np.clip(x[:, GHAT], _scalar(P, "ghat_min"), _scalar(P, "ghat_max"))
    x[:, BHAT] = np.clip(x[:, BHAT], _vector(P, "bhat_min"), _vector(P, "bhat_max"))
    return x


def simulate(P: Params, B: int = 1, T: float = 20.0, dt: float = 1e-3) -> dict[str, Array]:
    """SPEC 7-8: classical RK4 with stages at t_k, t_k + dt/2, t_k + dt (t_k = k dt), and the
    metrics (B,) over the samples t_k, k = 0..N, from the controller outputs at (t_k, x_k)."""
    N = int(round(T / dt))
    x = initial_state(P, B)
    sum_ep2, sum_epsi2 = np.zeros(B), np.zeros(B)
    pos_max, pos_ult, yaw_ult = np.zeros(B), np.zeros(B), np.zeros(B)
    sat_count, finite = np.zeros(B), np.ones(B, dtype=bool)
    window_start = T - np.asarray(P["ultimate_window"], dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging sample may overflow
        for k in range(N + 1):
            t = k * dt
            k1, out = derivative(t, x, P)
            e_p = np.sqrt(np.sum((x[:, POS] - out["p_d"]) ** 2, axis=1))
            e_psi = np.abs(x[:, 8] - out["psi_d"])
            sum_ep2 += e_p**2
            sum_epsi2 += e_psi**2
            pos_max = np.maximum(pos_max, e_p)
            in_window = t >= window_start
            pos_ult = np.where(in_window, np.maximum(pos_ult, e_p), pos_ult)
            yaw_ult = np.where(in_window, np.maximum(yaw_ult, e_psi), yaw_ult)
            sat_count += out["sat"]
            finite &= np.all(np.isfinite(x), axis=1)
            if k == N:
                break
            k2, _ = derivative(t + dt / 2, x + dt / 2 * k1, P)
            k3, _ = derivative(t + dt / 2, x + dt / 2 * k2, P)
            k4, _ = derivative(t + dt, x + dt * k3, P)
            x = _clip_estimates(x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), P)
    diverged = ~finite | ~(pos_max <= np.asarray(P["diverge_pos"], dtype=float))
    return dict(
        pos_rmse=np.sqrt(sum_ep2 / (N + 1)),
        yaw_rmse=np.sqrt(sum_epsi2 / (N + 1)),
        pos_ultimate=pos_ult,
        yaw_ultimate=yaw_ult,
        pos_max=pos_max,
        sat_fraction=sat_count / (N + 1),
        diverged=diverged,
        success=(
            ~diverged
            & (pos_ult <= np.asarray(P["success_pos"], dtype=float))
            & (yaw_ult <= np.asarray(P["success_yaw"], dtype=float))
        ),
        x_final=x,
    )


def main() -> None:
    """CLI: run one scenario and preset, print the SPEC 8 metrics and the throughput."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", choices=("A", "B"), default="A")
    parser.add_argument("--preset", choices=("default", "paper"), default="default")
    parser.add_argument("--T", type=float, default=20.0)
    parser.add_argument("--dt", type=float, default=1e-3)
    parser.add_argument("--batch", type=int, default=1)
    args = parser.parse_args()
    P = params(args.preset, args.scenario)
    start = time.perf_counter()
    result = simulate(P, B=args.batch, T=args.T, dt=args.dt)
    wall = time.perf_counter() - start
    steps = int(round(args.T / args.dt))
    print(
        f"scenario {args.scenario}, preset {args.preset}, T = {args.T}, dt = {args.dt}, "
        f"batch = {args.batch}" + (" (identical samples, sample 0 shown)" if args.batch > 1 else "")
    )
    for name in METRICS:
        print(f"  {name:13s} {result[name][0]}")
    print(f"  wall time     {wall:.3f} s, {args.batch * steps / wall:.4g} sample-steps/s")


if __name__ == "__main__":
    main()
