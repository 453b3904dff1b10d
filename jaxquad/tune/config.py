"""Tuning configs (TOML), validated strictly: an unknown key, a wrong type or an impossible
range is a ``ValueError`` naming the key, before any compute.

    name = "robust"
    train = "../sweeps/robust.toml"         # the training distribution (a sweep config)
    validation = "../sweeps/robust_wide.toml" # held out: another sweep config (its own seed)
    start = "../gains/start.toml"   # optional gains file to start from (default: the train sweep's gains, else Table 2)
    dtype = "float32"
    method = "hybrid"         # CMA-ES with guarded gradient steps ([hybrid]); "adam": Adam alone
    train_samples = 64        # a fixed training set: sample indices 0..n-1 of `train`
    steps = 60                # Adam steps (method "adam"; the plain-gradient baseline of "hybrid")
    learning_rate = 0.05
    schedule = "cosine"       # or "constant"; warmup steps first
    warmup = 5
    clip_norm = 1.0           # global gradient-norm clip
    sample_clip = 3.0         # cap on each sample's |d log J_i / d raw|; 0: the plain gradient
    smoothing = 0.2           # sample i flies raw gains + smoothing N(0, 1) (fixed offsets); 0: none
    backtrack = 0.5           # an iterate worse than the best by > backtrack_tolerance: back, step x 0.5
    backtrack_tolerance = 0.1 # relative; backtrack = 0: off
    truncate = 0.0            # s; > 0: gradients truncated to segments of this length
    cvar = 0.0                # 0: mean over samples; in (0, 1): mean of the worst fraction
    checkpoint_every = 5
    validate_every = 10
    validation_samples = 256  # monitored during training
    report_samples = 1024     # per scenario, in the final report

    [weights]                 # jaxquad.tune.objective.Weights
    track = 1.0
    late = 1000.0
    ...

    [tune]                    # the tuned gains; {} = default range [g0/10, 10 g0]
    "position.alpha" = {}
    "attitude.c" = { min = 1.0, max = 30.0 }

    [hybrid]                  # jaxquad.tune.hybrid
    generations = 40          # CMA-ES generations
    population = 8
    sigma = 0.5               # CMA-ES's first step (raw units)
    patience = 3              # CMA-ES stalled this many generations: guarded gradient steps
    max_steps = 8             # at most this many per phase, while the guard takes them
    min_gain = 2e-3           # and each lowers the objective by at least this (relative)
    inject = true             # a phase's result joins CMA-ES's next population
    line_steps = 7            # step sizes tried per gradient step
    step = 1.0                # the first gradient step, in CMA-ES standard deviations
    guard_samples = 64        # held-out samples that must confirm a step (default train_samples)
    gradient_cost = 10.0      # a gradient counted as this many rollouts per sample in budgets
    seed = 0

    [adversarial]             # optional (or --adversarial): min-max rounds after the tuner
    rounds = 4                # attack the gains, add the worst case to the pool, tune again
    attack = "../attacks/default.toml"
    scenarios = ["A", "B"]    # each round attacks each scenario's nominal plant
    restarts = 16             # the attack's search per round
    steps = 20
    weight = 1e-3             # of the pool's worst cost
    generations = 8           # hybrid generations per round, CMA-ES step sigma
    sigma = 0.2
    guard_tolerance = 0.05    # a round's result is kept only if the guard objective rises by at most 5 %

    [baselines]               # gradient-free baselines at budget_factor x the tuner's rollouts
    budget_factor = 3.0
    random_factor = 1.2       # random search: each gain times exp(U[-f, f]) around the base
    cma_sigma = 0.5           # CMA-ES in the raw space
    cma_population = 8
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated, Literal

import pydantic

from jaxquad import configs
from jaxquad.io import toml_io
from jaxquad.io.gains_io import pydantic_message
from jaxquad.tune.objective import Weights
from jaxquad.tune.space import TUNABLE

Finite = Annotated[float, pydantic.Field(allow_inf_nan=False)]
Positive = Annotated[float, pydantic.Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, pydantic.Field(ge=0, allow_inf_nan=False)]
Count = Annotated[int, pydantic.Field(ge=1)]


class _Strict(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid")


# The default of each field of jaxquad.tune.objective.Weights (the [weights] table takes exactly
# those fields): the weights are >= 0, the divergence penalty's start and width (m) > 0.
WEIGHT_DEFAULTS = {"track": 1.0, "late": 1000.0, "ultimate": 10.0, "yaw": 1.0, "saturation": 1e-4, "divergence": 1.0,
                   "divergence_start": 2.0, "divergence_width": 0.5}  # fmt: skip
_WeightsModel = pydantic.create_model(
    "_WeightsModel",
    __config__=pydantic.ConfigDict(extra="forbid"),
    **{
        f.name: (Positive if f.name.startswith("divergence_") else NonNegative, WEIGHT_DEFAULTS[f.name])
        for f in dataclasses.fields(Weights)
    },
)


class RangeModel(_Strict):
    min: Finite | list[Finite] | None = None
    max: Finite | list[Finite] | None = None
    factor: Annotated[float, pydantic.Field(gt=1, allow_inf_nan=False)] = 10.0


class BaselinesModel(_Strict):
    budget_factor: Positive = 3.0
    random_factor: Positive = 1.2
    cma_sigma: Positive = 0.5
    cma_population: Annotated[int, pydantic.Field(ge=2)] = 8


class HybridModel(_Strict):
    """The hybrid tuner's settings (:mod:`jaxquad.tune.hybrid`)."""

    generations: Count = 40
    population: Annotated[int, pydantic.Field(ge=2)] = 8
    sigma: Positive = 0.5  # CMA-ES's initial step, raw units
    patience: Count = 3  # generations without improvement before a gradient phase (doubled after a refused one)
    max_steps: Count = 8  # gradient steps per phase at most
    min_gain: NonNegative = 2e-3  # a phase goes on while each step lowers the objective by this much (relative)
    inject: bool = True  # a phase's result joins CMA-ES's next population
    line_steps: Annotated[int, pydantic.Field(ge=1, le=7)] = 7  # step sizes tried (with the incumbent: 8 on the guard)
    step: Positive = 1.0  # the first step, in CMA-ES standard deviations
    guard_samples: Count | None = None  # held-out samples of the guard (default: train_samples, one program)
    gradient_cost: Positive = 10.0  # rollouts per sample a gradient counts as in budgets
    seed: Annotated[int, pydantic.Field(ge=0)] = 0  # CMA-ES's


