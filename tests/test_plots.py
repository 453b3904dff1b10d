"""The figures show what they claim: units and labels on every axis, one legend where one is
promised, the lumped disturbance the observer really converges to, diverged runs marked,
channels named, whole-number ticks for counts. Tiny horizons; rendering only where needed."""

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
import pytest

import jaxquad as jq
from jaxquad import plots
from jaxquad.attack import report as attack_report
from jaxquad.io import run_io
from jaxquad.sweep import report as sweep_report
from jaxquad.sweep.loading import load_config
from jaxquad.tune import report as tune_report


@pytest.fixture(scope="module")
def run():
    """Scenario B (time-varying disturbance, saturating at once) over 0.2 s: arrays, metrics,
    and what was needed to make them."""
    params = jq.make("default", "B")
    metrics, traj = jq.simulate(params, jq.Horizon(0.2, 1e-3), save_every=10)
    return run_io.trajectory_arrays(traj, params), run_io.metrics_dict(metrics), params, traj


def _texts(fig) -> list[str]:
    texts = [t.get_text() for t in fig.texts]
    for ax in fig.axes:
        texts += [ax.get_title(), ax.get_xlabel(), ax.get_ylabel()]
        if ax.get_legend():
            texts += [t.get_text() for t in ax.get_legend().get_texts()]
    for legend in fig.legends:
        texts += [t.get_text() for t in legend.get_texts()]
    return texts


def test_observer_target_is_what_the_observer_error_dynamics_drive_dhat_to(run):
    # dhat_dot = lam (target - dhat): recover the target from the closed loop's own derivative
    a, _, params, traj = run
    target = plots.observer_target(a)
    gains = params.gains
    for k in (0, 7, len(a["t"]) - 1):
        state = jax.tree.map(lambda x, k=k: x[k], traj.state)
        slope, out = jq.derivative(jnp.asarray(a["t"][k]), state, params)
        dhat_dot_pos = slope.position.z + gains.position.lam * slope.plant.v
        dhat_dot_att = slope.attitude.z + gains.attitude.lam * slope.plant.omega
        position = out.position.dhat + dhat_dot_pos / gains.position.lam
        attitude = out.attitude.dhat + dhat_dot_att / gains.attitude.lam
        expected = np.concatenate([position, attitude])
        np.testing.assert_allclose(target[k], expected, rtol=1e-9, atol=1e-9)
    # and it differs from the lumped disturbance with the true gains wherever the estimates are off
    assert np.max(np.abs(target - a["d_lumped"])) > 0.1


def test_observer_figure_has_units_on_every_axis_one_legend_and_no_clipped_signal(run):
    a = run[0]
    fig = plots.observer(a, "observer")
    assert len(fig.legends) == 1 and not any(ax.get_legend() for ax in fig.axes)
    assert "lumped disturbance the DO estimates" in [t.get_text() for t in fig.legends[0].get_texts()]
    units = [ax.get_ylabel() for ax in fig.axes if ax.get_ylabel()]
    assert len(units) == 6 and all(u.endswith(("(m/s^2)", "(rad/s^2)")) for u in units)
    assert all(ax.get_xlabel() == "t (s)" for ax in fig.axes[-2:])
    whole_run = fig.axes[0::2]  # left column: every signal inside the limits
    signals = np.concatenate([plots.observer_target(a), a["d"], a["dhat_pos"], a["dhat_att"]], axis=1)
    for j, ax in enumerate(whole_run):
        low, high = ax.get_ylim()
        channel = signals[:, j::6]
        assert low <= channel.min() and channel.max() <= high
    plt.close(fig)


def test_lyapunov_draws_both_parts_apart_with_the_slack(run):
    a, m = run[0], run[1]
    fig = plots.lyapunov(a, m, "V")
    top, slack = fig.axes
    labels = [line.get_label() for line in top.get_lines()]
    assert any(label.startswith("V_pos") for label in labels) and any(label.startswith("V_att") for label in labels)
    assert "slack" in slack.get_ylabel() and "unit" in top.get_ylabel()
    assert len(fig.legends) == 1 and top.get_legend() is None  # outside the axes, covering no curve
    verdicts = [t.get_text() for t in fig.legends[0].get_texts() if t.get_text().startswith("bound")]
    assert len(verdicts) == 2 and all(v.endswith(("holds", "violated")) for v in verdicts)
    plt.close(fig)


