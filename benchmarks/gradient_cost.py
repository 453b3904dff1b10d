"""Cost of one gradient of a Monte Carlo objective against its forward pass: run and compile time, peak memory.

    python benchmarks/gradient_cost.py [--quick | --smoke] [--samples 256] [--T 20] [--dtype float32]
                                       [--devices N] [--json FILE] [--check]

The objective is the mean over a Monte Carlo batch (``_common.monte_carlo_batch``: mass, inertia
and disturbance step amplitudes sampled per run, scenario A, dt = 1 ms) of pos_rmse^2 +
pos_ultimate_smooth, through ``jq.simulate_batch``. Two cases:

* shared gains: the gradient with respect to every controller gain, shared by the batch (the
  tuner's case);
* per-sample parameters: the gradient with respect to each run's mass, inertia and disturbance
  step amplitudes (the attack's and a sensitivity study's case).

The gradient is ``jax.value_and_grad`` of that function, which runs the rollout's discrete
adjoint (jaxquad.sim.adjoint). Each pass also reports XLA's own count (``cost_analysis``) of the
arithmetic and memory traffic of its compiled program per sample-step: XLA counts a loop's body
once, so this is one step's work (the gradient's: its forward step, the recomputed step and its
transpose, and with checkpoints the segment's recomputation), and the ratio of the counts is the
gradient's cost at the forward pass's efficiency.

Every (case, pass) is measured in its own Python process, so each peak resident memory
(``ru_maxrss``) is its own; the process's memory before compiling (JAX and the batch) is
reported apart. The run times of the two processes are minutes apart, and this machine's speed
can change by 1.8x within minutes, so the gradient's process then also compiles the forward pass
and runs the two alternately (``PAIRS`` times, after its peak memory is read): the ratio of each
adjacent pair, whose median is the "paired" column, is measured at one speed.

``--check`` also compares, in float64 over the same horizon, the adjoint gradient of both
scenarios with JAX's reverse mode through the plain scan (``rollout.plain_metrics_rollout``,
every step's residuals stored) on a few runs.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

CASES = ("shared gains", "per-sample m, J, step amplitudes")
PER_SAMPLE = ("plant.m", "plant.J", "disturbance.step_amp")


def _objective(case: str, params, axes, horizon):
    """(objective of the differentiated leaves, those leaves at the batch's values)."""
    import jax.numpy as jnp

    import jaxquad as jq
    from jaxquad._pytree import replace

    def value(m) -> jnp.ndarray:
        return jnp.mean(m.pos_rmse**2 + m.pos_ultimate_smooth)

    if case == CASES[0]:
        return (lambda g, p: value(jq.simulate_batch(replace(p, gains=g), axes, horizon))), params.gains

    def objective(leaves, p):
        for path, x in zip(PER_SAMPLE, leaves, strict=True):
            p = jq.set_path(p, path, x)
        return value(jq.simulate_batch(p, axes, horizon))

    return objective, tuple(jq.get_path(params, path) for path in PER_SAMPLE)


def measure(case: str, kind: str, samples: int, T: float, dtype: str, repeats: int) -> dict:
    """Compile and run ``kind`` ("forward" or "gradient") of ``case`` in this process."""
    import jax
    import jax.numpy as jnp

    import jaxquad as jq
    from jaxquad.sim import compiled

    horizon = jq.Horizon(T, 1e-3)
    params, axes = _common.monte_carlo_batch(samples, dtype)
    objective, wrt = _objective(case, params, axes, horizon)
    fn = jax.jit(objective if kind == "forward" else jax.value_and_grad(objective))
    before = _common.peak_rss_mib()
    first, run, out = _common.timed(lambda: fn(wrt, params), repeats)
    value = out if kind == "forward" else out[0]
    finite = kind == "forward" or all(bool(jnp.all(jnp.isfinite(g))) for g in jax.tree.leaves(out[1]))
    cost = fn.lower(wrt, params).compile().cost_analysis()  # the program just run, from jit's cache
    cost = cost[0] if isinstance(cost, list) else cost
    block = compiled.split(samples, len(jax.devices()))[1]  # the samples each loop body runs
    result = {
        # XLA's own count for the program, whose loops it counts once: a step's work for the block
        "xla_flops_per_sample_step": cost.get("flops", 0.0) / block,
        "xla_bytes_per_sample_step": cost.get("bytes accessed", 0.0) / block,
        "compile_s": first - run,
        "run_s": run,
        "rss_before_mib": before,
        "peak_rss_mib": _common.peak_rss_mib(),
        "value": float(value),
        "finite_gradient": finite,
        "devices": len(jax.devices()),
    }
    if kind == "gradient":
        result["paired"] = _paired(jax.jit(objective), fn, wrt, params)
    return result


PAIRS = 5  # forward and gradient runs alternated in the gradient's process


def _paired(forward, gradient, wrt, params) -> dict:
    """``PAIRS`` runs of ``forward`` and ``gradient`` (both compiled first), alternated: their
    times (s) and the ratio of each adjacent pair."""
    import jax

    def once(fn) -> float:
        start = time.perf_counter()
        jax.block_until_ready(fn(wrt, params))
        return time.perf_counter() - start

    once(forward)  # compiled here (the gradient already is)
    once(gradient)
    times = [(once(forward), once(gradient)) for _ in range(PAIRS)]
    return {"forward_s": [f for f, _ in times], "gradient_s": [g for _, g in times],
            "ratios": [g / f for f, g in times]}  # fmt: skip


def check(T: float, runs: int = 3) -> list[dict]:
    """Adjoint against JAX's reverse mode through the plain scan, float64, both scenarios: the
    largest relative difference per gradient leaf, over ``runs`` runs of each scenario."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    import jaxquad as jq
    from jaxquad.sim import layout, rollout

    horizon = jq.Horizon(T, 1e-3)
    out = []
    for scenario in jq.SCENARIOS:
        params, axes = _common.monte_carlo_batch(runs, "float64", scenario)
        size = runs

        def loss(p, fn, axes=axes, size=size):
            with jax.numpy_rank_promotion("allow"):
                m = layout.metrics_to_batch_major(fn(layout.to_batch_minor(p, axes), horizon, (size,)), size)
            return jnp.mean(m.pos_rmse**2 + m.pos_ultimate_smooth)

        start = time.perf_counter()
        adjoint = jax.jit(jax.grad(lambda p: loss(p, rollout.metrics_rollout)))(params)
        plain = jax.jit(jax.grad(lambda p: loss(p, rollout.plain_metrics_rollout)))(params)
        worst, where = 0.0, ""
        for path, a, b in zip(jq.leaf_paths(params), jax.tree.leaves(adjoint), jax.tree.leaves(plain), strict=True):
            a, b = np.asarray(a), np.asarray(b)
            scale = float(np.max(np.abs(b))) if b.size else 0.0
            if scale > 0:
                err = float(np.max(np.abs(a - b))) / scale
                worst, where = (err, path) if err > worst else (worst, where)
        out.append({"scenario": scenario, "runs": runs, "T": T, "max_rel_diff": worst, "leaf": where,
                    "seconds": time.perf_counter() - start})  # fmt: skip
    return out


def main() -> None:
    parser = _common.parser(__doc__, "64 samples, T = 2 s", repeats=1)
    parser.add_argument("--smoke", action="store_true", help="8 samples, T = 0.05 s: that the script runs")
    parser.add_argument("--samples", type=int, default=None, help="default 256 (64 with --quick)")
    parser.add_argument("--T", type=float, default=None, help="horizon (s); default 20 (2 with --quick)")
    parser.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    parser.add_argument("--json", type=Path, help="write the measurements here")
    parser.add_argument("--check", action="store_true", help="also compare with JAX's reverse mode (float64)")
    parser.add_argument("--measure", nargs=2, metavar=("CASE", "KIND"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    samples = args.samples or (8 if args.smoke else 64 if args.quick else 256)
    T = args.T or (0.05 if args.smoke else 2.0 if args.quick else 20.0)
    _common.use_host_devices(args.devices)
    if args.measure:
        case = CASES[int(args.measure[0])]
        print(json.dumps(measure(case, args.measure[1], samples, T, args.dtype, args.repeats)))
        return

    info = _common.machine()
    _common.print_machine(info)
    steps = int(round(T / 1e-3))
    print(f"# mean of pos_rmse^2 + pos_ultimate_smooth over {samples} samples, T = {T} s, {args.dtype}")
    results: dict = {"machine": info, "samples": samples, "T": T, "dtype": args.dtype, "cases": {}}
    rows = []
    for index, case in enumerate(CASES):
        passes = {}
        for kind in ("forward", "gradient"):
            command = [sys.executable, __file__, "--measure", str(index), kind, "--samples", str(samples)]
            command += ["--T", str(T), "--dtype", args.dtype, "--repeats", str(args.repeats)]
            if args.devices:
                command += ["--devices", str(args.devices)]
            done = subprocess.run(command, capture_output=True, text=True, check=True)
            passes[kind] = json.loads(done.stdout.strip().splitlines()[-1])
        fwd, grad = passes["forward"], passes["gradient"]
        ratios = grad["paired"]["ratios"]
        passes["ratio_run"] = grad["run_s"] / fwd["run_s"]
        passes["ratio_paired"] = statistics.median(ratios)
        passes["ratio_peak_rss"] = grad["peak_rss_mib"] / fwd["peak_rss_mib"]
        passes["ratio_xla_flops"] = grad["xla_flops_per_sample_step"] / fwd["xla_flops_per_sample_step"]
        passes["ratio_xla_bytes"] = grad["xla_bytes_per_sample_step"] / fwd["xla_bytes_per_sample_step"]
        results["cases"][case] = passes
        paired = f"{passes['ratio_paired']:.2f} ({min(ratios):.2f}-{max(ratios):.2f})"
        for kind in ("forward", "gradient"):
            r = passes[kind]
            rate = samples * steps / r["run_s"]
            rows.append([case, kind, f"{r['compile_s']:.1f}", f"{r['run_s']:.2f}", f"{rate:.3g}",
                         f"{r['rss_before_mib']:.0f}", f"{r['peak_rss_mib']:.0f}",
                         f"{r['xla_flops_per_sample_step']:.3g}", f"{r['xla_bytes_per_sample_step']:.3g}",
                         f"{passes['ratio_run']:.2f}" if kind == "gradient" else "",
                         paired if kind == "gradient" else ""])  # fmt: skip
        print(_common.table(HEADERS, rows[-2:]).split("\n", 2)[2], flush=True)
    print()
    print(_common.table(HEADERS, rows))
    for case, passes in results["cases"].items():
        print(f"{case}: gradient / forward {passes['ratio_run']:.2f}x run time ({passes['ratio_paired']:.2f}x "
              f"paired), {passes['ratio_peak_rss']:.2f}x "
              f"peak RSS; gradient finite: {passes['gradient']['finite_gradient']}; "
              f"{passes['forward']['devices']} devices; by XLA's count {passes['ratio_xla_flops']:.2f}x the "
              f"arithmetic and {passes['ratio_xla_bytes']:.2f}x the memory traffic")  # fmt: skip
    if args.check:
        import jax

        jax.config.update("jax_enable_x64", True)
        results["check"] = check(T)
        for c in results["check"]:
            print(f"float64, scenario {c['scenario']}, {c['runs']} runs, T = {c['T']} s: adjoint vs reverse mode "
                  f"through the scan, max relative difference {c['max_rel_diff']:.2e} ({c['leaf']})")  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


HEADERS = ["case", "pass", "compile (s)", "run (s)", "sample-steps/s", "RSS before (MiB)", "peak RSS (MiB)",
           "XLA flop / sample-step", "XLA bytes / sample-step", "gradient / forward (two processes)",
           "paired: median (range)"]  # fmt: skip


if __name__ == "__main__":
    main()
