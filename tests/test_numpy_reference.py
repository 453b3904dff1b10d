"""Agreement with an independent NumPy implementation of docs/model.md (tests/numpy_spec.py,
written from the spec alone): same vector field at random states, same metrics."""

import jax
import jax.numpy as jnp
import numpy as np
import numpy_spec
import pytest
from jax.flatten_util import ravel_pytree

import jaxquad as jq

CASES = [(preset, scenario) for preset in jq.PRESETS for scenario in jq.SCENARIOS]


@pytest.mark.parametrize(("preset", "scenario"), CASES)
def test_initial_state_and_vector_field_agree(preset, scenario):
    p = jq.make(preset, scenario)
    P = numpy_spec.params(preset, scenario)
    x0, unravel = ravel_pytree(jq.init(p))
    np.testing.assert_allclose(numpy_spec.initial_state(P, 1)[0], x0, rtol=1e-14, atol=1e-14)
    rng = np.random.default_rng(0)
    scale = np.concatenate([np.full(12, 0.5), np.full(10, 0.3), np.full(6, 0.2), np.full(12, 0.3)])
    states = np.asarray(x0)[None] + scale * rng.standard_normal((64, 40))
    states[:, 21] = np.asarray(x0)[21] * rng.uniform(0.6, 1.8, 64)  # ghat inside its interval
    states[:, 37:] = np.asarray(x0)[37:] * rng.uniform(0.6, 1.8, (64, 3))  # bhat likewise
    field = jax.jit(jax.vmap(lambda t, y: ravel_pytree(jq.derivative(t, unravel(y), p)[0])[0]))
    for t in (0.0, 1.0, 3.7, 12.0):
        ours = np.asarray(field(jnp.full(64, t), jnp.asarray(states)))
        theirs, _ = numpy_spec.derivative(t, states, P)
        np.testing.assert_allclose(ours, theirs, rtol=1e-11, atol=1e-10)


def _all_presets(scenario: str) -> dict:
    """numpy_spec's parameters of every preset as one batch, a sample per preset (in jq.PRESETS'
    order): batched entries where the presets differ, so that one NumPy loop flies them all."""
    P = [numpy_spec.params(preset, scenario) for preset in jq.PRESETS]
    same = {k: isinstance(v, str) or all(np.array_equal(v, p[k]) for p in P) for k, v in P[0].items()}
    return {k: P[0][k] if s else np.stack([np.asarray(p[k], float) for p in P]) for k, s in same.items()}


@pytest.mark.parametrize("scenario", jq.SCENARIOS)
def test_metrics_of_a_run_agree(scenario):
    T = 6.0  # past every step onset of scenario A
    theirs = numpy_spec.simulate(_all_presets(scenario), B=len(jq.PRESETS), T=T, dt=1e-3)
    for i, preset in enumerate(jq.PRESETS):
        ours = jq.simulate_metrics(jq.make(preset, scenario), jq.Horizon(T, 1e-3))
        # The paper preset diverges: rounding differences (summation order) grow with the error,
        # so its runs agree to the six digits docs/model.md reports for two implementations.
        rel = 1e-6 if preset == "paper" else 1e-9
        for name in ("pos_rmse", "yaw_rmse", "pos_max", "sat_fraction"):
            expected = pytest.approx(float(theirs[name][i]), rel=rel, abs=1e-12)
            assert float(getattr(ours, name)) == expected, (preset, name)
        assert bool(ours.diverged) == bool(theirs["diverged"][i])
