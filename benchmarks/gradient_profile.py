"""Where a gradient step's time goes: kernel time per stage of the closed loop, forward pass against gradient.

    python benchmarks/gradient_profile.py [--smoke] [--samples 256] [--T 0.2] [--devices 1] [--json FILE]

The objective and both cases are ``gradient_cost.py``'s (shared gains; per-sample mass, inertia
and disturbance step amplitudes). For this process only, each stage function of the vector field
(the position loop, the desired attitude (30), the command filter (12), the attitude loop, the
plant) and the rollout's estimate clip and metrics update are wrapped in a ``jax.named_scope``.
The wrapping changes the programs' names, not their arithmetic. Each compiled program (forward,
and ``jax.value_and_grad``) then runs once under ``jax.profiler.trace``, and every kernel of the
trace (an XLA CPU thunk, named after its HLO instruction) is counted in the outermost stage scope
of that instruction's ``op_name``. So a fusion that mixes stages is counted in one of them, and
kernels outside every stage are "unscoped" (RK4's combinations, the state's concatenation, the
freezing of diverged samples, the cotangent sums).

The gradient's column holds the forward pass, the recomputed step of the adjoint's reverse scan
and its transpose: XLA fuses the recomputed step into the transposed kernels, so the three are
not told apart. Under the profiler the kernel times are not the program's run time, and a
change that makes the program faster can make its kernels look slower (benchmarks/RESULTS.md
§0n). Read the shares within one run, and take run times from ``gradient_cost.py``.
"""

from __future__ import annotations

import functools
import gzip
import json
import re
import sys
import tempfile
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402
import gradient_cost  # noqa: E402

PREFIX = "stage_"
# (module, function, stage): the functions wrapped, each in the scope of its stage
STAGES = [
    ("jaxquad.model.position_loop", "control", "position loop"),
    ("jaxquad.model.attitude_loop", "desired_attitude", "desired attitude"),
    ("jaxquad.model.command_filter", "derivative", "command filter"),
    ("jaxquad.model.command_filter", "reference", "command filter"),
    ("jaxquad.model.attitude_loop", "control", "attitude loop"),
    ("jaxquad.model.plant", "derivative", "plant"),
    ("jaxquad.model.closed_loop", "clip_estimates", "estimate clip"),
    ("jaxquad.sim.metrics", "update", "metrics"),
]
UNSCOPED = "unscoped"
CONTROL_FLOW = ("while", "conditional", "call")  # thunks that span the kernels inside them


def scope_stages() -> None:
    """Wrap each function of STAGES in ``jax.named_scope`` (before anything is traced)."""
    import importlib

    for module_name, name, stage in STAGES:
        module = importlib.import_module(module_name)
        setattr(module, name, _scoped(getattr(module, name), PREFIX + stage.replace(" ", "_")))


def _scoped(fn, scope: str):
    import jax

    @functools.wraps(fn)
    def scoped(*args, **kwargs):
        with jax.named_scope(scope):
            return fn(*args, **kwargs)

    return scoped


def stage_of(op_name: str) -> str:
    found = re.search(PREFIX + r"(\w+)", op_name)
    return found.group(1).replace("_", " ") if found else UNSCOPED


def kernel_times(compiled, args, folder: Path) -> tuple[Counter, Counter, dict[str, str]]:
    """(microseconds per instruction, kernels run per instruction, each instruction's stage) of one run."""
    import jax

    stages = {}
    for line in compiled.as_text().splitlines():
        found = re.match(r'\s*(?:ROOT )?%?([\w.\-]+) = (.*?)metadata=\{op_name="([^"]*)"', line)
        opcode = re.search(r" ([a-z][\w-]*)\(", " " + found.group(2)) if found else None
        if found and opcode and opcode.group(1) not in CONTROL_FLOW:
            stages[found.group(1)] = stage_of(found.group(3))
    jax.block_until_ready(compiled(*args))  # warm
    with jax.profiler.trace(str(folder), create_perfetto_trace=True):
        jax.block_until_ready(compiled(*args))
    trace = next(folder.glob("**/*.json.gz"))
    events = json.loads(gzip.decompress(trace.read_bytes()))
    events = events["traceEvents"] if isinstance(events, dict) else events
    micros, count = Counter(), Counter()
    for event in events:
        name = event.get("name", "")
        if event.get("ph") == "X" and name in stages:
            micros[name] += event["dur"]
            count[name] += 1
    return micros, count, stages


