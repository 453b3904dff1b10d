"""The gain tuner: the objective's gradient against finite differences, the reparametrisation
always gives valid gains, a short run lowers the objective, the NaN guard skips bad updates,
resume continues exactly where an interrupted run stopped, configs fail clearly, and the CLI
writes usable gains and a report."""

import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxquad as jq
from jaxquad._pytree import get_path
from jaxquad.cli import main
from jaxquad.io.gains_io import load_gains, save_gains
from jaxquad.sweep import load_config, sample_one
from jaxquad.tune.config import load_tune_config
from jaxquad.tune.objective import batch_metrics, sample_cost
from jaxquad.tune.problem import _programs, base_gains, make_problem, make_space, smoothing_offsets, value_of
from jaxquad.tune.space import THRESHOLDS, Range, Space, check_range, default_range
from jaxquad.tune.train import Taken, gradient_tune, learning_rate, tuner

TRAIN = """
name = "tiny"
seed = 3
n_samples = 8
preset = "default"
dtype = "float64"
T = {T}
dt = 1e-3
chunk_size = 8
variants = ["full"]

[[sample]]
path = "scenario"
dist = "choice"
values = ["A", "B"]

[[sample]]
name = "mass_scale"
path = "plant.m"
mode = "scale"
dist = "uniform"
low = 0.8
high = 1.2
"""


def _config(tmp_path, T=0.3, **overrides):
    (tmp_path / "train.toml").write_text(TRAIN.format(T=T))
    data = {
        "name": "tiny", "train": "train.toml", "validation": "train.toml", "dtype": "float64", "train_samples": 3,
        "steps": 4, "learning_rate": 0.3, "schedule": "constant", "warmup": 0, "checkpoint_every": 2,
        "validate_every": 2, "validation_samples": 2, "report_samples": 2,
        "weights": {"late": 0.0, "ultimate": 0.0, "saturation": 0.1},  # terms the gains move within 0.3 s
        "tune": {"position.c": {}, "attitude.c": {}, "position.gamma": {}, "filter.wn": {}},
    } | overrides  # fmt: skip
    config = load_tune_config(data)
    return config.model_copy(update={"base_dir": str(tmp_path)})


@pytest.fixture(scope="module")
def problem(tmp_path_factory):
    config = _config(tmp_path_factory.mktemp("tune"))
    return config, make_problem(config)


def test_objective_gradient_matches_central_differences(problem):
    _, p = problem
    _check_gradient(p, p.space.raw(p.base))


def _check_gradient(p, raw):
    (value, _), grads = p.value_and_grad(raw, p.params)
    rng = np.random.default_rng(0)
    direction = {k: jnp.asarray(rng.standard_normal(v.shape)) for k, v in raw.items()}
    analytic = sum(float(jnp.sum(grads[k] * direction[k])) for k in raw)
    h = 1e-5

    def at(s):
        shifted = {k: raw[k] + s * direction[k] for k in raw}
        return float(p.values({k: v[None] for k, v in shifted.items()}, p.params)[0])

    numeric = (at(h) - at(-h)) / (2 * h)
    assert np.isfinite(float(value)) and abs(analytic) > 1e-8
    assert abs(analytic - numeric) <= 1e-5 * abs(numeric)


raws = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False) | st.sampled_from([-np.inf, np.inf])


@settings(max_examples=60, deadline=None)
@given(values=st.lists(raws, min_size=24, max_size=24))
def test_any_raw_input_gives_a_valid_gain_set_inside_the_ranges(values):
    base = jq.table2_gains("float64")
    space = Space(tuple(default_range(path, base) for path in THRESHOLDS))
    it = iter(values * 4)
    raw = {}
    for r in space.ranges:
        shape = np.shape(jq.get_path(base, r.path))
        raw[r.path] = jnp.asarray(np.reshape([next(it) for _ in range(int(np.prod(shape)))], shape))
    gains = space.gains(raw, base)
    jq.check_gains(gains)  # every stability condition of docs/model.md §6
    for r in space.ranges:
        g = np.asarray(jq.get_path(gains, r.path))
        assert np.all(g >= np.asarray(r.lo) * (1 - 1e-12)) and np.all(g <= np.asarray(r.hi) * (1 + 1e-12))
        assert np.all(g > THRESHOLDS[r.path])


