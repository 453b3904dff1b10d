"""The hybrid tuner and the min-max mode on tiny sizes: the guard's rule, the direction, the
budget accounting, determinism and exact resume, a hybrid whose every gradient step is refused
is CMA-ES exactly, and the adversarial pool's objective is the worst member's cost."""

import dataclasses
import json
from pathlib import Path

import jax
import numpy as np
import pytest
from helpers import tiny_sweep

import jaxquad as jq
from jaxquad.cli import main
from jaxquad.io.gains_io import load_gains
from jaxquad.tune import adversarial, baselines, hybrid
from jaxquad.tune import problem as problem_module
from jaxquad.tune.config import load_tune_config
from jaxquad.tune.objective import batch_metrics, sample_cost
from jaxquad.tune.problem import Problem, make_problem, value_of

ROOT = Path(__file__).resolve().parents[1]


def _config(tmp_path, **overrides):
    (tmp_path / "train.toml").write_text(tiny_sweep(seed=3))
    (tmp_path / "held.toml").write_text(tiny_sweep(seed=4))
    data = {
        "name": "tiny", "train": "train.toml", "validation": "held.toml", "train_samples": 3, "steps": 2,
        "validation_samples": 2, "report_samples": 2,
        "weights": {"late": 0.0, "ultimate": 0.0, "saturation": 0.1},  # terms the gains move within 0.3 s
        "tune": {"position.c": {}, "attitude.c": {}, "position.gamma": {}},
        "hybrid": {"generations": 4, "population": 4, "patience": 1, "max_steps": 2, "sigma": 0.3},
    } | overrides  # fmt: skip
    return load_tune_config(data).model_copy(update={"base_dir": str(tmp_path)})


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    config = _config(tmp_path_factory.mktemp("hybrid"))
    return config, make_problem(config), hybrid.guard_problem(config)


def test_guard_takes_the_lowest_candidate_that_the_held_out_samples_confirm():
    train = np.array([0.9, 0.5, 0.7, np.nan, 0.4])
    guard = np.array([1.0, 2.1, 1.9, 1.0, np.inf])
    # 0.4 (guard not finite) and 0.5 (guard worse) are refused; 0.7 is the lowest confirmed
    assert hybrid.accept(train, guard, current=1.0, current_guard=2.0) == 2
    assert hybrid.accept(train, guard, current=0.6, current_guard=2.0) == -1  # none lowers the objective
    assert hybrid.accept(train, guard, current=1.0, current_guard=0.5) == -1  # none keeps the guard
    assert hybrid.accept(train, guard, current=1.0, current_guard=np.nan) == -1


def test_direction_is_a_unit_descent_step_in_cma_es_standard_deviations():
    rng = np.random.default_rng(0)
    g, stds = rng.standard_normal(5), rng.uniform(0.1, 2.0, 5)
    d = hybrid.direction(g, stds)
    assert np.linalg.norm(d / stds) == pytest.approx(1.0)
    assert g @ d < 0
    # the steepest descent in that metric: no other unit step (in std units) goes down faster
    for _ in range(20):
        other = rng.standard_normal(5) * stds
        other /= np.linalg.norm(other / stds)
        assert g @ d <= g @ other + 1e-12
    assert not np.any(hybrid.direction(np.zeros(5), stds))
    assert not np.any(hybrid.direction(np.full(5, np.nan), stds))


def test_a_run_is_deterministic_counts_its_budget_and_resumes_exactly(tiny, tmp_path):
    config, problem, guard = tiny
    settings = config.hybrid
    raw, value, history = hybrid.tune(problem, guard, settings, progress=False)
    again = hybrid.tune(problem, guard, settings, progress=False)
    assert value == again[1] and all(np.array_equal(raw[k], again[0][k]) for k in raw)
    n, pop, lines = problem.n_samples, settings.population, settings.line_steps
    steps = [h for h in history if h["kind"] == "gradient"]
    assert steps  # patience 1: a gradient phase after the first generation that does not improve
    guarded = sum(h["guard_flown"] for h in steps)  # the guard is flown where a candidate was lower
    expected = settings.generations * pop * n + len(steps) * (settings.gradient_cost + lines) * n
    assert history[-1]["rollouts"] == pytest.approx(expected + guarded * (lines + 1) * guard.n_samples)
    assert np.all(np.diff([h["best_objective"] for h in history]) <= 0)  # the incumbent never gets worse
    stacked = {k: v[None] for k, v in raw.items()}
    assert float(problem.values(stacked, problem.params)[0]) == pytest.approx(value, rel=1e-6)
    # interrupted after 2 generations, then resumed from the checkpoint: the same run
    checkpoint = hybrid.Checkpoint(tmp_path / "checkpoint.npz", "hash", {})
    half = settings.model_copy(update={"generations": 2})
    hybrid.tune(problem, guard, half, progress=False, checkpoint=checkpoint)
    np.random.seed(12345)  # noqa: NPY002 (whatever ran in between: the checkpoint restores CMA-ES's generator)
    resumed = hybrid.tune(problem, guard, settings, progress=False, checkpoint=checkpoint)
    assert resumed[1] == value
    assert [h["best_objective"] for h in resumed[2]] == [h["best_objective"] for h in history]
    assert [h["rollouts"] for h in resumed[2]] == [h["rollouts"] for h in history]


