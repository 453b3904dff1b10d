"""Cost of one gradient of a tuning objective against its forward pass: wall time and peak memory.

    python benchmarks/gradient_cost.py [--quick] [--samples 256] [--T 20] [--dtype float32] [--devices N]

The objective is the mean over a Monte Carlo batch (``_common.monte_carlo_batch``, scenario A)
of pos_rmse^2 + pos_ultimate_smooth, at dt = 1 ms, as a function of the gains (shared by the
batch), run batch-minor (``jaxquad.sim.layout``) without vmap. The forward pass is the plain metrics
rollout; the gradient is ``jax.value_and_grad`` through ``metrics_rollout(..., remat=True)``
(two-level checkpointing, O(sqrt N) stored steps). Each measurement runs in its own Python
process, so the peak resident memory (``ru_maxrss``) of one does not include the other; the
memory of that process before compiling (JAX, the batch) is reported apart.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402


def measure(kind: str, samples: int, T: float, dtype: str, repeats: int) -> dict:
    """Compile and run ``kind`` ("forward" or "gradient") in this process."""
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    import jaxquad as jq
    from jaxquad._pytree import replace
    from jaxquad.sim import layout
    from jaxquad.sim.compiled import _spread

    horizon = jq.Horizon(T, 1e-3)
    params, axes = _common.monte_carlo_batch(samples, dtype)
    flat_axes = tuple(layout.axes_leaves(axes))
    params = _spread(params, flat_axes)  # split the batch over the devices, as jq.simulate_batch does

    def objective(gains, params, remat):
        m = layout.batch_metrics(replace(params, gains=gains), axes, horizon, remat=remat)
        return jnp.mean(m.pos_rmse**2 + m.pos_ultimate_smooth)

    if kind == "forward":
        fn = jax.jit(lambda g, p: objective(g, p, False))
    else:
        fn = jax.jit(jax.value_and_grad(lambda g, p: objective(g, p, True)))
    before = _common.peak_rss_mib()
    first, run, out = _common.timed(lambda: fn(params.gains, params), repeats)
    value = out if kind == "forward" else out[0]
    finite = True if kind == "forward" else all(bool(jnp.all(jnp.isfinite(g))) for g in jax.tree.leaves(out[1]))
    return {
        "compile_s": first - run,
        "run_s": run,
        "rss_before_mib": before,
        "peak_rss_mib": _common.peak_rss_mib(),
        "value": float(value),
        "finite_gradient": finite,
        "devices": len(jax.devices()),
    }


def main() -> None:
    parser = _common.parser(__doc__, "64 samples, T = 2 s", repeats=1)
    parser.add_argument("--samples", type=int, default=None, help="default 256 (64 with --quick)")
    parser.add_argument("--T", type=float, default=None, help="horizon (s); default 20 (2 with --quick)")
    parser.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    parser.add_argument("--measure", choices=("forward", "gradient"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    samples = args.samples or (64 if args.quick else 256)
    T = args.T or (2.0 if args.quick else 20.0)
    _common.use_host_devices(args.devices)
    if args.measure:
        print(json.dumps(measure(args.measure, samples, T, args.dtype, args.repeats)))
        return

    import jax

    _common.print_machine(_common.machine())
    steps = int(round(T / 1e-3))
    print(f"# objective: mean of pos_rmse^2 + pos_ultimate_smooth over {samples} samples, T = {T} s, {args.dtype}")
    results = {}
    for kind in ("forward", "gradient"):
        command = [sys.executable, __file__, "--measure", kind, "--samples", str(samples), "--T", str(T)]
        command += ["--dtype", args.dtype, "--repeats", str(args.repeats)]
        if args.devices:
            command += ["--devices", str(args.devices)]
        start = time.perf_counter()
        done = subprocess.run(command, capture_output=True, text=True, check=True)
        results[kind] = json.loads(done.stdout.strip().splitlines()[-1])
        print(f"# {kind}: {results[kind]} ({time.perf_counter() - start:.0f} s in all)", flush=True)
    fwd, grad = results["forward"], results["gradient"]
    rows = [
        [kind, f"{r['compile_s']:.1f}", f"{r['run_s']:.2f}", f"{samples * steps / r['run_s']:.3g}",
         f"{r['rss_before_mib']:.0f}", f"{r['peak_rss_mib']:.0f}", f"{r['peak_rss_mib'] - r['rss_before_mib']:.0f}"]
        for kind, r in results.items()
    ]  # fmt: skip
    print()
    headers = ["pass", "compile (s)", "run (s)", "sample-steps/s", "RSS before (MiB)", "peak RSS (MiB)", "added (MiB)"]
    print(_common.table(headers, rows))
    print()
    print(
        f"gradient / forward: run time {grad['run_s'] / fwd['run_s']:.2f}x, "
        f"peak RSS {grad['peak_rss_mib'] / fwd['peak_rss_mib']:.2f}x; "
        f"objective {fwd['value']:.6g} (forward) vs {grad['value']:.6g} (gradient pass), "
        f"gradient finite: {grad['finite_gradient']}; {fwd['devices']} devices; jax {jax.__version__}"
    )


if __name__ == "__main__":
    main()
