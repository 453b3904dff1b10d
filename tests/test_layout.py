"""The batch-minor layout (batch as trailing axes, no vmap) gives the numbers vmap gives."""

import jax
import jax.numpy as jnp
import numpy as np

import jaxquad as jq
from jaxquad.sim import layout, rollout


def test_batch_minor_layout_equals_vmap():
    base = jq.make("default", "B")
    samples = [
        jq.set_path(jq.set_path(base, "plant.m", jnp.asarray(m)), "gains.attitude.c", jnp.full(3, c))
        for m, c in ((1.8, 4.0), (2.0, 5.0), (2.3, 6.5))
    ]
    batch, axes = jq.stack(samples)
    horizon = jq.Horizon(2.0, 1e-3)
    by_vmap = jq.simulate_batch(batch, axes, horizon)
    with jax.numpy_rank_promotion("allow"):
        minor = jax.jit(lambda p: rollout.metrics_rollout(layout.to_batch_minor(p, axes), horizon, (3,)))(batch)
    for a, b in zip(jax.tree.leaves(layout.metrics_to_batch_major(minor, 3)), jax.tree.leaves(by_vmap), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-14)