def test_lyapunov_marks_a_diverged_run_and_does_not_say_holds(run):
    a, m = dict(run[0]), dict(run[1])
    a["p"] = a["p"] + np.linspace(0.0, 50.0, len(a["t"]))[:, None]  # as if it flew away
    m |= {"diverged": True, "bound_holds_kappa": True, "bound_holds_kappa_prime": True}
    fig = plots.lyapunov(a, m, "V")
    texts = " ".join(_texts(fig))
    assert "holds:" not in texts and ": holds" not in texts
    assert "DIVERGED" in fig.axes[0].get_title()
    assert plots.divergence_time(a) is not None
    plt.close(fig)


def test_inputs_label_their_limit_lines(run):
    fig = plots.inputs(run[0], "inputs")
    for ax in fig.axes:
        notes = [t.get_text() for t in ax.texts]
        assert any(n.startswith("max ") for n in notes) and any(n.startswith("min ") for n in notes)
    assert all("input limits" in [t.get_text() for t in ax.get_legend().get_texts()] for ax in fig.axes[:2])
    plt.close(fig)


def test_trajectory_3d_marks_start_and_end_on_equal_axes(run):
    fig = plots.trajectory_3d(run[0], "3d")
    ax = fig.axes[0]
    assert ax.get_aspect() == "equal"
    names = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(n.startswith("start") for n in names) and any(n.startswith("end") for n in names)
    plt.close(fig)


SWEEP = {
    "name": "labels", "n_samples": 4, "T": 0.2, "variants": ["full"],
    "sample": [
        {"path": "scenario", "dist": "choice", "values": ["A", "B"]},
        {"name": "mass_scale", "path": "plant.m", "mode": "scale", "dist": "uniform", "low": 0.8, "high": 1.2},
        {"name": "d_scale", "path": ["disturbance.offset", "disturbance.step_amp"], "mode": "scale",
         "per_channel": True, "dist": "uniform", "low": 0.5, "high": 1.0},
        {"name": "onset_shift", "path": "disturbance.step_onset", "mode": "shift", "per_channel": True,
         "scenarios": ["A"], "dist": "uniform", "low": -0.5, "high": 0.5},
    ],
}  # fmt: skip


def test_success_panels_name_channels_label_x_axes_and_say_scenario_a_only():
    config = load_config(SWEEP)
    columns = [
        "scenario",
        "mass_scale",
        *(f"d_scale_{c}" for c in plots.CHANNELS),
        *(f"onset_shift_{c}" for c in plots.CHANNELS),
    ]
    labels = sweep_report.column_labels(config, columns)
    rng = np.random.default_rng(0)
    n = 40
    data = {"variant": np.array(["full"] * n), "success": rng.random(n) < 0.5, "scenario": np.array(["A", "B"] * 20)}
    data |= {c: rng.random(n) for c in columns[1:]}
    fig = sweep_report.success_vs_parameters(data, ["full"], columns, labels)
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert len(panels) == len(columns) and all(ax.get_xlabel() for ax in panels)
    titles = [ax.get_title() for ax in panels]
    assert not any("[" in t for t in titles)
    assert [t.split("channel ")[1] for t in titles if t.startswith("d_scale")] == list(plots.CHANNELS)
    assert all(t.endswith("(scenario A only)") for t in titles if t.startswith("onset_shift"))
    assert not any("only" in t for t in titles if not t.startswith("onset_shift"))
    assert labels["onset_shift_x"][1].endswith("(s)")
    plt.close(fig)


def _integer_ticks(ax) -> bool:
    ax.figure.canvas.draw()
    ticks = [t for t in ax.get_xticks() if ax.get_xlim()[0] <= t <= ax.get_xlim()[1]]
    return len(ticks) >= 2 and all(float(t).is_integer() for t in ticks)


def test_tuning_and_attack_counts_have_whole_number_ticks():
    history = [{"step": i, "objective": 5.0 - i, "grad_norm": 1.0 + i, "train_success": 0.5} for i in range(3)]
    history[2]["validation_success"] = 0.75
    fig = tune_report.learning_curve(history)
    assert _integer_ticks(fig.axes[-1])
    plt.close(fig)
    curves = {"gradient": ([4, 8, 12], [3.0, 2.0, 1.5]), "random": ([6, 12], [2.5, 2.2])}
    fig = tune_report.objective_vs_rollouts(curves)
    assert _integer_ticks(fig.axes[0])
    plt.close(fig)
    history = np.array([[0.1, 0.2], [0.3, 0.1], [0.2, 0.4]])
    fig = attack_report.search_figure(
        SimpleNamespace(method="gradient", pos_ultimate_history=history),
        SimpleNamespace(method="random", pos_ultimate_history=history / 2),
        "search",
    )
    assert _integer_ticks(fig.axes[0])
