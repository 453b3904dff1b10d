"""Input checks that run on the host before any compute: each failure is a ``ValueError``
naming the parameter, its value and what is allowed. What is allowed is each field's
:class:`~jaxquad._pytree.Spec` (its bounds, unit and the condition they come from, stated on the
field); :func:`allowed` puts it in words. Traced values (inside ``jit``, ``vmap`` or ``grad``)
cannot be checked and are skipped."""

from __future__ import annotations

import jax
import numpy as np

from jaxquad._pytree import Spec, leaf_paths, leaf_specs
from jaxquad.model.params import Gains, Params

_NAMED = {0.5: "1/2", float(np.pi / 2): "pi/2"}  # bounds as the stability conditions write them


def _number(x: float) -> str:
    return _NAMED.get(x, f"{x:g}")


def allowed(spec: Spec) -> str:
    """A field's bounds in words, e.g. 'must be > 1/2 on every axis (stability condition ... of (28))'."""
    if spec.le is not None:
        low, bracket = (spec.gt, "(") if spec.gt is not None else (spec.ge, "[")
        text = f"must be in {bracket}{_number(low)}, {_number(spec.le)}]"
    else:
        text = f"must be > {_number(spec.gt)}" if spec.gt is not None else f"must be >= {_number(spec.ge)}"
    text += f" {spec.unit}" if spec.unit else ""
    text += " on every axis" if spec.shape == (3,) else ""
    return text + (f" ({spec.why})" if spec.why else "")


def _bounded(spec: Spec) -> bool:
    return spec.gt is not None or spec.ge is not None or spec.le is not None


def _within(value: np.ndarray, spec: Spec) -> np.ndarray:
    """Elementwise: the bounds of ``spec`` hold (compared in the value's dtype)."""
    ok = np.ones(value.shape, bool)
    for bound, holds in ((spec.gt, np.greater), (spec.ge, np.greater_equal), (spec.le, np.less_equal)):
        if bound is not None:
            ok &= holds(value, np.asarray(bound, value.dtype))
    return ok


def _show(value: np.ndarray, bad: np.ndarray) -> str:
    if value.size <= 6:
        return np.array2string(value, separator=", ") if value.ndim else repr(float(value))
    index = tuple(int(i) for i in np.argwhere(bad)[0])
    return f"{float(value[index])!r} at index {index}"


def _concrete(tree) -> dict[str, np.ndarray]:
    names = leaf_paths(tree)
    leaves = jax.tree.leaves(tree)
    return {n: np.asarray(x) for n, x in zip(names, leaves, strict=True) if not isinstance(x, jax.core.Tracer)}


def _check_leaves(values: dict[str, np.ndarray], specs: dict[str, Spec], prefix: str = "") -> None:
    """Every float leaf finite (or +inf where its spec allows it) and within its spec's bounds."""
    for name, value in values.items():
        if not np.issubdtype(value.dtype, np.floating):
            continue
        spec = specs.get(name, Spec())
        finite = np.isfinite(value) | (spec.infinite & (value == np.inf))
        if not np.all(finite):
            raise ValueError(f"{prefix}{name} = {_show(value, ~finite)}: must be finite (no NaN or infinity)")
        if _bounded(spec):
            ok = _within(value, spec)
            if not np.all(ok):
                raise ValueError(f"{prefix}{name} = {_show(value, ~ok)}: {allowed(spec)}")


def _check_order(values: dict[str, np.ndarray], specs: dict[str, Spec]) -> None:
    """Every field with ``above`` / ``at_least`` lies above (not below) its sibling."""
    for high, spec in specs.items():
        sibling = spec.above or spec.at_least
        low = f"{high.rpartition('.')[0]}.{sibling}" if sibling else None
        if low not in values or high not in values:
            continue
        lo, hi = np.broadcast_arrays(values[low], values[high])
        ok = lo < hi if spec.above else lo <= hi
        if not np.all(ok):
            relation = "<" if spec.above else "<="
            raise ValueError(f"{low} = {_show(lo, ~ok)}, {high} = {_show(hi, ~ok)}: need {low} {relation} {high}")


def check_gains(gains: Gains, prefix: str = "gains.") -> None:
    """Raise ``ValueError`` unless every gain is finite and meets docs/model.md §6's conditions."""
    _check_leaves(_concrete(gains), leaf_specs(Gains), prefix)


def check_params(params: Params) -> None:
    """Raise ``ValueError`` on the first parameter that is non-finite or out of range."""
    values = _concrete(params)
    specs = leaf_specs(params)
    _check_leaves(values, specs)
    _check_order(values, specs)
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


MAX_STEPS = 2**31 - 1  # the scan's step counter is an int32


def check_horizon(T: float, dt: float, save_every: int | None = None) -> int:
    """Raise ``ValueError`` unless dt > 0, T > 0 and T is a whole number of steps; returns N."""
    for name, value in (("dt", dt), ("T", T)):
        if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
            raise ValueError(f"{name} = {value!r}: must be a finite number > 0 (s)")
    n = round(T / dt)
    if n > MAX_STEPS:
        raise ValueError(f"T = {T!r}, dt = {dt!r}: {n:.3g} steps, more than the {MAX_STEPS} a run can count (int32)")
    if n < 1 or abs(T / dt - n) > 1e-9 * max(n, 1):
        raise ValueError(f"T = {T!r}: must be a whole number of steps of dt = {dt!r} (T/dt = {T / dt!r})")
    if save_every is not None and (not isinstance(save_every, int) or save_every < 1 or n % save_every):
        raise ValueError(f"save_every = {save_every!r}: must be a positive divisor of the step count N = {n}")
    return n
