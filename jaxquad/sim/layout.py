"""Batch-minor layout: a batch as trailing axes of every leaf, run without ``vmap``.

Every core function takes components on the leading axes (a vector is (3,), a per-channel
array (6, K)) and broadcasts over whatever trailing axes the parameters carry. Putting the
batch last makes each component a contiguous (B,) row, so XLA fuses each step into loops
over contiguous memory; ``vmap`` (batch first) gives the same numbers. :func:`batch_metrics`
is the whole round trip, used by every batched entry point (``jq.simulate_batch``, the tuner,
the attack).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from jaxquad.model.params import Params
from jaxquad.sim.metrics import Metrics
from jaxquad.sim.rollout import Horizon, metrics_rollout


def batch_metrics(params: Params, in_axes: Any, horizon: Horizon, **options: Any) -> Metrics:
    """``metrics_rollout(..., **options)`` of a batch (batched leaves with a leading axis where
    ``in_axes`` is 0), run batch-minor; metrics with a leading batch axis, as ``vmap`` gives."""
    size = batch_size(params, in_axes)
    with jax.numpy_rank_promotion("allow"):  # shared (..., 1) leaves broadcast against (..., B)
        minor = to_batch_minor(params, in_axes)
        return metrics_to_batch_major(metrics_rollout(minor, horizon, (size,), **options), size)


def batch_size(params: Params, in_axes: Any) -> int:
    """The common length of the batched leaves' batch axis (1 when none is batched)."""
    pairs = zip(jax.tree.leaves(params), axes_leaves(in_axes), strict=True)
    sizes = {x.shape[a] for x, a in pairs if a is not None}
    if len(sizes) > 1:
        raise ValueError(f"in_axes: the batched leaves have leading axes of different lengths {sorted(sizes)}")
    return sizes.pop() if sizes else 1


def to_batch_minor(params: Params, in_axes: Any) -> Params:
    """Move the batch axis of batched leaves (``in_axes`` 0) last; give shared leaves a
    trailing axis of 1 so they broadcast against the batch."""

    def move(x: jax.Array, axis: int | None) -> jax.Array:
        return x[..., None] if axis is None else jnp.moveaxis(x, axis, -1)

    leaves = [move(x, a) for x, a in zip(jax.tree.leaves(params), axes_leaves(in_axes), strict=True)]
    return jax.tree.unflatten(jax.tree.structure(params), leaves)


def metrics_to_batch_major(metrics: Metrics, size: int) -> Metrics:
    """(..., B) leaves of a batch-minor run to (B, ...), as ``vmap`` returns them (a leaf
    that depends on shared parameters only, such as kappa, is broadcast to the batch)."""
    return jax.tree.map(lambda x: jnp.moveaxis(jnp.broadcast_to(x, x.shape[:-1] + (size,)), -1, 0), metrics)


def axes_leaves(in_axes: Any) -> list[int | None]:
    """The leaves of an ``in_axes`` pytree (0 or None), None included."""
    return jax.tree.leaves(in_axes, is_leaf=lambda x: x is None)
