"""Parameterised, differentiable disturbance models d(t) of Section 3 (docs/model.md §3).

Six channels (x, y, z, phi, theta, psi) entering (1) as accelerations (m/s^2, rad/s^2):

    d(t) = offset + sum_k step_amp_k H_k(t) + sum_k sin_amp_k sin(sin_omega_k t + sin_phase_k)
           + pwc_values[:, floor(t / pwc_duration)]

H_k is a step at ``step_onset`` (exact, ``t >= onset``, when ``step_rise`` is 0; otherwise a C1
smoothstep from onset to onset + rise, so the onset can be differentiated). The last term is a
piecewise-constant signal of K segments of ``pwc_duration`` seconds (held after the last one).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad._pytree import parameter, pytree_dataclass


@pytree_dataclass
class Disturbance:
    """Amplitudes per channel; step/sinusoid/segment arrays have shape (6, K) (K may be 0).
    Like every parameter, each may carry trailing batch axes (see :mod:`jaxquad.sim.layout`)."""

    offset: jax.Array  # (6,)
    step_amp: jax.Array  # (6, Ks)
    step_onset: jax.Array  # (6, Ks) s
    step_rise: jax.Array = parameter(unit="s", ge=0.0, why="0 = exact step")  # (6, Ks)
    sin_amp: jax.Array  # (6, Kw)
    sin_omega: jax.Array  # (6, Kw) rad/s
    sin_phase: jax.Array  # (6, Kw) rad
    pwc_values: jax.Array  # (6, Kp)
    pwc_duration: jax.Array = parameter(unit="s", gt=0.0)  # () per segment


def evaluate(dist: Disturbance, t: jax.Array) -> jax.Array:
    """d(t), shape (6,)."""
    rise = dist.step_rise
    positive = rise > 0
    s = jnp.clip((t - dist.step_onset) / jnp.where(positive, rise, 1.0), 0.0, 1.0)
    heaviside = jnp.where(positive, s * s * (3.0 - 2.0 * s), (t >= dist.step_onset).astype(t.dtype))
    d = dist.offset + jnp.sum(dist.step_amp * heaviside, axis=1)
    d = d + jnp.sum(dist.sin_amp * jnp.sin(dist.sin_omega * t + dist.sin_phase), axis=1)
    n_segments = dist.pwc_values.shape[1]
    if n_segments:
        index = jnp.clip(jnp.floor(t / dist.pwc_duration), 0, n_segments - 1).astype(jnp.int32)
        one_hot = jax.nn.one_hot(index, n_segments, dtype=t.dtype)
        d = d + jnp.sum(dist.pwc_values * one_hot.reshape((1, n_segments) + (1,) * (dist.pwc_values.ndim - 2)), axis=1)
    return d


def make(
    *,
    offset=0.0,
    step_amp=0.0,
    step_onset=0.0,
    step_rise=0.0,
    sin_amp=0.0,
    sin_omega=0.0,
    sin_phase=0.0,
    pwc_values=None,
    pwc_duration: float = 1.0,
    dtype: jnp.dtype = jnp.float64,
) -> Disturbance:
    """Build a :class:`Disturbance` from scalars, per-channel (6,) or (6, K) values.

    Each group (steps, sinusoids) is broadcast to a common (6, K); the default is one zero
    step and one zero sinusoid per channel and no piecewise-constant part.
    """

    def group(*values):
        shaped = [np.asarray(v, np.float64).reshape(6, -1) if np.ndim(v) else np.full((6, 1), v) for v in values]
        return [jnp.asarray(a, dtype) for a in np.broadcast_arrays(*shaped)]

    steps = group(step_amp, step_onset, step_rise)
    sines = group(sin_amp, sin_omega, sin_phase)
    pwc = np.zeros((6, 0)) if pwc_values is None else np.asarray(pwc_values, np.float64).reshape(6, -1)
    return Disturbance(
        jnp.asarray(np.broadcast_to(offset, (6,)), dtype),
        *steps,
        *sines,
        jnp.asarray(pwc, dtype),
        jnp.asarray(pwc_duration, dtype),
    )


def scenario_a(dtype: jnp.dtype = jnp.float64) -> Disturbance:
    """Section 4.A: steps that switch on and stay: d_x = 1 (t >= 1), d_y = 1 (3), d_z = 8 (5),
    d_phi = 20 (1), d_theta = 20 (3), d_psi = 30 (5)."""
    return make(step_amp=[1.0, 1.0, 8.0, 20.0, 20.0, 30.0], step_onset=[1.0, 3.0, 5.0, 1.0, 3.0, 5.0], dtype=dtype)


def scenario_b(dtype: jnp.dtype = jnp.float64) -> Disturbance:
    """(51): d_pos = (1 + 0.1 sin wt, 1 + 0.1 cos wt, 3 + 0.1 cos wt),
    d_att = 0.1 (sin wt, cos wt, sin wt), w = 0.1 pi rad/s (cos as sin with phase pi/2)."""
    half_pi = np.pi / 2
    return make(
        offset=[1.0, 1.0, 3.0, 0.0, 0.0, 0.0],
        sin_amp=[0.1] * 6,
        sin_omega=[0.1 * np.pi] * 6,
        sin_phase=[0.0, half_pi, half_pi, 0.0, half_pi, 0.0],
        dtype=dtype,
    )
