"""sin, cos and arctan for the hot path of the closed loop, each computed once per argument.

XLA's CPU backend evaluates float32 ``sin``/``cos``/``atan2`` with scalar library calls (3-30 ns
per element, benchmarks/RESULTS.md), and its loop fusion copies an elementwise producer into
every consumer, so one sin of a batch of angles is evaluated again in each fusion that uses
it. Here float32 uses minimax polynomials after a Cody-Waite reduction (the Cephes single-
precision coefficients: |error| <= 1.2e-7 for |x| < 1e4, the accuracy of the library functions),
which vectorise like any other arithmetic; float64 uses ``jnp`` unchanged, so float64 results
are those of the straightforward formulas. An optimisation barrier materialises each result,
so every sin/cos/arctan is computed once, whatever number of consumers it has.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

_TWO_OVER_PI = 0.63661977236758134
# pi/2 in three parts, each product n * part exact for the |n| this model meets (Cody-Waite).
_HALF_PI = (1.5703125, 4.837512969970703125e-4, 7.54978995489188216e-8)
_TAN_PI_8, _TAN_3PI_8 = 0.4142135623730950, 2.414213562373095


def _is_single(x: jax.Array) -> bool:
    return jnp.asarray(x).dtype == jnp.float32


def _sincos_f32(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """sin and cos by reduction to r = x - n pi/2 in [-pi/4, pi/4] and polynomials in r^2."""
    n = jnp.round(x * _TWO_OVER_PI)
    r = ((x - n * _HALF_PI[0]) - n * _HALF_PI[1]) - n * _HALF_PI[2]
    z = r * r
    s = r + r * z * (-1.6666654611e-1 + z * (8.3321608736e-3 + z * -1.9515295891e-4))
    c = 1.0 - 0.5 * z + z * z * (4.166664568298827e-2 + z * (-1.388731625493765e-3 + z * 2.443315711809948e-5))
    quadrant = n - 4.0 * jnp.floor(0.25 * n)  # n mod 4, in floating point (no integer overflow)
    odd = (quadrant == 1.0) | (quadrant == 3.0)
    sin = jnp.where(odd, c, s)
    cos = jnp.where(odd, s, c)
    return jnp.where(quadrant >= 2.0, -sin, sin), jnp.where((quadrant == 1.0) | (quadrant == 2.0), -cos, cos)


def _arctan_f32(x: jax.Array) -> jax.Array:
    """arctan by reduction of |x| to [0, tan(pi/8)] (one division) and an odd polynomial."""
    a = jnp.abs(x)
    big, mid = a > _TAN_3PI_8, a > _TAN_PI_8
    w = jnp.where(big, -1.0, jnp.where(mid, a - 1.0, a)) / jnp.where(big, a, jnp.where(mid, a + 1.0, 1.0))
    offset = jnp.where(big, jnp.pi / 2, jnp.where(mid, jnp.pi / 4, 0.0))
    z = w * w
    y = (
        offset
        + w
        + w * z * (-3.33329491539e-1 + z * (1.99777106478e-1 + z * (-1.38776856032e-1 + z * 8.05374449538e-2)))
    )
    return jnp.copysign(y, x)


def sincos(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(sin x, cos x), computed once."""
    return jax.lax.optimization_barrier(_sincos_f32(x) if _is_single(x) else (jnp.sin(x), jnp.cos(x)))


def cos(x: jax.Array) -> jax.Array:
    """cos x, computed once."""
    return jax.lax.optimization_barrier(_sincos_f32(x)[1] if _is_single(x) else jnp.cos(x))


def arctan(x: jax.Array) -> jax.Array:
    """arctan x (rad, in (-pi/2, pi/2)), computed once."""
    return jax.lax.optimization_barrier(_arctan_f32(x) if _is_single(x) else jnp.arctan(x))
