"""Min-max tuning against the attack: the worst case found before and after, and what it costs.

1. From ``--gains`` (default: the recommended set), the min-max rounds of
   :mod:`jaxquad.tune.adversarial` on the tune config's training batch (default
   tuning/robust_slow_adaptation.toml, ``[adversarial]`` at its defaults unless the config sets
   it): per round the attack's worst pos_ultimate on each scenario's nominal plant against the
   gains it attacked, the Monte Carlo, pool and guard objectives after the round, and whether
   the round's gains were kept;
2. both gain sets under the attack of ``--attack`` (default attacks/default.toml: 16 restarts x
   20 steps of projected gradient ascent, scenario A's nominal plant) with seeds 0..``--seeds``-1
   (none of them the seeds the rounds used, which start at 1000);
3. both on ``--fresh`` fresh samples per scenario of the config's train and validation sweeps
   (seeds + 2000);
4. the authority the bounds leave: the thrust and tilt margins of the nominal plant against the
   largest disturbance of the family.

    python benchmarks/tune_adversarial.py [--seeds 5] [--json adversarial.json]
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
ROUND_SEED = 1000  # the rounds' attacks use keys from this seed: the evaluation's seeds 0..4 are others
SCENARIO = "A"  # the nominal plant the evaluation attacks, as `jaxquad attack attacks/default.toml` does


def main() -> int:
    p = parser(__doc__, "2 rounds, 2 seeds, 256 fresh samples", repeats=1,
               smoke="a tiny copy of the config, 2 rounds of 2 x 2 attack steps, 1 seed, 2 fresh samples")  # fmt: skip
    p.add_argument("--config", type=Path, default=ROOT / "tuning" / "robust_slow_adaptation.toml")
    p.add_argument("--gains", default="recommended", help="the start: a gains file or shipped name")
    p.add_argument("--attack", type=Path, default=ROOT / "attacks" / "default.toml")
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--fresh", type=int, default=2000)
    p.add_argument("--json", type=Path)
    p.add_argument("--out", type=Path, default=ROOT / "out" / "tune_adversarial")
    args = p.parse_args()
    from _common import use_host_devices

    use_host_devices(args.devices)  # before anything starts JAX (the smoke configs import jaxquad)
    overrides: dict = {"seed": ROUND_SEED, "attack": str(args.attack)}
    restarts, steps = None, None
    if args.quick:
        overrides |= {"rounds": 2}
        args.seeds, args.fresh = 2, 256
    if args.smoke:
        args.config = smoke_tune_config(args.config, Path(tempfile.mkdtemp(prefix="smoke_")))
        overrides |= {"rounds": 2, "restarts": 2, "steps": 2, "generations": 2}
        args.seeds, args.fresh, restarts, steps = 1, SMOKE_SAMPLES, 2, 2
        args.out = args.config.parent
    info = machine()
    print_machine(info)

    import jax
    import numpy as np

    from jaxquad.attack import config as attack_config
    from jaxquad.attack import search
    from jaxquad.io.gains_io import load_gains, save_gains
    from jaxquad.model.presets import build_params
    from jaxquad.tune import adversarial, hybrid
    from jaxquad.tune.config import AdversarialModel, load_tune_config
    from jaxquad.tune.problem import make_problem

    config = load_tune_config(args.config)
    settings = (config.adversarial or AdversarialModel()).model_copy(update=overrides)
    config = config.model_copy(update={"adversarial": settings})
    problem, guard = make_problem(config), hybrid.guard_problem(config)
    start_gains = load_gains(args.gains, config.dtype)
    start = problem.space.raw(start_gains)

    t0 = time.perf_counter()
    raw, value, rounds, pool = adversarial.tune(problem, guard, config, start, progress=False)
    tuning_s = time.perf_counter() - t0
    print(f"\n## 1. Min-max rounds from {args.gains} ({config.name}; {settings.rounds} rounds, weight "
          f"{settings.weight:g}, {tuning_s:.0f} s with compiles)\n")  # fmt: skip
    print(table(["round", *[f"attacked pos_ultimate {s} (m)" for s in settings.scenarios], "objective",
                 "Monte Carlo objective", "pool objective", "guard objective", "kept", "s"],
                [[r["round"], *[f"{r['attacked_pos_ultimate'][s]:.4f}" for s in settings.scenarios],
                  f"{r['objective']:.4f}", f"{r['mc_objective']:.4f}", f"{r['pool_objective']:.3g}",
                  f"{r['guard_objective']:.4f}", "yes" if r["kept"] else "no", f"{r['wall_s']:.0f}"]
                 for r in rounds]))  # fmt: skip
    gain_sets = {"start": start_gains, "adversarial": problem.space.gains(raw, problem.base)}
    args.out.mkdir(parents=True, exist_ok=True)
    header = f"min-max tuned from {args.gains}: benchmarks/tune_adversarial.py on {args.config.name}"
    save_gains(gain_sets["adversarial"], args.out / "adversarial_gains.toml", header=header)

    cfg = attack_config.load_config(args.attack)
    search_settings = cfg.search
    restarts, steps = restarts or search_settings.restarts, steps or search_settings.steps
    horizon = problem.horizon
    bounds = attack_config.bounds(cfg, horizon.T, horizon.dt, config.dtype)
    worst: dict[str, list[float]] = {name: [] for name in gain_sets}
    for seed in range(args.seeds):
        for name, gains in gain_sets.items():
            params = build_params("default", SCENARIO, config.dtype, gains=gains)
            found = search.gradient_ascent(params, bounds, horizon, jax.random.PRNGKey(seed), restarts, steps,
                                           search_settings.learning_rate, search_settings.surrogate, False)  # fmt: skip
            worst[name].append(found.pos_ultimate)
        print(f"seed {seed}: " + ", ".join(f"{n} {w[-1]:.4f} m" for n, w in worst.items()), flush=True)
    ratio = np.asarray(worst["adversarial"]) / np.asarray(worst["start"])
    print(f"\n## 2. Worst pos_ultimate under {args.attack.name} ({restarts} restarts x {steps} steps, scenario "
          f"{SCENARIO}, {config.dtype}), seeds 0-{args.seeds - 1}\n")  # fmt: skip
    print(table(["gains", *[f"seed {s}" for s in range(args.seeds)], "median"],
                [[n, *[f"{v:.4f}" for v in w], f"{np.median(w):.4f}"] for n, w in worst.items()]
                + [["adversarial / start", *[f"{r:.3f}" for r in ratio], f"{np.median(ratio):.3f}"]]))  # fmt: skip

    fresh = _common.fresh_held_out(config, gain_sets, args.fresh)
    print(f"\n## 3. {args.fresh} fresh samples per scenario (seeds + {_common.FRESH_SEED_OFFSET})\n")
    print(_common.fresh_table(fresh))

    nominal = build_params("default", SCENARIO, config.dtype)
    m, g = float(nominal.plant.m), 9.81
    thrust_max = float(np.asarray(nominal.limits.thrust_max))
    D = np.asarray(cfg.D, np.float64)
    need = m * np.linalg.norm([D[0], D[1], g + D[2]])
    tilt = float(np.degrees(np.asarray(nominal.limits.tilt_max)))
    lateral = (g - D[2]) * np.tan(np.radians(tilt))
    print(f"\n## 4. Authority against the family's bounds (nominal plant, scenario {SCENARIO})\n")
    print(f"thrust to hold the largest disturbance: {need:.1f} N of {thrust_max:.1f} N; at the {tilt:.0f}-degree "
          f"tilt cap, less {D[2]:g} m/s^2 of vertical disturbance: {lateral:.2f} m/s^2 of horizontal authority for "
          f"{np.hypot(D[0], D[1]):.2f} m/s^2 of horizontal disturbance")  # fmt: skip
    if args.json:
        record = {"machine": info, "config": str(args.config), "start": args.gains, "settings": settings.model_dump(),
                  "rounds": rounds, "tuning_s": tuning_s, "worst": worst, "fresh": fresh}  # fmt: skip
        args.json.write_text(json.dumps(record, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
