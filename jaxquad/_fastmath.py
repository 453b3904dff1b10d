"""sin, cos and arctan for the hot path of the closed loop, each computed once per argument.

XLA's CPU backend evaluates float32 ``sin``/``cos``/``atan2`` with scalar library calls (3-30 ns
per element, benchmarks/RESULTS.md), and its loop fusion copies an elementwise producer into
every consumer, so one sin of a batch of angles is evaluated again in each fusion that uses
it. Here float32 uses minimax polynomials after a Cody-Waite reduction (the Cephes single-
precision coefficients: |error| <= 1.2e-7 for |x| < 1e4, the accuracy of the library functions),
which vectorise like any other arithmetic. float64 uses ``jnp.sin``/``jnp.cos`` and, for arctan,
the Cephes double-precision rational approximation (within 2 ulp of ``jnp.arctan``): XLA picks
its float64 arctan by the shape of the array, so ``jnp.arctan`` of one sample differs in the last
bit between batch sizes, where arithmetic alone does not. Each float32 result is stored and
computed once, whatever number of consumers it has (:func:`_once`).
Derivatives are defined directly (cos for sin, 1/(1 + x^2) for arctan), not through the
polynomials.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import jax
import jax.numpy as jnp

_exact = False  # set by exact(): jnp's functions, no barriers (the reference rollout's formulas)


@contextlib.contextmanager
def exact() -> Iterator[None]:
    """Within this context (at trace time), sincos/cos/arctan are ``jnp``'s functions unchanged."""
    global _exact
    previous, _exact = _exact, True
    try:
        yield
    finally:
        _exact = previous


def is_exact() -> bool:
    """Whether :func:`exact` is in effect. It is read at trace time and is not part of a jitted
    function's cache key: a jitted caller whose trace depends on it takes it as a static argument."""
    return _exact


_TWO_OVER_PI = 0.63661977236758134
# pi/2 in three parts, each product n * part exact for the |n| this model meets (Cody-Waite).
_HALF_PI = (1.5703125, 4.837512969970703125e-4, 7.54978995489188216e-8)
_TAN_PI_8, _TAN_3PI_8 = 0.4142135623730950, 2.414213562373095
# Cephes atan (double): arctan(w) = w + w z P(z)/Q(z), z = w^2, after reduction to |w| <= 0.66.
_ATAN_P = (-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
           -1.228866684490136173410e2, -6.485021904942025371773e1)  # fmt: skip
_ATAN_Q = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
           4.853903996359136964868e2, 1.945506571482613964425e2)  # fmt: skip
_ATAN_MOREBITS = 6.123233995736765886130e-17  # pi/2 - fl(pi/2)


def _is_single(x: jax.Array) -> bool:
    return jnp.asarray(x).dtype == jnp.float32


@jax.custom_jvp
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


@_sincos_f32.defjvp
def _sincos_f32_jvp(primals: tuple[jax.Array], tangents: tuple[jax.Array]) -> tuple:
    """d sin = cos dx, d cos = -sin dx, from the values already computed (not the derivative of
    the polynomials, which would cost as much again in every gradient)."""
    (x,), (dx,) = primals, tangents
    s, c = _sincos_f32(x)
    return (s, c), (c * dx, -s * dx)


@jax.custom_jvp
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


@jax.custom_jvp
def _arctan_f64(x: jax.Array) -> jax.Array:
    """arctan by reduction of |x| to [0, 0.66] (one division) and a rational approximation."""
    a = jnp.abs(x)
    big, mid = a > _TAN_3PI_8, a > 0.66
    w = jnp.where(big, -1.0, jnp.where(mid, a - 1.0, a)) / jnp.where(big, a, jnp.where(mid, a + 1.0, 1.0))
    offset = jnp.where(big, jnp.pi / 2, jnp.where(mid, jnp.pi / 4, 0.0))
    more = jnp.where(big, _ATAN_MOREBITS, jnp.where(mid, 0.5 * _ATAN_MOREBITS, 0.0))
    z = w * w
    p = z * (z * (z * (z * _ATAN_P[0] + _ATAN_P[1]) + _ATAN_P[2]) + _ATAN_P[3]) + _ATAN_P[4]
    q = z * (z * (z * (z * (z + _ATAN_Q[0]) + _ATAN_Q[1]) + _ATAN_Q[2]) + _ATAN_Q[3]) + _ATAN_Q[4]
    return jnp.copysign(offset + ((w * (z * p / q) + w) + more), x)


@_arctan_f32.defjvp
@_arctan_f64.defjvp
def _arctan_jvp(primals: tuple[jax.Array], tangents: tuple[jax.Array]) -> tuple[jax.Array, jax.Array]:
    """d arctan = dx / (1 + x^2)."""
    (x,), (dx,) = primals, tangents
    return arctan_value(x), dx / (1.0 + x * x)


def arctan_value(x: jax.Array) -> jax.Array:
    """arctan x without the barrier: the float32 polynomial or the float64 rational approximation."""
    return _arctan_f32(x) if _is_single(x) else _arctan_f64(x)


def _once(x: jax.Array, *values: jax.Array) -> tuple[jax.Array, ...]:
    """``values`` (functions of x), stored once rather than recomputed by each consumer.

    XLA's CPU fusion copies an elementwise producer made of cheap operations (these polynomials)
    into every fusion that consumes it, and drops optimisation barriers before fusing, so a sin
    used by three rows of R(eta) e3 would be evaluated three times per element. A division is
    an expensive operation to XLA, which it never duplicates: dividing by 1 (exactly, unless x is
    NaN, so no constant XLA could fold) makes each value a stored result, computed once."""
    one = jnp.where(jnp.isnan(x), 2.0, 1.0).astype(x.dtype)
    return tuple(v / one for v in values)


def sincos(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(sin x, cos x), computed once."""
    if _exact:
        return jnp.sin(x), jnp.cos(x)
    if _is_single(x):
        return _once(x, *_sincos_f32(x))
    return jax.lax.optimization_barrier((jnp.sin(x), jnp.cos(x)))


def cos(x: jax.Array) -> jax.Array:
    """cos x, computed once."""
    return sincos(x)[1]


def arctan(x: jax.Array) -> jax.Array:
    """arctan x (rad, in (-pi/2, pi/2)), computed once."""
    if _exact:
        return jnp.arctan(x)
    return jax.lax.optimization_barrier(arctan_value(x))
