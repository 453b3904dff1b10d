"""Why no local tuner reaches the CMA-ES objective: two basins, and gradient estimators compared.

On the training objective of a tune config (default tuning/robust.toml: 64 samples, float32,
the objective ``jaxquad tune`` descends), three measurements:

1. Lines: the objective on 21 points of the straight line between two gain sets in the raw
   space of the reparametrisation (Table 2 -> the CMA-ES best, gradient-tuned -> CMA-ES).
2. Inside the CMA-ES basin, from the point ``--inside`` of the way from the gradient-tuned set
   to the CMA-ES set, Adam at the constant rate ``--inside-rate`` on the tuner's own gradient
   (clipped) and on the zeroth-order estimate (sigma 0.1, with its smoothed objective).
3. Estimators that see jumps, from Table 2, Adam until the plain run's budget of rollouts
   (``steps`` x ``train_samples`` of the config, 2,560) is spent: the zeroth-order estimator
   and the mixed first/zeroth-order one (perturbation ``--sigma``, trust tolerance ``--tol``).

The estimators and the descent (the tuner's step around each optimiser) are the package's,
:mod:`jaxquad.tune.estimators`, which defines them.

    python benchmarks/tune_estimators.py [--quick] [--out out/estimators]
"""

from __future__ import annotations

import sys
import tempfile
import time
from collections.abc import Sequence
from functools import partial
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine, parser, print_machine, smoke_tune_config, table  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ZEROTH = [  # (sigma, learning rate, Adam b1, schedule)
    (0.1, 0.1, 0.9, "cosine"),
    (0.1, 0.05, 0.0, "cosine"),
    (0.1, 0.3, 0.0, "constant"),
    (0.5, 0.3, 0.0, "constant"),
]


