"""Tuning methods at equal wall time: the hybrid, CMA-ES, random search and Adam, several seeds.

For each tune config (default: tuning/robust.toml, from Table 2, and
tuning/robust_slow_adaptation.toml, from the slowed start), on its training batch and objective
exactly as ``jaxquad tune`` evaluates them:

1. every program is compiled first (compile times printed apart), then each method runs for
   ``--wall`` seconds per seed: the hybrid (:mod:`jaxquad.tune.hybrid`), CMA-ES and random
   search (:mod:`jaxquad.tune.baselines`) with seeds 0..``--seeds``-1, and Adam on the pathwise
   gradient (:func:`jaxquad.tune.train.gradient_tune`, deterministic, so one run);
2. a table of the best training objective at the wall budget (median, min-max over seeds), the
   rollouts spent (a gradient counted at its measured cost in forward rollouts), and per seed
   whether the hybrid ended below CMA-ES;
3. the learning curves (best objective against wall time, every seed) on one figure;
4. the lowest hybrid set of each config on ``--fresh`` fresh samples per scenario of the train
   and validation sweeps (their seeds + 2000: neither training, guard nor the tuner's report saw
   them), next to the lowest CMA-ES set and the recommended gains.

    python benchmarks/tune_methods.py [--wall 60] [--seeds 5] [--json methods.json]
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402
from _common import SMOKE_SAMPLES, machine, parser, print_machine, smoke_tune_config, table  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = (ROOT / "tuning" / "robust.toml", ROOT / "tuning" / "robust_slow_adaptation.toml")


def main() -> int:
    p = parser(__doc__, "20 s per method and seed, 2 seeds, 256 fresh samples", repeats=1,
               smoke="tiny copies of the configs, 0.5 s per method, 1 seed, 2 fresh samples")  # fmt: skip
    p.add_argument("--config", type=Path, action="append", help="tune config (repeatable; default: both headline)")
    p.add_argument("--wall", type=float, default=60.0, help="seconds per method and seed")
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--fresh", type=int, default=2000, help="fresh held-out samples per scenario (0: none)")
    p.add_argument("--methods", default="hybrid,cma_es,random_search,adam",
                   help="comma-separated: hybrid[_inject|_apart], cma_es, random_search, adam")  # fmt: skip
    p.add_argument("--json", type=Path, help="write the results here")
    p.add_argument("--out", type=Path, default=ROOT / "out" / "tune_methods", help="figure and gains files")
    args = p.parse_args()
    from _common import use_host_devices

    use_host_devices(args.devices)  # before anything starts JAX (the smoke configs import jaxquad)
    configs = args.config or list(CONFIGS)
    if args.quick:
        args.wall, args.seeds, args.fresh = 20.0, 2, 256
    if args.smoke:
        folder = Path(tempfile.mkdtemp(prefix="smoke_"))
        configs = [smoke_tune_config(configs[0], folder)]
        args.wall, args.seeds, args.fresh, args.out = 0.5, 1, SMOKE_SAMPLES, folder
    info = machine()
    print_machine(info)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from jaxquad.io.gains_io import load_gains, save_gains
    from jaxquad.tune import hybrid
    from jaxquad.tune.config import load_tune_config
    from jaxquad.tune.problem import make_problem
    from jaxquad.tune.train import gradient_tune

    args.out.mkdir(parents=True, exist_ok=True)
    results: dict = {"machine": info, "wall_s": args.wall, "seeds": args.seeds, "configs": {}}
    fig, axes = plt.subplots(1, len(configs), figsize=(6.5 * len(configs), 4.2), squeeze=False)
    for ax, path in zip(axes[0], configs, strict=True):
        config = load_tune_config(path)
        settings = config.hybrid.model_copy(update={"generations": 10**6})
        problem, guard = make_problem(config), hybrid.guard_problem(config)
        compile_s = _compile_times(problem, guard)
        print(f"\n## {path.name}: first call (compile and run) and second call (run), s\n")
        print(table(["program", "first call", "second call"],
                    [[k, f"{a:.1f}", f"{b:.2f}"] for k, (a, b) in compile_s.items()]))  # fmt: skip
        names = args.methods.split(",")
        runs: dict[str, list[dict]] = {name: [] for name in names}
        best_sets = {}
        for seed in range(args.seeds):
            for name in [m for m in names if m != "adam"]:
                best, value, history = _method(name, problem, guard, config, settings, seed, args.wall)
                at = _at(history, args.wall)  # a run overshoots by its last generation: judged at the budget
                runs[name].append({"seed": seed, "objective": at, "final_objective": value, "history": history})
                if name not in best_sets or value < best_sets[name][1]:
                    best_sets[name] = (best, value)
                print(f"{path.stem} seed {seed} {name}: {value:.5g} after {history[-1]['wall_s']:.1f} s, "
                      f"{history[-1]['rollouts']:.0f} rollouts", flush=True)  # fmt: skip
        adam_cost = compile_s["value_and_grad"][1] / (compile_s["values (8 candidates)"][1] / 8)
        if "adam" in runs:
            with tempfile.TemporaryDirectory() as folder:
                steps = max(1, int(args.wall / max(compile_s["value_and_grad"][1], 1e-3)) + 1)
                adam_config = config.model_copy(update={"steps": steps})
                best, value, history = gradient_tune(problem, adam_config, Path(folder), "benchmark", progress=False)
            within = [h for h in history if h["wall_s"] <= args.wall] or history[:1]
            curve = [{"best_objective": float(np.minimum.accumulate([h["objective"] for h in within])[i]),
                      "wall_s": h["wall_s"], "rollouts": (i + 1) * adam_cost * problem.n_samples}
                     for i, h in enumerate(within)]  # fmt: skip
            runs["adam"].append({"seed": None, "objective": curve[-1]["best_objective"], "history": curve})
            print(f"{path.stem} adam: {curve[-1]['best_objective']:.5g} after {curve[-1]['wall_s']:.1f} s")

        rows = []
        for name, entries in runs.items():
            values = np.asarray([e["objective"] for e in entries])
            rollouts = np.asarray([e["history"][-1]["rollouts"] for e in entries])
            rows.append([name, len(entries), f"{np.median(values):.4f}", f"{values.min():.4f}-{values.max():.4f}",
                         f"{np.median(rollouts):.0f}"])  # fmt: skip
        wins = {}
        print(f"\n## {path.name}: best training objective after {args.wall:g} s per run ({problem.n_samples} "
              f"samples; a gradient counted as {adam_cost:.1f} rollouts per sample)\n")  # fmt: skip
        print(table(["method", "runs", "median", "min-max", "rollouts (median)"], rows))
        for name in [m for m in runs if m.startswith("hybrid") and "cma_es" in runs]:
            pairs = list(zip(runs[name], runs["cma_es"], strict=True))
            wins[name] = sum(h["objective"] < c["objective"] for h, c in pairs)
            print(f"\n{name} below CMA-ES in {wins[name]} of {len(pairs)} seeds: "
                  + ", ".join(f"{h['objective']:.4f} vs {c['objective']:.4f}" for h, c in pairs))  # fmt: skip
        colours = dict(zip(names, ("C0", "C1", "C2", "C3", "C4", "C5"), strict=False))
        for name, entries in runs.items():
            for i, e in enumerate(entries):
                ax.step([h["wall_s"] for h in e["history"]], [h["best_objective"] for h in e["history"]],
                        where="post", color=colours[name], alpha=0.7, label=name if i == 0 else None)  # fmt: skip
        ax.set(yscale="log", xlabel="wall time (s, compile excluded)", ylabel="best training objective",
               title=f"{path.stem}: {args.seeds} seeds, {problem.n_samples} samples")  # fmt: skip
        ax.grid(alpha=0.3)
        ax.legend()

        results["configs"][path.name] = {
            "compile_s": compile_s, "gradient_cost_rollouts_per_sample": adam_cost, "wins_over_cma_es": wins,
            "runs": runs,
        }  # fmt: skip
        for name, (raw, _) in best_sets.items():
            header = f"lowest {name} set of benchmarks/tune_methods.py on {path.name} ({args.wall:g} s per run)"
            save_gains(problem.space.gains(raw, problem.base), args.out / f"{path.stem}_{name}.toml", header=header)
        if args.fresh == 0:
            continue
        gain_sets = {name: problem.space.gains(raw, problem.base) for name, (raw, _) in best_sets.items()
                     if name != "random_search"}  # fmt: skip
        gain_sets["recommended"] = load_gains("recommended", config.dtype)
        fresh = _common.fresh_held_out(config, gain_sets, args.fresh)
        print(f"\n## {path.name}: {args.fresh} fresh samples per scenario (seeds + {_common.FRESH_SEED_OFFSET})\n")
        print(_common.fresh_table(fresh))
        results["configs"][path.name]["fresh"] = fresh
    fig.tight_layout()
    fig.savefig(args.out / "tune_methods.png", dpi=110)
    print(f"\nfigure: {args.out / 'tune_methods.png'}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1, default=float) + "\n")
    return 0


def _at(history: list[dict], wall: float) -> float:
    """The best objective a run had reached by ``wall`` seconds (its first row if none is earlier)."""
    rows = [h for h in history if h["wall_s"] <= wall] or history[:1]
    return float(min(h["best_objective"] for h in rows))


def _compile_times(problem, guard) -> dict[str, tuple[float, float]]:
    """(first call, second call) in s of the three programs every method runs."""
    import jax

    from jaxquad.tune import baselines

    raw = problem.space.raw(problem.base)
    stacked = baselines.stack([raw] * 8)
    out = {}
    for name, call in (
        ("values (8 candidates)", lambda: problem.values(stacked, problem.params)),
        ("guard values", lambda: guard.values(stacked, guard.params)),
        ("value_and_grad", lambda: problem.value_and_grad(raw, problem.params)),
    ):
        times = []
        for _ in range(2):
            t0 = time.perf_counter()
            jax.block_until_ready(call())
            times.append(time.perf_counter() - t0)
        out[name] = (times[0], times[1])
    return out


def _method(name: str, problem, guard, config, settings, seed: int, wall: float):
    """(best raw, objective, history) of one method's run of ``wall`` seconds."""
    from jaxquad.tune import baselines, hybrid

    if name.startswith("hybrid"):  # "hybrid": the config's settings; "hybrid_inject" / "hybrid_apart": inject on / off
        if name != "hybrid":
            settings = settings.model_copy(update={"inject": name == "hybrid_inject"})
        return hybrid.tune(problem, guard, settings, progress=False, wall_s=wall, seed=seed)
    if name == "cma_es":
        return baselines.cma_es(problem, 10**12, settings.sigma, settings.population, seed, progress=False, wall_s=wall)
    factor = config.baselines.random_factor
    return baselines.random_search(problem, 10**12, factor, seed, progress=False, wall_s=wall)


if __name__ == "__main__":
    raise SystemExit(main())
