"""Metrics of docs/model.md §8, accumulated sample by sample inside the scan (constant memory).

Samples are t_k = k dt, k = 0..N, each taken from the controller's signals at (t_k, x_k).
The Lyapunov functions (27) + (43) use the true g_pos = 1/m and b = l/J and the lumped
disturbance each DO estimates. The bound V(t) <= V(0) e^(-kappa t) + C/kappa (1 - e^(-kappa t))
is checked for all k >= 1 through the smallest C that satisfies it,
C_required = max_k kappa (V(t_k) - V(0) e^(-kappa t_k)) / (1 - e^(-kappa t_k)),
so the check holds iff C_required <= C, where C uses nu, the largest |du| of the whole run.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxquad._broadcast import component_max, component_sum, stack
from jaxquad._pytree import pytree_dataclass
from jaxquad.model.closed_loop import Outputs, State
from jaxquad.model.params import Gains, Params

LIMIT_NAMES = ("thrust", "tilt", "uz", "torque")
# Accumulator fields whose update reads another field (besides its own): the adjoint differentiates
# only the fields an objective uses and those they read (jaxquad.sim.adjoint).
READS = {"C_required": ("V0",)}
SMOOTH_POWER = 8  # p of the late-window p-norm: within (1/n)^(1/p) of the max, differentiable


@pytree_dataclass
class Accumulator:
    """Running sums and maxima over the samples seen so far."""

    pos_sq: jax.Array
    yaw_sq: jax.Array
    pos_max: jax.Array
    yaw_max: jax.Array
    pos_ultimate: jax.Array
    yaw_ultimate: jax.Array
    late_pos_sq: jax.Array  # sum of |e_p|^2 over the ultimate window
    late_pos_p: jax.Array  # sum of |e_p|^SMOOTH_POWER over the ultimate window
    late_count: jax.Array  # samples in the ultimate window
    du_pos_sq: jax.Array  # sum of |du_pos|^2 (N^2)
    du_att_sq: jax.Array  # sum of |du_att|^2 ((N m)^2)
    any_limit: jax.Array  # count of samples where any limit acts
    limits: jax.Array  # (4,) counts per limit, LIMIT_NAMES
    nu_pos: jax.Array  # max |du_pos| (N)
    nu_att: jax.Array  # (3,) max |du_att_i| (N m)
    V0: jax.Array
    V_max: jax.Array
    V_final: jax.Array
    C_required: jax.Array  # (2,) for kappa and kappa'


@pytree_dataclass
class Metrics:
    """docs/model.md §8 metrics of one run (names as in the spec), plus the per-limit shares and
    smooth quantities for gradient-based tuning and attacks: the RMS error over the ultimate
    window, its SMOOTH_POWER-norm (a smooth lower bound of pos_ultimate), and the RMS of
    du_pos and du_att (how hard the saturations bite)."""

    pos_rmse: jax.Array
    yaw_rmse: jax.Array
    pos_ultimate: jax.Array
    yaw_ultimate: jax.Array
    pos_max: jax.Array
    yaw_max: jax.Array
    pos_rmse_late: jax.Array
    pos_ultimate_smooth: jax.Array
    du_pos_rms: jax.Array
    du_att_rms: jax.Array
    sat_fraction: jax.Array
    thrust_sat_fraction: jax.Array
    tilt_sat_fraction: jax.Array
    uz_sat_fraction: jax.Array
    torque_sat_fraction: jax.Array
    diverged: jax.Array
    blowup: jax.Array
    success: jax.Array
    kappa: jax.Array
    kappa_prime: jax.Array
    C: jax.Array
    nu_pos: jax.Array
    nu_att: jax.Array
    V0: jax.Array
    V_max: jax.Array
    V_final: jax.Array
    C_required_kappa: jax.Array
    C_required_kappa_prime: jax.Array
    bound_holds_kappa: jax.Array
    bound_holds_kappa_prime: jax.Array


def safe_sqrt(x: jax.Array) -> jax.Array:
    """sqrt(x) for x >= 0 with a finite (zero) gradient at x = 0."""
    positive = x > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


def _safe_root(x: jax.Array, p: int) -> jax.Array:
    """x^(1/p) for x >= 0 with a finite (zero) gradient at x = 0."""
    positive = x > 0
    return jnp.where(positive, jnp.where(positive, x, 1.0) ** (1.0 / p), 0.0)


def safe_norm(x: jax.Array) -> jax.Array:
    """|x| with a finite gradient at x = 0."""
    return safe_sqrt(component_sum(x**2))


def lyapunov(state: State, out: Outputs, params: Params) -> tuple[jax.Array, jax.Array]:
    """(V_pos, V_att) of (27) and (43) with the true g_pos = 1/m and b = l/J."""
    gains, plant = params.gains, params.plant
    pos, att = state.position, state.attitude
    d_pos = out.d_lumped[:3] - out.position.dhat
    d_att = out.d_lumped[3:] - out.attitude.dhat
    g_err = 1.0 / plant.m - pos.ghat
    b_err = plant.l / plant.J - att.bhat
    v_pos = 0.5 * component_sum(out.position.sigma**2 + pos.beta1**2 + pos.beta2**2 + d_pos**2)
    v_pos = v_pos + g_err**2 / (2.0 * gains.position.gamma)
    v_att = 0.5 * (out.attitude.sigma**2 + att.beta3**2 + att.beta4**2 + d_att**2) + b_err**2 / (
        2.0 * gains.attitude.gamma
    )
    return v_pos, component_sum(v_att)


def rates(gains: Gains) -> jax.Array:
    """(kappa, kappa'): kappa = min(kappa1, kappa2) of (29), (45), (48), and
    kappa' = min(kappa, gamma1 o1, gamma_i o_i) (docs/model.md §8)."""
    p, a = gains.position, gains.attitude
    kappa1 = jnp.min(stack([p.alpha - 0.5, p.h1, p.h2 - 0.5, p.lam - 0.5, stack([p.o / 2] * 3)]), axis=(0, 1))
    kappa2 = jnp.min(stack([a.alpha - 0.5, a.h3, a.h4 - 0.5, a.lam - 0.5, a.o / 2]), axis=(0, 1))
    kappa = jnp.minimum(kappa1, kappa2)
    return stack([kappa, jnp.minimum(kappa, jnp.minimum(p.gamma * p.o, jnp.min(a.gamma * a.o, axis=0)))])


def bound_constant(params: Params, nu_pos: jax.Array, nu_att: jax.Array) -> jax.Array:
    """C = C1 + C2 of (29), (45): C1 = (nu^2/4 + o1/2)/m^2, C2 = sum_i (nu_i^2/4 + o_i/2) b_i^2."""
    plant, gains = params.plant, params.gains
    c1 = (nu_pos**2 / 4 + gains.position.o / 2) / plant.m**2
    c2 = jnp.sum((nu_att**2 / 4 + gains.attitude.o / 2) * (plant.l / plant.J) ** 2, axis=0)
    return c1 + c2


def empty(dtype: jnp.dtype, batch_shape: tuple[int, ...] = ()) -> Accumulator:
    """The accumulator before the first sample (for a trailing batch of ``batch_shape``)."""
    zero = jnp.zeros(batch_shape, dtype)
    return Accumulator(
        pos_sq=zero, yaw_sq=zero, pos_max=zero, yaw_max=zero, pos_ultimate=zero, yaw_ultimate=zero,
        late_pos_sq=zero, late_pos_p=zero, late_count=zero, du_pos_sq=zero, du_att_sq=zero, any_limit=zero,
        limits=jnp.zeros((4, *batch_shape), dtype), nu_pos=zero,
        nu_att=jnp.zeros((3, *batch_shape), dtype), V0=zero, V_max=zero, V_final=zero,
        C_required=jnp.full((2, *batch_shape), -jnp.inf, dtype),
    )  # fmt: skip


def update(
    acc: Accumulator, k: jax.Array, state: State, out: Outputs, params: Params, n_steps: int, dt: float
) -> Accumulator:
    """Add sample k (at t_k = k dt) to the accumulator."""
    dtype = acc.pos_sq.dtype
    t = k.astype(dtype) * dt
    e_p = state.plant.p - out.ref.p
    e_pos = safe_norm(e_p)
    e_yaw = jnp.abs(state.plant.eta[2] - out.ref.psi)
    window_steps = jnp.round(params.thresholds.ultimate_window / dt)
    in_window = k.astype(dtype) >= n_steps - window_steps
    sat = out.position.sat
    flags = stack([sat.thrust_clipped, sat.tilt_capped, sat.uz_raised, out.attitude.clipped]).astype(dtype)
    v_pos, v_att = lyapunov(state, out, params)
    V = v_pos + v_att
    V0 = jnp.where(k == 0, V, acc.V0)
    kappas = rates(params.gains)
    first = k == 0
    decay = jnp.exp(-kappas * t)
    growth = jnp.where(first, 1.0, -jnp.expm1(-kappas * t))
    c_required = jnp.where(first, -jnp.inf, kappas * (V - V0 * decay) / growth)
    return Accumulator(
        pos_sq=acc.pos_sq + e_pos**2,
        yaw_sq=acc.yaw_sq + e_yaw**2,
        pos_max=jnp.maximum(acc.pos_max, e_pos),
        yaw_max=jnp.maximum(acc.yaw_max, e_yaw),
        pos_ultimate=jnp.where(in_window, jnp.maximum(acc.pos_ultimate, e_pos), acc.pos_ultimate),
        yaw_ultimate=jnp.where(in_window, jnp.maximum(acc.yaw_ultimate, e_yaw), acc.yaw_ultimate),
        late_pos_sq=acc.late_pos_sq + jnp.where(in_window, e_pos**2, 0.0),
        late_pos_p=acc.late_pos_p + jnp.where(in_window, e_pos**SMOOTH_POWER, 0.0),
        late_count=acc.late_count + in_window.astype(dtype),
        du_pos_sq=acc.du_pos_sq + component_sum(sat.du**2),
        du_att_sq=acc.du_att_sq + component_sum(out.attitude.du**2),
        any_limit=acc.any_limit + component_max(flags),
        limits=acc.limits + flags,
        nu_pos=jnp.maximum(acc.nu_pos, safe_norm(sat.du)),
        nu_att=jnp.maximum(acc.nu_att, jnp.abs(out.attitude.du)),
        V0=V0,
        V_max=jnp.maximum(acc.V_max, V),
        V_final=V,
        C_required=jnp.maximum(acc.C_required, c_required),
    )


def finalize(acc: Accumulator, params: Params, n_steps: int, blowup: jax.Array) -> Metrics:
    """Metrics from the accumulated N + 1 samples; ``blowup`` says the state was frozen."""
    n = n_steps + 1
    th = params.thresholds
    diverged = blowup | (acc.pos_max > th.pos_diverged)
    success = ~diverged & (acc.pos_ultimate <= th.pos_success) & (acc.yaw_ultimate <= th.yaw_success)
    kappas = rates(params.gains)
    C = bound_constant(params, acc.nu_pos, acc.nu_att)
    shares = acc.limits / n
    late = jnp.maximum(acc.late_count, 1.0)
    return Metrics(
        pos_rmse=safe_sqrt(acc.pos_sq / n),
        yaw_rmse=safe_sqrt(acc.yaw_sq / n),
        pos_ultimate=acc.pos_ultimate,
        yaw_ultimate=acc.yaw_ultimate,
        pos_max=acc.pos_max,
        yaw_max=acc.yaw_max,
        pos_rmse_late=safe_sqrt(acc.late_pos_sq / late),
        pos_ultimate_smooth=_safe_root(acc.late_pos_p / late, SMOOTH_POWER),
        du_pos_rms=safe_sqrt(acc.du_pos_sq / n),
        du_att_rms=safe_sqrt(acc.du_att_sq / n),
        sat_fraction=acc.any_limit / n,
        thrust_sat_fraction=shares[0],
        tilt_sat_fraction=shares[1],
        uz_sat_fraction=shares[2],
        torque_sat_fraction=shares[3],
        diverged=diverged,
        blowup=blowup,
        success=success,
        kappa=kappas[0],
        kappa_prime=kappas[1],
        C=C,
        nu_pos=acc.nu_pos,
        nu_att=acc.nu_att,
        V0=acc.V0,
        V_max=acc.V_max,
        V_final=acc.V_final,
        C_required_kappa=acc.C_required[0],
        C_required_kappa_prime=acc.C_required[1],
        bound_holds_kappa=acc.C_required[0] <= C,
        bound_holds_kappa_prime=acc.C_required[1] <= C,
    )


def bound(t: jax.Array, V0: jax.Array, kappa: jax.Array, C: jax.Array) -> jax.Array:
    """V(0) e^(-kappa t) + C/kappa (1 - e^(-kappa t)), the UUB bound of (47)."""
    return V0 * jnp.exp(-kappa * t) - C / kappa * jnp.expm1(-kappa * t)
