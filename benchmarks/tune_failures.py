"""Which samples the tuned gain sets fail on, and why the gradient is stopped there.

1. Held-out failures (the tuner report's samples and seeds, ``--samples`` per scenario, on the
   training distribution and the wider validation one) of each committed gain set: the count
   by failure mode (diverged, or the input limit that holds the limit cycle) and the sampled
   value whose lower and upper thirds differ most in failure rate;
2. the edge the gradient runs into from the slowed start (gains/table2_slow_adaptation.toml,
   the objective of tuning/robust_slow_adaptation.toml): the gradient per gain group, the
   objective along the sign of the gradient restricted to each group (Adam's first step), the
   training samples that jump there with their limit shares, and the objective's terms along
   the normalised gradient: what the descent buys and what it pays in saturation.

    python benchmarks/tune_failures.py [--quick]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import SMOKE_SAMPLES, machine, parser, peak_rss_mib, print_machine, smoke_tune_config, table  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
GAIN_FILES = {
    "Table 2": None,
    "gradient from Table 2 (robust_tuned)": "gains/robust_tuned.toml",
    "CMA-ES from Table 2 (robust_cma_es)": "gains/robust_cma_es.toml",
    "Table 2, gamma x 0.01 (table2_slow_adaptation)": "gains/table2_slow_adaptation.toml",
    "CMA-ES from it (robust_slow_adaptation_cma_es)": "gains/robust_slow_adaptation_cma_es.toml",
}
GROUPS = {
    "position lam, alpha, c": ("position.lam", "position.alpha", "position.c"),
    "position h1, h2": ("position.h1", "position.h2"),
    "position gamma": ("position.gamma",),
    "position o": ("position.o",),
    "attitude (all)": ("attitude.lam", "attitude.alpha", "attitude.c", "attitude.h3", "attitude.h4",
                       "attitude.gamma", "attitude.o"),
    "filter wn, zeta": ("filter.wn", "filter.zeta"),
}  # fmt: skip
JUMP = 10.0  # a training sample jumps where its cost exceeds this multiple of its cost at the start


def main() -> int:
    p = parser(__doc__, "256 held-out samples per scenario, coarser line scans", repeats=1,
               smoke="a tiny copy of the edge config, 2 held-out samples, 3-point scans")  # fmt: skip
    p.add_argument("--samples", type=int, default=1024)
    p.add_argument("--edge-config", type=Path, default=ROOT / "tuning" / "robust_slow_adaptation.toml")
    args = p.parse_args()
    print_machine(machine())  # as `jaxquad tune` runs it: one device, float32
    samples = SMOKE_SAMPLES if args.smoke else 256 if args.quick else args.samples
    if args.smoke:
        args.edge_config = smoke_tune_config(args.edge_config, Path(tempfile.mkdtemp(prefix="smoke_")))

    import jax.numpy as jnp
    import numpy as np

    import jaxquad as jq
    from jaxquad.io.gains_io import load_gains
    from jaxquad.sweep import load_config, make_sampler
    from jaxquad.tune import report
    from jaxquad.tune.config import load_tune_config
    from jaxquad.tune.objective import sample_cost
    from jaxquad.tune.problem import make_problem

    config = load_tune_config(args.edge_config)
    gain_sets = {k: jq.table2_gains(config.dtype) if f is None else load_gains(ROOT / f, config.dtype)
                 for k, f in GAIN_FILES.items()}  # fmt: skip

    print(f"\n## 1. Held-out failures ({samples} samples per scenario, the tuner report's seeds)\n")
    rows = []
    for (_, scenario), held in report.held_out_sets(config).items():
        results = report.evaluate(gain_sets, held, samples, config.dtype, progress=False)
        for name, r in results.items():
            rows.append([f"{held.name} {scenario}", name, f"{100 * r['success_rate']:.1f} %",
                         report.failure_line(r["failures"])])  # fmt: skip
    print(table(["held out", "gains", "success", "failures"], rows))

    print(
        f"\n## 2. The edge from the slowed start ({args.edge_config.name}, {config.train_samples} training samples)\n"
    )
    problem = make_problem(config)
    raw0 = problem.space.raw(problem.base)
    (value, m0), grad = problem.value_and_grad(raw0, problem.params)
    costs0 = np.asarray(sample_cost(m0, problem.weights))

    def sign_on(keys: tuple[str, ...]) -> dict:
        """-sign(gradient) on the gains ``keys``, zero elsewhere (Adam's first step there)."""
        return {k: -jnp.sign(grad[k]) if k in keys else jnp.zeros_like(grad[k]) for k in raw0}

    def along(direction: dict, t: float):
        """(J_i, metrics) of every training sample at raw0 + t direction."""
        return problem.sample_costs(problem.copies({k: raw0[k] + t * direction[k] for k in raw0}))

    norms = {g: float(np.sqrt(sum(np.sum(np.asarray(grad[k]) ** 2) for k in ks))) for g, ks in GROUPS.items()}
    ts = np.linspace(0.0, 0.3, 3 if args.smoke else 16 if args.quick else 31)
    rows = []
    for group, keys in GROUPS.items():
        direction = sign_on(keys)
        line = {k: jnp.stack([raw0[k] + t * direction[k] for t in ts]) for k in raw0}
        values = np.asarray(problem.values(line, problem.params), np.float64)
        jumps = ts[values > 1.5 * float(value)]
        rows.append([group, f"{norms[group]:.3g}", f"{values.min():.4f}", f"{values[-1]:.4g}",
                     f"{jumps[0]:.2f}" if jumps.size else "none"])  # fmt: skip
    norm = float(np.sqrt(sum(v**2 for v in norms.values())))
    print(f"objective at the start {float(value):.4f}; gradient norm {norm:.3g}\n")
    print(table(["group moved by -sign(gradient)", "|gradient| of the group", "lowest", "at 0.3", "first jump at"],
                rows))  # fmt: skip

    direction = sign_on(GROUPS["position lam, alpha, c"])
    train = make_sampler(load_config(config.resolve(config.train)), config.dtype)
    drawn = train.columns(train.draw(np.arange(config.train_samples)))

    def row(label: str, i: int, cost: str, m) -> list[str]:
        scales = [f"{k.removesuffix('_scale')} x{drawn[k][i]:.3f}" for k in ("mass_scale", "Jxy_scale") if k in drawn]
        plant = ", ".join([str(drawn["scenario"][i]), *scales])
        shares = [f"{float(getattr(m, f'{k}_sat_fraction')[i]):.2f}" for k in ("tilt", "torque", "thrust")]
        return [label, str(i), plant, cost, f"{1e3 * float(m.pos_ultimate[i]):.3g}", *shares]

    rows, dt = [], ts[1] - ts[0]
    for t in ts:
        costs, m = along(direction, t)
        jumped = [int(i) for i in np.flatnonzero(np.asarray(costs) > JUMP * costs0)[:3]]
        if jumped:
            c, before = along(direction, t - dt)
            rows += [row(f"{t - dt:.2f}", i, f"{float(c[i]):.3g} (at 0: {costs0[i]:.3g})", before) for i in jumped]
            rows += [row(f"{t:.2f}", i, f"{float(costs[i]):.3g}", m) for i in jumped]
            break
    print("\nthe first training samples to jump along -sign(gradient) on position lam, alpha, c: one scan step")
    print("before the jump, and at it:\n")
    print(table(["step (raw)", "sample", "sampled plant", "cost", "pos_ultimate (mm)", "tilt share", "torque share",
                 "thrust share"], rows))  # fmt: skip

    w = problem.weights
    rows = []
    for t in np.linspace(
        0.0, 0.45, 2 if args.smoke else 10 if args.quick else 19
    ):  # raw0 - t grad / |grad|, rounded as in RESULTS §9
        costs, m = problem.sample_costs(problem.copies({k: raw0[k] - t * grad[k] / norm for k in raw0}))
        mean = {k: float(np.mean(np.asarray(getattr(m, k), np.float64) ** 2)) for k in
                ("pos_rmse", "pos_rmse_late", "du_pos_rms", "du_att_rms")}  # fmt: skip
        late = float(w.late) * mean["pos_rmse_late"] + float(w.ultimate) * float(np.mean(m.pos_ultimate_smooth))
        rows.append([f"{t:.3f}", f"{float(np.mean(costs)):.4f}", f"{float(w.track) * mean['pos_rmse']:.4f}",
                     f"{late:.4f}", f"{mean['du_pos_rms'] + mean['du_att_rms']:.2f}",
                     f"{float(np.mean(m.sat_fraction)):.4f}", f"{100 * float(np.mean(m.success)):.1f} %"])  # fmt: skip
    print("\nthe objective's terms along the normalised negative gradient (raw units):\n")
    print(table(["step", "objective", "track", "late + ultimate", "mean du_pos^2 + du_att^2", "sat_fraction",
                 "training success"], rows))  # fmt: skip
    print(f"\npeak RSS {peak_rss_mib():.0f} MiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
