"""Input checks that run on the host before any compute: each failure is a ``ValueError``
naming the parameter, its value and what is allowed. Traced values (inside ``jit``,
``vmap`` or ``grad``) cannot be checked and are skipped."""

from __future__ import annotations

from collections.abc import Callable

import jax
import numpy as np

from jaxquad._pytree import leaf_paths
from jaxquad.model.params import Gains, Params

Rule = tuple[Callable[[np.ndarray], np.ndarray], str]


def _gt(x: float) -> Callable[[np.ndarray], np.ndarray]:
    return lambda v: v > x


def _ge(x: float) -> Callable[[np.ndarray], np.ndarray]:
    return lambda v: v >= x


# Stability conditions of (28)-(29) and (44)-(45) (SPEC Section 6) and physical ranges.
GAIN_RULES: dict[str, Rule] = {
    "position.lam": (_gt(0.5), "must be > 1/2 (stability condition lambda - 1/2 > 0 of (28))"),
    "position.alpha": (_gt(0.5), "must be > 1/2 (stability condition alpha - 1/2 > 0 of (28))"),
    "position.c": (_gt(0.0), "must be > 0 (sliding surface (18))"),
    "position.h1": (_gt(0.0), "must be > 0 (stability condition h1 > 0 of (28))"),
    "position.h2": (_gt(0.5), "must be > 1/2 (stability condition h2 - 1/2 > 0 of (28))"),
    "position.gamma": (_gt(0.0), "must be > 0 (adaptive law (23))"),
    "position.o": (_gt(0.0), "must be > 0 (stability condition o1 > 0 of (28))"),
    "attitude.lam": (_gt(0.5), "must be > 1/2 (stability condition lambda - 1/2 > 0 of (44))"),
    "attitude.alpha": (_gt(0.5), "must be > 1/2 (stability condition alpha - 1/2 > 0 of (44))"),
    "attitude.c": (_gt(0.0), "must be > 0 (sliding surface (36))"),
    "attitude.h3": (_gt(0.0), "must be > 0 (stability condition h3 > 0 of (44))"),
    "attitude.h4": (_gt(0.5), "must be > 1/2 (stability condition h4 - 1/2 > 0 of (44))"),
    "attitude.gamma": (_gt(0.0), "must be > 0 (adaptive law (40))"),
    "attitude.o": (_gt(0.0), "must be > 0 (stability condition o_i > 0 of (44))"),
    "filter.wn": (_gt(0.0), "must be > 0 rad/s (command filter (12))"),
    "filter.zeta": (_gt(0.0), "must be > 0 (command filter (12))"),
}

PARAM_RULES: dict[str, Rule] = {
    "plant.m": (_gt(0.0), "must be > 0 kg"),
    "plant.J": (_gt(0.0), "must be > 0 kg m^2 on every axis"),
    "plant.l": (_gt(0.0), "must be > 0 m"),
    "plant.g": (_ge(0.0), "must be >= 0 m/s^2"),
    "nominal.m": (_gt(0.0), "must be > 0 kg"),
    "nominal.J": (_gt(0.0), "must be > 0 kg m^2 on every axis"),
    "nominal.l": (_gt(0.0), "must be > 0 m"),
    "limits.thrust_min": (_ge(0.0), "must be >= 0 N"),
    "limits.tilt_max": (lambda v: (v > 0) & (v <= np.pi / 2 + 1e-7), "must be in (0, pi/2] rad (pi/2 = no cap)"),
    "limits.uz_min": (_gt(0.0), "must be > 0 N"),
    "limits.nu_pos": (_gt(0.0), "must be > 0 N (inf = no clip)"),
    "limits.nu_att": (_gt(0.0), "must be > 0 N m (inf = no clip)"),
    "bounds.ghat_min": (_gt(0.0), "must be > 0 1/kg"),
    "bounds.bhat_min": (_gt(0.0), "must be > 0 on every axis"),
    "disturbance.step_rise": (_ge(0.0), "must be >= 0 s (0 = exact step)"),
    "disturbance.pwc_duration": (_gt(0.0), "must be > 0 s"),
    "switches.do": (lambda v: (v >= 0) & (v <= 1), "must be in [0, 1]"),
    "switches.aux": (lambda v: (v >= 0) & (v <= 1), "must be in [0, 1]"),
    "switches.adapt": (lambda v: (v >= 0) & (v <= 1), "must be in [0, 1]"),
    "thresholds.pos_success": (_gt(0.0), "must be > 0 m"),
    "thresholds.yaw_success": (_gt(0.0), "must be > 0 rad"),
    "thresholds.ultimate_window": (_gt(0.0), "must be > 0 s"),
    "thresholds.pos_diverged": (_gt(0.0), "must be > 0 m"),
    "thresholds.blowup": (_gt(0.0), "must be > 0"),
} | {f"gains.{k}": v for k, v in GAIN_RULES.items()}

