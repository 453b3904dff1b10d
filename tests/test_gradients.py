"""Gradients through the whole rollout: against central finite differences at a smooth
point, the discrete adjoint against JAX's own reverse mode through the scan (every carry
stored, and checkpointed segments), and free of NaN where limits act."""

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import hover_params, smooth_params

import jaxquad as jq
from jaxquad.sim import adjoint, rollout

PATHS = [
    "gains.position.alpha[0]",
    "gains.position.gamma",
    "gains.attitude.alpha[2]",
    "gains.attitude.c[2]",
    "gains.filter.wn",
    "plant.m",
    "disturbance.offset[2]",
    "disturbance.sin_amp[5,0]",
]


def _cost(params, horizon, rollout_fn=rollout.metrics_rollout):
    m = rollout_fn(params, horizon)
    return m.pos_rmse**2 + m.yaw_rmse**2


SMOOTH = jq.Horizon(2.0, 1e-3)
_smooth_cost = jax.jit(lambda q: _cost(q, SMOOTH))


@pytest.fixture(scope="module")
def smooth_gradient():
    base = smooth_params()
    return base, jax.jit(jax.grad(lambda q: _cost(q, SMOOTH)))(base)


@pytest.mark.parametrize("path", PATHS)
def test_gradient_matches_central_differences_at_a_smooth_point(path, smooth_gradient):
    base, grads = smooth_gradient
    x0 = jq.get_path(base, path)
    grad = float(jq.get_path(grads, path))
    h = 1e-3 * max(abs(float(x0)), 1.0)  # five-point central stencil: truncation O(h^4)
    f = [float(_smooth_cost(jq.set_path(base, path, x0 + k * h))) for k in (-2, -1, 1, 2)]
    fd = (f[0] - 8 * f[1] + 8 * f[2] - f[3]) / (12 * h)
    assert abs(grad - fd) <= 1e-5 * abs(fd), (grad, fd)


@pytest.mark.parametrize("memory", [adjoint.MEMORY, 1])  # every carry stored; checkpoints every 40 steps
def test_adjoint_gradient_equals_reverse_mode_through_the_scan(memory):
    p = jq.make("default", "A")
    horizon = jq.Horizon(1.0, 1e-3)
    g_plain = jax.jit(jax.grad(lambda q: _cost(q, horizon, rollout.plain_metrics_rollout)))(p)
    adjoint_rollout = partial(rollout.metrics_rollout, adjoint_memory=memory)
    g_adjoint = jax.jit(jax.grad(lambda q: _cost(q, horizon, adjoint_rollout)))(p)
    for a, b in zip(jax.tree.leaves(g_plain), jax.tree.leaves(g_adjoint), strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-14)


def test_truncated_gradients_keep_values_and_cut_only_across_segments():
    """truncate changes no value; a segment longer than the run cuts nothing; a short one cuts
    the state's influence: the gradient of the initial position then sees only the first
    segment, whose cost share is small, so it shrinks."""
    p = jq.make("default", "A")
    horizon = jq.Horizon(0.4, 1e-3)

    def cost(q, truncate):
        m = rollout.metrics_rollout(q, horizon, truncate=truncate)
        return m.pos_rmse**2, m

    grad = jax.jit(jax.grad(cost, has_aux=True), static_argnums=1)
    (g_full, m_full), (g_long, m_long), (g_cut, m_cut) = (grad(p, t) for t in (0.0, 10.0, 0.1))
    for a, b in zip(jax.tree.leaves((m_full, m_full)), jax.tree.leaves((m_long, m_cut)), strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(jax.tree.leaves(g_full), jax.tree.leaves(g_long), strict=True):
        np.testing.assert_array_equal(a, b)
    full, cut = (float(jnp.linalg.norm(g.initial.p)) for g in (g_full, g_cut))
    assert np.isfinite(cut) and cut < 0.9 * full


def _all_finite(tree) -> list[str]:
    names = jq.leaf_paths(tree)
    return [n for n, x in zip(names, jax.tree.leaves(tree), strict=True) if not np.all(np.isfinite(np.asarray(x)))]


def _long_cost(q):
    m = rollout.metrics_rollout(q, jq.Horizon(20.0, 1e-3))
    return m.pos_rmse**2 + m.pos_ultimate + m.yaw_ultimate + m.pos_max


_long_grad = jax.jit(jax.grad(_long_cost))


@pytest.mark.parametrize("scenario", ["A", "B"])
def test_no_nan_in_gradients_of_the_default_scenarios(scenario):
    grads = _long_grad(jq.make("default", scenario))
    assert _all_finite(grads) == []
    assert float(jnp.abs(grads.gains.position.alpha).sum()) > 0  # gradients do flow


def test_no_nan_in_gradients_where_the_horizontal_command_is_zero():
    p = hover_params(d=[0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    _, out = jq.derivative(jnp.asarray(0.0), jq.init(p), p)
    assert float(jnp.sum(out.position.U[:2] ** 2)) == 0.0
    assert _all_finite(_long_grad(p)) == []
