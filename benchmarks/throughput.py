"""Throughput of the metrics-only rollout (``jq.simulate_batch``): sample-steps per second.

    python benchmarks/throughput.py [--quick | --smoke] [--json FILE] [--devices N] [--T SECONDS]
                                    [--sweeps NAME ...]

For each dtype (float32, float64) and batch size (1, 64, 1024, 4096, 16384): the compile time
(first call minus a later one), the best run time of ``--repeats`` calls, sample-steps/s =
batch * steps / run time, and the peak resident memory of the process after that size. The
batch is Monte Carlo-like (mass, inertia and disturbance amplitudes sampled per run). By default
the batch is split over one JAX CPU device per core (``--devices 1`` to compare with a single
device). In the same run, the NumPy vectorised implementation (tests/numpy_spec.py, float64,
batch 1024, 0.5 s) gives the baseline of the kernel's speed-up. ``--json`` writes
{dtype: {batch: sample-steps/s}} and "numpy_float64_1024" (sample-steps/s).

``--sweeps default robust`` then runs those sweeps (``jaxquad.sweep.run``, full size) in the same
process, each as ``jaxquad sweep --kernel`` runs it: between two measurements of the kernel
(float32, batch 4096, T = 2 s), and prints each sweep's summary ``throughput`` as a share of the
mean of the kernel figures around it: on a machine whose speed drifts within minutes, the
kernel is measured right before and right after the sweep it is compared with. ``--json`` then
also writes "sweeps": {name: {...}}.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

BATCHES = (1, 64, 1024, 4096, 16384)
HEADERS = ["dtype", "batch", "compile (s)", "run (s)", "sample-steps/s", "peak RSS (MiB)"]


def main() -> None:
    parser = _common.parser(
        __doc__, "batches 1, 1024, 4096 and a 0.5 s horizon", smoke=f"batch 64, T = {_common.SMOKE_T} s"
    )
    parser.add_argument("--json", type=Path, help="write {dtype: {batch: sample-steps/s}} here")
    parser.add_argument("--T", type=float, default=None, help="horizon (s); default 2 (0.5 with --quick)")
    parser.add_argument("--sweeps", nargs="*", default=[], metavar="NAME",
                        help="sweep configs to run against the kernel (--smoke: a 4-sample default sweep)")  # fmt: skip
    args = parser.parse_args()
    _common.start(args)
    import jaxquad as jq
    from jaxquad.sim import kernel

    batches = (64,) if args.smoke else (1, 1024, 4096) if args.quick else BATCHES
    horizon = jq.Horizon(args.T or (_common.SMOKE_T if args.smoke else 0.5 if args.quick else 2.0), 1e-3)
    print(f"# metrics-only rollout, scenario A default preset, T = {horizon.T} s, dt = {horizon.dt} s")
    rows, result = [], {}
    for dtype in ("float32", "float64"):
        result[dtype] = {}
        for size in batches:
            figure = kernel.rate(size, dtype, horizon, args.repeats)
            first, run, rate = figure["first_call_s"], figure["run_s"], figure["sample_steps_per_s"]
            result[dtype][str(size)] = rate
            rss = _common.peak_rss_mib()
            rows.append([dtype, size, f"{first - run:.2f}", f"{run:.3f}", f"{rate:.3g}", f"{rss:.0f}"])
            _common.print_row(HEADERS, rows[-1])
    import compare

    numpy_horizon = jq.Horizon(min(horizon.T, 0.5), horizon.dt)
    params, _ = _common.monte_carlo_batch(1024, "float64")
    seconds, _ = compare.run_numpy(params, 1024, numpy_horizon)
    result["numpy_float64_1024"] = 1024 * numpy_horizon.n_steps / seconds
    rows.append(["numpy float64", 1024, "-", f"{seconds:.3f}", f"{result['numpy_float64_1024']:.3g}", "-"])
    print()
    print(_common.table(HEADERS, rows))
    if "4096" in result["float32"]:
        ratio = result["float32"]["4096"] / result["numpy_float64_1024"]
        print(f"\nfloat32 at batch 4096 / NumPy float64 at batch 1024: {ratio:.1f}x")
    sweeps = ["default"] if args.smoke else args.sweeps
    if sweeps:
        kernel_size = 64 if args.smoke else 4096
        result["sweeps"] = sweeps_against_kernel(sweeps, kernel_size, args.smoke)
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")


SWEEP_HEADERS = ["sweep", "kernel before", "sweep", "kernel after", "sweep / kernel", "chunks measured", "devices"]


def sweeps_against_kernel(names: list[str], size: int, smoke: bool) -> dict[str, dict]:
    """Each sweep's steady sample-steps/s (its summary's ``throughput``) against the kernel at batch
    ``size`` as the sweep itself measures it (``jaxquad.sweep.run(kernel=size)``, as ``jaxquad
    sweep --kernel``: right before and right after its chunks, at T = 2 s)."""
    import tempfile

    from jaxquad import sweep

    rows, out = [], {}
    for name in names:
        overrides = {"n_samples": 4, "T": _common.SMOKE_T} if smoke else None
        config = sweep.load_config(name, overrides)
        with tempfile.TemporaryDirectory() as folder:
            done = sweep.run(config, Path(folder) / "out", overwrite=True, progress=False, figures=False, kernel=size)
        t, k = done.summary["throughput"], done.summary["kernel"]
        out[name] = {"kernel_before": k["before"], "sweep": t["sample_steps_per_s"], "kernel_after": k["after"],
                     "ratio": done.summary["throughput_of_kernel"], "measured_chunks": t["measured_chunks"],
                     "devices": t["devices"]}  # fmt: skip
        rows.append([name, f"{k['before']:.3g}", f"{t['sample_steps_per_s']:.3g}", f"{k['after']:.3g}",
                     f"{100 * out[name]['ratio']:.0f} %", t["measured_chunks"], t["devices"]])  # fmt: skip
        _common.print_row(SWEEP_HEADERS, rows[-1])
    print(f"\n# sweeps against the float32 kernel at batch {size} (T = 2 s, measured by each sweep)")
    print(_common.table(SWEEP_HEADERS, rows))
    return out


if __name__ == "__main__":
    main()
