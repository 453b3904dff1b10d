"""The tuning space: which gains are tuned, their ranges, and a reparametrisation that
always meets docs/model.md §6's stability conditions.

Each tuned gain g (per axis where the gain is per axis) lives in [lo, hi] with lo above the
stability threshold of its condition (alpha > 1/2, h1 > 0, ...); it is written as

    g = lo (hi / lo) ** sigmoid(raw)

so any finite or infinite raw value gives a valid gain (log-uniform in the range, smooth in
raw), and the optimiser can never produce an invalid gain set.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad._pytree import get_path, leaf_specs, set_path
from jaxquad.model.params import Gains

SPECS = leaf_specs(Gains)  # path relative to Gains -> the field's Spec
THRESHOLDS = {path: spec.gt for path, spec in SPECS.items()}  # the strict lower bound of each gain
TUNABLE = tuple(THRESHOLDS)


@dataclasses.dataclass(frozen=True)
class Range:
    """Range of one gain (scalars or per-axis tuples), static."""

    path: str  # e.g. "position.alpha" (relative to Gains)
    lo: tuple[float, ...]
    hi: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class Space:
    """The tuned gains and their ranges (static: hashable, part of the compiled program)."""

    ranges: tuple[Range, ...]

    @property
    def paths(self) -> tuple[str, ...]:
        return tuple(r.path for r in self.ranges)

    def gains(self, raw: dict[str, jax.Array], base: Gains) -> Gains:
        """The gain set of unconstrained ``raw`` values (one array per tuned path)."""
        out = base
        for r in self.ranges:
            leaf = get_path(base, r.path)
            lo, hi = (jnp.asarray(broadcast_end(v, leaf.shape), leaf.dtype) for v in (r.lo, r.hi))
            out = set_path(out, r.path, lo * (hi / lo) ** jax.nn.sigmoid(raw[r.path]))
        return out

    def raw(self, gains: Gains) -> dict[str, jax.Array]:
        """The inverse map (values at the ends of a range map to large finite raws)."""
        out = {}
        for r in self.ranges:
            leaf = np.asarray(get_path(gains, r.path), np.float64)
            lo, hi = broadcast_end(r.lo, leaf.shape), broadcast_end(r.hi, leaf.shape)
            s = np.clip(np.log(leaf / lo) / np.log(hi / lo), 1e-6, 1 - 1e-6)
            out[r.path] = jnp.asarray(np.log(s) - np.log1p(-s), get_path(gains, r.path).dtype)
        return out


def broadcast_end(values: tuple[float, ...], shape: tuple[int, ...]) -> np.ndarray:
    """A range end (one value, or one per axis) at the shape of its gain."""
    a = np.asarray(values, np.float64)
    return np.broadcast_to(a.reshape(()) if a.size == 1 else a, shape)


def default_range(path: str, base: Gains, factor: float = 10.0) -> Range:
    """[g0 / factor, g0 * factor] around the base gain g0, raised to stay above the threshold."""
    g0 = np.atleast_1d(np.asarray(get_path(base, path), np.float64))
    threshold = THRESHOLDS[path]
    lo = np.maximum(g0 / factor, threshold + 0.1 * (g0 - threshold))
    return Range(path, tuple(lo.tolist()), tuple((g0 * factor).tolist()))


def check_range(r: Range, base: Gains) -> None:
    """Raise ``ValueError`` unless the range is above the stability threshold and ordered."""
    if r.path not in THRESHOLDS:
        raise ValueError(f"tuned gain {r.path!r}: not a controller parameter; one of {', '.join(TUNABLE)}")
    size = int(np.asarray(get_path(base, r.path)).size)
    for name, values in (("min", r.lo), ("max", r.hi)):
        if len(values) not in (1, size):
            raise ValueError(f"{r.path}.{name} = {list(values)}: needs 1 or {size} values")
        if not np.all(np.isfinite(values)):
            raise ValueError(f"{r.path}.{name} = {list(values)}: must be finite")
    lo, hi = np.broadcast_arrays(np.asarray(r.lo), np.asarray(r.hi))
    if np.any(lo <= THRESHOLDS[r.path]):
        raise ValueError(f"{r.path}.min = {list(r.lo)}: must be > {THRESHOLDS[r.path]} ({SPECS[r.path].why})")
    if np.any(hi <= lo):
        raise ValueError(f"{r.path}: max = {list(r.hi)} must be > min = {list(r.lo)}")


def check_start(r: Range, base: Gains) -> None:
    """Raise ``ValueError`` unless the start gain lies in its range (else tuning would silently
    begin from the nearest end)."""
    g0 = np.asarray(get_path(base, r.path), np.float64)
    lo, hi = broadcast_end(r.lo, g0.shape), broadcast_end(r.hi, g0.shape)
    if np.any(g0 < lo * (1 - 1e-6)) or np.any(g0 > hi * (1 + 1e-6)):  # float32 gains: rounding allowed
        shown = g0.tolist()
        raise ValueError(
            f"tune {r.path}: the start value {shown} lies outside its range [min, max] = [{list(r.lo)}, {list(r.hi)}]; "
            "widen the range or start from other gains"
        )
