"""The position loop (13)-(23): DO, auxiliary system, sliding-mode virtual input, its
saturation, and the adaptive estimate ghat of g_pos = 1/m."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxquad._broadcast import component_sum
from jaxquad._pytree import parameter, pytree_dataclass
from jaxquad.model import adaptive_law, auxiliary, observer, sliding_mode
from jaxquad.model.adaptive_law import EstimateBounds
from jaxquad.model.plant import PlantState
from jaxquad.model.reference import RefSample
from jaxquad.model.saturation import Limits, VirtualInput, saturate_virtual_input
from jaxquad.model.switches import Switches


@pytree_dataclass
class PositionGains:
    """Table 2, position loop: lam, alpha, c, h1, h2 (3,) per axis x, y, z; gamma, o scalars (gamma1,
    o1); each bounded by the stability conditions (28)."""

    lam: jax.Array = parameter(shape=(3,), gt=0.5, why="stability condition lambda - 1/2 > 0 of (28)", equation="(13)")
    alpha: jax.Array = parameter(shape=(3,), gt=0.5, why="stability condition alpha - 1/2 > 0 of (28)", equation="(21)")
    c: jax.Array = parameter(shape=(3,), gt=0.0, why="sliding surface (18)", equation="(18)")
    h1: jax.Array = parameter(shape=(3,), gt=0.0, why="stability condition h1 > 0 of (28)", equation="(17)")
    h2: jax.Array = parameter(shape=(3,), gt=0.5, why="stability condition h2 - 1/2 > 0 of (28)", equation="(17)")
    gamma: jax.Array = parameter(shape=(), gt=0.0, why="adaptive law (23)", equation="(23)")
    o: jax.Array = parameter(shape=(), gt=0.0, why="stability condition o1 > 0 of (28)", equation="(23)")


@pytree_dataclass
class PositionState:
    """DO state z_pos (m/s^2), auxiliary states beta1 (m), beta2 (m/s), estimate ghat of 1/m (1/kg)."""

    z: jax.Array
    beta1: jax.Array
    beta2: jax.Array
    ghat: jax.Array


@pytree_dataclass
class PositionOutput:
    """The loop's signals at one instant: U_pos (N), the saturation, dhat_pos, sigma_pos."""

    U: jax.Array
    sat: VirtualInput
    dhat: jax.Array
    sigma: jax.Array


def gravity_term(g: jax.Array) -> jax.Array:
    """f_pos = (0, 0, -g) of (3) (m/s^2)."""
    return jnp.stack([jnp.zeros_like(g), jnp.zeros_like(g), -g])


def control(
    state: PositionState,
    plant: PlantState,
    ref: RefSample,
    gains: PositionGains,
    limits: Limits,
    bounds: EstimateBounds,
    *,
    g: jax.Array,
    switches: Switches,
) -> tuple[PositionState, PositionOutput]:
    """Controller state derivative and outputs for gravity g (m/s^2); the ``switches`` (1 = on,
    0 = off) remove the DO, the auxiliary system or adaptation for ablations."""
    f = gravity_term(g)
    dhat = observer.estimate(state.z, gains.lam, plant.v)
    beta1_dot = auxiliary.first_rate(state.beta1, state.beta2, gains.h1)
    aux = sliding_mode.Auxiliary(beta_a=state.beta1, beta_b=state.beta2, beta_a_dot=beta1_dot)
    law = sliding_mode.LawGains(c=gains.c, alpha=gains.alpha, h_a=gains.h1, h_b=gains.h2)
    e, e_dot = sliding_mode.tracking_error(x=plant.p, x_dot=plant.v, x_d=ref.p, x_d_dot=ref.v, aux=aux)
    sigma = sliding_mode.surface(e, e_dot, gains.c)
    U = sliding_mode.control(
        law, aux, inverse_gain=1.0 / state.ghat, e_dot=e_dot, sigma=sigma, f=f, x_d_ddot=ref.a, dhat=switches.do * dhat
    )
    sat = saturate_virtual_input(U, limits)
    sigma_u, beta_du = component_sum(sigma * sat.u), component_sum(state.beta2 * sat.du)
    ghat_rate = adaptive_law.rate(
        state.ghat,
        sigma_u=sigma_u,
        beta_du=beta_du,
        gamma=gains.gamma,
        o=gains.o,
        lower=bounds.ghat_min,
        upper=bounds.ghat_max,
    )
    state_dot = PositionState(
        z=observer.derivative(state.z, gains.lam, plant.v, f, state.ghat * sat.u),
        beta1=beta1_dot,
        beta2=auxiliary.second_rate(state.beta1, state.beta2, gains.h2, switches.aux * state.ghat * sat.du),
        ghat=switches.adapt * ghat_rate,
    )
    return state_dot, PositionOutput(U=U, sat=sat, dhat=dhat, sigma=sigma)
