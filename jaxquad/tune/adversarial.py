"""Min-max tuning: the gains against a growing pool of worst-case disturbances.

Tuning on random samples leaves the controller breakable inside the same disturbance bounds:
the attack (:mod:`jaxquad.attack.search`) finds disturbances of Assumption 1's family that the
Monte Carlo samples never contain. Each round of :func:`tune`

1. attacks the current gains (projected gradient ascent over the family of an attack config)
   on the nominal plant of each scenario of ``scenarios`` and adds each worst member found,
   with its scenario, to the pool;
2. tunes the gains with the hybrid (:mod:`jaxquad.tune.hybrid`, from the current gains with a
   smaller CMA-ES step) on the Monte Carlo objective plus ``weight`` times the largest cost of
   any pool member (:class:`MinMax`); the hybrid's guard (held-out Monte Carlo samples)
   confirms its gradient steps;
3. keeps the round's gains only if the guard's objective is at most ``1 + guard_tolerance``
   times that of the gains the run started from, so that no round trades the held-out
   samples' margins for the pool's; otherwise the round's start stays.

The pool has ``rounds x len(scenarios)`` slots filled cyclically with the members found so
far, so that every round runs the same compiled programs (a repeated member does not change a
maximum).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import jax
import numpy as np

from jaxquad._pytree import replace
from jaxquad.attack import config as attack_config
from jaxquad.attack import search
from jaxquad.attack.config import AttackConfig
from jaxquad.attack.family import Bounds, Coordinates, to_disturbance
from jaxquad.model.params import Params
from jaxquad.model.presets import build_params
from jaxquad.tune import hybrid
from jaxquad.tune.config import TuneConfig
from jaxquad.tune.problem import Problem, Raw, build_problem, value_of


@dataclasses.dataclass(frozen=True)
class MinMax:
    """The Monte Carlo problem ``mc`` plus ``weight`` times the worst cost over the pool problem
    ``pool`` (its aggregate is the maximum): the interface of :class:`Problem` that the hybrid
    uses (space, base, params, n_samples, values, value_and_grad)."""

    mc: Problem
    pool: Problem
    weight: float

    space = property(lambda self: self.mc.space)
    base = property(lambda self: self.mc.base)
    params = property(lambda self: self.mc.params)
    n_samples = property(lambda self: self.mc.n_samples + self.pool.n_samples)

    def values(self, raws: Raw, params: Any = None) -> jax.Array:
        """Objectives of stacked raw gain sets (``params`` ignored: each part has its own batch)."""
        return self.mc.values(raws, self.mc.params) + self.weight * self.pool.values(raws, self.pool.params)

    def value_and_grad(self, raw: Raw, params: Any = None) -> tuple[tuple[jax.Array, Any], Raw]:
        """((objective, the Monte Carlo metrics), gradient)."""
        (v_mc, m), g_mc = self.mc.value_and_grad(raw, self.mc.params)
        (v_pool, _), g_pool = self.pool.value_and_grad(raw, self.pool.params)
        grads = {k: g_mc[k] + self.weight * g_pool[k] for k in g_mc}
        return (v_mc + self.weight * v_pool, m), grads


@dataclasses.dataclass(frozen=True)
class Family:
    """The disturbance family the min-max rounds attack: the attack config and its bounds."""

    config: AttackConfig
    bounds: Bounds


def family(config: TuneConfig, mc: Problem) -> Family:
    """The family of ``config.adversarial.attack`` over ``mc``'s horizon (read once per run)."""
    path = config.adversarial.attack
    cfg = attack_config.load_config(config.resolve(path))
    return Family(cfg, attack_config.bounds(cfg, mc.horizon.T, mc.horizon.dt, config.dtype, f"attack {path!r}"))


@dataclasses.dataclass(frozen=True)
class Member:
    """A pool member: the scenario whose nominal plant it was found on, and its coordinates."""

    scenario: str
    x: Coordinates


def pool_problem(mc: Problem, members: list[Member], config: TuneConfig, bounds: Bounds) -> Problem:
    """Each member's scenario's nominal plant under its disturbance (``rounds x len(scenarios)``
    slots, filled cyclically), with ``mc``'s space, base gains and weights; its aggregate is the
    largest cost. A later pool of the same config is the same problem with other parameters
    (:func:`pool_batch`): its compiled programs serve every round."""
    params, in_axes = pool_batch(members, config, bounds)
    cvar = 1.0 / _slots(config)  # the mean of the worst 1 of the slots: the maximum
    return build_problem(mc.space, mc.base, params, in_axes, mc.horizon, mc.weights, cvar=cvar)


def _slots(config: TuneConfig) -> int:
    return config.adversarial.rounds * len(config.adversarial.scenarios)


