"""The sampler: batched parameters for any sample indices of a sweep config.

Sample i depends only on (config.seed, i): its uniforms come from
``numpy.random.default_rng([seed, i])`` (one block per sample, taken by the entries in config
order) and every distribution is an inverse CDF of them, computed on the host in float64, so
the sampled values do not depend on chunk size or device count, and float32 sweeps get the
float64 values rounded. Indices beyond ``n_samples`` give further samples of the same
distribution (e.g. held-out samples for the tuner). The grid cell of sample i is i mod G.

    params, in_axes = sample(config, np.arange(256), "float32")
    metrics = jq.simulate_batch(params, in_axes, config.horizon)

Only sampled leaves carry the batch axis (``in_axes`` 0); when the scenario is sampled, the
leaves in which scenarios A and B differ (reference, disturbance) are sampled leaves too.
"""

from __future__ import annotations

import dataclasses
import itertools
from statistics import NormalDist

import jax
import jax.numpy as jnp
import numpy as np

import jaxquad as jq
from jaxquad._pytree import _split
from jaxquad.io.disturbance_io import disturbance_from_dict
from jaxquad.io.gains_io import gains_from_dict
from jaxquad.sweep import columns
from jaxquad.sweep.config import SCENARIO_PATH, SampleEntry, SweepConfig

_NORMAL = NormalDist()
_inv_cdf = np.vectorize(_NORMAL.inv_cdf, otypes=[np.float64])
_cdf = np.vectorize(_NORMAL.cdf, otypes=[np.float64])


@dataclasses.dataclass(frozen=True)
class Target:
    """One target of an entry: the leaf (position in the flattened Params) and an element index."""

    leaf: int
    index: tuple[int, ...]
    shape: tuple[int, ...]  # shape of leaf[index]


@dataclasses.dataclass(frozen=True)
class Draws:
    """The sampled values of some samples: the scenario of each, and per entry an (n,) or,
    per channel, an (n, L) float64 array (entries in config order, the scenario entry excluded)."""

    indices: np.ndarray
    scenario: np.ndarray
    values: list[np.ndarray]