@dataclasses.dataclass(frozen=True)
class _Refusing:
    """A guard on ``guard``'s samples whose objective is never finite: it confirms no step."""

    guard: Problem

    def __getattr__(self, name):
        return getattr(self.guard, name)

    def values(self, raws, params):
        return np.full(len(next(iter(raws.values()))), np.inf)


@dataclasses.dataclass(frozen=True)
class _Worse(_Refusing):
    """A guard on which every gain set but ``start`` has a higher objective than ``start``."""

    start: dict

    def values(self, raws, params):
        def equal(k):
            x = np.asarray(raws[k])
            return np.all(x == np.asarray(self.start[k])[None], axis=tuple(range(1, x.ndim)))

        return np.where(np.all([equal(k) for k in raws], axis=0), 1.0, 2.0)


def test_problems_built_alike_share_their_programs_and_take_their_own_values(tiny):
    config, problem, _ = tiny
    heavier = dataclasses.replace(problem.weights, saturation=problem.weights.saturation * 4)
    before = problem_module._programs.cache_info()
    other = problem_module.build_problem(
        problem.space, problem.base, problem.params, problem.in_axes, problem.horizon, heavier, cvar=problem.cvar
    )
    after = problem_module._programs.cache_info()
    assert (after.misses, after.hits) == (before.misses, before.hits + 1)  # no new trace or compile
    raw = problem.space.raw(problem.base)
    assert value_of(other, raw) > value_of(problem, raw) > 0  # the weights are arguments, not constants


def test_a_hybrid_whose_steps_are_all_refused_is_cma_es_exactly(tiny):
    config, problem, guard = tiny
    settings = config.hybrid
    _, value, history = hybrid.tune(problem, _Refusing(guard), settings, progress=False, seed=5)
    assert not any(h["taken"] for h in history if h["kind"] == "gradient")
    budget = settings.generations * settings.population * problem.n_samples
    _, cma_value, _ = baselines.cma_es(problem, budget, settings.sigma, settings.population, 5, progress=False)
    assert value == cma_value


def test_the_pool_objective_is_the_worst_members_cost(tiny):
    config, problem, _ = tiny
    # 2 rounds, as in test_min_max_rounds_grow_the_pool_and_keep_one_program_per_part: one pool program for both
    config = config.model_copy(update={"adversarial": _adversarial(rounds=2)})
    fam = adversarial.family(config, problem)
    raw = problem.space.raw(problem.base)
    found = [adversarial.attack(raw, problem, config, fam, s, jax.random.PRNGKey(i), False) for i, s in enumerate("AB")]
    members = [adversarial.Member(s, f.best) for s, f in zip("AB", found, strict=True)]
    members.append(adversarial.Member("A", members[0].x))  # the A member on B's plant would cost otherwise
    pool = adversarial.pool_problem(problem, members, config, fam.bounds)
    assert pool.n_samples == 4  # 2 rounds x 2 scenarios, slots filled cyclically: members 0, 1, 2, 0
    m = batch_metrics(problem.base, pool.params, pool.in_axes, pool.horizon)
    costs = np.asarray(sample_cost(m, problem.weights), np.float64)
    assert costs[0] == costs[2] == costs[3]  # member 0, its copy 2, and member 0 again in the slot after the last
    assert costs[1] != costs[0]  # the B member flies scenario B's plant
    # each slot flies its member's scenario's nominal plant: per-slot leaves where A and B differ
    nominal = {s: jq.build_params("default", s, config.dtype) for s in "AB"}
    scenarios = [members[i % 3].scenario for i in range(4)]
    per_slot = 0
    for path, leaf, axis in zip(jq.leaf_paths(pool.params), jax.tree.leaves(pool.params),
                                jax.tree.leaves(pool.in_axes, is_leaf=lambda x: x is None), strict=True):  # fmt: skip
        if path.startswith(("disturbance", "gains")):
            continue
        for i, s in enumerate(scenarios):
            expected = np.asarray(jq.get_path(nominal[s], path))
            assert np.array_equal(np.asarray(leaf)[i] if axis == 0 else np.asarray(leaf), expected), (path, i)
        per_slot += axis == 0
    assert per_slot > 0
    stacked = {k: v[None] for k, v in raw.items()}
    assert float(pool.values(stacked, pool.params)[0]) == pytest.approx(costs.max(), rel=1e-5)
    combined = adversarial.MinMax(problem, pool, 0.25)
    expected = float(problem.values(stacked, problem.params)[0]) + 0.25 * costs.max()
    assert float(combined.values(stacked)[0]) == pytest.approx(float(expected), rel=1e-5)
    (value, _), grads = combined.value_and_grad(raw)
    assert float(value) == pytest.approx(float(expected), rel=1e-5)
    assert all(np.all(np.isfinite(np.asarray(g))) for g in grads.values())