def test_raw_round_trip_recovers_the_gains():
    base = jq.table2_gains("float64")
    space = Space(tuple(default_range(path, base) for path in THRESHOLDS))
    back = space.gains(space.raw(base), base)
    for path in THRESHOLDS:
        np.testing.assert_allclose(jq.get_path(back, path), jq.get_path(base, path), rtol=1e-9)


def test_a_short_run_lowers_the_objective(problem, tmp_path):
    config, p = problem
    raw, best, history = gradient_tune(p, config, tmp_path, "hash", progress=False)
    start = history[0]["objective"]
    final = float(p.values({k: v[None] for k, v in raw.items()}, p.params)[0])
    assert final == pytest.approx(best, rel=1e-12)  # the gains returned are the best seen
    assert final < 0.95 * start
    assert not any(h["skipped"] for h in history)
    assert history[-1]["rollouts"] == config.steps * p.n_samples


def test_tuner_step_is_a_pure_function_of_its_state():
    step = tuner(optax.adam(0.1), backtrack=0.5, tolerance=0.1)
    raw = {"a": jnp.asarray([1.0, -2.0]), "b": jnp.asarray(0.5)}
    grads = {"a": jnp.asarray([0.3, -0.1]), "b": jnp.asarray(2.0)}
    start = step.init(raw)
    first, taken = step.update(start, 3.0, grads)
    again, _ = step.update(start, 3.0, grads)
    assert taken == Taken(improved=True, skipped=False, rejected=False) and first.step == 1 and start.step == 0
    for a, b in zip(jax.tree.leaves(first), jax.tree.leaves(again), strict=True):  # same inputs, same state
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(start.raw["a"], raw["a"])  # the old state is untouched
    nan, taken = step.update(first, 2.0, jax.tree.map(lambda g: g * jnp.nan, grads))
    assert taken.skipped and nan.step == 2 and nan.best_value == 2.0
    for a, b in zip(
        jax.tree.leaves((nan.raw, nan.opt_state)), jax.tree.leaves((first.raw, first.opt_state)), strict=True
    ):
        np.testing.assert_array_equal(a, b)
    back, taken = step.update(nan, 10.0, grads)  # far above the best: back to it, half the step
    assert taken.rejected and back.scale == 0.5
    for k in raw:
        np.testing.assert_allclose(back.raw[k], nan.best[k] + 0.5 * nan.best_step[k], rtol=1e-12)


@pytest.mark.parametrize("schedule", ["cosine", "constant"])
def test_warmup_starts_at_a_positive_rate_and_reaches_the_full_rate(tmp_path, schedule):
    config = _config(tmp_path, schedule=schedule, warmup=3, steps=10, learning_rate=0.2)
    rates = [float(learning_rate(config)(k)) for k in range(5)]
    np.testing.assert_allclose(rates[:4], [0.05, 0.1, 0.15, 0.2], rtol=1e-6)  # lr (k + 1) / (warmup + 1)
    assert rates[4] <= 0.2 + 1e-7
    assert float(learning_rate(_config(tmp_path, schedule=schedule, warmup=0))(0)) == pytest.approx(0.3)


def test_nan_gradient_skips_the_update_and_is_logged(problem, tmp_path):
    config, p = problem

    def poisoned(raw, params):
        (value, metrics), grads = p.value_and_grad(raw, params)
        return (value, metrics), jax.tree.map(lambda g: g * jnp.nan, grads)

    raw, _, history = gradient_tune(
        dataclasses.replace(p, value_and_grad=poisoned), config, tmp_path, "h", progress=False
    )
    assert all(h["skipped"] for h in history)
    start = p.space.raw(p.base)
    for k in raw:
        np.testing.assert_array_equal(raw[k], start[k])


