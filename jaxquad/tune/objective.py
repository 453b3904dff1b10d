"""The tuning objective: a per-sample tracking cost that sees what makes samples fail, and
its mean (or CVaR) over a batch of sampled plants, disturbances and scenarios.

Per sample, from the metrics accumulated inside the scan (jaxquad.sim.metrics):

    J = w_track pos_rmse^2 + w_late pos_rmse_late^2 + w_ultimate pos_ultimate_smooth
        + w_yaw yaw_rmse^2 + w_saturation (du_pos_rms^2 + du_att_rms^2)
        + w_divergence softplus((pos_max - divergence_start) / divergence_width)

``pos_rmse_late`` and ``pos_ultimate_smooth`` cover the ultimate window (the last 5 s),
where limit cycles live; the whole-run term keeps the climb honest; the saturation term
is the smooth counterpart of sat_fraction; the last term rises smoothly as a sample heads
for divergence.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from jaxquad._pytree import pytree_dataclass, replace
from jaxquad.model.params import Gains, Params
from jaxquad.sim.compiled import simulate_batch
from jaxquad.sim.metrics import Metrics
from jaxquad.sim.rollout import Horizon


@pytree_dataclass
class Weights:
    """Weights of the per-sample cost (units: 1/m^2, 1/m, 1/rad^2, 1/N^2) and the divergence
    penalty's start and width (m)."""

    track: jax.Array
    late: jax.Array
    ultimate: jax.Array
    yaw: jax.Array
    saturation: jax.Array
    divergence: jax.Array
    divergence_start: jax.Array
    divergence_width: jax.Array


def sample_cost(m: Metrics, w: Weights) -> jax.Array:
    """J of one sample (or a batch, elementwise)."""
    return (
        w.track * m.pos_rmse**2
        + w.late * m.pos_rmse_late**2
        + w.ultimate * m.pos_ultimate_smooth
        + w.yaw * m.yaw_rmse**2
        + w.saturation * (m.du_pos_rms**2 + m.du_att_rms**2)
        + w.divergence * jax.nn.softplus((m.pos_max - w.divergence_start) / w.divergence_width)
    )


def aggregate(costs: jax.Array, cvar: float) -> jax.Array:
    """The mean of the costs, or with ``cvar`` in (0, 1) the mean of the worst fraction (CVaR)."""
    if cvar <= 0:
        return jnp.mean(costs)
    k = max(1, int(round(cvar * costs.shape[0])))
    return jnp.mean(jax.lax.top_k(costs, k)[0])


def batch_metrics(
    gains: Gains,
    params: Params,
    in_axes: Any,
    horizon: Horizon,
    truncate: float = 0.0,
    gains_axis: int | None = None,
) -> Metrics:
    """Metrics of a batch of samples (leading axis where ``in_axes`` is 0) flown with ``gains``:
    shared (unbatched), or with ``gains_axis`` = 0 one gain set per sample on a leading axis
    (``jq.simulate_batch``, whose gradient is the discrete adjoint)."""
    axes = replace(in_axes, gains=jax.tree.map(lambda _: gains_axis, gains))
    return simulate_batch(replace(params, gains=gains), axes, horizon, truncate=truncate)


def objective(
    gains: Gains,
    params: Params,
    in_axes: Any,
    weights: Weights,
    horizon: Horizon,
    cvar: float,
    truncate: float = 0.0,
) -> tuple[jax.Array, Metrics]:
    """(aggregate cost, per-sample metrics) of ``gains`` over the batch ``params``; ``truncate``
    (s) as in :func:`jaxquad.sim.rollout.metrics_rollout`."""
    m = batch_metrics(gains, params, in_axes, horizon, truncate)
    return aggregate(sample_cost(m, weights), cvar), m