def profile(case: str, samples: int, T: float, dtype: str, folder: Path) -> dict:
    import jax

    import jaxquad as jq

    horizon = jq.Horizon(T, 1e-3)
    params, axes = _common.monte_carlo_batch(samples, dtype)
    objective, wrt = gradient_cost._objective(case, params, axes, horizon)
    n = horizon.n_steps
    result = {}
    for kind, fn in (("forward", objective), ("gradient", jax.value_and_grad(objective))):
        compiled = jax.jit(fn).lower(wrt, params).compile()
        micros, count, stages = kernel_times(compiled, (wrt, params), folder / case.split()[0] / kind)
        per_stage_us, per_stage_kernels = Counter(), Counter()
        for kernel, t in micros.items():
            per_stage_us[stages[kernel]] += t / n
            per_stage_kernels[stages[kernel]] += count[kernel] / n
        result[kind] = {
            "us_per_step": dict(per_stage_us),
            "kernels_per_step": dict(per_stage_kernels),
            "top_kernels": [{"kernel": k, "stage": stages[k], "us_per_step": t / n} for k, t in micros.most_common(10)],
        }
    return result


def stage_rows(fwd: dict, grad: dict) -> list[list[str]]:
    """Table rows: each stage (longest in the gradient first), then the total, as "us (kernels)"
    per step of both passes and their ratio."""

    def with_total(counts: dict) -> dict:
        return {**counts, "total": sum(counts.values())}

    us = [with_total(p["us_per_step"]) for p in (fwd, grad)]
    kernels = [with_total(p["kernels_per_step"]) for p in (fwd, grad)]
    stages = sorted((set(us[0]) | set(us[1])) - {"total"}, key=lambda s: -us[1].get(s, 0.0))
    rows = []
    for stage in [*stages, "total"]:
        cells = [f"{u.get(stage, 0.0):.1f} ({k.get(stage, 0.0):.0f})" for u, k in zip(us, kernels, strict=True)]
        ratio = f"{us[1].get(stage, 0.0) / us[0][stage]:.1f}" if us[0].get(stage, 0.0) > 0 else ""
        rows.append([stage, *cells, ratio])
    return rows


def main() -> None:
    parser = _common.parser(__doc__, "64 samples", repeats=1, smoke="8 samples, T = 0.05 s, shared gains only")
    parser.add_argument("--samples", type=int, default=None, help="default 256 (64 with --quick)")
    parser.add_argument("--T", type=float, default=None, help="horizon (s); default 0.2")
    parser.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    parser.add_argument("--json", type=Path, help="write the profiles here")
    args = parser.parse_args()
    samples = args.samples or (8 if args.smoke else 64 if args.quick else 256)
    T = args.T or (0.05 if args.smoke else 0.2)
    _common.use_host_devices(args.devices or 1)  # one device: one program's kernels, not two interleaved
    scope_stages()
    info = _common.machine()
    _common.print_machine(info)
    print(f"# {samples} samples, T = {T} s, {args.dtype}; kernel microseconds per step (kernels per step)")
    results: dict = {"machine": info, "samples": samples, "T": T, "dtype": args.dtype, "cases": {}}
    cases = gradient_cost.CASES[:1] if args.smoke else gradient_cost.CASES
    with tempfile.TemporaryDirectory(prefix="gradient_profile_") as tmp:
        for case in cases:
            results["cases"][case] = prof = profile(case, samples, T, args.dtype, Path(tmp))
            fwd, grad = prof["forward"], prof["gradient"]
            print(f"\n## {case}\n")
            print(_common.table(["stage", "forward", "gradient", "gradient / forward"], stage_rows(fwd, grad)))
            top = [[k["kernel"], k["stage"], f"{k['us_per_step']:.1f}"] for k in grad["top_kernels"]]
            print("\nlongest gradient kernels:\n")
            print(_common.table(["HLO instruction", "stage", "us per step"], top))
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