@dataclasses.dataclass(frozen=True)
class Sampler:
    """A config resolved against the parameter pytree (build with :func:`make_sampler`)."""

    config: SweepConfig
    dtype: np.dtype
    treedef: jax.tree_util.PyTreeDef
    names: list[str]  # leaf paths
    bases: dict[str, list[np.ndarray]]  # scenario -> float64 leaves
    entries: list[SampleEntry]  # without the scenario entry
    targets: list[list[Target]]
    channels: list[int]  # values per entry and sample: L (the leading length) when per_channel, else 1
    batched: list[bool]
    by_scenario: list[bool]  # batched only because the scenarios' values differ (no entry samples it)

    @property
    def in_axes(self) -> jq.Params:
        """Mirrors Params: 0 for batched leaves, None for shared ones."""
        return jax.tree.unflatten(self.treedef, [0 if b else None for b in self.batched])

    def draw(self, indices: np.ndarray) -> Draws:
        """The sampled values of samples ``indices`` (non-negative integers)."""
        indices = _check_indices(indices)
        config = self.config
        counts = [_uniform_count(e, c) for e, c in zip(config.sample, self._all_channels(), strict=True)]
        uniforms = np.stack([np.random.default_rng([config.seed, int(i)]).random(sum(counts)) for i in indices])
        cells = self._grid_cells(indices)
        scenario = np.full(len(indices), config.scenarios[0])
        values, offset = [], 0
        for entry, count, channels in zip(config.sample, counts, self._all_channels(), strict=True):
            u = uniforms[:, offset : offset + count]
            offset += count
            drawn = _transform(entry, u, cells.get(id(entry)), len(indices), channels)
            if entry.path == SCENARIO_PATH:
                scenario = drawn
            else:
                values.append(drawn)
        return Draws(indices=indices, scenario=scenario, values=values)

    def values(self, draws: Draws) -> dict[str, np.ndarray]:
        """The sampled values: ``scenario`` and each entry's draws (per channel by name,
        ``d_scale_x`` ... ``d_scale_psi``); NaN where an entry's ``scenarios`` excludes the sample's
        scenario."""
        return dict(self._columns(draws, physical=False))

    def columns(self, draws: Draws) -> dict[str, np.ndarray]:
        """Result columns: :meth:`values`, each factor or offset followed by the physical values it
        gives (the parameter elements flown, named by path: ``plant.m`` in kg beside ``mass_scale``)."""
        return dict(self._columns(draws, physical=True))

    def _columns(self, draws: Draws, physical: bool) -> list[tuple[str, np.ndarray]]:
        leaves = self.leaves(draws) if physical else []
        n = len(draws.indices)
        out = [("scenario", draws.scenario.astype(str))]
        for entry, targets, value in zip(self.entries, self.targets, draws.values, strict=True):
            applies = _applies(entry, draws.scenario)
            shown = np.where(applies[:, None] if value.ndim == 2 else applies, value, np.nan)
            if entry.per_channel:
                path = entry.paths[0]
                out += [(columns.channel_column(entry.column, path, k), shown[:, k]) for k in range(shown.shape[1])]
            else:
                out.append((entry.column, shown))
            if not physical or entry.mode == "set":  # a set value is the parameter value already
                continue
            for t in targets:
                for position in np.ndindex(t.shape):
                    index = t.index + position
                    leaf = leaves[t.leaf]
                    element = leaf[(slice(None), *index)] if self.batched[t.leaf] else np.full(n, leaf[index])
                    out.append((columns.path_column(self.names[t.leaf], index), element.astype(np.float64)))
        return out

    def describe(self) -> dict[str, str]:
        """What each sampled column holds (for the manifest and the report)."""
        out = {"scenario": f"scenario, {_law(self.config.scenario_entry)}"}
        for entry, channels in zip(self.entries, self.channels, strict=True):
            only = "" if entry.scenarios is None else f" (scenarios {', '.join(entry.scenarios)} only)"
            text = f"{columns.MODE_WORDS[entry.mode]} {' = '.join(entry.paths)}"
            if entry.per_channel:
                path = entry.paths[0]
                out |= {
                    columns.channel_column(entry.column, path, k): f"{text}, channel {columns.channel_name(path, k)}, "
                    f"{_law(entry)}{only}"
                    for k in range(channels)
                }
            else:
                out[entry.column] = f"{text}, {_law(entry)}{only}"
        return out

    def leaves(self, draws: Draws) -> list[np.ndarray]:
        """Leaves of the batched Params in ``self.dtype`` (batched ones with a leading axis)."""
        n = len(draws.indices)
        out = []
        for j, batched in enumerate(self.batched):
            if not batched:
                out.append(self._shared(j))
                continue
            base = self.bases[self.config.scenarios[0]][j]
            leaf = np.array(np.broadcast_to(base, (n, *base.shape)))
            for name, leaves in self.bases.items():
                leaf[draws.scenario == name] = leaves[j]
            for entry, targets, value in zip(self.entries, self.targets, draws.values, strict=True):
                _apply(leaf, entry, [t for t in targets if t.leaf == j], value, _applies(entry, draws.scenario))
            out.append(_cast(leaf, self.dtype))
        return out

    def scenario_leaves(self, draws: Draws) -> tuple[list[np.ndarray], list[bool]]:
        """(leaves, batched) of samples that all share one scenario: the leaves that only the
        scenario varies are shared (cheaper to run: functions of time alone are then computed
        once per step, not per sample), the others as in :meth:`leaves`."""
        scenario = str(draws.scenario[0])
        if not np.all(draws.scenario == scenario):
            raise ValueError("scenario_leaves needs samples of one scenario")
        leaves = self.leaves(draws)
        for j in np.flatnonzero(self.by_scenario):
            leaves[j] = self._shared(int(j), scenario)
        return leaves, [b and not s for b, s in zip(self.batched, self.by_scenario, strict=True)]

    def params(self, draws: Draws) -> tuple[jq.Params, jq.Params]:
        """(batched Params of jax arrays, in_axes)."""
        leaves = [jnp.asarray(x) for x in self.leaves(draws)]
        return jax.tree.unflatten(self.treedef, leaves), self.in_axes

    def _shared(self, j: int, scenario: str | None = None) -> np.ndarray:
        """A shared leaf: the value of ``scenario`` (default the first) with the fixed entries applied."""
        scenario = self.config.scenarios[0] if scenario is None else scenario
        leaf = np.array(self.bases[scenario][j][None])
        for entry, targets in zip(self.entries, self.targets, strict=True):
            mine = [t for t in targets if t.leaf == j]
            if mine:
                _apply(leaf, entry, mine, np.full(1, entry.value), _applies(entry, np.array([scenario])))
        return _cast(leaf[0], self.dtype)

    def _all_channels(self) -> list[int]:
        it = iter(self.channels)
        return [1 if e.path == SCENARIO_PATH else next(it) for e in self.config.sample]

    def _grid_cells(self, indices: np.ndarray) -> dict[int, np.ndarray]:
        grid = self.config.grid_entries
        if not grid:
            return {}
        cells = np.unravel_index(indices % self.config.grid_size, [len(e.values) for e in grid])
        return {id(e): c for e, c in zip(grid, cells, strict=True)}


