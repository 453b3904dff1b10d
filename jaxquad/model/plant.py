"""The quadrotor plant (1): rigid-body translation and the simplified Euler-angle rotation."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxquad import _fastmath as fastmath
from jaxquad._broadcast import stack
from jaxquad._pytree import parameter, pytree_dataclass


@pytree_dataclass
class Plant:
    """True physical parameters (Table 1, SI units)."""

    m: jax.Array = parameter(unit="kg", gt=0.0, equation="(1)")  # mass
    J: jax.Array = parameter(unit="kg m^2", shape=(3,), gt=0.0, equation="(1)")  # inertias Jx, Jy, Jz
    l: jax.Array = parameter(unit="m", gt=0.0, equation="(1)")  # arm length
    g: jax.Array = parameter(unit="m/s^2", ge=0.0, equation="(1)")  # gravity, also known to the controller


@pytree_dataclass
class PlantState:
    """Plant state of (1): position p (m), velocity v (m/s), Euler angles eta = (phi, theta, psi)
    (rad) and their rates omega = eta_dot (rad/s)."""

    p: jax.Array
    v: jax.Array
    eta: jax.Array
    omega: jax.Array


def thrust_direction(eta: jax.Array) -> jax.Array:
    """R(eta) e3 of (1): the body z axis in the world frame (dimensionless, (3,))."""
    (sphi, cphi), (stheta, ctheta), (spsi, cpsi) = (fastmath.sincos(angle) for angle in jnp.unstack(eta))
    return stack([cphi * stheta * cpsi + sphi * spsi, cphi * stheta * spsi - sphi * cpsi, cphi * ctheta])


def euler_coupling(omega: jax.Array, J: jax.Array) -> jax.Array:
    """Gyroscopic terms of (1)/(5): (theta_dot psi_dot a1, phi_dot psi_dot a2, phi_dot theta_dot a3)
    with a1 = (Jy - Jz)/Jx, a2 = (Jz - Jx)/Jy, a3 = (Jx - Jy)/Jz (rad/s^2, (3,))."""
    (Jx, Jy, Jz), (p, q, r) = jnp.unstack(J), jnp.unstack(omega)
    a = stack([(Jy - Jz) / Jx, (Jz - Jx) / Jy, (Jx - Jy) / Jz])
    return a * stack([q * r, p * r, p * q])


def derivative(state: PlantState, thrust: jax.Array, torque: jax.Array, d: jax.Array, plant: Plant) -> PlantState:
    """Time derivative of (1) for the applied thrust (N), torques (3,) (N m) and the
    disturbance d = (d_pos, d_att) (6,) in accelerations (m/s^2, rad/s^2)."""
    gravity = stack([jnp.zeros_like(plant.g), jnp.zeros_like(plant.g), -plant.g])
    d_pos, d_att = jnp.split(d, 2)
    v_dot = gravity + (thrust / plant.m) * thrust_direction(state.eta) + d_pos
    omega_dot = euler_coupling(state.omega, plant.J) + plant.l * torque / plant.J + d_att
    return PlantState(p=state.v, v=v_dot, eta=state.omega, omega=omega_dot)