def pool_batch(members: list[Member], config: TuneConfig, bounds: Bounds) -> tuple[Params, Params]:
    """(params, in_axes): each slot's nominal plant under its member's disturbance. The leaves in
    which the config's scenarios differ, and the disturbance, are per slot; the gains and the
    rest are shared, so the batch's layout is the same in every round."""
    slots = [members[i % len(members)] for i in range(_slots(config))]
    x = jax.tree.map(lambda *leaves: np.stack(leaves), *[m.x for m in slots])
    dist = replace(jax.vmap(to_disturbance, in_axes=(0, None))(x, bounds), pwc_duration=bounds.pwc_duration)
    nominal = {s: build_params("default", s, config.dtype) for s in config.adversarial.scenarios}
    first = next(iter(nominal.values()))
    varies = jax.tree.map(lambda *leaves: not all(np.array_equal(leaves[0], v) for v in leaves[1:]), *nominal.values())
    varies = replace(varies, gains=jax.tree.map(lambda _: False, first.gains))
    stacked = jax.tree.map(lambda *leaves: np.stack(leaves), *[nominal[m.scenario] for m in slots])
    params = jax.tree.map(lambda v, s, f: s if v else f, varies, stacked, first)
    in_axes = jax.tree.map(lambda v: 0 if v else None, varies)
    in_axes = replace(in_axes, disturbance=replace(jax.tree.map(lambda _: 0, dist), pwc_duration=None))
    return replace(params, disturbance=dist), in_axes


def attack(
    gains_raw: Raw, mc: Problem, config: TuneConfig, fam: Family, scenario: str, key: jax.Array, progress: bool
) -> search.Result:
    """The attack's projected gradient ascent over ``fam`` on ``scenario``'s nominal plant flown with ``gains_raw``."""
    settings = config.adversarial
    params = build_params("default", scenario, config.dtype, gains=mc.space.gains(gains_raw, mc.base))
    return search.gradient_ascent(params, fam.bounds, mc.horizon, key, settings.restarts, settings.steps,
                                  settings.learning_rate, fam.config.search.surrogate, progress)  # fmt: skip


def member_record(member: Member) -> dict[str, Any]:
    """A pool member's scenario and coordinates as lists (report.json)."""
    coordinates = {f.name: np.asarray(getattr(member.x, f.name)).tolist() for f in dataclasses.fields(member.x)}
    return {"scenario": member.scenario} | coordinates


def tune(
    mc: Problem, guard: Problem, config: TuneConfig, start: Raw, progress: bool = True
) -> tuple[Raw, float, list[dict], list[Member]]:
    """``config.adversarial.rounds`` rounds of attack and hybrid tuning from ``start``; returns
    the raw gains kept after the last round, their min-max objective, the per-round history
    (the attack's worst pos_ultimate per scenario against the gains it attacked, the round's
    Monte Carlo, pool and guard objectives, whether its gains were kept, wall time) and the pool."""
    settings = config.adversarial
    inner = config.hybrid.model_copy(update={"generations": settings.generations, "sigma": settings.sigma})
    key = jax.random.PRNGKey(settings.seed)
    raw, pool, history, t0 = start, [], [], time.perf_counter()
    value, problem, fam = math.inf, None, family(config, mc)
    limit = (1.0 + settings.guard_tolerance) * value_of(guard, start)
    for r in range(settings.rounds):
        found = {}
        for i, scenario in enumerate(settings.scenarios):
            round_key = jax.random.fold_in(key, r * len(settings.scenarios) + i)
            found[scenario] = attack(raw, mc, config, fam, scenario, round_key, progress)
            pool.append(Member(scenario, found[scenario].best))
        if problem is None:
            problem = MinMax(mc, pool_problem(mc, pool, config, fam.bounds), settings.weight)
        else:  # the same programs, the grown pool as their parameters
            params = pool_batch(pool, config, fam.bounds)[0]
            problem = dataclasses.replace(problem, pool=dataclasses.replace(problem.pool, params=params))
        candidate, candidate_value, _ = hybrid.tune(problem, guard, inner, progress, start=raw, seed=settings.seed + r)
        guard_value = value_of(guard, candidate)
        kept = guard_value <= limit
        raw = candidate if kept else raw  # a refused round leaves its start
        mc_value, pool_value = value_of(mc, raw), value_of(problem.pool, raw)
        value = candidate_value if kept else mc_value + settings.weight * pool_value
        history.append({
            "round": r, "attacked_pos_ultimate": {s: f.pos_ultimate for s, f in found.items()}, "objective": value,
            "mc_objective": mc_value, "pool_objective": pool_value, "guard_objective": guard_value,
            "guard_limit": limit, "kept": kept, "wall_s": time.perf_counter() - t0,
        })  # fmt: skip
    return raw, value, history, pool
