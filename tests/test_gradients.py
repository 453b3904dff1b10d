"""Gradients through the whole rollout: against central finite differences at a smooth
point, the discrete adjoint against JAX's own reverse mode through the scan (every carry
stored, and checkpointed segments), and free of NaN where limits act."""

from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import env_with_devices, hover_params, smooth_params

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


SCAN = jq.Horizon(1.0, 1e-3)  # the horizon of the adjoint-against-reverse-mode tests


@pytest.fixture(scope="module")
def plain_gradient():
    """Scenario A over SCAN and the gradient of its cost by JAX's reverse mode through the plain scan."""
    p = jq.make("default", "A")
    return p, jax.jit(jax.grad(lambda q: _cost(q, SCAN, rollout.plain_metrics_rollout)))(p)


@pytest.mark.parametrize("memory", [adjoint.MEMORY, 1])  # every carry stored; checkpoints every 40 steps
def test_adjoint_gradient_equals_reverse_mode_through_the_scan(memory, plain_gradient):
    p, g_plain = plain_gradient
    adjoint_rollout = partial(rollout.metrics_rollout, adjoint_memory=memory)
    g_adjoint = jax.jit(jax.grad(lambda q: _cost(q, SCAN, adjoint_rollout)))(p)
    for a, b in zip(jax.tree.leaves(g_plain), jax.tree.leaves(g_adjoint), strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-14)


def test_truncated_gradients_keep_values_and_cut_only_across_segments():
    """truncate changes no value (to rounding: a truncated gradient is another program, whose
    forward pass XLA may fuse differently); a segment longer than the run cuts nothing; a short
    one cuts the state's influence: the gradient of the initial position then sees only the
    first segment, whose cost share is small, so it shrinks."""
    p = jq.make("default", "A")
    horizon = jq.Horizon(0.4, 1e-3)

    def cost(q, truncate):
        m = rollout.metrics_rollout(q, horizon, truncate=truncate)
        return m.pos_rmse**2, m

    grad = jax.jit(jax.grad(cost, has_aux=True), static_argnums=1)
    (g_full, m_full), (g_long, m_long), (g_cut, m_cut) = (grad(p, t) for t in (0.0, 10.0, 0.1))
    for a, b in zip(jax.tree.leaves(m_full), jax.tree.leaves(m_long), strict=True):  # the same program
        np.testing.assert_array_equal(a, b)
    for a, b in zip(jax.tree.leaves(m_full), jax.tree.leaves(m_cut), strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-13, atol=0)
    for a, b in zip(jax.tree.leaves(g_full), jax.tree.leaves(g_long), strict=True):  # the same program
        np.testing.assert_array_equal(b, a)
    full, cut = (float(jnp.linalg.norm(g.initial.p)) for g in (g_full, g_cut))
    assert np.isfinite(cut) and cut < 0.9 * full


def _all_finite(tree) -> list[str]:
    names = jq.leaf_paths(tree)
    return [n for n, x in zip(names, jax.tree.leaves(tree), strict=True) if not np.all(np.isfinite(np.asarray(x)))]


def _long_cost(q):
    m = rollout.metrics_rollout(q, jq.Horizon(20.0, 1e-3))
    return m.pos_rmse**2 + m.pos_ultimate + m.yaw_ultimate + m.pos_max


def _hover() -> jq.Params:
    return hover_params(d=[0.0, 0.0, 1.0, 0.0, 0.0, 0.0])  # a vertical disturbance only


@pytest.fixture(scope="module")
def long_grads():
    """The 20 s gradient of each default scenario and of a hover where the horizontal command is
    zero (the norm in the desired attitude (30) at its non-smooth point), in one vmapped program:
    a batch of three costs little more than one run."""
    cases = {"A": jq.make("default", "A"), "B": jq.make("default", "B"), "hover": _hover()}
    batch, axes = jq.stack(list(cases.values()))
    grads = jax.jit(jax.vmap(jax.grad(_long_cost), in_axes=(axes,)))(batch)
    return {name: jax.tree.map(lambda x, i=i: x[i], grads) for i, name in enumerate(cases)}


@pytest.mark.parametrize("scenario", ["A", "B"])
def test_no_nan_in_gradients_of_the_default_scenarios(scenario, long_grads):
    grads = long_grads[scenario]
    assert _all_finite(grads) == []
    assert float(jnp.abs(grads.gains.position.alpha).sum()) > 0  # gradients do flow


def test_no_nan_in_gradients_where_the_horizontal_command_is_zero(long_grads):
    p = _hover()
    _, out = jq.derivative(jnp.asarray(0.0), jq.init(p), p)
    assert float(jnp.sum(out.position.U[:2] ** 2)) == 0.0
    assert _all_finite(long_grads["hover"]) == []


def _mixed_batch(dtype: str = "float64"):
    """Two runs of each scenario (same pytree structure) with their own mass, inertia and
    disturbance amplitudes; the gains are shared."""
    rng = np.random.default_rng(2)
    samples = []
    for i in range(4):
        p = jq.make("default", "AB"[i % 2], dtype)
        p = jq.set_path(p, "plant.m", p.plant.m * rng.uniform(0.8, 1.2))
        p = jq.set_path(p, "plant.J", p.plant.J * jnp.asarray(rng.uniform(0.8, 1.2, 3), dtype))
        p = jq.set_path(p, "disturbance.step_amp", p.disturbance.step_amp * jnp.asarray(rng.uniform(0.5, 1.0), dtype))
        samples.append(jq.set_path(p, "disturbance.step_onset", p.disturbance.step_onset * 0.1))
    return jq.stack(samples)


