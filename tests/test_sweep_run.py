"""Running a sweep in-process: variants on the same samples equal independent runs, a
diverging sample is contained, the Parquet table and manifest hold what they promise, the
summary agrees with numpy and scipy, ``--report`` rebuilds without simulating, the worst
samples are re-simulated, memory is bounded by the chunk, and the progress bar reports rates."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy import stats

import jaxquad as jq
from jaxquad import sweep
from jaxquad.cli import main
from jaxquad.sim import compiled
from jaxquad.sim.metrics import Metrics
from jaxquad.sweep import load_config, make_sampler, report, runner, sample_one, storage, summary
from jaxquad.sweep.runner import run_sweep
from jaxquad.sweep.variants import VARIANTS, with_variant

ALL = ["full", "no_do", "no_aux", "no_adapt", "pd"]
# two grid entries (scenario x DO-gain factor: 5000 x lam_att makes RK4 unstable, so every 5th
# sample blows up next to well-behaved ones in the same chunk) and a random mass
RUN = {
    "name": "run", "seed": 11, "n_samples": 20, "T": 0.5, "dtype": "float64", "chunk_size": 5, "variants": ALL,
    "sample": [
        {"path": "scenario", "dist": "grid", "values": ["A", "B"]},
        {"path": "gains.attitude.lam", "mode": "scale", "dist": "grid", "values": [1.0, 1.0, 1.0, 1.0, 5000.0],
         "name": "lam_scale"},
        {"path": "plant.m", "mode": "scale", "dist": "uniform", "low": 0.8, "high": 1.2, "name": "mass_scale"},
    ],
}  # fmt: skip


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "run"
    config = load_config(RUN)
    run_sweep(config, out, progress=False)
    return config, out, pq.read_table(out / storage.RESULTS).to_pydict()


def _rows(table, sample):
    return [i for i, s in enumerate(table["sample"]) if s == sample]


def test_table_has_one_row_per_sample_and_variant_with_every_metric(swept):
    config, out, table = swept
    # one scenario per chunk: scenario A's samples (grid cells 0-4 of 10), then B's, each in sample order
    order = [i for i in range(20) if i % 10 < 5] + [i for i in range(20) if i % 10 >= 5]
    assert table["sample"] == [i for i in order for _ in ALL]
    assert table["variant"] == ALL * 20
    metric_names = [f.name for f in dataclasses.fields(Metrics) if f.name != "nu_att"]
    physical = ["gains.attitude.lam[0]", "gains.attitude.lam[1]", "gains.attitude.lam[2]", "plant.m"]
    expected = ["sample", "variant", "scenario", "lam_scale", "mass_scale", *physical, *metric_names]
    assert set(table) == set(expected) | {"nu_att[0]", "nu_att[1]", "nu_att[2]"}
    for i in range(20):  # every variant of a sample ran on the same sampled values
        rows = _rows(table, i)
        for name in ("scenario", "lam_scale", "mass_scale"):
            assert len({table[name][r] for r in rows}) == 1
    manifest = json.loads((out / storage.MANIFEST).read_text())
    assert manifest["config_hash"] == config.config_hash() and load_config(manifest["config"]) == config
    assert manifest["n_chunks"] == 4 and sorted(storage.done_chunks(out)) == [0, 1, 2, 3]
    assert set(manifest["columns"]) == {"scenario", "lam_scale", "mass_scale"}


def test_variants_equal_independent_runs_and_a_diverging_sample_is_contained(swept):
    config, _, table = swept
    for index in (3, 4):  # sample 4 blows up, sample 3 is its neighbour in the same chunk
        for r, variant in zip(_rows(table, index), ALL, strict=True):
            params = with_variant(sample_one(config, index), variant)
            assert [float(x) for x in (params.switches.do, params.switches.aux, params.switches.adapt)] == list(
                VARIANTS[variant]
            )
            alone, _ = jq.simulate(params, config.horizon, 10)
            assert bool(alone.diverged) == table["diverged"][r] == (index == 4)
            assert bool(alone.blowup) == table["blowup"][r] == (index == 4)
            if index == 3:
                for name in ("pos_rmse", "pos_ultimate", "yaw_ultimate", "sat_fraction", "V_max", "C"):
                    np.testing.assert_allclose(table[name][r], float(getattr(alone, name)), rtol=1e-9, err_msg=name)
    diverged = np.asarray(table["diverged"])
    np.testing.assert_array_equal(diverged, np.asarray(table["lam_scale"]) == 5000.0)
    assert not np.any(np.asarray(table["success"])[diverged])
    for name, column in table.items():  # NaN-safe: every float metric of every row is finite
        if name not in ("sample", "variant", "scenario") and isinstance(column[0], float):
            assert np.all(np.isfinite(column)), name
    full = np.asarray(table["variant"]) == "full"
    assert len(set(np.asarray(table["pos_rmse"])[full & ~diverged])) == int(np.sum(full & ~diverged))


def test_summary_agrees_with_numpy_and_scipy(swept):
    _, out, table = swept
    s = summary.write_summary(out)
    assert json.loads((out / "summary.json").read_text()) == json.loads(json.dumps(s))
    md = (out / "summary.md").read_text()
    printed = summary.format_table(s)
    variant = np.asarray(table["variant"])
    for name in ALL:
        rows = variant == name
        success = np.asarray(table["success"])[rows]
        v = s["variants"][name]
        assert v["n"] == 20 and v["successes"] == int(success.sum()) and v["diverged"] == 4
        ci = stats.binomtest(v["successes"], v["n"]).proportion_ci(0.95, method="wilson")
        np.testing.assert_allclose(v["success_ci95"], [ci.low, ci.high], rtol=1e-12)
        for metric in summary.STAT_METRICS:
            x = np.asarray(table[metric])[rows]
            got = v["metrics"][metric]
            np.testing.assert_allclose(
                [got["mean"], got["median"], got["p95"], got["p99"], got["max"]],
                [x.mean(), np.median(x), np.percentile(x, 95), np.percentile(x, 99), x.max()], rtol=1e-12,
            )  # fmt: skip
        assert sum(r["n"] for r in v["by_scenario"].values()) == 20
        assert f"| {name} | 20 |" in md and printed.count(f"\n{name} ") == 1
    t = s["throughput"]
    assert t["sample_steps_per_s"] > 0 and t["runs_per_s"] == pytest.approx(5 * t["samples_per_s"])
    for k, n, (low, high) in [(0, 10, (0.0, 0.2775327998628899)), (10, 10, (0.7224672001371101, 1.0))]:
        np.testing.assert_allclose(summary.wilson(k, n), (low, high), rtol=1e-12)


def test_report_rebuilds_summary_and_figures_without_simulating(swept, monkeypatch, capsys):
    _, out, _ = swept
    before = summary.summarize(out)

    def forbidden(*args, **kwargs):
        raise AssertionError("--report must not simulate")

    for name in ("simulate_batch", "simulate_metrics", "simulate"):
        monkeypatch.setattr(jq, name, forbidden)
    monkeypatch.setattr(compiled, "_dispatched", forbidden)
    monkeypatch.setattr(compiled, "_sharded", forbidden)
    assert main(["sweep", "--report", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "no_adapt" in printed and "sample-steps/s" in printed
    assert json.loads((out / "summary.json").read_text()) == json.loads(json.dumps(before))
    for name in ("ecdf_pos_ultimate", "success_vs_parameters", "heatmap_scenario__lam_scale"):
        assert (out / "plots" / f"{name}.png").stat().st_size > 10_000


def test_worst_samples_are_resimulated_with_their_trajectories(swept):
    config, out, table = swept
    assert set(report.worst_samples(out, 4)["full"]) == {4, 9, 14, 19}  # diverged first
    records = report.resimulate_worst(out, 1, ["full", "pd"])
    assert [r["variant"] for r in records] == ["full", "pd"]
    for r in records:
        folder = out / r["folder"]
        metrics = json.loads((folder / "metrics.json").read_text())
        assert metrics["diverged"] and r["sample"] % 5 == 4  # the worst are the blown-up samples
        assert (folder / "trajectory.npz").exists() and (folder / "position.png").stat().st_size > 10_000
    assert json.loads((out / "worst" / "worst.json").read_text()) == records


def test_sweep_run_returns_the_table_and_summary_of_its_folder(swept, tmp_path):
    config, _, table = swept
    result = sweep.run(config, tmp_path / "again", progress=False, figures=False)
    assert result.table.to_pydict() == table  # the same rows as the runner's, read from the folder
    assert result.summary == summary.summarize(tmp_path / "again") and result.figures == [] == result.worst
    assert result.sampled == ["scenario", "lam_scale", "mass_scale"]
    np.testing.assert_array_equal(result.columns(["pos_rmse"])["pos_rmse"], table["pos_rmse"])


def test_resume_and_overwrite_rules(swept, tmp_path):
    config, out, table = swept
    with pytest.raises(ValueError, match="holds a sweep: pass --resume"):
        run_sweep(config, out, progress=False)
    changed = load_config({**RUN, "seed": 12})
    with pytest.raises(ValueError, match="the config changed"):
        run_sweep(changed, out, resume=True, progress=False)
    with pytest.raises(ValueError, match="no sweep there"):
        run_sweep(config, tmp_path / "empty", resume=True, progress=False)
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="not empty"):
        run_sweep(config, tmp_path / "busy", progress=False)
    run_sweep(config, out, resume=True, progress=False)  # finished: nothing to compute, same table
    assert pq.read_table(out / storage.RESULTS).to_pydict() == table


def test_memory_is_bounded_by_the_chunk_not_by_n(tmp_path, monkeypatch, capsys):
    """100,000 samples in chunks of 2,500, the simulation replaced by zeros: every array the
    runner builds or sends to the devices has one chunk's size, results go to disk chunk by chunk."""
    batches = []

    def zeros(params, in_axes, horizon):
        axes = jax.tree.leaves(in_axes, is_leaf=lambda a: a is None)
        size = max(x.shape[0] for x, a in zip(jax.tree.leaves(params), axes, strict=True) if a == 0)
        batches.append(size)
        shapes = {f.name: (size, 3) if f.name == "nu_att" else (size,) for f in dataclasses.fields(Metrics)}
        return Metrics(**{k: jnp.zeros(v) for k, v in shapes.items()})

    monkeypatch.setattr(runner.jq, "simulate_batch", zeros)
    config = load_config({**RUN, "n_samples": 100_000, "chunk_size": 2500, "T": 20.0, "variants": ["full", "pd"]})
    run_sweep(config, tmp_path / "big", progress=True)
    assert batches == [5000] * 40  # 2,500 samples x 2 variants per call, whatever n_samples is
    assert pq.read_metadata(tmp_path / "big" / storage.RESULTS).num_rows == 200_000
    err = capsys.readouterr().err
    assert "100000/100000" in err and "sample/s" in err and "sample-steps/s" in err  # tqdm: rate and ETA


