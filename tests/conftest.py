"""Strict JAX for the whole suite: float64 available, no implicit rank or dtype promotion."""

import jax
import pytest

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update("jax_numpy_dtype_promotion", "strict")


@pytest.fixture(scope="session")
def horizon20():
    import jaxquad as jq

    return jq.Horizon(20.0, 1e-3)
