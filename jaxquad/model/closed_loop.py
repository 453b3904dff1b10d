"""The closed loop as one continuous ODE (docs/model.md §7): plant, both loops, command filter.

``derivative(t, state, params)`` returns the 40-state derivative and the controller's signals
at that instant. It is ``field(state, exogenous(t, params), params)``: the signals that depend
on time alone (the reference and the disturbance, Sections 2-3) are computed apart, so a rollout
evaluates them once per instant for a whole batch instead of once per sample and RK4 stage.
``init`` gives the initial state of docs/model.md §7; ``clip_estimates`` is the post-step clip of
the projected estimates.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxquad._pytree import pytree_dataclass, replace
from jaxquad.model import attitude_loop, command_filter, disturbance, plant, position_loop
from jaxquad.model.attitude_loop import AttitudeOutput, AttitudeState
from jaxquad.model.command_filter import FilterState
from jaxquad.model.params import Params
from jaxquad.model.plant import PlantState
from jaxquad.model.position_loop import PositionOutput, PositionState
from jaxquad.model.reference import RefSample


@pytree_dataclass
class State:
    """The 40 states: plant (12), position loop (10), command filter (6), attitude loop (12)."""

    plant: PlantState
    position: PositionState
    filter: FilterState
    attitude: AttitudeState


STATE_SIZE = 40  # values in a State, for memory estimates that must not trace init (tests check it)


@pytree_dataclass
class Outputs:
    """Signals at one instant: the reference, both loops' outputs, the commanded attitude
    alpha = (phi_c, theta_c, psi_d), the filtered xi_d, the true disturbance d and the lumped
    disturbance each DO estimates (d_pos + (thrust R e3 - u_pos)/m; d_att + Coriolis mismatch)."""

    ref: RefSample
    position: PositionOutput
    attitude: AttitudeOutput
    alpha: jax.Array
    xi_d: jax.Array
    d: jax.Array
    d_lumped: jax.Array


def _position_loop(
    position: PositionState, plant_state: PlantState, ref: RefSample, params: Params
) -> tuple[PositionState, PositionOutput]:
    p = params
    return position_loop.control(
        position, plant_state, ref, p.gains.position, p.limits, p.bounds, g=p.plant.g, switches=p.switches
    )


@pytree_dataclass
class Exogenous:
    """The signals at one instant that depend on time only: the reference and the disturbance d (6,)."""

    ref: RefSample
    d: jax.Array


def exogenous(t: jax.Array, params: Params) -> Exogenous:
    """The reference (docs/model.md §2) and the disturbance (Section 3) at time t (s)."""
    return Exogenous(ref=params.reference(t), d=disturbance.evaluate(params.disturbance, t))


def derivative(t: jax.Array, state: State, params: Params) -> tuple[State, Outputs]:
    """The closed-loop vector field at time t (s) and the signals that produce it."""
    return field(state, exogenous(t, params), params)


def field(state: State, exo: Exogenous, params: Params) -> tuple[State, Outputs]:
    """The closed-loop vector field for the time-only signals ``exo``, and the signals that produce it."""
    p = params
    ref, d = exo.ref, exo.d
    g = params.plant.g
    position_dot, pos = _position_loop(state.position, state.plant, ref, params)
    alpha = attitude_loop.desired_attitude(pos.sat.u, ref.psi)
    filter_dot = command_filter.derivative(state.filter, alpha, params.gains.filter)
    xi_d = command_filter.reference(state.filter, filter_dot, params.gains.filter)
    attitude_dot, att = attitude_loop.control(
        state.attitude,
        state.plant,
        xi_d,
        p.gains.attitude,
        p.limits,
        p.bounds,
        J_nominal=p.nominal.J,
        switches=p.switches,
    )
    plant_dot = plant.derivative(state.plant, pos.sat.thrust, att.u, d, params.plant)
    b_true = params.plant.l / params.plant.J
    d_lumped = jnp.concatenate(
        [
            plant_dot.v - position_loop.gravity_term(g) - pos.sat.u / params.plant.m,
            plant_dot.omega - plant.euler_coupling(state.plant.omega, params.nominal.J) - b_true * att.u,
        ]
    )
    outputs = Outputs(ref=ref, position=pos, attitude=att, alpha=alpha, xi_d=xi_d[0], d=d, d_lumped=d_lumped)
    return State(plant_dot, position_dot, filter_dot, attitude_dot), outputs


def init(params: Params, batch: tuple[int, ...] = ()) -> State:
    """docs/model.md §7: plant at ``params.initial``, dhat(0) = 0 (z = -lam * rate), beta = 0,
    estimates from the nominal model, filter at h1(0) = alpha(0), h2(0) = 0; every leaf broadcast
    to the trailing ``batch`` axes (the batch-minor layout of jaxquad.sim.layout; () for one run)."""
    x0 = params.initial
    gains = params.gains
    zeros = jnp.zeros_like(x0.p)
    position = PositionState(z=-gains.position.lam * x0.v, beta1=zeros, beta2=zeros, ghat=1.0 / params.nominal.m)
    attitude = AttitudeState(
        z=-gains.attitude.lam * x0.omega, beta3=zeros, beta4=zeros, bhat=params.nominal.l / params.nominal.J
    )
    ref = params.reference(jnp.zeros_like(params.plant.m))
    _, pos = _position_loop(position, x0, ref, params)
    alpha0 = attitude_loop.desired_attitude(pos.sat.u, ref.psi)
    state = State(plant=x0, position=position, filter=FilterState(h1=alpha0, h2=zeros), attitude=attitude)
    return jax.tree.map(lambda x: jnp.broadcast_to(x, x.shape[: x.ndim - len(batch)] + batch), state)


def clip_estimates(state: State, params: Params) -> State:
    """Clip ghat and bhat to their projection intervals after a step (docs/model.md §4)."""
    b = params.bounds
    return replace(
        state,
        position=replace(state.position, ghat=jnp.clip(state.position.ghat, b.ghat_min, b.ghat_max)),
        attitude=replace(state.attitude, bhat=jnp.clip(state.attitude.bhat, b.bhat_min, b.bhat_max)),
    )
