"""Projected adaptive laws (23)-(24) and (40)-(41), with the leakage term -o * estimate.

    a = sigma . u - beta_b . du - o est
    est_dot = gamma a, except 0 when (est >= est_max and a > 0) or (est <= est_min and a < 0)

After every integration step the estimates are also clipped to their intervals (docs/model.md §4).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxquad._pytree import parameter, pytree_dataclass


@pytree_dataclass
class EstimateBounds:
    """Projection intervals: ghat (estimate of 1/m, 1/kg) and bhat (3,) (estimates of l/J, 1/(kg m))."""

    ghat_min: jax.Array = parameter(unit="1/kg", gt=0.0, equation="(24)")
    ghat_max: jax.Array = parameter(unit="1/kg", at_least="ghat_min", equation="(24)")
    bhat_min: jax.Array = parameter(unit="1/(kg m)", shape=(3,), gt=0.0, equation="(41)")
    bhat_max: jax.Array = parameter(unit="1/(kg m)", shape=(3,), at_least="bhat_min", equation="(41)")


def rate(
    estimate: jax.Array,
    *,
    sigma_u: jax.Array,
    beta_du: jax.Array,
    gamma: jax.Array,
    o: jax.Array,
    lower: jax.Array,
    upper: jax.Array,
) -> jax.Array:
    """est_dot of (23)/(40) with the projection (24)/(41); sigma_u = sigma . u, beta_du = beta_b . du."""
    a = sigma_u - beta_du - o * estimate
    blocked = ((estimate >= upper) & (a > 0)) | ((estimate <= lower) & (a < 0))
    return jnp.where(blocked, 0.0, gamma * a)