# (lower, upper, what): lower <= upper (strictly below when the flag is set).
ORDER_RULES = [
    ("limits.thrust_min", "limits.thrust_max", True),
    ("limits.tau_min", "limits.tau_max", True),
    ("bounds.ghat_min", "bounds.ghat_max", False),
    ("bounds.bhat_min", "bounds.bhat_max", False),
]

INFINITE_ALLOWED = {"limits.nu_pos", "limits.nu_att", "thresholds.blowup", "thresholds.pos_diverged"}


def _show(value: np.ndarray, bad: np.ndarray) -> str:
    if value.size <= 6:
        return np.array2string(value, separator=", ") if value.ndim else repr(float(value))
    index = tuple(int(i) for i in np.argwhere(bad)[0])
    return f"{float(value[index])!r} at index {index}"


def _concrete(tree) -> dict[str, np.ndarray]:
    names = leaf_paths(tree)
    leaves = jax.tree.leaves(tree)
    return {n: np.asarray(x) for n, x in zip(names, leaves, strict=True) if not isinstance(x, jax.core.Tracer)}


def _apply(values: dict[str, np.ndarray], rules: dict[str, Rule], prefix: str = "") -> None:
    for name, value in values.items():
        if not np.issubdtype(value.dtype, np.floating):
            continue
        finite = np.isfinite(value) | ((name in INFINITE_ALLOWED) & (value == np.inf))
        if not np.all(finite):
            raise ValueError(f"{prefix}{name} = {_show(value, ~finite)}: must be finite (no NaN or infinity)")
        if name in rules:
            test, allowed = rules[name]
            ok = test(value)
            if not np.all(ok):
                raise ValueError(f"{prefix}{name} = {_show(value, ~ok)}: {allowed}")


def check_gains(gains: Gains, prefix: str = "gains.") -> None:
    """Raise ``ValueError`` unless every gain is finite and meets SPEC Section 6's conditions."""
    _apply(_concrete(gains), GAIN_RULES, prefix)


def check_params(params: Params) -> None:
    """Raise ``ValueError`` on the first parameter that is non-finite or out of range."""
    values = _concrete(params)
    _apply(values, PARAM_RULES)
    for low, high, strict in ORDER_RULES:
        if low in values and high in values:
            lo, hi = np.broadcast_arrays(values[low], values[high])
            ok = lo < hi if strict else lo <= hi
            if not np.all(ok):
                relation = "<" if strict else "<="
                raise ValueError(f"{low} = {_show(lo, ~ok)}, {high} = {_show(hi, ~ok)}: need {low} {relation} {high}")
    _check_initial_estimates(values)


def _check_initial_estimates(values: dict[str, np.ndarray]) -> None:
    pairs = [
        ("1/nominal.m", "nominal.m", lambda v: 1.0 / v["nominal.m"], "ghat"),
        ("nominal.l/nominal.J", "nominal.J", lambda v: v["nominal.l"][..., None] / v["nominal.J"], "bhat"),
    ]
    for label, needed, initial, name in pairs:
        keys = (needed, "nominal.l", f"bounds.{name}_min", f"bounds.{name}_max")
        if not all(k in values for k in keys):
            continue
        x0 = initial(values)
        lo, hi = values[f"bounds.{name}_min"], values[f"bounds.{name}_max"]
        ok = (lo <= x0 * (1 + 1e-6)) & (x0 <= hi * (1 + 1e-6))
        if not np.all(ok):
            raise ValueError(
                f"{name}(0) = {label} = {_show(np.asarray(x0), ~ok)}: must lie in "
                f"[bounds.{name}_min, bounds.{name}_max] = [{_show(lo, ~ok)}, {_show(hi, ~ok)}]"
            )


def check_horizon(T: float, dt: float, save_every: int | None = None) -> int:
    """Raise ``ValueError`` unless dt > 0, T > 0 and T is a whole number of steps; returns N."""
    for name, value in (("dt", dt), ("T", T)):
        if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
            raise ValueError(f"{name} = {value!r}: must be a finite number > 0 (s)")
    n = round(T / dt)
    if n < 1 or abs(T / dt - n) > 1e-9 * max(n, 1):
        raise ValueError(f"T = {T!r}: must be a whole number of steps of dt = {dt!r} (T/dt = {T / dt!r})")
    if save_every is not None and (not isinstance(save_every, int) or save_every < 1 or n % save_every):
        raise ValueError(f"save_every = {save_every!r}: must be a positive divisor of the step count N = {n}")
    return n