def _adversarial(**overrides):
    from jaxquad.tune.config import AdversarialModel

    settings = {"rounds": 2, "attack": str(ROOT / "attacks" / "default.toml"), "restarts": 2, "steps": 2,
                "generations": 2, "weight": 1e-2}  # fmt: skip
    return AdversarialModel(**(settings | overrides))


def test_min_max_rounds_grow_the_pool_and_keep_one_program_per_part(tiny):
    config, problem, guard = tiny
    config = config.model_copy(update={"adversarial": _adversarial()})
    start = problem.space.raw(problem.base)
    raw, value, rounds, pool = adversarial.tune(problem, guard, config, start, progress=False)
    assert len(rounds) == 2 and [m.scenario for m in pool] == ["A", "B", "A", "B"]
    assert [r["round"] for r in rounds] == [0, 1]
    for r in rounds:
        assert all(r["attacked_pos_ultimate"][s] > 0 for s in "AB") and np.isfinite(r["objective"])
        assert r["objective"] == pytest.approx(r["mc_objective"] + 1e-2 * r["pool_objective"], rel=1e-5)
        assert r["kept"] == (r["guard_objective"] <= r["guard_limit"])
    jq.check_gains(problem.space.gains(raw, problem.base))
    record = adversarial.member_record(pool[1])
    assert record["scenario"] == "B" and set(record) >= {"step_amp", "pwc_values"} and json.dumps(record)


def test_a_round_that_raises_the_guard_objective_keeps_its_start(tiny):
    config, problem, guard = tiny
    config = config.model_copy(update={"adversarial": _adversarial(rounds=2, guard_tolerance=0.0)})
    start = problem.space.raw(problem.base)
    raw, _, rounds, _ = adversarial.tune(problem, _Worse(guard, start), config, start, progress=False)
    assert all(r["kept"] == (r["guard_objective"] <= 1.0) for r in rounds)
    assert not all(r["kept"] for r in rounds)  # a round whose CMA-ES moved the gains is refused
    assert all(np.array_equal(raw[k], start[k]) for k in start)


def test_cli_tunes_with_the_hybrid_by_default_and_min_max_on_request(tmp_path):
    config = _config(tmp_path)
    data = config.model_dump(mode="json") | {"hybrid": {"generations": 2, "population": 4, "patience": 1}}
    data["baselines"] = {"budget_factor": 1.0, "cma_population": 2}
    data["adversarial"] = _adversarial().model_dump() | {"rounds": 2}
    (tmp_path / "tune.toml").write_text(_toml(data))
    out = tmp_path / "out"
    assert main(["tune", str(tmp_path / "tune.toml"), "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert set(report["methods"]) == {"hybrid", "adversarial", "random_search", "cma_es"}
    hybrid_run = report["methods"]["hybrid"]
    assert hybrid_run["gradient_steps"] == sum(h["kind"] == "gradient" for h in report["history"])
    assert hybrid_run["gradient_steps_taken"] == sum(h.get("taken", False) for h in report["history"])
    assert report["methods"]["cma_es"]["rollouts"] <= hybrid_run["rollouts"]
    assert set(report["held_out"]["train_distribution/A"]) == {"table2", "hybrid", "adversarial", "random_search",
                                                                "cma_es"}  # fmt: skip
    for name in ("tuned_gains.toml", "adversarial_gains.toml", "learning_curve.png"):
        assert (out / name).stat().st_size > 0
    jq.check_gains(load_gains(out / "adversarial_gains.toml"))
    # the hybrid's checkpoint: a finished run resumed does no more work and gives the same gains
    tuned = load_gains(out / "tuned_gains.toml")
    assert main(["tune", str(tmp_path / "tune.toml"), "--out", str(out), "--quiet", "--resume", "--no-baselines"]) == 0
    assert jax.tree.all(jax.tree.map(np.array_equal, load_gains(out / "tuned_gains.toml"), tuned))


def _toml(data: dict) -> str:
    from jaxquad.io import toml_io

    def strip(x):  # TOML has no null: unset keys take their defaults
        return {k: strip(v) for k, v in x.items() if v is not None} if isinstance(x, dict) else x

    return toml_io.dumps(strip(data))