def main() -> int:
    p = parser(__doc__, "a budget of 256 rollouts, 1 step inside the basin", repeats=1,
               smoke="a tiny copy of the config, 2-3 steps per estimator")  # fmt: skip
    p.add_argument("--config", type=Path, default=ROOT / "tuning" / "robust.toml")
    p.add_argument("--tuned", type=Path, default=ROOT / "gains" / "robust_tuned.toml")
    p.add_argument("--cma", type=Path, default=ROOT / "gains" / "robust_cma_es.toml")
    p.add_argument("--inside", type=float, default=0.3, help="start of part 2 on the tuned -> CMA-ES line")
    p.add_argument("--inside-rate", type=float, default=0.03)
    p.add_argument("--sigma", type=float, default=0.05, help="perturbation of the mixed estimator (raw units)")
    p.add_argument("--tol", type=float, default=0.5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=ROOT / "out" / "estimators")
    args = p.parse_args()
    if args.smoke:
        args.config = smoke_tune_config(args.config, Path(tempfile.mkdtemp(prefix="smoke_")))
        args.out = Path(tempfile.mkdtemp(prefix="smoke_"))
    print_machine(machine())  # as `jaxquad tune` runs it: one device, float32 unless the config says float64

    import jax.numpy as jnp
    import matplotlib.pyplot as plt
    import numpy as np
    import optax

    import jaxquad.plots  # noqa: F401  (Agg backend)
    from jaxquad.io.gains_io import load_gains
    from jaxquad.tune.config import load_tune_config
    from jaxquad.tune.estimators import descend, estimators
    from jaxquad.tune.problem import make_problem
    from jaxquad.tune.train import optimizer

    config = load_tune_config(args.config)
    problem = make_problem(config)
    n, space = problem.n_samples, problem.space
    budget = 6 * n if args.smoke else 256 if args.quick else config.steps * n
    raws = {"Table 2": space.raw(problem.base)}
    for name, path in (("gradient", args.tuned), ("CMA-ES", args.cma)):
        raws[name] = space.raw(load_gains(path, config.dtype))

    pathwise, zeroth, mixed = estimators(problem, tol=args.tol)

    def along(a, b, t):
        return {k: (1 - t) * a[k] + t * b[k] for k in a}

    # 1. lines between gain sets
    ts = np.linspace(0.0, 1.0, 21)
    lines = {}
    for a, b in (("Table 2", "CMA-ES"), ("gradient", "CMA-ES")):
        candidates = {k: jnp.stack([along(raws[a], raws[b], t)[k] for t in ts]) for k in raws[a]}
        lines[f"{a} -> {b}"] = np.asarray(problem.values(candidates, problem.params), np.float64)
    distance = {name: float(np.sqrt(sum(np.sum((np.asarray(r[k]) - np.asarray(raws["Table 2"][k])) ** 2) for k in r)))
                for name, r in raws.items()}  # fmt: skip
    print("\n## 1. The objective on straight lines between gain sets (raw distance from Table 2: "
          + ", ".join(f"{k} {v:.2f}" for k, v in distance.items()) + ")\n")  # fmt: skip
    header = ["line", *[f"{t:.2f}" for t in ts[::2]]]
    print(table(header, [[k, *[f"{x:.3g}" for x in v[::2]]] for k, v in lines.items()]))
    for k, v in lines.items():
        print(f"{k}: highest {v[1:-1].max():.3g} at t = {ts[1:-1][np.argmax(v[1:-1])]:.2f}; lowest {v.min():.4f} "
              f"at t = {ts[np.argmin(v)]:.2f}; falling to it from t = {ts[_falling_from(v)]:.2f}")  # fmt: skip

    def adam(rate, b1, schedule, steps):
        return optax.adam(optax.cosine_decay_schedule(rate, steps) if schedule == "cosine" else rate, b1=b1)

    # 2. inside the CMA-ES basin: the tuner's pathwise gradient, and a zeroth-order estimator
    start = along(raws["gradient"], raws["CMA-ES"], args.inside)
    rate = args.inside_rate
    inside = optimizer(config.model_copy(update={"schedule": "constant", "warmup": 0, "learning_rate": rate}))
    short = args.quick or args.smoke
    path = descend(pathwise, inside, start, 1 if short else 5, 0.0, args.seed)
    zo = descend(zeroth, adam(rate, 0.9, "constant", 0), start, 2 if short else 12, 0.1, args.seed)
    print(f"\n## 2. From t = {args.inside} on the gradient -> CMA-ES line, Adam at constant rate {rate}\n")
    rows = [[k, f"{path[k][1]:.4f}" if k < len(path) else "", f"{path[k][2]:.3g}" if k < len(path) else "",
             f"{zo[k][1]:.4f}", f"{zo[k][2]:.4f}"] for k in range(len(zo))]  # fmt: skip
    print(table(["step", "pathwise (tuner, clipped): objective", "its |gradient|", "zeroth order, sigma 0.1: objective",
                 "its smoothed objective"], rows))  # fmt: skip

    # 3. estimators that see jumps, from Table 2
    runs = [(f"zeroth order, sigma {s}, rate {r}, b1 {b}, {sch}", zeroth, s, 3 * n, partial(adam, r, b, sch))
            for s, r, b, sch in ZEROTH]  # fmt: skip
    runs.append((f"mixed, sigma {args.sigma}, tol {args.tol}, the tuner's optimiser", mixed, args.sigma, 2 * n,
                 lambda steps: optimizer(config.model_copy(update={"steps": steps}))))  # fmt: skip
    results, curves = [], {}
    for name, estimator, sigma, per_step, make_optimizer in runs:
        steps, t0 = budget // per_step, time.perf_counter()
        rows = descend(estimator, make_optimizer(steps), raws["Table 2"], steps, sigma, args.seed)
        curve = np.array([(r, min(v for _, v, _ in rows[: i + 1])) for i, (r, _, _) in enumerate(rows)])
        curves[name] = curve
        at512 = min([b for r, b in curve if r <= 512], default=np.inf)
        note = f"trusted {min(x for *_, x in rows)}-{max(x for *_, x in rows)} of {n}" if estimator is mixed else ""
        results.append([name, f"{at512:.4g}", f"{curve[-1, 1]:.4g}", steps, int(curve[-1, 0]),
                        f"{time.perf_counter() - t0:.0f}", note])  # fmt: skip
        print(f"{name}: best {curve[-1, 1]:.4g} in {int(curve[-1, 0])} rollouts", flush=True)
    print(f"\n## 3. From Table 2 ({lines['Table 2 -> CMA-ES'][0]:.4g}), a budget of {budget} rollouts each\n")
    print(table(["estimator", "best by 512 rollouts", "best", "steps", "rollouts", "s", ""], results))

    args.out.mkdir(parents=True, exist_ok=True)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 3.8))
    for k, v in lines.items():
        ax0.semilogy(ts, v, "o-", ms=3, label=k)
    ax0.set(xlabel="t along the line (raw space)", ylabel="training objective")
    for k, c in curves.items():
        ax1.semilogy(c[:, 0], c[:, 1], "o-", ms=3, label=k)
    ax1.axhline(lines["gradient -> CMA-ES"][-1], color="k", ls="--", lw=0.8, label="CMA-ES best")
    ax1.set(xlabel="rollouts", ylabel="best objective so far")
    for ax in (ax0, ax1):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.savefig(args.out / "estimators.png", dpi=110, bbox_inches="tight")
    print(f"\nfigure: {args.out / 'estimators.png'}")
    return 0


def _falling_from(values: Sequence[float]) -> int:
    """The first index from which the values fall without a rise to their minimum."""
    i = min(range(len(values)), key=values.__getitem__)
    while i > 0 and values[i - 1] >= values[i]:
        i -= 1
    return i


if __name__ == "__main__":
    raise SystemExit(main())