def _law(entry: SampleEntry | None) -> str:
    if entry is None:
        return "fixed A"
    keys = {k: getattr(entry, k) for k in ("value", "low", "high", "mean", "std", "values", "weights")}
    return entry.dist + " " + ", ".join(f"{k}={v}" for k, v in keys.items() if v is not None)


def _check_indices(indices: np.ndarray) -> np.ndarray:
    indices = np.asarray(indices)
    if indices.ndim != 1 or indices.size == 0 or not np.issubdtype(indices.dtype, np.integer) or np.any(indices < 0):
        raise ValueError(f"indices = {indices!r}: need a non-empty 1-D array of non-negative integers")
    return indices.astype(np.int64)


def _uniform_count(entry: SampleEntry, channels: int) -> int:
    return 0 if entry.dist in ("fixed", "grid") else channels


def _transform(entry: SampleEntry, u: np.ndarray, cell: np.ndarray | None, n: int, channels: int) -> np.ndarray:
    """Draws from uniforms by the inverse CDF: (n,) or, per channel, (n, L)."""
    if entry.dist == "fixed":
        drawn = np.full(n, entry.value)
    elif entry.dist == "grid":
        drawn = np.asarray(entry.values)[cell]
    elif entry.dist == "choice":
        weights = np.ones(len(entry.values)) if entry.weights is None else np.asarray(entry.weights)
        edges = np.cumsum(weights) / np.sum(weights)
        pick = np.minimum(np.searchsorted(edges, u, side="right"), len(entry.values) - 1)
        drawn = np.asarray(entry.values)[pick]
    elif entry.dist == "uniform":
        drawn = entry.low + u * (entry.high - entry.low)
    elif entry.dist == "loguniform":
        drawn = np.exp(np.log(entry.low) + u * (np.log(entry.high) - np.log(entry.low)))
    else:  # truncnormal
        a, b = _cdf((np.array([entry.low, entry.high]) - entry.mean) / entry.std)
        p = np.clip(a + u * (b - a), np.nextafter(0.0, 1.0), np.nextafter(1.0, 0.0))
        drawn = np.clip(entry.mean + entry.std * _inv_cdf(p), entry.low, entry.high)
    if entry.path == SCENARIO_PATH:
        return np.asarray(drawn).reshape(n)
    drawn = np.asarray(drawn, np.float64)
    return drawn.reshape(n, channels) if entry.per_channel else drawn.reshape(n)


def _applies(entry: SampleEntry, scenario: np.ndarray) -> np.ndarray:
    return np.ones(scenario.shape, bool) if entry.scenarios is None else np.isin(scenario, entry.scenarios)


def _apply(leaf: np.ndarray, entry: SampleEntry, targets: list[Target], value: np.ndarray, applies: np.ndarray) -> None:
    """Write an entry's draws into a per-sample leaf of shape (n, ...), in place."""
    for t in targets:
        where = (slice(None), *t.index)
        current = leaf[where]
        trailing = (1,) * (len(t.shape) - (1 if entry.per_channel else 0))
        draw = value.reshape(value.shape + trailing)
        new = {"set": draw, "scale": current * draw, "shift": current + draw}[entry.mode]
        mask = applies.reshape((-1,) + (1,) * len(t.shape))
        leaf[where] = np.where(mask, np.broadcast_to(new, current.shape), current)


def _cast(x: np.ndarray, dtype: np.dtype) -> np.ndarray:
    return np.asarray(x, dtype) if np.issubdtype(x.dtype, np.floating) else x


def _base(config: SweepConfig, scenario: str, dtype: str) -> jq.Params:
    gains = None if config.gains is None else gains_from_dict(config.gains, dtype=dtype)
    params = jq.make(config.preset, scenario, dtype, gains=gains)
    if config.disturbance is None:
        return params
    return jq.set_path(params, "disturbance", disturbance_from_dict(config.disturbance, dtype=dtype))