def test_no_aux_no_adapt_switches_off_the_auxiliary_systems_and_adaptation_only():
    params = with_variant(jq.make("default", "A"), "no_aux_no_adapt")
    assert [float(x) for x in (params.switches.do, params.switches.aux, params.switches.adapt)] == [1.0, 0.0, 0.0]


def test_results_file_carries_version_seed_hash_and_units_and_a_diverged_row_never_holds_the_bound(tmp_path):
    config = load_config({**RUN, "variants": ["full"]})
    sampler = make_sampler(config)
    storage.prepare(tmp_path, config, sampler.describe(), resume=False, overwrite=False, count=1)
    flags = {"diverged": [True, False], "blowup": [True, False], "success": [False, True]}
    flags |= {"bound_holds_kappa": [True, True], "bound_holds_kappa_prime": [True, True]}
    fields = {f.name: np.zeros((2, 3) if f.name == "nu_att" else 2) for f in dataclasses.fields(Metrics)}
    metrics = Metrics(**(fields | {k: np.asarray(v) for k, v in flags.items()}))
    columns = {"sample": np.arange(2), "variant": np.array(["full"] * 2), **sampler.columns(sampler.draw(np.arange(2)))}
    storage.write_chunk(tmp_path, 0, columns | storage.metric_columns(metrics), {"wall_s": 1.0})
    storage.combine(tmp_path, 1)
    path = tmp_path / storage.RESULTS
    meta = json.loads(pq.read_schema(path).metadata[b"jaxquad"])
    assert meta["seed"] == 11 and meta["jaxquad_version"] == jq.__version__
    assert meta["config_hash"] == config.config_hash() and load_config(meta["config"]) == config
    table = pq.read_table(path)
    assert set(meta["units"]) == set(table.column_names)
    units = meta["units"]
    assert (units["mass_scale"], units["plant.m"], units["pos_ultimate"], units["nu_att[0]"]) == ("1", "kg", "m", "N m")
    assert units["gains.attitude.lam[0]"] == "" and units["success"] == "bool"
    assert table["bound_holds_kappa"].to_pylist() == table["bound_holds_kappa_prime"].to_pylist() == [False, True]


