"""vmap equals per-sample runs, jit equals eager, a Python loop equals the scan, and new
parameter values never recompile."""

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq
from jaxquad.model import closed_loop
from jaxquad.sim import compiled, rollout
from jaxquad.sim.integrator import rk4_step

SHORT = jq.Horizon(0.5, 1e-3)


def _variants():
    base = jq.make("default", "A")
    masses, alphas, steps = [1.7, 2.0, 2.4], [15.0, 20.0, 26.0], [6.0, 8.0, 10.0]
    out = []
    for m, a, s in zip(masses, alphas, steps, strict=True):
        p = jq.set_path(base, "plant.m", jnp.asarray(m))
        p = jq.set_path(p, "gains.position.alpha", jnp.full(3, a))
        out.append(jq.set_path(p, "disturbance.step_amp[2,0]", s))
    return out


def _leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def test_vmap_over_a_batch_equals_per_sample_runs():
    samples = _variants()
    batched, axes = jq.stack(samples)
    assert jax.tree.leaves(axes).count(0) == 3  # only the three varied leaves carry a batch axis
    together = jq.simulate_batch(batched, axes, SHORT)
    for i, p in enumerate(samples):
        alone = jq.simulate_metrics(p, SHORT)
        for a, b in zip(_leaves(alone), _leaves(together), strict=True):
            np.testing.assert_allclose(b[i], a, rtol=1e-13, atol=1e-15)


def test_jit_equals_eager_on_a_few_steps():
    p = jq.make("default", "B")
    state = jq.init(p)
    f = partial(closed_loop.derivative, params=p)

    def steps(s):
        for k in range(5):
            s, _ = rk4_step(f, jnp.asarray(k * 1e-3), jnp.asarray(1e-3), s)
        return s

    with jax.disable_jit():
        eager = steps(state)
    jitted = jax.jit(steps)(state)
    for a, b in zip(_leaves(eager), _leaves(jitted), strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-13, atol=1e-15)


def test_python_loop_of_steps_equals_the_scan():
    p = jq.make("default", "A")
    horizon = jq.Horizon(0.05, 1e-3)
    carry = rollout._initial_carry(p, horizon, ())
    step = jax.jit(partial(rollout._step, p, horizon))
    for k in range(horizon.n_steps):
        carry = step(carry, jnp.asarray(k))
    looped, _ = rollout._final_sample(p, horizon, carry)
    scanned = jq.simulate_metrics(p, horizon)
    for a, b in zip(_leaves(looped), _leaves(scanned), strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-15)


def test_new_values_of_mass_gains_and_amplitudes_do_not_retrace():
    traces = []

    def run(p):
        traces.append(1)
        return rollout.metrics_rollout(p, SHORT)

    jitted = jax.jit(run)
    for p in _variants():
        jitted(p)
    assert len(traces) == 1
    batched, axes = jq.stack(_variants())
    jq.simulate_batch(batched, axes, SHORT)
    size = compiled._local_jit._cache_size()
    scaled = jq.Params(
        **{
            **vars(batched),
            **{k: jax.tree.map(lambda x: 1.01 * x, getattr(batched, k)) for k in ("plant", "gains", "disturbance")},
        }
    )
    jq.simulate_batch(scaled, axes, SHORT)
    assert compiled._local_jit._cache_size() == size


def test_batch_by_path_equals_stack_of_single_runs():
    base = jq.make("default", "A")
    masses, tau = [1.7, 2.0, 2.4], [[5.0, 5.0, 5.0], [6.0, 6.0, 6.0], [7.0, 8.0, 9.0]]
    batched, axes = jq.batch(base, {"plant.m": masses, "limits.tau_max": tau})
    singles = [
        jq.set_path(jq.set_path(base, "plant.m", jnp.asarray(m)), "limits.tau_max", jnp.asarray(t))
        for m, t in zip(masses, tau, strict=True)
    ]
    stacked, stacked_axes = jq.stack(singles)
    assert jax.tree.structure(axes) == jax.tree.structure(stacked_axes)
    assert jax.tree.leaves(axes) == jax.tree.leaves(stacked_axes) == [0, 0]
    for a, b in zip(_leaves(batched), _leaves(stacked), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(
        jq.simulate_batch(batched, axes, SHORT).pos_rmse, jq.simulate_batch(stacked, stacked_axes, SHORT).pos_rmse
    )
    # n scalars fill an array leaf
    filled, _ = jq.batch(base, {"limits.tau_max": [5.0, 6.0]})
    np.testing.assert_array_equal(filled.limits.tau_max, [[5.0] * 3, [6.0] * 3])


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"plant.mass": [1.0]}, "plant.mass: no such parameter"),
        ({"plant": [1.0]}, "plant: is not a leaf"),
        ({"plant.m": [1.8, 2.0], "plant.l": [0.2]}, "same number of values, got plant.m: 2, plant.l: 1"),
        ({"plant.J": [[0.02, 0.02]]}, r"plant.J: expected an array of shape \(n, 3\), got shape \(1, 2\)"),
        ({"plant.m": 2.0}, r"plant.m: expected an array of shape \(n,\)"),
        ({}, "no values given"),
    ],
)
def test_batch_names_the_bad_path(values, message):
    with pytest.raises(ValueError, match=message):
        jq.batch(jq.make("default", "A"), values)


def test_a_concrete_batch_on_two_devices_traces_its_program_once_and_takes_python_scalars(tmp_path):
    """On several devices, a concrete batch's per-device program is traced once, in the calling
    thread (device threads that miss JAX's trace cache together would each trace it), and a
    shared leaf given as a Python scalar runs as its array does. A subprocess: the device count
    is fixed at start-up."""
    import json
    import subprocess
    import sys

    from helpers import env_with_devices

    script = tmp_path / "two.py"
    script.write_text(
        "import collections, json, jax, jax.monitoring, numpy as np\n"
        "import jaxquad as jq\n"
        "from jaxquad.sim import kernel\n"
        "traces = collections.Counter()\n"
        "def count(event, duration, fun_name=None, **kwargs):\n"
        "    if event.endswith('jaxpr_trace_duration'):\n"
        "        traces[fun_name] += 1\n"
        "jax.monitoring.register_event_duration_secs_listener(count)\n"
        "p, a = kernel.monte_carlo_batch(40)\n"
        "h = jq.Horizon(0.01, 1e-3)\n"
        "array = jq.simulate_batch(p, a, h).pos_rmse\n"
        "scalar = jq.simulate_batch(jq.set_path(p, 'plant.g', float(jq.get_path(p, 'plant.g'))), a, h).pos_rmse\n"
        "print(json.dumps({'devices': len(jax.devices()), 'traces': traces['_local'],\n"
        "                  'equal': bool(np.array_equal(array, scalar))}))\n"
    )
    done = subprocess.run([sys.executable, str(script)], env=env_with_devices(2), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    # two programs (the Python scalar is weakly typed), each traced once
    assert json.loads(done.stdout.strip().splitlines()[-1]) == {"devices": 2, "traces": 2, "equal": True}