def _resolve(entry: SampleEntry, names: list[str], shapes: list[tuple[int, ...]]) -> list[Target]:
    """The targets of an entry; ValueError on an unknown, non-leaf, switch or out-of-range path."""
    targets = []
    for path in entry.paths:
        parts, index = _split(path)
        name = ".".join(parts)
        if name.startswith("switches"):
            raise ValueError(f"{path!r}: the switches belong to the variants (full, no_do, ..., pd), not to samples")
        if name not in names:
            leaves = [n for n in names if n.startswith(name + ".")]
            hint = f" (a group of leaves: {', '.join(leaves[:4])}, ...)" if leaves else ""
            raise ValueError(f"{path!r}: not a parameter leaf{hint}; list them with jq.leaf_paths(jq.make())")
        leaf = names.index(name)
        shape = shapes[leaf]
        index = () if index is None else index
        try:
            target_shape = np.empty(shape)[index].shape
        except IndexError:
            raise ValueError(f"{path!r}: index {list(index)} out of range for {name} of shape {shape}") from None
        if entry.per_channel and not target_shape:
            raise ValueError(f"{path!r}: per_channel needs an array target (one draw per leading index), not a scalar")
        targets.append(Target(leaf, index, target_shape))
    if entry.per_channel and len({t.shape[0] for t in targets}) > 1:
        raise ValueError(f"paths {entry.paths!r}: per_channel needs targets with the same leading length")
    return targets


def _check_overlaps(entries: list[SampleEntry], targets: list[list[Target]], names: list[str], shapes: list) -> None:
    """No element may be the target of two entries (or twice of one)."""
    owner: dict[int, np.ndarray] = {}
    for k, entry_targets in enumerate(targets):
        for t in entry_targets:
            taken = owner.setdefault(t.leaf, np.full(shapes[t.leaf], -1))
            where = t.index if t.index else Ellipsis
            clash = np.asarray(taken[where])
            if np.any(clash >= 0):
                other = entries[int(clash[clash >= 0].flat[0])].column
                raise ValueError(f"sample entries {other!r} and {entries[k].column!r} both set {names[t.leaf]}")
            taken[where] = k


def _check_columns(entries: list[SampleEntry], channels: list[int]) -> None:
    """Result column names must be distinct and must not shadow the fixed columns or a metric."""
    reserved = {"sample", "variant", "scenario", *(f.name for f in dataclasses.fields(jq.Metrics))}
    names = [
        columns.channel_column(e.column, e.paths[0], k) if e.per_channel else e.column
        for e, c in zip(entries, channels, strict=True)
        for k in range(c)
    ]
    clash = sorted({c for c in names if names.count(c) > 1 or c.partition("[")[0] in reserved})
    if clash:
        raise ValueError(f"sample entry names give the column(s) {clash}, which are taken: rename with 'name'")


def make_sampler(config: SweepConfig, dtype: str | None = None) -> Sampler:
    """Resolve ``config`` against the parameter pytree for ``dtype`` (default config.dtype)."""
    dtype = config.dtype if dtype is None else dtype
    structure = _base(config, "A", "float32")
    names = jq.leaf_paths(structure)
    shapes = [tuple(np.shape(x)) for x in jax.tree.leaves(structure)]
    treedef = jax.tree.structure(structure)
    bases = {s: [np.asarray(x, np.float64) for x in jax.tree.leaves(_base(config, s, dtype))] for s in config.scenarios}
    entries, targets = [], []
    for position, entry in enumerate(config.sample):
        if entry.path == SCENARIO_PATH:
            continue
        try:
            targets.append(_resolve(entry, names, shapes))
        except ValueError as error:
            raise ValueError(f"sample[{position}] ({entry.column!r}): {error}") from None
        entries.append(entry)
    _check_overlaps(entries, targets, names, shapes)
    channels = [t[0].shape[0] if e.per_channel else 1 for e, t in zip(entries, targets, strict=True)]
    _check_columns(entries, channels)
    varies = len(config.scenarios) > 1
    first = bases[config.scenarios[0]]
    by_scenario = [
        varies and any(not np.array_equal(b[j], first[j]) for b in bases.values()) for j in range(len(names))
    ]
    batched = list(by_scenario)
    for entry, entry_targets in zip(entries, targets, strict=True):
        filtered = varies and entry.scenarios is not None and not set(config.scenarios) <= set(entry.scenarios)
        if entry.dist != "fixed" or filtered:
            for t in entry_targets:
                batched[t.leaf] = True
                by_scenario[t.leaf] = False
    return Sampler(config, np.dtype(dtype), treedef, names, bases, entries, targets, channels, batched, by_scenario)


