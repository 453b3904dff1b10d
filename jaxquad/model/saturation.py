"""Input limits: the virtual-input saturation of the position loop (docs/model.md §4) and the
torque clip of the attitude loop (docs/model.md §5)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad._broadcast import component_any, component_sum
from jaxquad._pytree import parameter, pytree_dataclass


@pytree_dataclass
class Limits:
    """Actuator limits (Section 4 of the paper) and the controller's saturation design."""

    thrust_min: jax.Array = parameter(unit="N", ge=0.0, equation="(30)")
    thrust_max: jax.Array = parameter(unit="N", above="thrust_min", equation="(30)")
    tau_min: jax.Array = parameter(unit="N m", shape=(3,))
    tau_max: jax.Array = parameter(unit="N m", shape=(3,), above="tau_min")
    tilt_max: jax.Array = parameter(unit="rad", gt=0.0, le=np.pi / 2, why="pi/2 = no cap")
    uz_min: jax.Array = parameter(unit="N", gt=0.0)  # floor of the vertical virtual input
    # clips of du_pos (the finite-energy bound after (17)) and du_att
    nu_pos: jax.Array = parameter(unit="N", shape=(3,), gt=0.0, infinite=True, why="inf = no clip", equation="(17)")
    nu_att: jax.Array = parameter(unit="N m", shape=(3,), gt=0.0, infinite=True, why="inf = no clip", equation="(35)")


@pytree_dataclass
class VirtualInput:
    """The saturated virtual input u_pos (N), the thrust sent to the plant (N), du_pos (N) and
    which limit acted."""

    u: jax.Array
    thrust: jax.Array
    du: jax.Array
    thrust_clipped: jax.Array
    tilt_capped: jax.Array
    uz_raised: jax.Array


def saturate_virtual_input(U: jax.Array, limits: Limits) -> VirtualInput:
    """docs/model.md §4: U_z floored at uz_min, the horizontal part capped at tan(tilt_max) U_z,
    the thrust |Ubar| clipped to [thrust_min, thrust_max] (30), du_pos clipped to nu_pos (17)."""
    horizontal, vertical = jnp.split(U, [2])  # one split: its transpose is one concatenate, not a pad per slice
    uz = vertical[0]
    uz_bar = jnp.maximum(uz, limits.uz_min)
    norm_sq = component_sum(horizontal**2)
    nonzero = norm_sq > 0
    norm = jnp.sqrt(jnp.where(nonzero, norm_sq, 1.0))  # guarded: no NaN in value or gradient
    no_cap = limits.tilt_max >= jnp.pi / 2
    capacity = jnp.tan(jnp.where(no_cap, 0.0, limits.tilt_max)) * uz_bar
    tilt_capped = nonzero & ~no_cap & (norm > capacity)
    scale = jnp.where(tilt_capped, capacity / norm, 1.0)
    u_bar = jnp.concatenate([horizontal * scale, uz_bar[None]])
    thrust_bar = jnp.sqrt(component_sum(u_bar**2))
    thrust = jnp.clip(thrust_bar, limits.thrust_min, limits.thrust_max)
    u = (thrust / thrust_bar) * u_bar
    return VirtualInput(
        u=u,
        thrust=thrust,
        du=jnp.clip(u - U, -limits.nu_pos, limits.nu_pos),
        thrust_clipped=(thrust_bar > limits.thrust_max) | (thrust_bar < limits.thrust_min),
        tilt_capped=tilt_capped,
        uz_raised=uz < limits.uz_min,
    )


def saturate_torque(U: jax.Array, limits: Limits) -> tuple[jax.Array, jax.Array, jax.Array]:
    """docs/model.md §5: u_att = clip(U_att, tau_min, tau_max), du_att clipped to nu_att;
    returns (u_att, du_att, any torque clipped)."""
    u = jnp.clip(U, limits.tau_min, limits.tau_max)
    clipped = component_any((U > limits.tau_max) | (U < limits.tau_min))
    return u, jnp.clip(u - U, -limits.nu_att, limits.nu_att), clipped
