"""The adaptation rate is what makes the tuning objective rough: Table 2 with slower adaptation.

Table 2 gains with the adaptation gains gamma of both loops (position gamma1, attitude gamma2,
(23)/(40)) scaled by a factor, everything else unchanged:

1. the training objective of a tune config (default tuning/robust.toml: 64 samples, float32, as
   ``jaxquad tune`` evaluates it) and the training success rate for each factor;
2. from the factor ``--factor`` (default 0.01), the tuner's pathwise gradient (its norm) and
   Adam steps on it (clip + Adam, constant rate ``--rate``), with gamma's range widened down to
   ``--gamma-min`` so that the slower rates lie inside the tuning space;
3. held-out success (``--samples`` per scenario, the report's seeds) of Table 2 and of Table 2
   with gamma times ``--factor``, on the training distribution and on the wider validation one.

    python benchmarks/tune_adaptation.py [--quick] [--factor 0.01]
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import SMOKE_SAMPLES, machine, parser, print_machine, smoke_tune_config, table  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FACTORS = (1.0, 0.5, 0.3, 0.1, 0.03, 0.01, 0.001, 0.0)
GAMMAS = ("position.gamma", "attitude.gamma")


def main() -> int:
    p = parser(__doc__, "2 Adam steps, 256 held-out samples per scenario", repeats=1,
               smoke="a tiny copy of the config, 2 factors, 2 Adam steps, 2 held-out samples")  # fmt: skip
    p.add_argument("--config", type=Path, default=ROOT / "tuning" / "robust.toml")
    p.add_argument("--factor", type=float, default=0.01)
    p.add_argument("--gamma-min", type=float, default=2e-4)
    p.add_argument("--rate", type=float, default=0.03)
    p.add_argument("--steps", type=int, default=8)
    p.add_argument("--samples", type=int, default=1024)
    args = p.parse_args()
    factors = FACTORS
    if args.smoke:
        args.config = smoke_tune_config(args.config, Path(tempfile.mkdtemp(prefix="smoke_")))
        args.steps, args.samples, factors = 2, SMOKE_SAMPLES, (1.0, args.factor)
    print_machine(machine())  # as `jaxquad tune` runs it: one device, float32 unless the config says float64

    import numpy as np
    import optax

    from jaxquad._pytree import get_path, set_path
    from jaxquad.tune import report
    from jaxquad.tune.config import load_tune_config
    from jaxquad.tune.objective import batch_metrics, sample_cost
    from jaxquad.tune.problem import make_problem
    from jaxquad.tune.train import optimizer, tuner

    config = load_tune_config(args.config)
    wide = {k: v.model_copy(update={"min": args.gamma_min}) for k, v in config.tune.items() if k in GAMMAS}
    config = config.model_copy(update={"tune": config.tune | wide})
    problem = make_problem(config)

    def slowed(factor):
        gains = problem.base
        for path in GAMMAS:
            gains = set_path(gains, path, get_path(gains, path) * factor)
        return gains

    # 1. the objective against the adaptation rate
    rows = []
    for factor in factors:
        m = batch_metrics(slowed(factor), problem.params, problem.in_axes, problem.horizon, False)
        cost = np.asarray(sample_cost(m, problem.weights), np.float64)
        rows.append([f"{factor:g}", f"{cost.mean():.4f}", f"{np.mean(np.asarray(m.success)):.3f}",
                     f"{float(np.mean(np.asarray(m.pos_rmse))):.4f}",
                     f"{1e3 * np.quantile(np.asarray(m.pos_ultimate), 0.95):.2f}"])  # fmt: skip
    print(f"\n## 1. Training objective of {args.config.name}, Table 2 with gamma x factor (both loops)\n")
    print(table(["factor", "objective", "success", "pos_rmse mean (m)", "pos_ult p95 (mm)"], rows))

    # 2. the pathwise gradient and Adam from the slowed set
    opt = optimizer(config.model_copy(update={"schedule": "constant", "warmup": 0, "learning_rate": args.rate}))
    adam = tuner(opt)
    state, rows = adam.init(problem.space.raw(slowed(args.factor))), []
    for step in range(2 if args.quick else args.steps):
        t0 = time.perf_counter()
        (value, m), grads = problem.value_and_grad(state.raw, problem.params)
        state, _ = adam.update(state, float(value), grads)
        rows.append([step, f"{float(value):.4f}", f"{state.best_value:.4f}", f"{float(optax.tree.norm(grads)):.3g}",
                     f"{np.mean(np.asarray(m.success)):.3f}", f"{time.perf_counter() - t0:.0f}"])  # fmt: skip
    print(f"\n## 2. Adam (constant rate {args.rate}) on the pathwise gradient from gamma x {args.factor:g}, "
          f"gamma >= {args.gamma_min:g}\n")  # fmt: skip
    print(table(["step", "objective", "best", "|gradient|", "success", "s"], rows))

    # 3. held-out success
    n = 256 if args.quick else args.samples
    gain_sets = {"Table 2": problem.base, f"gamma x {args.factor:g}": slowed(args.factor)}
    rows = []
    for (label, scenario), held in report.held_out_sets(config).items():
        results = report.evaluate(gain_sets, held, n, config.dtype, progress=False)
        for name, r in results.items():
            rows.append([f"{label.replace('_', ' ')}, {scenario}", name, f"{100 * r['success_rate']:.1f} %",
                         f"{r['pos_rmse_mean']:.4f}", f"{1e3 * r['pos_ultimate_p95']:.2f}",
                         f"{r['sat_fraction_mean']:.3f}"])  # fmt: skip
    print(f"\n## 3. Held out, {n} samples per scenario (the report's seeds)\n")
    print(table(["distribution", "gains", "success", "pos_rmse mean (m)", "pos_ult p95 (mm)", "sat_fraction"], rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
