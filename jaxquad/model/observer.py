"""The nonlinear disturbance observer of Lemma 1 (9), as used by both loops (15), (33).

For a channel x_ddot = f + g u + d with p(x) = lam x_dot, the observer state z gives
dhat = z + lam x_dot and z_dot = -lam (z + lam x_dot + f + ghat u).
"""

from __future__ import annotations

import jax


def estimate(z: jax.Array, lam: jax.Array, rate: jax.Array) -> jax.Array:
    """dhat = z + p, p = lam x_dot ((13), (15); (31), (33)): the disturbance estimate
    (m/s^2 or rad/s^2)."""
    return z + lam * rate


def derivative(z: jax.Array, lam: jax.Array, rate: jax.Array, f: jax.Array, gu: jax.Array) -> jax.Array:
    """z_dot = -lam (z + p + f + ghat u) of (15)/(33); ``gu`` is ghat u for the applied u."""
    return -lam * (estimate(z, lam, rate) + f + gu)
