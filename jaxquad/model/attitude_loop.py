"""The attitude loop (30)-(41): desired attitude from the saturated virtual input, DO,
auxiliary system, sliding-mode torques, torque clip, and adaptive estimates bhat of b = l/J."""

from __future__ import annotations

import jax

from jaxquad import _fastmath as fastmath
from jaxquad._broadcast import stack
from jaxquad._pytree import parameter, pytree_dataclass
from jaxquad.model import adaptive_law, auxiliary, observer, sliding_mode
from jaxquad.model.adaptive_law import EstimateBounds
from jaxquad.model.plant import PlantState, euler_coupling
from jaxquad.model.saturation import Limits, saturate_torque
from jaxquad.model.switches import Switches


@pytree_dataclass
class AttitudeGains:
    """Table 2, attitude loop, (3,) each per axis phi, theta, psi: lam, alpha, c, h3, h4, gamma, o;
    each bounded by the stability conditions (44)."""

    lam: jax.Array = parameter(shape=(3,), gt=0.5, why="stability condition lambda - 1/2 > 0 of (44)", equation="(31)")
    alpha: jax.Array = parameter(shape=(3,), gt=0.5, why="stability condition alpha - 1/2 > 0 of (44)", equation="(38)")
    c: jax.Array = parameter(shape=(3,), gt=0.0, why="sliding surface (36)", equation="(36)")
    h3: jax.Array = parameter(shape=(3,), gt=0.0, why="stability condition h3 > 0 of (44)", equation="(35)")
    h4: jax.Array = parameter(shape=(3,), gt=0.5, why="stability condition h4 - 1/2 > 0 of (44)", equation="(35)")
    gamma: jax.Array = parameter(shape=(3,), gt=0.0, why="adaptive law (40)", equation="(40)")
    o: jax.Array = parameter(shape=(3,), gt=0.0, why="stability condition o_i > 0 of (44)", equation="(40)")


@pytree_dataclass
class AttitudeState:
    """DO state z_att (rad/s^2), auxiliary beta3 (rad), beta4 (rad/s), estimates bhat of l/J (1/(kg m))."""

    z: jax.Array
    beta3: jax.Array
    beta4: jax.Array
    bhat: jax.Array


@pytree_dataclass
class AttitudeOutput:
    """U_att before the clip (N m), u_att applied (N m), du_att, whether a torque was clipped,
    dhat_att (rad/s^2) and sigma_att."""

    U: jax.Array
    u: jax.Array
    du: jax.Array
    clipped: jax.Array
    dhat: jax.Array
    sigma: jax.Array


def desired_attitude(u_pos: jax.Array, psi_d: jax.Array) -> jax.Array:
    """(30): (phi_c, theta_c, psi_d) (rad) from the saturated virtual input u_pos (u_z > 0)."""
    s, c = fastmath.sincos(psi_d)
    theta = fastmath.arctan((u_pos[0] * c + u_pos[1] * s) / u_pos[2])
    phi = fastmath.arctan(fastmath.cos(theta) * (u_pos[0] * s - u_pos[1] * c) / u_pos[2])
    return stack([phi, theta, psi_d])


def control(
    state: AttitudeState,
    plant: PlantState,
    xi_d: tuple[jax.Array, jax.Array, jax.Array],
    gains: AttitudeGains,
    limits: Limits,
    bounds: EstimateBounds,
    *,
    J_nominal: jax.Array,
    switches: Switches,
) -> tuple[AttitudeState, AttitudeOutput]:
    """Controller state derivative and outputs for the filtered reference xi_d = (xi_d,
    xi_d_dot, xi_d_ddot); the Coriolis terms f_att use the nominal inertia (docs/model.md §1)."""
    f = euler_coupling(plant.omega, J_nominal)
    dhat = observer.estimate(state.z, gains.lam, plant.omega)
    beta3_dot = auxiliary.first_rate(state.beta3, state.beta4, gains.h3)
    aux = sliding_mode.Auxiliary(beta_a=state.beta3, beta_b=state.beta4, beta_a_dot=beta3_dot)
    law = sliding_mode.LawGains(c=gains.c, alpha=gains.alpha, h_a=gains.h3, h_b=gains.h4)
    e, e_dot = sliding_mode.tracking_error(x=plant.eta, x_dot=plant.omega, x_d=xi_d[0], x_d_dot=xi_d[1], aux=aux)
    sigma = sliding_mode.surface(e, e_dot, gains.c)
    U = sliding_mode.control(
        law,
        aux,
        inverse_gain=1.0 / state.bhat,
        e_dot=e_dot,
        sigma=sigma,
        f=f,
        x_d_ddot=xi_d[2],
        dhat=switches.do * dhat,
    )
    u, du, clipped = saturate_torque(U, limits)
    bhat_rate = adaptive_law.rate(
        state.bhat,
        sigma_u=sigma * u,
        beta_du=state.beta4 * du,
        gamma=gains.gamma,
        o=gains.o,
        lower=bounds.bhat_min,
        upper=bounds.bhat_max,
    )
    state_dot = AttitudeState(
        z=observer.derivative(state.z, gains.lam, plant.omega, f, state.bhat * u),
        beta3=beta3_dot,
        beta4=auxiliary.second_rate(state.beta3, state.beta4, gains.h4, switches.aux * state.bhat * du),
        bhat=switches.adapt * bhat_rate,
    )
    return state_dot, AttitudeOutput(U=U, u=u, du=du, clipped=clipped, dhat=dhat, sigma=sigma)
