"""``jaxquad attack`` end to end on a tiny problem: the ascent climbs, the budgets are equal, the
saved worst cases respect the bounds and replay to the reported metric, ``--gains`` works."""

import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad.cli import main
from jaxquad.io.disturbance_io import load_disturbance
from jaxquad.io.gains_io import save_gains
from jaxquad.model import disturbance
from jaxquad.model.presets import table2_gains

# start on the reference of scenario A, so the late window (the last 1 s of 2 s) sees the disturbance
T = 2.0
START = ["initial.p=[0.5, 0, 2]", "initial.v=[0, 0.25, 0.1]", "thresholds.ultimate_window=1.0"]
SETS = [arg for text in START for arg in ("--set", text)]
D = [1.0, 1.0, 2.0, 10.0, 10.0, 10.0]
CONFIG = f"""
D = {D}
[steps]
count = 1
[sinusoids]
count = 1
f_max = 1.0
[pwc]
segments = 2
[search]
restarts = 3
steps = 4
learning_rate = 0.1
"""


@pytest.fixture(scope="module")
def attack(tmp_path_factory):
    """One attack of Table 2 gains and of the same gains read from a file."""
    folder = tmp_path_factory.mktemp("attack")
    (folder / "tiny.toml").write_text(CONFIG)
    save_gains(table2_gains(), folder / "table2.toml")
    assert main(
        ["attack", str(folder / "tiny.toml"), "--out", str(folder / "out"), "--T", str(T),
         "--gains", str(folder / "table2.toml"), "--no-progress", "--save-every", "20", *SETS]
    ) == 0  # fmt: skip
    return folder, json.loads((folder / "out" / "report.json").read_text())


def test_ascent_increases_the_objective(attack):
    _, report = attack
    run = report["runs"]["table2"]
    assert run["gradient"]["rollouts"] == 12
    surrogate = np.asarray(run["gradient"]["surrogate_history"])  # (steps, restarts)
    assert surrogate.shape == (4, 3) and np.all(surrogate[-1] > surrogate[0])
    best = run["gradient"]["best_so_far"]
    assert len(best) == 4 and best[-1] > best[0]
    out = attack[0] / "out" / "table2"
    assert (out / "search.png").stat().st_size > 10_000


def test_random_search_gets_the_same_budget(attack):
    _, report = attack
    run = report["runs"]["table2"]
    assert run["random"]["rollouts"] == run["gradient"]["rollouts"] == report["budget"]["rollouts"] == 12
    for method in ("gradient", "random"):
        assert run[method]["wall_s"] > 0 and run[method]["compile_s"] > 0
    worse = max(("gradient", "random"), key=lambda m: run[m]["pos_ultimate"])
    assert run["worst"] == worse
    assert run["ratio"] == pytest.approx(run["gradient"]["pos_ultimate"] / run["random"]["pos_ultimate"])


def test_saved_worst_cases_respect_the_bounds(attack):
    folder, _ = attack
    times = jnp.linspace(0.0, T, 2001)
    for name in ("gradient", "random", "worst"):
        dist = load_disturbance(folder / "out" / "table2" / f"{name}.toml")
        d = jax.vmap(lambda t, dist=dist: disturbance.evaluate(dist, t))(times)
        assert np.all(np.abs(np.asarray(d)) <= np.asarray(D) * (1 + 1e-9))
        assert np.all((dist.step_onset >= 0.0) & (dist.step_onset <= T))
        assert np.all(dist.sin_omega <= 2 * np.pi * 1.0 + 1e-12)


def test_search_metric_equals_the_replay_of_the_saved_file(attack):
    _, report = attack
    for method in ("gradient", "random"):
        record = report["runs"]["table2"][method]
        assert record["pos_ultimate_search"] == pytest.approx(record["pos_ultimate"], rel=1e-9)


def test_simulate_replays_the_worst_case_to_the_reported_metric(attack):
    folder, report = attack
    run = report["runs"]["table2"]
    assert run["replay"].startswith("jaxquad simulate --scenario A")
    replay = subprocess.run(
        [sys.executable, "-m", "jaxquad", "simulate", "--scenario", "A", "--T", str(T), "--save-every", "20",
         "--disturbance", str(folder / "out" / "table2" / "worst.toml"), "--out", str(folder / "replay"), *SETS],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert replay.returncode == 0, replay.stderr
    metrics = json.loads((folder / "replay" / "metrics.json").read_text())
    assert metrics["pos_ultimate"] == pytest.approx(run[run["worst"]]["pos_ultimate"], rel=1e-9)
    written = json.loads((folder / "out" / "table2" / "worst" / "metrics.json").read_text())
    assert written["pos_ultimate"] == pytest.approx(metrics["pos_ultimate"], rel=1e-9)
    assert (folder / "out" / "table2" / "worst" / "position.png").stat().st_size > 10_000


def test_gains_file_is_attacked_too(attack):
    folder, report = attack
    table2, tuned = report["runs"]["table2"], report["runs"]["tuned"]
    assert tuned["gains"].endswith("table2.toml") and "--gains" in tuned["replay"]
    for method in ("gradient", "random"):  # the file holds Table 2: same seed, same search, same result
        assert tuned[method]["pos_ultimate"] == pytest.approx(table2[method]["pos_ultimate"], rel=1e-12)
    assert (folder / "out" / "tuned" / "worst.toml").exists()