def _meta(wall: float, samples: int, first: bool = False) -> dict:
    return {"wall_s": wall, "first_in_process": first, "samples": samples, "size": 4, "runs": 2 * samples,
            "steps": 100, "devices": 1, "platform": "cpu"}  # fmt: skip


def test_throughput_counts_every_chunk_after_the_compiling_one_with_its_padding():
    # chunk 0 compiled; chunk 2 holds 2 samples but runs at the chunk's shape of 4
    t = summary.throughput([_meta(10.0, 4, first=True), _meta(2.0, 4), _meta(2.0, 2)])
    assert t["measured_chunks"] == 2 and t["includes_padding"] and not t["includes_compile"]
    assert t["sample_steps_per_s"] == pytest.approx((8 + 4) * 100 / 4.0)  # real runs over the chunks' time
    assert t["compile_s"] == pytest.approx(10.0 - 8 * 4.0 / 16)  # beyond the rate per run flown
    alone = summary.throughput([_meta(10.0, 4, first=True)])
    assert alone["includes_compile"] and alone["compile_s"] is None and alone["measured_chunks"] == 1


SMALL = {"name": "small", "seed": 0, "n_samples": 4, "T": 0.05, "dtype": "float32", "variants": ["full"],
         "sample": [{"path": "plant.m", "mode": "scale", "dist": "uniform", "low": 0.9, "high": 1.1}]}  # fmt: skip