def test_resume_continues_exactly_where_an_interrupted_run_stopped(problem, tmp_path):
    config, p = problem
    (tmp_path / "whole").mkdir()
    whole, _, _ = gradient_tune(p, config, tmp_path / "whole", "h", progress=False)
    calls = {"n": 0}

    def interrupted(raw, params):
        calls["n"] += 1
        if calls["n"] == 3:  # after the checkpoint of step 2
            raise KeyboardInterrupt
        return p.value_and_grad(raw, params)

    (tmp_path / "cut").mkdir()
    with pytest.raises(KeyboardInterrupt):
        gradient_tune(dataclasses.replace(p, value_and_grad=interrupted), config, tmp_path / "cut", "h", progress=False)
    with pytest.raises(ValueError, match="--resume"):
        gradient_tune(p, config, tmp_path / "cut", "h", progress=False)
    with pytest.raises(ValueError, match="different tune config"):
        gradient_tune(p, config, tmp_path / "cut", "other", resume=True, progress=False)
    resumed, _, history = gradient_tune(p, config, tmp_path / "cut", "h", resume=True, progress=False)
    assert [h["step"] for h in history] == list(range(config.steps))
    for k in whole:
        np.testing.assert_array_equal(resumed[k], whole[k])


@pytest.mark.parametrize(
    ("tune", "message"),
    [
        ({"position.cc": {}}, "'position.cc' is not a controller parameter"),
        ({"position.alpha": {"min": 0.4, "max": 2.0}}, r"position.alpha.min = \[0.4\]: must be > 0.5"),
        ({"attitude.c": {"min": 5.0, "max": 2.0}}, r"attitude.c: max = \[2.0\] must be > min"),
        ({"position.c": {"min": [1.0, 2.0], "max": 9.0}}, "needs 1 or 3 values"),
    ],
)
def test_bad_tuning_ranges_are_one_clear_error(tmp_path, tune, message):
    with pytest.raises(ValueError, match=message):
        make_problem(_config(tmp_path, tune=tune))


def test_check_range_rejects_a_range_through_the_threshold():
    base = jq.table2_gains("float64")
    with pytest.raises(ValueError, match="stability condition"):
        check_range(Range("attitude.h4", (0.5,), (3.0,)), base)


