"""The bounded disturbance family searched by ``jaxquad attack``, within Assumption 1's |d| <= D.

Per channel i (x, y, z, phi, theta, psi): an offset, ``steps`` steps (amplitude, onset in
[onset_min, onset_max], a fixed smoothstep rise so the onset is differentiable), ``sines``
sinusoids (amplitude >= 0, frequency in [f_min, f_max] Hz, phase) and a piecewise-constant
signal of ``segments`` segments spanning [0, T]. The search works in normalised coordinates
(:class:`Coordinates`: amplitudes in [-1, 1] or [0, 1] times their maximum, onsets and
frequencies in [0, 1] across their interval, phases in cycles), where the feasible set is

    box  and  g_i = offset_max_i |o_i| + sum_k step_amp_max_i |s_ik| + sum_k sin_amp_max_i a_ik
                    + pwc_max_i max_j |p_ij|  <=  D_i,

and g_i bounds sup_t |d_i(t)| (triangle inequality), so every member meets |d_i(t)| <= D_i.
:func:`project` is the Euclidean projection onto that convex set (phases are wrapped).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxquad._pytree import pytree_dataclass, replace, static_field
from jaxquad.model.disturbance import Disturbance

BISECTION_STEPS = 100  # halvings of the multiplier interval in :func:`project`


@pytree_dataclass
class Bounds:
    """Maxima per channel (6,), intervals as scalars, and the part counts (static)."""

    D: jax.Array  # (6,) bound of |d_i(t)|
    offset_max: jax.Array  # (6,)
    step_amp_max: jax.Array  # (6,)
    onset_min: jax.Array  # () s
    onset_max: jax.Array  # () s
    step_rise: jax.Array  # () s
    sin_amp_max: jax.Array  # (6,)
    f_min: jax.Array  # () Hz
    f_max: jax.Array  # () Hz
    pwc_max: jax.Array  # (6,)
    pwc_duration: jax.Array  # () s, T / segments
    steps: int = static_field()
    sines: int = static_field()
    segments: int = static_field()


@pytree_dataclass
class Coordinates:
    """One member of the family in normalised coordinates (shapes (6,) or (6, count))."""

    offset: jax.Array  # [-1, 1] x offset_max
    step_amp: jax.Array  # [-1, 1] x step_amp_max
    step_onset: jax.Array  # [0, 1] across [onset_min, onset_max]
    sin_amp: jax.Array  # [0, 1] x sin_amp_max
    sin_freq: jax.Array  # [0, 1] across [f_min, f_max]
    sin_phase: jax.Array  # cycles, wrapped to [0, 1)
    pwc_values: jax.Array  # [-1, 1] x pwc_max


_SIGNED = ("offset", "step_amp", "pwc_values")


def to_disturbance(x: Coordinates, b: Bounds) -> Disturbance:
    """The :class:`~jaxquad.model.disturbance.Disturbance` of a member (smooth in x)."""
    return Disturbance(
        offset=x.offset * b.offset_max,
        step_amp=x.step_amp * b.step_amp_max[:, None],
        step_onset=b.onset_min + x.step_onset * (b.onset_max - b.onset_min),
        step_rise=jnp.broadcast_to(b.step_rise, x.step_amp.shape),
        sin_amp=x.sin_amp * b.sin_amp_max[:, None],
        sin_omega=2.0 * jnp.pi * (b.f_min + x.sin_freq * (b.f_max - b.f_min)),
        sin_phase=2.0 * jnp.pi * x.sin_phase,
        pwc_values=x.pwc_values * b.pwc_max[:, None],
        pwc_duration=b.pwc_duration,
    )


def total_bound(x: Coordinates, b: Bounds) -> jax.Array:
    """g_i, the bound on sup_t |d_i(t)| of a member, (6,) in channel units."""
    g = b.offset_max * jnp.abs(x.offset)
    g = g + b.step_amp_max * jnp.sum(jnp.abs(x.step_amp), axis=1)
    g = g + b.sin_amp_max * jnp.sum(jnp.abs(x.sin_amp), axis=1)
    if b.segments:
        g = g + b.pwc_max * jnp.max(jnp.abs(x.pwc_values), axis=1)
    return g


def _linf_level(values: jax.Array, mass: jax.Array) -> jax.Array:
    """tau >= 0 with sum_j (|v_j| - tau)_+ = mass per row (the clip level of the prox of
    mass * max_j |v_j|); values (6, K), mass (6,)."""
    s = -jnp.sort(-jnp.abs(values), axis=1)
    count = jnp.arange(1, values.shape[1] + 1, dtype=values.dtype)
    levels = (jnp.cumsum(s, axis=1) - mass[:, None]) / count[None, :]
    rho = jnp.sum(s > levels, axis=1)
    level = jnp.take_along_axis(levels, jnp.maximum(rho - 1, 0)[:, None], axis=1)[:, 0]
    return jnp.maximum(jnp.where(rho > 0, level, s[:, 0]), 0.0)


def _shrink(z: Coordinates, b: Bounds, mu: jax.Array) -> Coordinates:
    """The prox of mu_i g_i plus the box at z: soft-thresholded amplitudes clipped to the box,
    and the piecewise-constant values clipped to a common level."""

    def soft(v: jax.Array, weight: jax.Array, low: float) -> jax.Array:
        t = (mu * weight).reshape((6,) + (1,) * (v.ndim - 1))
        return jnp.clip(jnp.sign(v) * jnp.maximum(jnp.abs(v) - t, 0.0), low, 1.0)

    pwc = z.pwc_values
    if b.segments:
        level = jnp.minimum(_linf_level(pwc, mu * b.pwc_max), 1.0)[:, None]
        pwc = jnp.clip(pwc, -level, level)
    return replace(
        z,
        offset=soft(z.offset, b.offset_max, -1.0),
        step_amp=soft(z.step_amp, b.step_amp_max, -1.0),
        sin_amp=soft(z.sin_amp, b.sin_amp_max, 0.0),
        pwc_values=pwc,
    )


def project(z: Coordinates, b: Bounds) -> Coordinates:
    """Euclidean projection onto the family (box and g_i <= D_i, phases wrapped): the
    multiplier mu_i of g_i <= D_i is found by bisection, keeping the feasible end. Each
    channel's bounds are first divided by its largest part bound (the set is the same), so the
    multiplier's bracket stays finite and reaches every threshold even for a bound near the
    smallest float."""
    scale = jnp.maximum(jnp.maximum(b.offset_max, b.step_amp_max), jnp.maximum(b.sin_amp_max, b.pwc_max))
    scale = jnp.where(scale > 0, scale, 1.0)
    b = replace(b, **{k: getattr(b, k) / scale for k in ("D", "offset_max", "step_amp_max", "sin_amp_max", "pwc_max")})
    phase = jnp.mod(z.sin_phase, 1.0)  # can round to 1.0 just below a whole number
    z = replace(
        z,
        step_onset=jnp.clip(z.step_onset, 0.0, 1.0),
        sin_freq=jnp.clip(z.sin_freq, 0.0, 1.0),
        sin_phase=jnp.where(phase < 1.0, phase, 0.0),
    )

    def ratio(v: jax.Array, weight: jax.Array) -> jax.Array:
        w = weight.reshape((6,) + (1,) * (v.ndim - 1))
        r = jnp.where(w > 0, jnp.abs(v) / jnp.where(w > 0, w, 1.0), 0.0)
        return r.reshape(6, -1).max(axis=1, initial=0.0)

    pwc_ratio = jnp.sum(jnp.abs(z.pwc_values), axis=1) / jnp.where(b.pwc_max > 0, b.pwc_max, 1.0)
    top = jnp.maximum(
        jnp.maximum(ratio(z.offset, b.offset_max), ratio(z.step_amp, b.step_amp_max)),
        jnp.maximum(ratio(z.sin_amp, b.sin_amp_max), pwc_ratio),
    )
    top = jnp.minimum(top, jnp.finfo(top.dtype).max / 16)  # a bound near the smallest float: mu * bound stays finite

    def halve(_, interval):
        low, high = interval
        mid = 0.5 * (low + high)
        feasible = total_bound(_shrink(z, b, mid), b) <= b.D
        return jnp.where(feasible, low, mid), jnp.where(feasible, mid, high)

    zero = jnp.zeros_like(b.D)
    boxed = _shrink(z, b, zero)
    _, mu = jax.lax.fori_loop(0, BISECTION_STEPS, halve, (zero, top + 1.0))
    mu = jnp.where(total_bound(boxed, b) <= b.D, zero, mu)
    return _shrink(z, b, mu)


def sample(key: jax.Array, b: Bounds) -> Coordinates:
    """A random member: every coordinate uniform over its box, then projected."""
    dtype = b.D.dtype
    shapes = {
        "offset": (6,),
        "step_amp": (6, b.steps),
        "step_onset": (6, b.steps),
        "sin_amp": (6, b.sines),
        "sin_freq": (6, b.sines),
        "sin_phase": (6, b.sines),
        "pwc_values": (6, b.segments),
    }
    keys = jax.random.split(key, len(shapes))
    drawn = {
        name: jax.random.uniform(k, shape, dtype, -1.0 if name in _SIGNED else 0.0, 1.0)
        for k, (name, shape) in zip(keys, shapes.items(), strict=True)
    }
    return project(Coordinates(**drawn), b)
