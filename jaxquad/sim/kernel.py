"""The kernel's speed: sample-steps per second of :func:`jaxquad.simulate_batch` on a Monte
Carlo-like batch, the figure a sweep's throughput is held against (``jaxquad sweep --kernel``
measures it in the sweep's own process; benchmarks/throughput.py tabulates it).

The batch is the default preset in one scenario with mass and inertia x U(0.8, 1.2) and the
disturbance step amplitudes x U(0.5, 1.5) per run; a figure is the best of ``repeats`` calls
after a first, compiling one.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad._pytree import set_path
from jaxquad.model.params import Params
from jaxquad.model.presets import make
from jaxquad.sim.compiled import simulate_batch
from jaxquad.sim.rollout import Horizon

BATCH = 4096  # samples: where the float32 kernel runs at its peak on a 2-core CPU (benchmarks/RESULTS.md)
T = 2.0  # s: the horizon of the reference figure (the program does not depend on its length)


def monte_carlo_batch(size: int, dtype: str = "float32", scenario: str = "A", seed: int = 0) -> tuple[Params, Params]:
    """``size`` runs of the default preset with sampled mass (+-20 %), inertia (+-20 %) and
    disturbance step amplitudes (x U(0.5, 1.5)): (params, in_axes) for ``jq.simulate_batch``."""
    rng = np.random.default_rng(seed)
    base = make("default", scenario, dtype)
    samples = {
        "plant.m": np.asarray(base.plant.m) * rng.uniform(0.8, 1.2, size),
        "plant.J": np.asarray(base.plant.J) * rng.uniform(0.8, 1.2, (size, 3)),
        "disturbance.step_amp": np.asarray(base.disturbance.step_amp) * rng.uniform(0.5, 1.5, (size, 6, 1)),
    }
    params, axes = base, jax.tree.map(lambda _: None, base)
    for path, values in samples.items():
        params = set_path(params, path, jnp.asarray(values, dtype))
        axes = set_path(axes, path, 0)
    return params, axes


def timed(fn: Callable[[], Any], repeats: int = 3) -> tuple[float, float, Any]:
    """(first call, best of ``repeats`` later calls, result) in s: first - best is the compile time."""
    start = time.perf_counter()
    result = jax.block_until_ready(fn())
    first = time.perf_counter() - start
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        result = jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - start)
    return first, best, result


def rate(size: int = BATCH, dtype: str = "float32", horizon: Horizon | None = None, repeats: int = 3) -> dict:
    """The kernel's figure on this process's devices (``horizon`` by default ``T`` at dt = 1 ms):
    {"batch", "T", "dt", "dtype", "devices", "first_call_s", "run_s", "sample_steps_per_s"}
    (``run_s`` the best of ``repeats`` calls)."""
    horizon = Horizon(T, 1e-3) if horizon is None else horizon
    params, axes = monte_carlo_batch(size, dtype)
    first, run, _ = timed(lambda: simulate_batch(params, axes, horizon), repeats)
    return {
        "batch": size, "T": horizon.T, "dt": horizon.dt, "dtype": dtype, "devices": len(jax.local_devices()),
        "first_call_s": first, "run_s": run, "sample_steps_per_s": size * horizon.n_steps / run,
    }  # fmt: skip
