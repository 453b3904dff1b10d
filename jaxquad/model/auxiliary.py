"""The auxiliary (anti-windup) system of (17) and (35), driven by the saturation excess du.

    beta_a_dot = -h_a beta_a + beta_b
    beta_b_dot = -h_b beta_b - beta_a + ghat du

(beta1, beta2, h1, h2 in the position loop; beta3, beta4, h3, h4 in the attitude loop.)
"""

from __future__ import annotations

import jax


def first_rate(beta_a: jax.Array, beta_b: jax.Array, h_a: jax.Array) -> jax.Array:
    """beta_a_dot = -h_a beta_a + beta_b ((17) first row, (35) first row)."""
    return -h_a * beta_a + beta_b


def second_rate(beta_a: jax.Array, beta_b: jax.Array, h_b: jax.Array, g_du: jax.Array) -> jax.Array:
    """beta_b_dot = -h_b beta_b - beta_a + ghat du ((17), (35) second row)."""
    return -h_b * beta_b - beta_a + g_du
