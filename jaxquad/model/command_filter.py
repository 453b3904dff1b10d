"""The second-order command filter of Lemma 2 (12), one per commanded angle (docs/model.md §5).

h1_dot = wn h2,  h2_dot = -2 zeta wn h2 - wn (h1 - alpha)
xi_d = h1,  xi_d_dot = wn h2,  xi_d_ddot = wn h2_dot
"""

from __future__ import annotations

import jax

from jaxquad._pytree import parameter, pytree_dataclass


@pytree_dataclass
class FilterGains:
    """Natural frequency wn (rad/s) and damping zeta (not in Table 2; docs/model.md §5: 50, 0.9)."""

    wn: jax.Array = parameter(unit="rad/s", shape=(), gt=0.0, why="command filter (12)", equation="(12)")
    zeta: jax.Array = parameter(shape=(), gt=0.0, why="command filter (12)", equation="(12)")


@pytree_dataclass
class FilterState:
    """h1 (rad, the filtered attitude reference) and h2 (rad/s divided by wn), (3,) each."""

    h1: jax.Array
    h2: jax.Array


def derivative(state: FilterState, alpha: jax.Array, gains: FilterGains) -> FilterState:
    """(12) driven by the commanded angles alpha = (phi_c, theta_c, psi_d) (rad)."""
    return FilterState(
        h1=gains.wn * state.h2,
        h2=-2.0 * gains.zeta * gains.wn * state.h2 - gains.wn * (state.h1 - alpha),
    )


def reference(state: FilterState, state_dot: FilterState, gains: FilterGains) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(xi_d, xi_d_dot, xi_d_ddot) (rad, rad/s, rad/s^2), the attitude reference of (36)-(38)."""
    return state.h1, gains.wn * state.h2, gains.wn * state_dot.h2
