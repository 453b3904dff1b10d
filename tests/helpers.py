"""Shared set-ups for the tests."""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys

import jax.numpy as jnp
from fast_compile import FAST_COMPILE

import jaxquad as jq
from jaxquad._pytree import replace
from jaxquad.model import disturbance
from jaxquad.model.adaptive_law import EstimateBounds
from jaxquad.model.params import Nominal


def tiny_sweep(seed: int = 3, T: float = 0.3, dtype: str = "float32") -> str:
    """A small sweep config (TOML text): 8 samples of T s, scenario A, the mass sampled +-20 %."""
    from jaxquad.io import toml_io

    mass = {"name": "mass_scale", "path": "plant.m", "mode": "scale", "dist": "uniform", "low": 0.8, "high": 1.2}
    return toml_io.dumps({"name": "tiny", "seed": seed, "n_samples": 8, "preset": "default", "dtype": dtype, "T": T,
                          "dt": 1e-3, "chunk_size": 8, "variants": ["full"], "sample": [mass]})  # fmt: skip


def smooth_params(dtype: str = "float64") -> jq.Params:
    """Scenario B started on its reference, with limits so wide that no saturation, cap or
    projection acts: the closed loop is a smooth ODE (for scipy, convergence and gradients)."""
    p = jq.make("default", "B", dtype)
    ref0 = p.reference(jnp.zeros((), p.plant.m.dtype))
    wide = 1e4 * jnp.ones(3, p.plant.m.dtype)
    limits = replace(
        p.limits,
        thrust_max=jnp.asarray(1e4, p.plant.m.dtype), tau_min=-wide, tau_max=wide,
        tilt_max=jnp.asarray(jnp.pi / 2, p.plant.m.dtype), uz_min=jnp.asarray(1e-6, p.plant.m.dtype),
        nu_pos=jnp.inf * wide, nu_att=jnp.inf * wide,
    )  # fmt: skip
    bounds = EstimateBounds(
        ghat_min=1e-3 * p.bounds.ghat_min, ghat_max=1e3 * p.bounds.ghat_max,
        bhat_min=1e-3 * p.bounds.bhat_min, bhat_max=1e3 * p.bounds.bhat_max,
    )  # fmt: skip
    initial = replace(p.initial, p=ref0.p, v=ref0.v)
    return replace(p, limits=limits, bounds=bounds, initial=initial)


def hover_params(d: list[float] | None = None, adapt: float = 0.0) -> jq.Params:
    """Hover at (0, 0, 1) with psi_d = 0, a constant reference, exact estimates (nominal model
    = true plant) and the constant disturbance ``d`` (default none); adaptation off unless asked."""
    p = jq.make("default", "A")
    f64 = p.plant.m.dtype
    zeros3, zeros32 = jnp.zeros(3, f64), jnp.zeros((3, 2), f64)
    target = jnp.asarray([0.0, 0.0, 1.0], f64)
    ref = jq.SinusoidReference(target, zeros3, zeros32, zeros32, zeros32, jnp.zeros((), f64))
    nominal = Nominal(m=p.plant.m, J=p.plant.J, l=p.plant.l)
    g0, b0 = 1.0 / nominal.m, nominal.l / nominal.J
    bounds = EstimateBounds(ghat_min=0.5 * g0, ghat_max=2.0 * g0, bhat_min=0.5 * b0, bhat_max=2.0 * b0)
    dist = disturbance.make(offset=[0.0] * 6 if d is None else d)
    return replace(
        p, reference=ref, nominal=nominal, bounds=bounds, disturbance=dist,
        initial=replace(p.initial, p=target), switches=replace(p.switches, adapt=jnp.asarray(adapt, f64)),
    )  # fmt: skip


def env_with_devices(devices: int | None, xla_defaults: bool = False, **extra: str) -> dict[str, str]:
    """This process's environment for a subprocess, with XLA told to make ``devices`` CPU devices
    (None: the count left to the subprocess), the suite's other XLA flags (conftest.py) kept
    unless ``xla_defaults``."""
    flags = [f for f in os.environ.get("XLA_FLAGS", "").split() if "xla_force_host_platform_device_count" not in f]
    if xla_defaults:
        flags = [f for f in flags if f not in FAST_COMPILE]
    if devices is not None:
        flags.append(f"--xla_force_host_platform_device_count={devices}")
    return {**os.environ, "XLA_FLAGS": " ".join(flags), **extra}


@functools.cache
def float32_metrics_at_xla_defaults(preset: str) -> dict[str, dict[str, object]]:
    """The float32 metrics of one default run (``jq.simulate_metrics``) of each scenario, keyed by
    scenario, computed in a process of their own at XLA's default settings and without 64-bit
    mode, as a user's float32 run is: rounding-sensitive figures (a chattering clip's
    sat_fraction) are those of that program, not of the suite's quicker compile (conftest.py).
    One process serves both scenarios (they share one program) and every caller."""
    code = (
        "import dataclasses, json, sys, jaxquad as jq\n"
        "out = {}\n"
        "for s in jq.SCENARIOS:\n"
        "    m = jq.simulate_metrics(jq.make(sys.argv[1], s, 'float32'))\n"
        "    out[s] = {f.name: getattr(m, f.name).tolist() for f in dataclasses.fields(m)}\n"
        "print(json.dumps(out))\n"
    )
    env = env_with_devices(None, xla_defaults=True, JAX_ENABLE_X64="0")
    done = subprocess.run([sys.executable, "-c", code, preset], env=env, capture_output=True, text=True,
                          check=True, timeout=600)  # fmt: skip
    return json.loads(done.stdout.splitlines()[-1])
