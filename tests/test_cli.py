"""The command line end to end, at a short horizon."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from jaxquad.cli import main

ROOT = Path(__file__).resolve().parents[1]

FIGURES = ("trajectory_3d", "position", "attitude", "inputs", "observer", "estimates", "lyapunov")
SPEC_KEYS = (
    *("pos_rmse", "yaw_rmse", "pos_ultimate", "yaw_ultimate", "pos_max", "sat_fraction", "diverged", "success"),
    *("kappa", "kappa_prime", "C", "nu_pos", "nu_att", "bound_holds_kappa", "bound_holds_kappa_prime"),
)


def _jaxquad(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "jaxquad", *args], capture_output=True, text=True, cwd=cwd, timeout=600
    )


def test_simulate_writes_metrics_trajectory_and_figures(tmp_path):
    gains = tmp_path / "gains.toml"
    from jaxquad.io.gains_io import save_gains
    from jaxquad.model.presets import table2_gains

    save_gains(table2_gains("float32"), gains)
    run = _jaxquad("simulate", "--scenario", "B", "--T", "2", "--dtype", "float32", "--gains", str(gains),
                   "--set", "plant.m=2.2", "--save-every", "20", "--out", "run", cwd=tmp_path)  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "pos_rmse" in run.stdout and "compile" in run.stdout
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert set(SPEC_KEYS) <= set(metrics)
    data = np.load(tmp_path / "run" / "trajectory.npz")
    assert data["t"].shape == (101,) and data["p"].shape == (101, 3)
    assert data["g_true"].dtype == np.float32 and abs(float(data["g_true"]) - 1 / 2.2) < 1e-6
    for name in FIGURES:
        assert (tmp_path / "run" / f"{name}.png").stat().st_size > 10_000


def test_reproduce_writes_both_scenarios_under_both_presets(tmp_path):
    run = _jaxquad("reproduce", "--T", "1", "--out", "repro", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    table = (tmp_path / "repro" / "comparison.md").read_text()
    for name in ("A_default", "B_default", "A_paper", "B_paper"):
        assert f"| {name} |" in table
    for n in range(1, 11):
        scenario = "A" if n <= 5 else "B"
        for preset in ("default", "paper"):
            assert list((tmp_path / "repro" / f"{scenario}_{preset}").glob(f"fig{n:02d}_*.png"))


def test_simulate_replays_a_disturbance_file(tmp_path):
    import jax.numpy as jnp

    from jaxquad.io.disturbance_io import load_disturbance, save_disturbance
    from jaxquad.model import disturbance

    dist = disturbance.make(step_amp=[0.5, 0, 2.0, 0, 1.0, 0], step_onset=0.5, sin_amp=0.2, sin_omega=3.0)
    save_disturbance(dist, tmp_path / "d.toml", header="test")
    loaded = load_disturbance(tmp_path / "d.toml")
    for a, b in zip(jax_leaves(loaded), jax_leaves(dist), strict=True):
        np.testing.assert_array_equal(a, b)
    run = _jaxquad("simulate", "--scenario", "A", "--T", "1", "--disturbance", "d.toml", "--out", "r", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    data = np.load(tmp_path / "r" / "trajectory.npz")
    expected = disturbance.evaluate(dist, jnp.asarray(1.0))
    np.testing.assert_allclose(data["d"][-1], expected, rtol=1e-12)
    (tmp_path / "bad.toml").write_text("offset = [1, 2]\n")
    bad = _jaxquad("simulate", "--scenario", "A", "--disturbance", "bad.toml", "--out", "x", cwd=tmp_path)
    assert bad.returncode == 2 and "offset" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def jax_leaves(tree):
    import jax

    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def test_list_names_every_shipped_file_and_commands_take_the_names(tmp_path, capsys):
    assert main(["list"]) == 0
    listed = capsys.readouterr().out
    for kind in ("sweeps", "tuning", "attacks", "gains"):
        for path in (ROOT / kind).glob("*.toml"):
            assert f"  {path.stem} " in listed, path
    assert "recommended" in listed
    assert main(["simulate", "--scenario", "A", "--gains", "recommended", "--T", "0.02", "--out", str(tmp_path)]) == 0
    assert main(["sweep", "no_such_config", "--out", str(tmp_path / "s")]) == 2
    assert "no shipped sweep config of that name" in capsys.readouterr().err
