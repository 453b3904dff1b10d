"""A tuning problem built from a config: the space, the base gains, a fixed training batch
drawn by the sweep sampler, the objective's weights, and its compiled evaluators."""

from __future__ import annotations

import dataclasses
import functools
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import jaxquad as jq
from jaxquad._pytree import get_path
from jaxquad.io.gains_io import gains_from_dict, load_gains
from jaxquad.model.params import Gains, Params
from jaxquad.sim import layout
from jaxquad.sim.compiled import pad_leading, replicated
from jaxquad.sim.rollout import Horizon
from jaxquad.sweep.config import SweepConfig
from jaxquad.sweep.loading import load_config
from jaxquad.sweep.sampling import make_sampler
from jaxquad.tune.config import TuneConfig
from jaxquad.tune.objective import Weights, aggregate, batch_metrics, objective, sample_cost
from jaxquad.tune.space import Range, Space, check_range, check_start, default_range

Raw = dict[str, jax.Array]


@dataclasses.dataclass(frozen=True)
class Problem:
    """Everything an evaluation of a gain set needs (parameters and compiled functions)."""

    space: Space
    base: Gains
    params: Params  # the training batch
    in_axes: Params
    horizon: Horizon
    weights: Weights
    cvar: float
    value_and_grad: Any  # raw -> ((objective, metrics), d objective / d raw)
    values: Any  # raws stacked on a leading candidate axis -> objectives (forward only)

    @property
    def n_samples(self) -> int:
        return layout.batch_size(self.params, self.in_axes) if self.batched else 1

    @property
    def batched(self) -> bool:
        return any(a == 0 for a in jax.tree.leaves(self.in_axes))

    def copies(self, raw: Raw) -> Raw:
        """``raw`` repeated on a leading axis, one copy per training sample."""
        return {k: jnp.broadcast_to(v, (self.n_samples, *jnp.shape(v))) for k, v in raw.items()}

    def sample_costs(self, copies: Raw) -> tuple[jax.Array, Any]:
        """(J_i, metrics) of every training sample i flown with its own raw gains ``copies``
        (leading axis)."""
        return sample_costs(self.space, self.base, self.in_axes, self.weights, self.horizon, copies, self.params, 0.0)


def value_of(problem: Problem, raw: Raw) -> float:
    """The objective of one raw gain set (``problem.values`` on a stack of one)."""
    return float(problem.values({k: v[None] for k, v in raw.items()}, problem.params)[0])


def reference_gains(sweep: SweepConfig, dtype: str) -> Gains:
    """The gains tuning is judged against: the train sweep's gains (gains-file layout), else Table 2."""
    return jq.table2_gains(dtype) if sweep.gains is None else gains_from_dict(sweep.gains, "train.gains", dtype)


def base_gains(config: TuneConfig, sweep: SweepConfig) -> Gains:
    """The gains tuning starts from: the config's ``start`` file, else the reference gains."""
    if config.start is not None:
        return load_gains(config.resolve(config.start), config.dtype)
    return reference_gains(sweep, config.dtype)


def make_space(config: TuneConfig, base: Gains) -> Space:
    """The tuned gains and their validated ranges."""
    ranges = []
    for path, spec in config.tune.items():
        default = default_range(path, base, spec.factor)
        lo = default.lo if spec.min is None else tuple(np.atleast_1d(spec.min).tolist())
        hi = default.hi if spec.max is None else tuple(np.atleast_1d(spec.max).tolist())
        r = Range(path, lo, hi)
        check_range(r, base)
        check_start(r, base)
        ranges.append(r)
    return Space(tuple(ranges))


def make_problem(config: TuneConfig) -> Problem:
    """Build the training problem of a config (samples 0..train_samples-1 of ``train``)."""
    sweep = load_config(config.resolve(config.train))
    base = base_gains(config, sweep)
    space = make_space(config, base)  # the ranges checked before anything is drawn
    sampler = make_sampler(sweep, config.dtype)
    params, in_axes = sampler.params(sampler.draw(np.arange(config.train_samples)))
    weights = Weights(**{k: jnp.asarray(v, config.dtype) for k, v in config.weights.model_dump().items()})
    options = dict(cvar=config.cvar, sample_clip=config.sample_clip, smoothing=config.smoothing,
                   truncate=config.truncate)  # fmt: skip
    return build_problem(space, base, params, in_axes, sweep.horizon, weights, **options)


