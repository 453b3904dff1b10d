"""Fixed-step classical RK4 on pytrees (docs/model.md §7)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import jax

Y = TypeVar("Y")
U = TypeVar("U")


def _axpy(a: jax.Array, x: Any, y: Y) -> Y:
    return jax.tree.map(lambda xi, yi: yi + a * xi, x, y)


def rk4_step(f: Callable[[jax.Array, Y], tuple[Y, Any]], t: jax.Array, dt: jax.Array, y: Y) -> tuple[Y, Any]:
    """One RK4 step of y' = f(t, y) from t to t + dt, stages at t, t + dt/2, t + dt.

    ``f`` returns (y', aux); the aux of the first stage (the signals at (t, y)) is returned.
    """
    return rk4_step_inputs(f, (t, t + 0.5 * dt, t + dt), dt, y)


def rk4_step_inputs(f: Callable[[U, Y], tuple[Y, Any]], inputs: tuple[U, U, U], dt: jax.Array, y: Y) -> tuple[Y, Any]:
    """The same step for y' = f(u(t), y) with the input u given at the stage times t, t + dt/2
    and t + dt (``inputs``; the two middle stages share u(t + dt/2))."""
    u0, u_half, u1 = inputs
    k1, aux = f(u0, y)
    k2, _ = f(u_half, _axpy(0.5 * dt, k1, y))
    k3, _ = f(u_half, _axpy(0.5 * dt, k2, y))
    k4, _ = f(u1, _axpy(dt, k3, y))
    increment = jax.tree.map(lambda a, b, c, d: (a + 2.0 * (b + c) + d) * (dt / 6.0), k1, k2, k3, k4)
    return jax.tree.map(lambda yi, di: yi + di, y, increment), aux