def sample(config: SweepConfig, indices: np.ndarray, dtype: str | None = None) -> tuple[jq.Params, jq.Params]:
    """Batched Params of samples ``indices`` and their in_axes (0 on sampled leaves only)."""
    sampler = make_sampler(config, dtype)
    return sampler.params(sampler.draw(indices))


def sample_one(config: SweepConfig, index: int, dtype: str | None = None) -> jq.Params:
    """The Params of one sample (no batch axis), e.g. to re-simulate it with jq.simulate."""
    params, in_axes = sample(config, np.array([index]), dtype)
    axes = jax.tree.leaves(in_axes, is_leaf=lambda x: x is None)
    leaves = [x[0] if a == 0 else x for x, a in zip(jax.tree.leaves(params), axes, strict=True)]
    return jax.tree.unflatten(jax.tree.structure(params), leaves)


MAX_CHECKED_ENTRIES = 16  # check_config checks 2^k corners per scenario


def check_config(config: SweepConfig) -> None:
    """Resolve every path and check the parameters (jq.check_params, once) at every corner of the
    sampled ranges: each sampled value at the low or the high end of its range, in every
    combination, for each scenario. Every check is monotone in each sampled value (a bound on a
    leaf that is set, scaled or shifted by it, or an order between two leaves), so the corners
    cover every sample the config can draw."""
    sampler = make_sampler(config, "float32")
    k = len(sampler.entries)
    if k > MAX_CHECKED_ENTRIES:
        raise ValueError(
            f"{k} sampled entries: at most {MAX_CHECKED_ENTRIES} (every corner of their ranges is checked)"
        )
    ends = np.asarray(list(itertools.product((0, 1), repeat=k)), int).reshape(2**k, k)
    corners = [(scenario, row) for scenario in config.scenarios for row in ends]

    def draws(rows: list[tuple[str, np.ndarray]]) -> Draws:
        values = []
        for j, (entry, channels) in enumerate(zip(sampler.entries, sampler.channels, strict=True)):
            value = np.asarray([entry.support()[row[j]] for _, row in rows], np.float64)
            values.append(np.repeat(value[:, None], channels, axis=1) if entry.per_channel else value)
        return Draws(indices=np.arange(len(rows)), scenario=np.asarray([s for s, _ in rows]), values=values)

    def check(rows: list[tuple[str, np.ndarray]]) -> None:
        jq.check_params(jax.tree.unflatten(sampler.treedef, sampler.leaves(draws(rows))))

    try:
        check(corners)
    except ValueError:
        for scenario, row in corners:  # the first corner that fails, for the message
            try:
                check([(scenario, row)])
            except ValueError as error:
                raise ValueError(f"with {_corner(sampler.entries, row)} (scenario {scenario}): {error}") from None
        raise


def _corner(entries: list[SampleEntry], row: np.ndarray) -> str:
    """'every sampled value at the low end of its range', or which entry is at which end."""
    ends = ["low" if end == 0 else "high" for end in row]
    if len(set(ends)) <= 1:
        return f"every sampled value at the {ends[0] if ends else 'low'} end of its range"
    return ", ".join(f"{e.column} at the {end} end" for e, end in zip(entries, ends, strict=True)) + " of their ranges"


CHECK_BLOCK = 4096  # samples drawn and checked at once by check_samples


def check_samples(config: SweepConfig, count: int | None = None) -> None:
    """Draw every sample of the sweep (the first ``count`` when given) on the host and check its
    parameters (jq.check_params), block by block; the first invalid sample is a ``ValueError``
    naming its index and sampled values. Catches what the corners of :func:`check_config`
    cannot: a combination of values that only some draws reach."""
    sampler = make_sampler(config, "float32")
    count = config.n_samples if count is None else count

    def check(indices: np.ndarray) -> None:
        draws = sampler.draw(indices)
        jq.check_params(jax.tree.unflatten(sampler.treedef, sampler.leaves(draws)))

    for start in range(0, count, CHECK_BLOCK):
        block = np.arange(start, min(start + CHECK_BLOCK, count))
        try:
            check(block)
        except ValueError:
            while len(block) > 1:  # halve to the first invalid sample
                low, high = block[: len(block) // 2], block[len(block) // 2 :]
                try:
                    check(low)
                    block = high
                except ValueError:
                    block = low
            try:
                check(block)
            except ValueError as error:
                values = sampler.columns(sampler.draw(block))
                shown = ", ".join(f"{k} = {v[0]:.6g}" if k != "scenario" else f"scenario {v[0]}"
                                  for k, v in values.items())  # fmt: skip
                raise ValueError(f"sample {int(block[0])} ({shown}): {error}") from None