def build_problem(
    space: Space,
    base: Gains,
    params: Params,
    in_axes: Params,
    horizon: Horizon,
    weights: Weights,
    *,
    cvar: float = 0.0,
    sample_clip: float = 0.0,
    smoothing: float = 0.0,
    truncate: float = 0.0,
) -> Problem:
    """The problem of tuning ``space`` from ``base`` on the batch ``params`` (``in_axes``):
    its compiled objective and gradient (the options as in a tune config)."""
    size, dtype = layout.batch_size(params, in_axes), jax.tree.leaves(base)[0].dtype
    offsets = smoothing_offsets(space, base, size, smoothing, dtype)
    # The base gains, weights, offsets and sample clip are call-time arguments, not constants of
    # the programs: runs that differ only in their values (other weights or clip; another start
    # where the config sets the ranges, which are constants) share compiled programs through the
    # persistent cache, and problems built alike in one process share them in memory (_programs).
    values_in = {"base": base, "weights": weights, "offsets": offsets}
    per_sample = sample_clip > 0 or smoothing > 0
    if per_sample:
        values_in["clip"] = jnp.asarray(sample_clip, dtype)
    axes = tuple(layout.axes_leaves(in_axes))  # hashable, as compiled.py keys its programs
    treedef = jax.tree.structure(params)
    value_and_grad, values = _programs(space, treedef, axes, horizon, cvar, truncate, per_sample)
    value_and_grad, values = _replicated(value_and_grad, values_in), _padded(_replicated(values, values_in))
    return Problem(space, base, params, in_axes, horizon, weights, cvar, value_and_grad, values)


@functools.lru_cache(maxsize=32)
def _programs(
    space: Space,
    treedef: Any,
    axes: tuple[int | None, ...],
    horizon: Horizon,
    cvar: float,
    truncate: float,
    per_sample: bool,
) -> tuple[Any, Any]:
    """The jitted (value_and_grad, values) of a problem's static configuration (``in_axes`` as
    the parameters' treedef and its leaves), built once per process: a second problem built
    alike (another start, other weights, clip or samples of the same shapes) reuses their traces
    and executables."""
    in_axes = jax.tree.unflatten(treedef, list(axes))
    fixed = dict(space=space, in_axes=in_axes, horizon=horizon)
    if per_sample:
        value_and_grad = jax.jit(lambda raw, p, v: _value_and_grad(raw, p, **fixed, **v, cvar=cvar, truncate=truncate))

        def value(raw: Raw, p: Params, v: dict) -> jax.Array:
            return _value(raw, p, **fixed, base=v["base"], weights=v["weights"], offsets=v["offsets"], cvar=cvar)

        values = jax.jit(jax.vmap(value, (0, None, None)))
    else:  # shared gains: the same numbers, summed in the order that produced gains/robust_tuned.toml

        def loss(raw: Raw, p: Params, v: dict, truncate: float = 0.0):
            return _loss(space, v["base"], in_axes, v["weights"], horizon, cvar, raw, p, truncate)

        value_and_grad = jax.jit(jax.value_and_grad(partial(loss, truncate=truncate), has_aux=True))
        values = jax.jit(jax.vmap(lambda raw, p, v: loss(raw, p, v)[0], in_axes=(0, None, None)))
    return value_and_grad, values


def _replicated(fn: Any, values_in: dict) -> Any:
    """``fn(raw, params, values_in)`` as a function of (raw, params), with ``raw`` and
    ``values_in`` placed on every device (:func:`replicated`), as the gradient it returns and
    the iterates made from it are, so that the first call and the later ones run one compiled
    program instead of two."""
    placed = replicated(values_in)
    return lambda raw, params: fn(replicated(raw), params, placed)


CANDIDATES = 8  # candidate stacks are padded to a multiple of this: one compiled program serves them all


