"""Component-axis helpers for arrays whose trailing batch axes may differ (shared (1,) against
batched (B,)); components lead (see :mod:`jaxquad.sim.layout`).

The reductions over the few leading components are unrolled (x[0] + x[1] + ...): XLA fuses them
into the surrounding elementwise arithmetic, where a reduction would be a kernel of its own.
"""

import functools
import operator
from collections.abc import Sequence

import jax
import jax.numpy as jnp


def stack(arrays: Sequence[jax.Array]) -> jax.Array:
    """``jnp.stack`` along a new leading component axis, after broadcasting the parts."""
    return jnp.stack(jnp.broadcast_arrays(*arrays))


def component_sum(x: jax.Array) -> jax.Array:
    """Sum over the leading (component) axis, e.g. a dot product ``component_sum(a * b)``."""
    return functools.reduce(operator.add, jnp.unstack(x))


def component_max(x: jax.Array) -> jax.Array:
    """Maximum over the leading (component) axis."""
    return functools.reduce(jnp.maximum, jnp.unstack(x))


def component_any(x: jax.Array) -> jax.Array:
    """Logical or over the leading (component) axis."""
    return functools.reduce(operator.or_, jnp.unstack(x))