BATCH = jq.Horizon(1.0, 1e-3)  # the horizon of the batch-gradient tests, which share one compiled program


def _batch_cost(params, axes, horizon, fast: bool):
    """The mean tuning-style cost of a batch, through jq.simulate_batch (the adjoint) or through the
    plain scan with JAX's reverse mode (``fast=False``)."""
    from jaxquad.sim import layout

    if fast:
        m = jq.simulate_batch(params, axes, horizon)
    else:
        size = layout.batch_size(params, axes)
        with jax.numpy_rank_promotion("allow"):
            minor = layout.to_batch_minor(params, axes)
            m = layout.metrics_to_batch_major(rollout.plain_metrics_rollout(minor, horizon, (size,)), size)
    return jnp.mean(m.pos_rmse**2 + m.pos_ultimate_smooth + 1e-3 * m.pos_max + m.du_att_rms**2)


@pytest.fixture(scope="module")
def batch_gradient():
    """The adjoint's gradient of the mixed batch's cost over BATCH on this process's one device."""
    params, axes = _mixed_batch()
    return jax.jit(jax.grad(partial(_batch_cost, axes=axes, horizon=BATCH, fast=True)))(params)


def test_batch_gradient_equals_reverse_mode_for_shared_and_per_sample_leaves(batch_gradient):
    """d/d(every leaf): the shared gains and reference, the per-sample mass, inertia and
    disturbance amplitudes, in float64 over 1 s of both scenarios."""
    params, axes = _mixed_batch()
    fast = batch_gradient
    plain = jax.jit(jax.grad(partial(_batch_cost, axes=axes, horizon=BATCH, fast=False)))(params)
    assert float(jnp.abs(fast.plant.J).sum()) > 0 and float(jnp.abs(fast.gains.attitude.c).sum()) > 0
    for path, a, b in zip(jq.leaf_paths(params), jax.tree.leaves(fast), jax.tree.leaves(plain), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12 * max(1.0, float(np.max(np.abs(b), initial=0))),
                                   err_msg=path)  # fmt: skip


def test_a_diverged_run_leaves_the_batch_gradient_finite_and_unchanged():
    """A run whose state overflows in its first step is frozen; the gradient of the batch holding
    it is finite and equals that of the same batch with a benign run in its place, left out of
    the cost (the frozen run contributes nothing)."""
    params, axes = _mixed_batch()
    horizon = jq.Horizon(0.2, 1e-3)
    axes = jq.set_path(axes, "disturbance.offset", 0)
    others = np.asarray([0, 1, 3])

    def total(gains, offsets):
        p = jq.set_path(jq.set_path(params, "gains", gains), "disturbance.offset", offsets)
        m = jq.simulate_batch(p, axes, horizon)
        return jnp.sum((m.pos_rmse**2 + m.pos_ultimate_smooth)[others]), m

    grad = jax.jit(jax.grad(total, has_aux=True))
    offsets = np.zeros((4, 6))
    g_benign, m_benign = grad(params.gains, jnp.asarray(offsets))
    offsets[2] = 1e200  # run 2's accelerations overflow within its first step (inf, then NaN as 0 * inf)
    g, m = grad(params.gains, jnp.asarray(offsets))
    assert np.asarray(m.blowup).tolist() == [False, False, True, False] and not bool(jnp.any(m_benign.blowup))
    assert _all_finite(g) == []
    for a, b in zip(jax.tree.leaves(g), jax.tree.leaves(g_benign), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)


def test_gradient_on_two_devices_equals_one_device(tmp_path, batch_gradient):
    """shard_map over two CPU devices (a subprocess, since the device count is fixed at start-up)
    gives the one-device gradient: each device's share of the shared gains' cotangent is summed
    once, at the end."""
    import subprocess
    import sys

    script = tmp_path / "two.py"
    script.write_text(
        "import sys, jax, numpy as np\n"
        "jax.config.update('jax_enable_x64', True)\n"
        f"sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        "import test_gradients as t, jaxquad as jq\n"
        "from functools import partial\n"
        "params, axes = t._mixed_batch()\n"
        "g = jax.jit(jax.grad(partial(t._batch_cost, axes=axes, horizon=t.BATCH, fast=True)))(params)\n"
        f"np.save({str(tmp_path / 'g.npy')!r}, np.concatenate([np.ravel(x) for x in jax.tree.leaves(g)]))\n"
        "print(len(jax.devices()))\n"
    )
    env = env_with_devices(2)
    done = subprocess.run([sys.executable, str(script)], env=env, capture_output=True, text=True, check=True)
    assert done.stdout.strip().splitlines()[-1] == "2"
    one = np.concatenate([np.ravel(x) for x in jax.tree.leaves(batch_gradient)])
    np.testing.assert_allclose(np.load(tmp_path / "g.npy"), one, rtol=1e-12, atol=1e-15)