def test_cli_writes_tuned_gains_a_report_and_figures(tmp_path, capsys):
    """The ranges are set (Table 2's default ranges), so the second run, started from the first
    one's CMA-ES gains, shares its compiled programs through the persistent cache."""
    config_path = tmp_path / "tune.toml"
    (tmp_path / "train.toml").write_text(TRAIN.format(T=0.3))
    config_path.write_text(
        'method = "adam"\ntrain = "train.toml"\nvalidation = "train.toml"\ndtype = "float64"\n'
        "train_samples = 2\nsteps = 2\n"
        "warmup = 0\nvalidation_samples = 2\nreport_samples = 2\n\n"
        '[tune]\n"attitude.c" = {min = 0.5, max = 50.0}\n"position.gamma" = {min = 0.02, max = 2.0}\n\n'
        "[baselines]\nbudget_factor = 2.0\ncma_population = 2\n"
    )
    assert main(["tune", str(config_path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    out = tmp_path / "out"
    tuned = load_gains(out / "tuned_gains.toml")
    jq.check_gains(tuned)
    report = json.loads((out / "report.json").read_text())
    assert set(report["methods"]) == {"gradient", "random_search", "cma_es"}
    assert report["methods"]["random_search"]["rollouts"] <= 2 * report["methods"]["gradient"]["rollouts"]
    for key in ("train_distribution/A", "validation_distribution/B"):
        assert set(report["held_out"][key]) == {"table2", "gradient", "random_search", "cma_es"}
    for held in report["held_out"].values():
        for r in held.values():  # every failing held-out sample is classified
            assert (
                r["failures"]["count"] == round((1 - r["success_rate"]) * 2) == sum(r["failures"]["by_mode"].values())
            )
    for name in (
        "learning_curve.png",
        "objective_vs_rollouts.png",
        "ecdf_train_distribution_A.png",
        "success_by_parameter_validation_distribution_B.png",
    ):
        assert (out / name).stat().st_size > 0
    assert main(["tune", str(tmp_path / "missing.toml"), "--out", str(out)]) == 2
    assert "missing.toml" in capsys.readouterr().err
    config_path.write_text('start = "out/cma_es_gains.toml"\n' + config_path.read_text())  # started elsewhere
    started = ["tune", str(config_path), "--out", str(tmp_path / "started"), "--quiet", "--no-baselines", "--no-plots"]
    assert main(started) == 0
    report = json.loads((tmp_path / "started" / "report.json").read_text())
    assert set(report["held_out"]["train_distribution/A"]) == {"table2", "start", "gradient"}
    assert not list((tmp_path / "started").glob("*.png"))


def test_sample_clip_caps_each_samples_relative_sensitivity(tmp_path):
    """The clip is a call-time value: problems that differ only in it share one compiled program."""
    plain = make_problem(_config(tmp_path))
    raw = plain.space.raw(plain.base)
    (value, _), grads = plain.value_and_grad(raw, plain.params)
    (same, _), loose = make_problem(_config(tmp_path, sample_clip=1e12)).value_and_grad(raw, plain.params)
    before = _programs.cache_info()
    (_, _), tight = make_problem(_config(tmp_path, sample_clip=1e-3)).value_and_grad(raw, plain.params)
    after = _programs.cache_info()
    assert (after.misses, after.hits) == (before.misses, before.hits + 1)
    assert float(same) == pytest.approx(float(value), rel=1e-12)
    scale = float(optax.tree.norm(grads))
    for k in raw:  # a cap no sample reaches: the per-sample path gives the shared-gains gradient
        np.testing.assert_allclose(loose[k], grads[k], rtol=1e-9, atol=1e-12 * scale)
    norm = float(optax.tree.norm(tight))  # |sum_i g_i / n| <= k mean_i J_i = k objective
    assert 0 < norm <= 1e-3 * float(value) * (1 + 1e-9) < float(optax.tree.norm(grads))


def test_smoothing_flies_each_sample_with_its_own_fixed_gain_offset(tmp_path):
    config = _config(tmp_path, smoothing=0.3)
    p = make_problem(config)
    raw = p.space.raw(p.base)
    offsets = smoothing_offsets(p.space, p.base, config.train_samples, 0.3, "float64")
    again = smoothing_offsets(p.space, p.base, config.train_samples, 0.3, "float64")
    costs = []
    for i in range(config.train_samples):  # sample i alone, flown with raw + offset_i
        np.testing.assert_array_equal(offsets["attitude.c"][i], again["attitude.c"][i])
        gains = p.space.gains({k: raw[k] + offsets[k][i] for k in raw}, p.base)
        one = sample_one(load_config(config.resolve(config.train)), i, "float64")  # training sample i is index i
        m = batch_metrics(gains, one, jax.tree.map(lambda _: None, p.in_axes), p.horizon)
        costs.append(float(sample_cost(m, p.weights)[0]))
    value = float(p.values({k: v[None] for k, v in raw.items()}, p.params)[0])
    assert value == pytest.approx(np.mean(costs), rel=1e-10)
    assert abs(value - float(make_problem(_config(tmp_path)).values({k: v[None] for k, v in raw.items()},
                                                                    p.params)[0])) > 1e-6  # fmt: skip


def test_smoothed_objective_gradient_matches_central_differences(tmp_path):
    p = make_problem(_config(tmp_path, smoothing=0.3))
    _check_gradient(p, p.space.raw(p.base))


def test_backtracking_returns_to_the_best_iterate_with_a_shorter_step(problem, tmp_path):
    config, p = problem
    config = config.model_copy(update={"backtrack": 0.5, "steps": 5})
    seen = []

    def spiking(raw, params):  # the third iterate lands on a spike of the objective
        seen.append(raw)
        (value, metrics), grads = p.value_and_grad(raw, params)
        return (value + (1e6 if len(seen) == 3 else 0.0), metrics), grads

    _, _, history = gradient_tune(dataclasses.replace(p, value_and_grad=spiking), config, tmp_path, "h",
                                  progress=False)  # fmt: skip
    assert [h["rejected"] for h in history] == [False, False, True, False, False]
    assert [h["scale"] for h in history] == [1.0, 1.0, 0.5, 0.5, 0.5]
    for k in seen[0]:  # the iterate after the spike: the best (the second) plus half the step taken from it
        np.testing.assert_allclose(seen[3][k], seen[1][k] + 0.5 * (seen[2][k] - seen[1][k]), rtol=1e-12)


def test_start_gains_file_is_where_tuning_begins(tmp_path):
    slowed = jq.set_path(jq.table2_gains("float64"), "position.gamma", jnp.asarray(0.002))
    save_gains(slowed, tmp_path / "start.toml")
    default = make_problem(_config(tmp_path))
    started = make_problem(_config(tmp_path, start=str(tmp_path / "start.toml")))
    for got, want in zip(jax.tree.leaves(default.base), jax.tree.leaves(jq.table2_gains("float64")), strict=True):
        np.testing.assert_array_equal(got, want)
    for got, want in zip(jax.tree.leaves(started.base), jax.tree.leaves(slowed), strict=True):
        np.testing.assert_array_equal(got, want)
    gamma = dict(zip(started.space.paths, started.space.ranges, strict=True))["position.gamma"]
    assert gamma.lo == pytest.approx((0.002 / 10,)) and gamma.hi == pytest.approx((0.02,))  # ranges follow the start
    value = value_of(started, started.space.raw(started.base))
    m = batch_metrics(slowed, started.params, started.in_axes, started.horizon, False)
    assert float(value) == pytest.approx(float(jnp.mean(sample_cost(m, started.weights))), rel=1e-9)
    with pytest.raises(ValueError, match="start = 'nowhere.toml': no such gains file"):
        load_tune_config(
            {"train": "t.toml", "validation": "t.toml", "start": "nowhere.toml", "tune": {"attitude.c": {}}}
        )


@pytest.mark.parametrize("path", sorted((Path(__file__).parents[1] / "tuning").glob("*.toml")), ids=lambda p: p.name)
def test_committed_tuning_configs_load_with_valid_starts_and_ranges(path):
    config = load_tune_config(path)
    base = base_gains(config, load_config(config.resolve(config.train)))
    jq.check_gains(base)
    space = make_space(config, base)
    raw = space.raw(base)
    for r in space.ranges:  # the start lies inside its ranges
        np.testing.assert_allclose(get_path(space.gains(raw, base), r.path), get_path(base, r.path), rtol=1e-5)


def test_failures_are_classified_by_mode_and_related_to_the_sampled_values():
    from jaxquad.tune.report import failure_line, failure_modes, failures

    n = 9
    m = {
        "success": np.array([1, 1, 1, 0, 0, 0, 1, 1, 0], bool),
        "diverged": np.array([0, 0, 0, 1, 0, 0, 0, 0, 0], bool),
        "pos_ultimate": np.array([1e-4, 1e-4, 1e-4, np.nan, 0.3, 0.2, 1e-4, 1e-4, 0.1]),
        "tilt_sat_fraction": np.array([0.5, 0, 0, 0.9, 0.8, 0.05, 0, 0, 0.2]),
        "torque_sat_fraction": np.array([0, 0, 0, 0, 0.3, 0.05, 0, 0, 0.6]),
        "thrust_sat_fraction": np.zeros(n),
        "uz_sat_fraction": np.zeros(n),
    }
    mass = np.array([0.9, 1.1, 1.2, 0.81, 0.8, 0.82, 1.15, 1.0, 1.05])
    assert failure_modes(m).tolist() == ["", "", "", "diverged", "tilt", "no limit", "", "", "torque"]
    f = failures(m, {"mass_scale": mass, "onset[0]": np.full(n, np.nan)})
    assert f["count"] == 4 and f["by_mode"] == {"diverged": 1, "tilt": 1, "no limit": 1, "torque": 1}
    assert f["failure_rate_by_third"] == {"mass_scale": [1.0, 1 / 3, 0.0]}  # the columns that apply only
    assert [w["index"] for w in f["worst"]] == [3, 4, 5, 8]  # diverged (NaN) first, then by pos_ultimate
    assert f["worst"][1]["limit_shares"]["tilt"] == 0.8 and f["worst"][1]["sampled"] == {"mass_scale": 0.8}
    assert failure_line(f) == (
        "4 failures (diverged 1, no limit 1, tilt 1, torque 1); by thirds of mass_scale: 100.0 / 33.3 / 0.0 % fail"
    )
    assert failure_line(failures({**m, "success": np.ones(n, bool)}, {"mass_scale": mass})) == "no failures"


def test_table2_failures_on_held_out_samples_are_tilt_cap_limit_cycles_of_the_drawn_plants():
    from jaxquad.sweep.sampling import make_sampler
    from jaxquad.tune.report import ACTIVE, evaluate, held_out

    held = held_out(load_config(Path(__file__).parents[1] / "sweeps" / "robust.toml"), "B", 1000)
    r = evaluate({"table2": jq.table2_gains("float32")}, held, 16, "float32", progress=False)["table2"]
    f = r["failures"]
    assert f["count"] == round(16 * (1 - r["success_rate"])) >= 2  # Table 2 fails about a third of them
    assert f["by_mode"] == {"tilt": f["count"]}  # as on all 1,024 (benchmarks/RESULTS.md §9)
    worst = f["worst"][0]
    assert worst["pos_ultimate"] > 0.05 and worst["limit_shares"]["tilt"] >= max(
        ACTIVE, *worst["limit_shares"].values()
    )
    sampler = make_sampler(held, "float32")  # the listed values are that sample's own draw
    drawn = sampler.values(sampler.draw(np.array([worst["index"]])))
    assert worst["sampled"] == {k: float(v[0]) for k, v in drawn.items() if k != "scenario" and np.isfinite(v[0])}


def test_smoke_sizes_apply_unless_an_option_sets_them():
    """``--smoke`` shrinks the run (steps, samples, generations); an option given with it wins,
    and an option left out neither undoes the smoke size nor the file's value."""
    from jaxquad.cli import build_parser
    from jaxquad.cli.tune import SMOKE, config_of

    parser, _ = build_parser()

    def config(*options):
        return config_of(parser.parse_args(["tune", "robust", "--out", "unused", *options]))

    smoke = config("--smoke")
    assert (smoke.steps, smoke.train_samples, smoke.validation_samples, smoke.report_samples) == (1, 2, 2, 2)
    assert smoke.hybrid.generations == SMOKE["hybrid"]["generations"]
    both = config("--smoke", "--steps", "3", "--method", "adam")
    assert (both.steps, both.report_samples, both.method) == (3, 2, "adam")
    file = load_tune_config(Path(__file__).resolve().parents[1] / "tuning" / "robust.toml")
    plain = config("--report-samples", "7")
    assert (plain.steps, plain.train_samples, plain.report_samples) == (file.steps, file.train_samples, 7)
