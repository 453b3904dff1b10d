"""A tuning problem built from a config: the space, the base gains, a fixed training batch
drawn by the sweep sampler, the objective's weights, and its compiled evaluators."""

from __future__ import annotations

import dataclasses
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import jaxquad as jq
from jaxquad.gains_io import gains_from_dict
from jaxquad.params import Gains, Params
from jaxquad.rollout import Horizon
from jaxquad.sweep.config import SweepConfig, load_config
from jaxquad.sweep.sampling import make_sampler
from jaxquad.tune.config import TuneConfig
from jaxquad.tune.objective import Weights, objective
from jaxquad.tune.space import Range, Space, check_range, default_range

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
        return int(np.shape(jax.tree.leaves(self.params)[0])[0]) if self.batched else 1

    @property
    def batched(self) -> bool:
        return any(a == 0 for a in jax.tree.leaves(self.in_axes))


def base_gains(sweep: SweepConfig, dtype: str) -> Gains:
    """The sweep config's gains (gains-file layout) or Table 2."""
    return jq.table2_gains(dtype) if sweep.gains is None else gains_from_dict(sweep.gains, "train.gains", dtype)


def make_space(config: TuneConfig, base: Gains) -> Space:
    """The tuned gains and their validated ranges."""
    ranges = []
    for path, spec in config.tune.items():
        default = default_range(path, base, spec.factor)
        lo = default.lo if spec.min is None else tuple(np.atleast_1d(spec.min).tolist())
        hi = default.hi if spec.max is None else tuple(np.atleast_1d(spec.max).tolist())
        r = Range(path, lo, hi)
        check_range(r, base)
        ranges.append(r)
    return Space(tuple(ranges))


def make_problem(config: TuneConfig) -> Problem:
    """Build the training problem of a config (samples 0..train_samples-1 of ``train``)."""
    sweep = load_config(config.resolve(config.train))
    sampler = make_sampler(sweep, config.dtype)
    params, in_axes = sampler.params(sampler.draw(np.arange(config.train_samples)))
    base = base_gains(sweep, config.dtype)
    space = make_space(config, base)
    weights = Weights(**{k: jnp.asarray(v, config.dtype) for k, v in config.weights.model_dump().items()})
    horizon = sweep.horizon
    loss = partial(_loss, space, base, in_axes, weights, horizon, config.cvar)
    value_and_grad = jax.jit(jax.value_and_grad(partial(loss, remat=True, truncate=config.truncate), has_aux=True))
    values = jax.jit(jax.vmap(lambda raw, p: loss(raw, p, remat=False)[0], in_axes=(0, None)))
    return Problem(space, base, params, in_axes, horizon, weights, config.cvar, value_and_grad, values)


def _loss(space, base, in_axes, weights, horizon, cvar, raw: Raw, params: Params, remat: bool, truncate: float = 0.0):
    return objective(space.gains(raw, base), params, in_axes, weights, horizon, cvar, remat, truncate)