class AdversarialModel(_Strict):
    """The min-max mode's settings (:mod:`jaxquad.tune.adversarial`)."""

    rounds: Annotated[int, pydantic.Field(ge=2)] = 4  # attack, then tune: the pool's size at the end
    attack: str = "../attacks/default.toml"  # the disturbance family and its bounds (relative to the config)
    # the nominal plants attacked, each once per round
    scenarios: Annotated[tuple[Literal["A", "B"], ...], pydantic.Field(min_length=1)] = ("A", "B")
    restarts: Count = 16
    steps: Count = 20
    learning_rate: Positive = 0.05
    weight: NonNegative = 1e-3  # of the pool's worst cost against the Monte Carlo mean
    generations: Count = 8  # hybrid generations per round
    sigma: Positive = 0.2  # CMA-ES's step per round (raw units)
    guard_tolerance: NonNegative = 0.05  # a round's gains are kept if the guard objective rises by at most this
    seed: Annotated[int, pydantic.Field(ge=0)] = 0

    @pydantic.field_validator("scenarios")
    @classmethod
    def _distinct(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        if len(set(value)) != len(value):
            raise ValueError(f"each scenario at most once, got {list(value)}")
        return value


class TuneConfig(_Strict):
    name: str = "tune"
    description: str = ""
    train: str
    validation: str
    start: str | None = None
    dtype: Literal["float32", "float64"] = "float32"
    method: Literal["hybrid", "adam"] = "hybrid"
    train_samples: Count = 64
    steps: Count = 60
    learning_rate: Positive = 0.05
    schedule: Literal["constant", "cosine"] = "cosine"
    warmup: Annotated[int, pydantic.Field(ge=0)] = 5
    clip_norm: Positive = 1.0
    sample_clip: NonNegative = 0.0
    smoothing: NonNegative = 0.0
    backtrack: Annotated[float, pydantic.Field(ge=0, lt=1)] = 0.0
    backtrack_tolerance: NonNegative = 0.1
    truncate: NonNegative = 0.0
    cvar: Annotated[float, pydantic.Field(ge=0, lt=1)] = 0.0
    checkpoint_every: Count = 5
    validate_every: Count = 10
    validation_samples: Count = 256
    report_samples: Count = 1024
    weights: _WeightsModel = _WeightsModel()
    tune: dict[str, RangeModel]
    hybrid: HybridModel = HybridModel()
    adversarial: AdversarialModel | None = None
    baselines: BaselinesModel = BaselinesModel()
    base_dir: str = pydantic.Field(default=".", exclude=True)

    @pydantic.field_validator("tune")
    @classmethod
    def _known(cls, tune: dict[str, RangeModel]) -> dict[str, RangeModel]:
        if not tune:
            raise ValueError("at least one gain to tune")
        for path in tune:
            if path not in TUNABLE:
                raise ValueError(f"{path!r} is not a controller parameter; one of {', '.join(TUNABLE)}")
        return tune

    @pydantic.model_validator(mode="after")
    def _start_exists(self) -> TuneConfig:
        if self.start is not None and not self.resolve(self.start).is_file():
            raise ValueError(f"start = {self.start!r}: no such gains file ({self.resolve(self.start)})")
        if self.adversarial is not None and not self.resolve(self.adversarial.attack).is_file():
            attack = self.adversarial.attack
            raise ValueError(f"adversarial.attack = {attack!r}: no such attack config ({self.resolve(attack)})")
        return self

    def resolve(self, relative: str) -> Path:
        """A path of the config, relative to the config file's folder."""
        path = Path(relative)
        return path if path.is_absolute() else Path(self.base_dir) / path


def load_tune_config(source: str | Path | dict, overrides: dict | None = None) -> TuneConfig:
    """Read and validate a tuning config (a TOML path, a shipped name such as ``robust``, or a
    mapping); ``overrides`` replace top-level keys (e.g. {"steps": 5})."""
    if isinstance(source, dict):
        data, where = dict(source), "tune config"
    else:
        source = configs.resolve("tuning", source)
        data, where = toml_io.load(source, "tune config"), f"tune config {str(source)!r}"
        data["base_dir"] = str(Path(source).parent)
    data.update(overrides or {})
    try:
        return TuneConfig.model_validate(data)
    except pydantic.ValidationError as error:
        raise ValueError(pydantic_message(error, where)) from None