def test_the_kernel_is_measured_beside_the_sweep_and_its_share_shown(tmp_path, monkeypatch):
    config, out = load_config(SMALL), tmp_path / "k"
    done = sweep.run(config, out, progress=False, figures=False, kernel=16)
    k, t = done.summary["kernel"], done.summary["throughput"]
    assert (k["batch"], k["T"], k["dt"], k["dtype"], k["devices"]) == (16, config.T, config.dt, "float32", 1)
    assert k["sample_steps_per_s"] == pytest.approx((k["before"] + k["after"]) / 2)
    assert k["before"] == pytest.approx(16 * config.horizon.n_steps / k["run_s"])
    assert done.summary["throughput_of_kernel"] == pytest.approx(t["sample_steps_per_s"] / k["sample_steps_per_s"])
    assert "% of the kernel's" in sweep.format_table(done.summary)
    assert json.loads((out / "summary.json").read_text())["kernel"] == k
    again = sweep.run(config, out, overwrite=True, progress=False, figures=False)  # no --kernel: no stale figure
    assert "kernel" not in again.summary and not (out / storage.KERNEL).exists()

    def forbidden(*args, **kwargs):
        raise AssertionError("the folder is checked before the kernel runs")

    monkeypatch.setattr(sweep.pipeline.kernel_rate, "rate", forbidden)
    with pytest.raises(ValueError, match="holds a sweep"):
        sweep.run(config, out, progress=False, figures=False, kernel=16)
