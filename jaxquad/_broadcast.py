"""Stacking components whose trailing batch axes may differ (shared (1,) against batched (B,))."""

from collections.abc import Sequence

import jax
import jax.numpy as jnp


def stack(arrays: Sequence[jax.Array]) -> jax.Array:
    """``jnp.stack`` along a new leading component axis, after broadcasting the parts."""
    return jnp.stack(jnp.broadcast_arrays(*arrays))
