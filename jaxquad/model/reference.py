"""Reference trajectories t -> (p_d, psi_d) with the exact derivatives the position loop needs.

Two kinds: :class:`SinusoidReference`, a parametric family (offset + rate t + sinusoids per
axis) that holds both scenarios of the paper with analytic derivatives and batchable
parameters; and :class:`FunctionReference`, any JAX function of t supplied by the user,
differentiated by forward-mode autodiff.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad._pytree import pytree_dataclass, static_field


@pytree_dataclass
class RefSample:
    """The reference at one instant: p_d (m), p_d_dot (m/s), p_d_ddot (m/s^2), psi_d (rad)."""

    p: jax.Array
    v: jax.Array
    a: jax.Array
    psi: jax.Array


@pytree_dataclass
class SinusoidReference:
    """p_d,i(t) = offset_i + rate_i t + sum_k amp_ik sin(omega_ik t + phase_ik); psi_d = yaw.

    offset (3,) m, rate (3,) m/s, amp/omega/phase (3, K) in m, rad/s, rad; yaw () rad.
    """

    offset: jax.Array
    rate: jax.Array
    amp: jax.Array
    omega: jax.Array
    phase: jax.Array
    yaw: jax.Array

    def __call__(self, t: jax.Array) -> RefSample:
        arg = self.omega * t + self.phase
        s, c = jnp.sin(arg), jnp.cos(arg)
        return RefSample(
            p=self.offset + self.rate * t + jnp.sum(self.amp * s, axis=1),
            v=self.rate + jnp.sum(self.amp * self.omega * c, axis=1),
            a=-jnp.sum(self.amp * self.omega**2 * s, axis=1),
            psi=self.yaw,
        )


@pytree_dataclass
class FunctionReference:
    """A user reference ``fn(t) -> (p_d (3,), psi_d ())``, pure JAX; derivatives by jvp in t."""

    fn: Callable[[jax.Array], tuple[jax.Array, jax.Array]] = static_field()

    def __call__(self, t: jax.Array) -> RefSample:
        def position(s: jax.Array) -> jax.Array:
            return self.fn(s)[0]

        def velocity(s: jax.Array) -> jax.Array:
            return jax.jvp(position, (s,), (jnp.ones_like(s),))[1]

        p, v = jax.jvp(position, (t,), (jnp.ones_like(t),))
        _, a = jax.jvp(velocity, (t,), (jnp.ones_like(t),))
        return RefSample(p=p, v=v, a=a, psi=self.fn(t)[1])


Reference = SinusoidReference | FunctionReference

# R_b of (50), taken literally as printed (docs/model.md §2).
R_B = np.array(
    [
        [1.0, 0.0, 0.0],
        [0.0, np.sin(np.pi / 20), np.cos(np.pi / 20)],
        [0.0, -np.cos(np.pi / 20), np.sin(np.pi / 20)],
    ]
)


def scenario_a(dtype: jnp.dtype = jnp.float64) -> SinusoidReference:
    """Section 4.A: p_d = (0.5 cos 0.5t, 0.5 sin 0.5t, 2 + 0.1t), psi_d = pi/4."""
    amp = np.array([[0.5, 0.0], [0.5, 0.0], [0.0, 0.0]])
    omega = np.array([[0.5, 0.0], [0.5, 0.0], [0.0, 0.0]])
    phase = np.array([[np.pi / 2, 0.0], [0.0, 0.0], [0.0, 0.0]])
    return _sinusoid([0.0, 0.0, 2.0], [0.0, 0.0, 0.1], amp, omega, phase, np.pi / 4, dtype)


def scenario_b(dtype: jnp.dtype = jnp.float64) -> SinusoidReference:
    """(49)-(50): p_d = R_b (1.2 cos 0.6t sin 0.6t, 1.2 sin 0.6t, 1.2), psi_d = pi/4.

    1.2 cos(0.6t) sin(0.6t) = 0.6 sin(1.2t), so the rotated terms are R_b's columns.
    """
    amp = np.stack([R_B @ [0.6, 0.0, 0.0], R_B @ [0.0, 1.2, 0.0]], axis=-1)
    omega = np.array([[1.2, 0.6]] * 3)
    return _sinusoid(R_B @ [0.0, 0.0, 1.2], [0.0] * 3, amp, omega, np.zeros((3, 2)), np.pi / 4, dtype)


def _sinusoid(offset, rate, amp, omega, phase, yaw, dtype) -> SinusoidReference:
    def arr(x):
        return jnp.asarray(np.asarray(x, dtype=np.float64), dtype=dtype)

    return SinusoidReference(arr(offset), arr(rate), arr(amp), arr(omega), arr(phase), arr(yaw))