def _padded(values: Any) -> Any:
    """``values(raws, params)`` on the stack ``raws`` padded with copies of its last candidate to
    a multiple of ``CANDIDATES`` (a population, a batch of random sets, one iterate), so that a
    tuning run compiles one forward program rather than one per stack size."""

    def call(raws: Raw, params: Params) -> jax.Array:
        n = int(np.shape(next(iter(raws.values())))[0])
        total = -(-n // CANDIDATES) * CANDIDATES
        return values({k: pad_leading(v, total) for k, v in raws.items()}, params)[:n]

    return call


def smoothing_offsets(space: Space, base: Gains, size: int, smoothing: float, dtype: Any) -> Raw:
    """Sample i's fixed offset smoothing * N(0, 1) of every raw gain (numpy generator, seed 0):
    sample i is flown with raw + offset_i, so the objective is a fixed, deterministic estimate
    of the mean over gain perturbations of that size, which rewards gain sets with margins
    rather than ones on the edge of a limit cycle."""
    rng = np.random.default_rng(0)
    return {
        path: jnp.asarray(smoothing * rng.standard_normal((size, *np.shape(get_path(base, path)))), dtype)
        for path in space.paths
    }


def sample_costs(space, base, in_axes, weights, horizon, copies: Raw, params: Params, truncate: float):
    """(J_i, metrics) of every sample i flown with its own raw gains ``copies`` (leading axis)."""
    gains = jax.vmap(space.gains, in_axes=(0, None))(copies, base)
    m = batch_metrics(gains, params, in_axes, horizon, truncate, gains_axis=0)
    return sample_cost(m, weights), m


def _perturbed(raw: Raw, offsets: Raw) -> Raw:
    """Sample i's raw gains raw + offset_i (leading axis)."""
    return {k: jnp.broadcast_to(raw[k], offsets[k].shape) + offsets[k] for k in raw}


def _value(raw: Raw, params: Params, *, space, base, in_axes, weights, horizon, offsets, cvar) -> jax.Array:
    """The objective of the raw gains (forward only)."""
    copies = _perturbed(raw, offsets)
    return aggregate(sample_costs(space, base, in_axes, weights, horizon, copies, params, 0.0)[0], cvar)


def _value_and_grad(
    raw: Raw, params: Params, *, space, base, in_axes, weights, horizon, offsets, clip, cvar, truncate
) -> tuple[tuple[jax.Array, Any], Raw]:
    """((objective, metrics), gradient) of the raw gains, from every sample's own gradient g_i
    (one reverse pass through a copy of the gains per sample). The gradient is the objective's,
    sum_i w_i g_i with w_i = d objective / d J_i, except that with the sample clip ``clip`` = k > 0 each
    g_i is scaled down to |g_i| <= k J_i: a sample's relative sensitivity |d log J_i / d raw|
    is capped at k, so the few samples whose gradient explodes through a chaotic stretch of
    their rollout (norms of 1e5-1e15 at costs of order 1) cannot steer the step."""
    size = layout.batch_size(params, in_axes)

    def total(copies: Raw):
        costs, m = sample_costs(space, base, in_axes, weights, horizon, copies, params, truncate)
        return jnp.sum(costs), (costs, m)

    per_sample, (costs, m) = jax.grad(total, has_aux=True)(_perturbed(raw, offsets))
    value, weight = jax.value_and_grad(aggregate)(costs, cvar)
    norm = jnp.sqrt(sum(jnp.sum(g.reshape(size, -1) ** 2, axis=1) for g in per_sample.values()))
    cap = clip * costs  # clip = 0: no cap, each w_i times exactly 1
    weight = weight * jnp.where((clip > 0) & (norm > cap), cap / norm, 1.0)
    return (value, m), {k: jnp.tensordot(weight, g, axes=1) for k, g in per_sample.items()}


def _loss(space, base, in_axes, weights, horizon, cvar, raw: Raw, params: Params, truncate: float = 0.0):
    return objective(space.gains(raw, base), params, in_axes, weights, horizon, cvar, truncate)
