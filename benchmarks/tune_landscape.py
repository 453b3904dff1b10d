"""Why a pathwise gradient cannot descend the tuning objective: a line scan through a gain set.

From a gain set (default: the CMA-ES best of the headline run, gains/robust_cma_es.toml), step
along the objective's negative gradient in the raw space of the reparametrisation and evaluate
the training objective of a tune config at every step, in float64 (so rounding cannot be the
cause). The table gives, per step, the objective, how many of the training samples jumped (cost
over 10x their cost at the start) and the worst of them; the per-sample gradient norms at the
start show how far each sample's sensitivity is from its cost. The figure shows the objective
along the line and the position error of the worst jumping sample on both sides of its jump.

    python benchmarks/tune_landscape.py [--gains gains/robust_cma_es.toml] [--out out/landscape]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parser, smoke_tune_config, start  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    p = parser(__doc__, "11 steps instead of 41", repeats=1, smoke="a tiny copy of the config, 3 steps")
    p.add_argument("--config", type=Path, default=ROOT / "tuning" / "robust.toml")
    p.add_argument("--gains", type=Path, default=ROOT / "gains" / "robust_cma_es.toml")
    p.add_argument("--length", type=float, default=0.2, help="largest step (raw units, Euclidean)")
    p.add_argument("--out", type=Path, default=ROOT / "out" / "landscape")
    args = p.parse_args()
    start(args)
    if args.smoke:
        args.config = smoke_tune_config(args.config, Path(tempfile.mkdtemp(prefix="smoke_")))
        args.out = args.config.parent

    import jax
    import jax.numpy as jnp
    import matplotlib.pyplot as plt
    import numpy as np

    import jaxquad as jq
    import jaxquad.plots  # noqa: F401  (Agg backend)
    from jaxquad._pytree import replace
    from jaxquad.io.gains_io import load_gains
    from jaxquad.sweep import load_config, sample_one
    from jaxquad.tune.config import load_tune_config
    from jaxquad.tune.problem import make_problem

    config = load_tune_config(args.config).model_copy(update={"dtype": "float64", "smoothing": 0.0})
    problem = make_problem(config)
    n = problem.n_samples
    raw = problem.space.raw(load_gains(args.gains, "float64"))

    grad_fn = jax.jit(jax.grad(lambda c: jnp.sum(problem.sample_costs(c)[0])))
    per_sample = grad_fn(problem.copies(raw))
    norms = np.sqrt(sum(np.sum(np.asarray(g).reshape(n, -1) ** 2, axis=1) for g in per_sample.values()))
    total = {k: np.asarray(g).sum(0) / n for k, g in per_sample.items()}
    length = np.sqrt(sum(np.sum(g**2) for g in total.values()))
    direction = {k: -g / length for k, g in total.items()}
    forward = jax.jit(problem.sample_costs)
    c0 = np.asarray(forward(problem.copies(raw))[0])
    print(f"\n{args.gains.name} on {n} training samples of {config.train} (float64): objective {c0.mean():.4f}")
    q = np.quantile(norms / c0, [0.5, 0.9, 1.0])
    print(f"per-sample |dJ_i/d raw| / J_i: median {q[0]:.3g}, p90 {q[1]:.3g}, max {q[2]:.3g}; "
          f"|mean gradient| {length:.3g}")  # fmt: skip

    steps = np.linspace(0.0, args.length, 3 if args.smoke else 11 if args.quick else 41)
    rows, all_costs = [], []
    for s in steps:
        c, m = forward(problem.copies({k: raw[k] + s * direction[k] for k in raw}))
        c = np.asarray(c)
        all_costs.append(c)
        jumped = np.flatnonzero(c > 10 * c0)
        worst = int(np.argmax(c / c0))
        rows.append((s, c.mean(), len(jumped), worst, c[worst], float(m.pos_ultimate[worst])))
    print(f"\n{'step':>7s} {'objective':>10s} {'jumped':>7s} {'worst':>6s} {'its cost':>9s} {'its ult (m)':>11s}")
    for s, v, j, w, cw, u in rows:
        print(f"{s:7.4f} {v:10.4f} {j:7d} {w:6d} {cw:9.3g} {u:11.4f}")
    all_costs = np.array(all_costs)
    ratio = all_costs / c0
    print(f"\n{int(np.sum(ratio.max(0) > 10))} of {n} samples jump somewhere on the line; "
          f"{int(np.sum(ratio.max(1) > 10))} of {len(steps)} steps have a jump")  # fmt: skip

    args.out.mkdir(parents=True, exist_ok=True)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 3.8))
    ax0.semilogy(steps, all_costs.mean(1), "o-", ms=3)
    ax0.set(xlabel="step along -gradient (raw units)", ylabel="training objective", title=args.gains.name)
    ax0.grid(True, alpha=0.3)
    worst = int(np.argmax(ratio.max(0)))
    k = int(np.argmax(ratio[:, worst]))
    calm = int(np.argmin(np.abs(steps - steps[k]) + 1e9 * (ratio[:, worst] > 2)))
    one = sample_one(load_config(config.resolve(config.train)), worst, "float64")  # training sample i is index i
    for idx, style in ((calm, "-"), (k, "--")):
        gains = problem.space.gains({key: raw[key] + steps[idx] * direction[key] for key in raw}, problem.base)
        _, tr = jq.simulate(replace(one, gains=gains), problem.horizon, save_every=10)
        e = np.linalg.norm(np.asarray(tr.state.plant.p) - np.asarray(tr.outputs.ref.p), axis=-1)
        ax1.semilogy(np.asarray(tr.t), e, style, label=f"step {steps[idx]:.3f}: J = {all_costs[idx, worst]:.3g}")
    ax1.set(xlabel="t (s)", ylabel="|e_p| (m)", title=f"training sample {worst}")
    ax1.legend()
    ax1.grid(True, alpha=0.3)
    fig.savefig(args.out / f"landscape_{args.gains.stem}.png", dpi=110, bbox_inches="tight")
    print(f"figure: {args.out / f'landscape_{args.gains.stem}.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
