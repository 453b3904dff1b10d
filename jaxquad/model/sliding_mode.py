"""Sliding surface (18)/(36) and the sliding-mode control law (21)/(38), common to both loops.

With e = x - x_d - beta_a and e_dot = x_dot - x_d_dot - beta_a_dot:

    sigma = c e + e_dot
    U = (1/ghat) (-c e_dot - f + x_d_ddot - alpha sigma - dhat - h_b beta_b - beta_a - h_a beta_a_dot)

(21) is printed with +f_pos; the derivation (20) needs -f (docs/model.md §4), used in both loops.
"""

from __future__ import annotations

import jax

from jaxquad._pytree import pytree_dataclass


@pytree_dataclass
class LawGains:
    """The gains of one loop's law: c of the surface (18)/(36), alpha of (21)/(38), and h_a, h_b of
    its auxiliary system (17)/(35) (h1, h2 in the position loop, h3, h4 in the attitude loop)."""

    c: jax.Array
    alpha: jax.Array
    h_a: jax.Array
    h_b: jax.Array


@pytree_dataclass
class Auxiliary:
    """The auxiliary states beta_a, beta_b of (17)/(35) and the rate beta_a_dot."""

    beta_a: jax.Array
    beta_b: jax.Array
    beta_a_dot: jax.Array


def tracking_error(
    *, x: jax.Array, x_dot: jax.Array, x_d: jax.Array, x_d_dot: jax.Array, aux: Auxiliary
) -> tuple[jax.Array, jax.Array]:
    """(e, e_dot) of (18)/(36): the tracking error shifted by the auxiliary state."""
    return x - x_d - aux.beta_a, x_dot - x_d_dot - aux.beta_a_dot


def surface(e: jax.Array, e_dot: jax.Array, c: jax.Array) -> jax.Array:
    """sigma = c e + e_dot ((18), (36))."""
    return c * e + e_dot


def control(
    gains: LawGains,
    aux: Auxiliary,
    *,
    inverse_gain: jax.Array,
    e_dot: jax.Array,
    sigma: jax.Array,
    f: jax.Array,
    x_d_ddot: jax.Array,
    dhat: jax.Array,
) -> jax.Array:
    """U of (21)/(38), with ``inverse_gain`` = 1/ghat (N per m/s^2 or N m per rad/s^2); the signals
    by keyword, as they all have one shape."""
    k, b = gains, aux
    return inverse_gain * (
        -k.c * e_dot - f + x_d_ddot - k.alpha * sigma - dhat - k.h_b * b.beta_b - b.beta_a - k.h_a * b.beta_a_dot
    )
