"""Worst case found by projected gradient ascent against random search, at equal budget.

    python benchmarks/attack_vs_random.py [--config attacks/default.toml] [--restarts 16] [--steps 20]
        [--seed S] [--seeds 1] [--gains FILE] [--json FILE]

For each seed: gradient ascent with R restarts x S steps (R S gradient evaluations, one
rollout each), random search with the same R S rollouts, and random search given the ascent's
wall time (as many batches of R as fit). Prints a Markdown table of the worst pos_ultimate
found (default preset, scenario A's reference, 20 s), the rollouts and the wall time.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jaxquad as jq  # noqa: E402
from jaxquad.attack import config, search  # noqa: E402
from jaxquad.io.gains_io import load_gains  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=Path("attacks/default.toml"))
    parser.add_argument("--scenario", default="A")
    parser.add_argument("--restarts", type=int)
    parser.add_argument("--steps", type=int)
    parser.add_argument("--seed", type=int, help="first seed (default: the config's)")
    parser.add_argument("--seeds", type=int, default=1, help="how many seeds, from the first")
    parser.add_argument("--T", type=float, default=20.0)
    parser.add_argument("--gains", type=Path, help="gains file instead of Table 2")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--smoke", action="store_true", help="2 restarts x 2 steps of 0.05 s; only checks that it runs")
    args = parser.parse_args()
    if args.smoke:
        args.restarts, args.steps, args.T = 2, 2, 0.05

    cfg = config.load_config(args.config)
    restarts = args.restarts or cfg.search.restarts
    steps = args.steps or cfg.search.steps
    horizon = jq.Horizon(args.T, 1e-3)
    bounds = config.bounds(cfg, args.T, horizon.dt)
    gains = load_gains(args.gains) if args.gains else None
    params = jq.make("default", args.scenario, gains=gains)
    s = cfg.search
    rows = []
    first_seed = s.seed if args.seed is None else args.seed
    for seed in range(first_seed, first_seed + args.seeds):
        ascent_key, random_key = jax.random.split(jax.random.PRNGKey(seed))
        gradient = search.gradient_ascent(
            params, bounds, horizon, ascent_key, restarts, steps, s.learning_rate, s.surrogate
        )
        same_count = search.random_search(params, bounds, horizon, random_key, restarts, steps, s.surrogate)
        batches = max(steps, math.ceil(gradient.wall_s / (same_count.wall_s / steps)))
        same_time = search.random_search(
            params, bounds, horizon, jax.random.fold_in(random_key, 1), restarts, batches, s.surrogate
        )
        beaten = gradient.pos_ultimate_history.max(axis=1) > same_count.pos_ultimate
        first = int(beaten.argmax()) + 1 if beaten.any() else None
        for name, result in (("gradient ascent", gradient), ("random, equal rollouts", same_count),
                             ("random, equal wall time", same_time)):  # fmt: skip
            rows.append({
                "seed": seed, "method": name, "pos_ultimate": result.pos_ultimate, "rollouts": result.rollouts,
                "wall_s": result.wall_s, "compile_s": result.compile_s,
                "seconds_per_rollout": result.seconds_per_rollout,
                "ratio": gradient.pos_ultimate / result.pos_ultimate,
                "ascent_rollouts_to_beat": None if first is None else first * restarts,
            })  # fmt: skip

    header = (
        f"# Gradient ascent vs random search: {args.config}, scenario {args.scenario} reference, default preset, "
        f"{'gains ' + str(args.gains) if args.gains else 'Table 2 gains'}, T = {args.T} s, float64\n"
        f"# {restarts} restarts x {steps} steps, surrogate {s.surrogate}, lr {s.learning_rate}; "
        f"{platform.processor() or platform.machine()}, {jax.devices()[0].device_kind}, {time.strftime('%Y-%m-%d')}\n"
    )
    lines = [
        "| seed | method | worst pos_ultimate (m) | rollouts | wall (s) | s / rollout | gradient / this |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    lines += [
        f"| {r['seed']} | {r['method']} | {r['pos_ultimate']:.4g} | {r['rollouts']} | {r['wall_s']:.0f} "
        f"| {r['seconds_per_rollout']:.3g} | {r['ratio']:.2f} |"
        for r in rows
    ]
    beat = [r for r in rows if r["method"] == "random, equal rollouts"]
    footer = "".join(
        f"\nseed {r['seed']}: the ascent passed random search's worst after {r['ascent_rollouts_to_beat']} rollouts"
        for r in beat
    )
    print(header + "\n".join(lines) + footer)
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "restarts": restarts, "steps": steps}, indent=2) + "\n")


if __name__ == "__main__":
    main()
