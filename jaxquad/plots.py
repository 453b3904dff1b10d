"""Figures of one run, from the arrays of ``trajectory.npz`` and the metrics (host-side)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

AXES = ("x", "y", "z")
ANGLES = ("phi", "theta", "psi")
CHANNELS = AXES + ANGLES


def _grid(rows: int, title: str, cols: int = 1, height: float = 2.0) -> tuple[Figure, np.ndarray]:
    fig, axes = plt.subplots(
        rows, cols, figsize=(8 if cols == 1 else 11, height * rows + 0.6), sharex=True, squeeze=False
    )
    fig.suptitle(title)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    return fig, axes


def trajectory_3d(a: dict, title: str) -> Figure:
    """3-D path against the reference (the paper's Figures 1 and 6)."""
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*a["p_d"].T, "k--", lw=1, label="reference")
    ax.plot(*a["p"].T, "C0", lw=1.2, label="quadrotor")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend()
    ax.set_title(title)
    return fig


def position(a: dict, title: str) -> Figure:
    """Position against the reference (Figures 2 and 7)."""
    fig, axes = _grid(3, title)
    for i, name in enumerate(AXES):
        ax = axes[i, 0]
        ax.plot(a["t"], a["p_d"][:, i], "k--", lw=1, label="reference")
        ax.plot(a["t"], a["p"][:, i], "C0", label="actual")
        ax.set_ylabel(f"{name} (m)")
    axes[0, 0].legend(loc="best")
    return fig


def attitude(a: dict, title: str) -> Figure:
    """Attitude against the filtered reference xi_d and the raw command (Figures 3 and 8)."""
    fig, axes = _grid(3, title)
    for i, name in enumerate(ANGLES):
        ax = axes[i, 0]
        ax.plot(a["t"], np.degrees(a["alpha"][:, i]), color="0.6", lw=0.8, label="commanded (30)")
        ax.plot(a["t"], np.degrees(a["xi_d"][:, i]), "k--", lw=1, label="filtered xi_d")
        ax.plot(a["t"], np.degrees(a["eta"][:, i]), "C1", label="actual")
        ax.set_ylabel(f"{name} (deg)")
    axes[0, 0].legend(loc="best")
    return fig


def inputs(a: dict, title: str) -> Figure:
    """Thrust and torques, applied and requested, with their limits (Figures 4 and 9)."""
    fig, axes = _grid(4, title)
    ax = axes[0, 0]
    ax.plot(a["t"], np.linalg.norm(a["U_pos"], axis=1), color="0.6", lw=0.8, label="|U_pos| requested")
    ax.plot(a["t"], a["thrust"], "C0", label="thrust applied")
    for limit in (a["thrust_min"], a["thrust_max"]):
        ax.axhline(float(limit), color="r", ls=":", lw=1)
    top = float(a["thrust_max"])
    if np.isfinite(top):
        ax.set_ylim(float(a["thrust_min"]) - 0.1 * top, 1.6 * top)
    ax.set_ylabel("U1 (N)")
    ax.legend(loc="best")
    for i, name in enumerate(ANGLES):
        ax = axes[i + 1, 0]
        ax.plot(a["t"], a["U_att"][:, i], color="0.6", lw=0.8, label="requested (38)")
        ax.plot(a["t"], a["u_att"][:, i], "C2", label="applied")
        ax.axhline(float(a["tau_min"][i]), color="r", ls=":", lw=1)
        ax.axhline(float(a["tau_max"][i]), color="r", ls=":", lw=1)
        span = float(a["tau_max"][i] - a["tau_min"][i])
        ax.set_ylim(float(a["tau_min"][i]) - 0.5 * span, float(a["tau_max"][i]) + 0.5 * span)
        ax.set_ylabel(f"U_{name} (N m)")
    axes[1, 0].legend(loc="best")
    return fig


def observer(a: dict, title: str) -> Figure:
    """DO estimates against the external and the lumped disturbance (Figures 5 and 10)."""
    fig, axes = _grid(3, title, cols=2)
    dhat = np.concatenate([a["dhat_pos"], a["dhat_att"]], axis=1)
    for j, name in enumerate(CHANNELS):
        ax = axes[j % 3, j // 3]
        ax.plot(a["t"], a["d_lumped"][:, j], color="0.6", lw=0.8, label="lumped d")
        ax.plot(a["t"], a["d"][:, j], "k--", lw=1, label="external d")
        ax.plot(a["t"], dhat[:, j], "C3", lw=1, label="DO estimate")
        ax.set_ylabel(f"d_{name}")
        d_range = np.ptp(a["d"][:, j])
        centre = np.median(a["d"][:, j])
        half = max(5 * d_range, 2.0, 1.5 * np.max(np.abs(a["d"][:, j] - centre)))
        ax.set_ylim(centre - half, centre + half)
    axes[0, 0].legend(loc="best", fontsize=8)
    return fig


def estimates(a: dict, title: str) -> Figure:
    """Adaptive estimates against the true values and their projection intervals."""
    fig, axes = _grid(4, title)
    series = [("ghat (1/kg)", a["ghat"], a["g_true"], a["ghat_min"], a["ghat_max"])]
    series += [
        (f"bhat_{n} (1/(kg m))", a["bhat"][:, i], a["b_true"][i], a["bhat_min"][i], a["bhat_max"][i])
        for i, n in enumerate(ANGLES)
    ]
    for ax, (label, est, true, lo, hi) in zip(axes[:, 0], series, strict=True):
        ax.plot(a["t"], est, "C4", label="estimate")
        ax.axhline(float(true), color="k", ls="--", lw=1, label="true")
        ax.axhspan(float(lo), float(hi), color="C4", alpha=0.08, label="interval")
        ax.set_ylabel(label)
    axes[0, 0].legend(loc="best", fontsize=8)
    return fig


def lyapunov(a: dict, m: dict, title: str) -> Figure:
    """V(t) = V_pos + V_att against the UUB bound for kappa and kappa' (SPEC Section 8)."""
    fig, ax = plt.subplots(figsize=(8, 4))
    t = a["t"]
    V = a["V_pos"] + a["V_att"]
    ax.semilogy(t, V, "C0", label="V(t)")
    ax.semilogy(t, a["V_pos"], "C0", lw=0.7, ls=":", label="V_pos")
    for key, style in (("kappa", "r--"), ("kappa_prime", "m-.")):
        kappa, C, V0 = m[key], m["C"], m["V0"]
        bound = V0 * np.exp(-kappa * t) - C / kappa * np.expm1(-kappa * t)
        holds = m[f"bound_holds_{key}"]
        ax.semilogy(t, bound, style, lw=1, label=f"bound, {key} = {kappa:.3g} ({'holds' if holds else 'violated'})")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("V")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    return fig


FIGURES = {
    "trajectory_3d": lambda a, m, t: trajectory_3d(a, t),
    "position": lambda a, m, t: position(a, t),
    "attitude": lambda a, m, t: attitude(a, t),
    "inputs": lambda a, m, t: inputs(a, t),
    "observer": lambda a, m, t: observer(a, t),
    "estimates": lambda a, m, t: estimates(a, t),
    "lyapunov": lyapunov,
}


def save_run_figures(a: dict, m: dict, out: str | Path, title: str, names: dict[str, str] | None = None) -> list[Path]:
    """Write every figure of a run as PNG; ``names`` maps figure keys to file stems."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for key, make in FIGURES.items():
        fig = make(a, m, f"{title}: {key.replace('_', ' ')}")
        path = out / f"{(names or {}).get(key, key)}.png"
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        written.append(path)
    return written
