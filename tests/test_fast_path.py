"""The fast path (``jq.simulate_batch``: flat state, stage inputs carried, batch-minor layout,
split over devices) gives the float64 metrics of the straightforward closed loop
(benchmarks/straightforward.py: ``jax.vmap`` of an RK4 scan on the ``State`` pytree) to 1e-12."""

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import straightforward  # noqa: E402

HORIZON = jq.Horizon(0.3, 1e-3)


def _batch(scenario: str):
    """Eight runs: sampled mass, inertia and disturbance offsets and steps, one under the paper
    preset, and one with a blow-up bound its states cross (so it is frozen within the run)."""
    rng = np.random.default_rng(1)
    base = jq.make("default", scenario)
    samples = []
    for i in range(8):
        p = jq.make("paper", scenario) if i == 6 else base
        p = jq.set_path(p, "plant.m", jnp.asarray(2.0 * rng.uniform(0.8, 1.2)))
        p = jq.set_path(p, "plant.J", p.plant.J * jnp.asarray(rng.uniform(0.8, 1.2, 3)))
        p = jq.set_path(p, "disturbance.offset", jnp.asarray(rng.uniform(-2.0, 2.0, 6)))
        p = jq.set_path(p, "disturbance.step_onset", p.disturbance.step_onset * 0.1)  # steps inside 0.3 s
        if i == 7:
            p = jq.set_path(p, "thresholds.blowup", jnp.asarray(14.0))
        samples.append(p)
    return jq.stack(samples)


@pytest.mark.parametrize("scenario", jq.SCENARIOS)
def test_fast_path_equals_straightforward_float64(scenario):
    params, axes = _batch(scenario)
    fast = jq.simulate_batch(params, axes, HORIZON)
    slow = straightforward.simulate_batch(params, axes, HORIZON)
    assert bool(fast.blowup[7]) and not bool(jnp.any(fast.blowup[:7]))  # the frozen sample is exercised
    for name, a, b in zip(fast.__dataclass_fields__, jax.tree.leaves(fast), jax.tree.leaves(slow), strict=True):
        assert a.shape == b.shape, name
        assert a.dtype == b.dtype == (jnp.bool_ if a.dtype == jnp.bool_ else jnp.float64), name
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=0.0, err_msg=name)
