"""Figures of one run, from the arrays of ``trajectory.npz`` and the metrics (host-side)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

AXES = ("x", "y", "z")
ANGLES = ("phi", "theta", "psi")
CHANNELS = AXES + ANGLES
ACCELERATION_UNITS = ("m/s^2",) * 3 + ("rad/s^2",) * 3  # of the six disturbance channels
LIMIT_STYLE = {"color": "r", "ls": ":", "lw": 1}


def _grid(rows: int, title: str, cols: int = 1, height: float = 2.0) -> tuple[Figure, np.ndarray]:
    fig, axes = plt.subplots(
        rows, cols, figsize=(8 if cols == 1 else 11, height * rows + 0.6), sharex=True, squeeze=False
    )
    fig.suptitle(title)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    return fig, axes


def fixed_margins(fig: Figure, rows: int, cols: int, *, left: float, right: float, top: float, bottom: float,
                  across: float = 0.0, down: float = 0.0) -> None:  # fmt: skip
    """Place a rows x cols grid of axes with margins and gaps given in inches (room for tick labels,
    axis labels, titles and legends). A fixed layout: ``tight_layout`` and the constrained layout
    measure every text of every panel at each draw, which took longer than drawing the figure."""
    width, height = fig.get_figwidth(), fig.get_figheight()
    axis_w = (width - left - right - (cols - 1) * across) / cols
    axis_h = (height - top - bottom - (rows - 1) * down) / rows
    fig.subplots_adjust(left=left / width, right=1 - right / width, top=1 - top / height, bottom=bottom / height,
                        wspace=across / axis_w, hspace=down / axis_h)  # fmt: skip


def trajectory_3d(a: dict, title: str) -> Figure:
    """3-D path against the reference (the paper's Figures 1 and 6), with start and end markers,
    on equal axis scales."""
    fig = plt.figure(figsize=(7, 7))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*a["p_d"].T, "k--", lw=1, label="reference")
    ax.plot(*a["p"].T, "C0", lw=1.2, label="quadrotor")
    for path, face in ((a["p"], None), (a["p_d"], "none")):
        ax.scatter(*path[0], marker="o", s=40, color="C2", facecolors=face, depthshade=False)
        ax.scatter(*path[-1], marker="s", s=40, color="C3", facecolors=face, depthshade=False)
    t = a["t"]
    ax.scatter([], [], marker="o", color="C2", label=f"start, t = {t[0]:g} s (hollow: reference)")
    ax.scatter([], [], marker="s", color="C3", label=f"end, t = {t[-1]:g} s (hollow: reference)")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_aspect("equal")  # one metre is as long on every axis
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4))
    fig.subplots_adjust(bottom=0.14)
    fig.legend(loc="lower center", ncol=2, fontsize=8)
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
        ax.plot(a["t"], np.degrees(a["alpha"][:, i]), color="0.6", lw=0.8, label="commanded by the position loop")
        ax.plot(a["t"], np.degrees(a["xi_d"][:, i]), "k--", lw=1, label="filtered xi_d")
        ax.plot(a["t"], np.degrees(a["eta"][:, i]), "C1", label="actual")
        ax.set_ylabel(f"{name} (deg)")
    axes[0, 0].legend(loc="best")
    return fig


def _limit_lines(ax, low: float, high: float, unit: str) -> None:
    """The two limits of an input as labelled dotted lines (one legend entry, values written on the lines)."""
    for value, name in ((low, "min"), (high, "max")):
        ax.axhline(value, **LIMIT_STYLE, label="input limits" if name == "min" else None)
        ax.annotate(f"{name} {value:g} {unit}", (1.0, value), xycoords=("axes fraction", "data"), xytext=(3, 0),
                    textcoords="offset points", va="center", fontsize=7, color="r")  # fmt: skip


def inputs(a: dict, title: str) -> Figure:
    """Thrust and torques, applied and requested, with their limits (Figures 4 and 9)."""
    fig, axes = _grid(4, title)
    ax = axes[0, 0]
    ax.plot(a["t"], np.linalg.norm(a["U_pos"], axis=1), color="0.6", lw=0.8, label="requested |U_pos|")
    ax.plot(a["t"], a["thrust"], "C0", label="applied thrust U1")
    _limit_lines(ax, float(a["thrust_min"]), float(a["thrust_max"]), "N")
    top = float(a["thrust_max"])
    if np.isfinite(top):
        ax.set_ylim(float(a["thrust_min"]) - 0.1 * top, 1.6 * top)
    ax.set_ylabel("U1 (N)")
    ax.legend(loc="upper right", fontsize=8)
    for i, name in enumerate(ANGLES):
        ax = axes[i + 1, 0]
        ax.plot(a["t"], a["U_att"][:, i], color="0.6", lw=0.8, label="requested (before the clip)")
        ax.plot(a["t"], a["u_att"][:, i], "C2", label="applied")
        _limit_lines(ax, float(a["tau_min"][i]), float(a["tau_max"][i]), "N m")
        span = float(a["tau_max"][i] - a["tau_min"][i])
        ax.set_ylim(float(a["tau_min"][i]) - 0.5 * span, float(a["tau_max"][i]) + 0.5 * span)
        ax.set_ylabel(f"U_{name} (N m)")
    axes[1, 0].legend(loc="upper right", fontsize=8)
    return fig


def observer_target(a: dict) -> np.ndarray:
    """The lumped disturbance each DO estimates, (N, 6) in m/s^2 and rad/s^2: the signal its
    error dynamics drive dhat to, dhat_dot = lam (target - dhat).

    With z_dot = -lam (dhat + f + bhat u) and dhat = z + lam x_dot, dhat_dot = lam (x_ddot - f -
    bhat u - dhat), so the target is x_ddot - f - bhat u with the controller's own estimate bhat
    (ghat in the position loop). ``d_lumped`` is x_ddot - f - b u with the true gain b (1/m,
    l/J), hence target = d_lumped + (b - bhat) u: position d_pos + (U1 R e3 - u_pos)/m +
    (1/m - ghat) u_pos, attitude d_att + the Coriolis mismatch of the nominal inertia +
    (l/J - bhat) u_att."""
    position = a["d_lumped"][:, :3] + (a["g_true"] - a["ghat"])[:, None] * a["u_pos"]
    attitude = a["d_lumped"][:, 3:] + (a["b_true"] - a["bhat"]) * a["u_att"]
    return np.concatenate([position, attitude], axis=1)


def _zoom_start(t: np.ndarray) -> float:
    """Start of the zoomed window: the last 5 s, or the second half of a shorter run."""
    return float(t[-1] - min(5.0, 0.5 * (t[-1] - t[0])))


def _padded_limits(*series: np.ndarray) -> tuple[float, float]:
    values = np.concatenate([np.ravel(x) for x in series])
    values = values[np.isfinite(values)]
    low, high = (float(values.min()), float(values.max())) if values.size else (-1.0, 1.0)
    pad = max(0.08 * (high - low), 1e-3 * max(abs(low), abs(high)), 1e-9)
    return low - pad, high + pad


# Wrapped here: matplotlib's wrap=True measures the text word by word at every draw.
_OBSERVER_NOTE = textwrap.fill(
    "lumped disturbance = what the observer's error dynamics drive dhat to: position d + (U1 R e3 - u)/m "
    "+ (1/m - ghat) u; attitude d + Coriolis mismatch of the nominal inertia + (l/J - bhat) u "
    "(docs/model.md, sections 4 and 5)",
    160,
)


def observer(a: dict, title: str) -> Figure:
    """DO estimates against the external disturbance and the lumped disturbance each DO
    estimates (Figures 5 and 10): the whole run at its full range, and the last seconds zoomed."""
    t = a["t"]
    dhat = np.concatenate([a["dhat_pos"], a["dhat_att"]], axis=1)
    target = observer_target(a)
    start = _zoom_start(t)
    late = t >= start
    fig, axes = plt.subplots(6, 2, figsize=(11, 12.5), sharex="col", squeeze=False)
    fig.suptitle(title)
    for j, (name, unit) in enumerate(zip(CHANNELS, ACCELERATION_UNITS, strict=True)):
        for col, keep in enumerate((np.ones_like(late), late)):
            ax = axes[j, col]
            ax.plot(t[keep], target[keep, j], color="0.72", lw=2.4, label="lumped disturbance the DO estimates")
            ax.plot(t[keep], a["d"][keep, j], "k--", lw=1, label="external disturbance d")
            ax.plot(t[keep], dhat[keep, j], "C3", lw=1, label="DO estimate dhat")
            ax.set_ylim(*_padded_limits(target[keep, j], a["d"][keep, j], dhat[keep, j]))
            ax.grid(alpha=0.3)
        axes[j, 0].set_ylabel(f"d_{name} ({unit})")
    axes[0, 0].set_title("whole run (full range)", fontsize=9)
    axes[0, 1].set_title(f"zoom: t >= {start:g} s", fontsize=9)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=3, fontsize=8, bbox_to_anchor=(0.5, 0.965))
    fig.text(0.5, 0.005, _OBSERVER_NOTE, ha="center", va="bottom", fontsize=7)
    fixed_margins(fig, 6, 2, left=0.88, right=0.22, top=1.25, bottom=1.0, across=0.82, down=0.23)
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


def divergence_time(a: dict) -> float | None:
    """First saved time at which |p - p_d| exceeds the divergence bound (``pos_diverged``, m;
    10 m when the arrays do not carry it), or None."""
    error = np.linalg.norm(a["p"] - a["p_d"], axis=1)
    beyond = np.flatnonzero(~(error <= float(a.get("pos_diverged", 10.0))))
    return float(a["t"][beyond[0]]) if beyond.size else None


def lyapunov(a: dict, m: dict, title: str) -> Figure:
    """V(t) = V_pos + V_att of (27) and (43) against the ultimate bound for kappa and kappa',
    and the bound's slack V(t) / bound(t). A diverged run is marked, and its check not judged."""
    fig, (ax, slack) = plt.subplots(2, 1, figsize=(9, 7), sharex=True, gridspec_kw={"height_ratios": (2, 1)})
    # two-line axis labels on the left, a two-line title above, the five-entry legend below
    fixed_margins(fig, 2, 1, left=1.05, right=0.2, top=0.55, bottom=1.2, down=0.15)
    t = a["t"]
    V = a["V_pos"] + a["V_att"]
    diverged = bool(m.get("diverged", False))
    ax.semilogy(t, V, "C0", lw=1.6, label="V = V_pos + V_att")
    ax.semilogy(t, a["V_pos"], "C1", lw=0.9, label="V_pos, position loop, eq. (27)")
    ax.semilogy(t, a["V_att"], "C2", lw=0.9, label="V_att, attitude loop, eq. (43)")
    for key, style, name in (("kappa", "r--", "kappa"), ("kappa_prime", "m-.", "kappa'")):
        kappa, C, V0 = m[key], m["C"], m["V0"]
        bound = V0 * np.exp(-kappa * t) - C / kappa * np.expm1(-kappa * t)
        if diverged:
            verdict = "not judged (diverged)"
        else:
            verdict = "holds" if m[f"bound_holds_{key}"] else "violated"
        needed = m.get(f"C_required_{key}")
        detail = "" if needed is None else f", needs C >= {needed:.3g}"
        ax.semilogy(t, bound, style, lw=1, label=f"bound, {name} = {kappa:.3g}, C = {C:.3g}{detail}: {verdict}")
        with np.errstate(divide="ignore", invalid="ignore"):
            slack.semilogy(t[1:], V[1:] / bound[1:], style, lw=1)
    slack.axhline(1.0, color="k", lw=0.8)
    slack.set_ylabel("slack: V(t) / bound(t)\n(below 1: bound holds)")
    slack.set_xlabel("t (s)")
    ax.set_ylabel("V (sum of squared SI errors;\nmixed units, no single unit)")
    if diverged:
        when = divergence_time(a)
        if when is not None:
            for axis in (ax, slack):
                axis.axvspan(when, t[-1], color="r", alpha=0.08, lw=0)
        where = "" if when is None else f": |p - p_d| beyond the divergence bound from t = {when:g} s (shaded)"
        title += f"\nDIVERGED{where}"
    ax.set_title(title, color="r" if diverged else "k")
    for axis in (ax, slack):
        axis.grid(alpha=0.3)
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", ncol=2, fontsize=8, bbox_to_anchor=(0.5, 0.005))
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


def save_figure(fig: Figure | None, path: str | Path) -> None:
    """Write ``fig`` as PNG (whatever the path's suffix) and close it (None: a figure with nothing
    to show, skipped)."""
    if fig is not None:
        fig.savefig(path, dpi=110, format="png")
        plt.close(fig)


def save_run_figures(a: dict, m: dict, out: str | Path, title: str, names: dict[str, str] | None = None) -> list[Path]:
    """Write every figure of a run as PNG; ``names`` maps figure keys to file stems."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for key, make in FIGURES.items():
        fig = make(a, m, f"{title}: {key.replace('_', ' ')}")
        path = out / f"{(names or {}).get(key, key)}.png"
        save_figure(fig, path)
        written.append(path)
    return written
