"""The schema of a sweep config (TOML): what to sample, how many samples, which controller variants.

:func:`jaxquad.sweep.load_config` (:mod:`jaxquad.sweep.loading`) reads a file against this schema
and then against the parameter pytree: an unknown key, a wrong type, an unknown or out-of-range
path, an impossible range or a value range that would give invalid parameters is a
``ValueError`` naming the key, before any compute.

    name = "robust"            # optional, default the file name
    seed = 0                   # sample i depends only on (seed, i)
    n_samples = 2000
    preset = "default"         # or "paper"
    dtype = "float32"          # or "float64"
    T = 20.0                   # horizon (s), dt (s)
    dt = 1e-3
    chunk_size = 256           # optional: samples per compiled batch (times the variants); default
                               # from the device count (jaxquad.sweep.runner.default_chunk_size)
    variants = ["full", "no_do", "no_aux", "no_adapt", "pd"]
    gains = "gains/tuned.toml" # optional: a gains file (relative to this file) or a [gains] table
    disturbance = "worst.toml" # optional: a disturbance file (relative to this file; jaxquad.io.disturbance_io)
                               # or a [disturbance] table, replacing every scenario's disturbance

    [[sample]]                 # one entry per sampled quantity
    path = "plant.m"           # jq.get_path syntax; a list ties several targets to one draw
    mode = "scale"             # set (default): value = draw; scale: nominal x draw; shift: nominal + draw
    dist = "uniform"           # fixed | uniform | truncnormal | loguniform | choice | grid
    low = 0.8
    high = 1.2
    # per_channel = true       # one independent draw per index of the leading axis
    # scenarios = ["A"]        # apply only to samples of these scenarios (others keep the nominal)
    # name = "mass_scale"      # the column name in the results (default: the path)

The scenario is an entry too: ``path = "scenario"`` with ``dist`` fixed, choice or grid over
"A" and "B" (default: scenario A for every sample). Grid entries form a Cartesian product of
G cells (the first entry varies slowest); sample i lies in cell i mod G, so ``n_samples``
must be a multiple of G. Distribution keys: fixed: value; uniform and loguniform: low, high;
truncnormal: mean, std, low, high; choice: values (and optional weights); grid: values.
With ``disturbance``, entries on ``disturbance.*`` scale or shift the file's values (e.g. a
factor on the worst case that ``jaxquad attack`` saved).
"""

from __future__ import annotations

import hashlib
import json
import math
from typing import Annotated, Any, Literal

import pydantic

from jaxquad.sim.rollout import Horizon
from jaxquad.sweep.variants import VARIANTS

Finite = Annotated[float, pydantic.Field(allow_inf_nan=False)]
SCENARIO_PATH = "scenario"

# keys each distribution takes (required, optional)
DIST_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "fixed": (("value",), ()),
    "uniform": (("low", "high"), ()),
    "truncnormal": (("mean", "std", "low", "high"), ()),
    "loguniform": (("low", "high"), ()),
    "choice": (("values",), ("weights",)),
    "grid": (("values",), ()),
}
DIST_FIELDS = ("value", "low", "high", "mean", "std", "values", "weights")


class _Strict(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid", strict=True, frozen=True)


class SampleEntry(_Strict):
    """One sampled quantity: its target path(s), mode and distribution."""

    path: str | list[str]
    dist: Literal["fixed", "uniform", "truncnormal", "loguniform", "choice", "grid"]
    name: str | None = None
    mode: Literal["set", "scale", "shift"] = "set"
    per_channel: bool = False
    scenarios: Annotated[list[Literal["A", "B"]], pydantic.Field(min_length=1)] | None = None
    value: Finite | str | None = None
    low: Finite | None = None
    high: Finite | None = None
    mean: Finite | None = None
    std: Finite | None = None
    values: Annotated[list[Finite | str], pydantic.Field(min_length=1)] | None = None
    weights: list[Finite] | None = None

    @pydantic.model_validator(mode="after")
    def _distribution(self) -> SampleEntry:
        required, optional = DIST_KEYS[self.dist]
        given = {k for k in DIST_FIELDS if k in self.model_fields_set}
        allowed = ", ".join(required + optional)
        for key in sorted(given - set(required) - set(optional)):
            raise ValueError(f"{key!r} is not a key of dist = {self.dist!r} (it takes {allowed})")
        for key in required:
            if key not in given:
                raise ValueError(f"dist = {self.dist!r} needs {key!r} (it takes {allowed})")
        if isinstance(self.path, list) and (not self.path or self.name is None):
            raise ValueError("a list of paths (targets tied to one draw) needs at least one path and a 'name'")
        if self.path == SCENARIO_PATH:
            return self._scenario()
        numbers = [self.value] if self.dist == "fixed" else (self.values or [])
        if any(isinstance(v, str) for v in numbers):
            raise ValueError(f"only path = {SCENARIO_PATH!r} takes strings; this entry needs numbers")
        self._ranges()
        if self.per_channel and self.dist in ("fixed", "grid"):
            raise ValueError(f"per_channel = true needs a random dist, not {self.dist!r}")
        return self

    def _scenario(self) -> SampleEntry:
        if self.dist not in ("fixed", "choice", "grid"):
            raise ValueError(f"path = 'scenario' takes dist fixed, choice or grid, not {self.dist!r}")
        values = [self.value] if self.dist == "fixed" else self.values
        bad = [v for v in values if v not in ("A", "B")]
        if bad:
            raise ValueError(f"scenario values must be 'A' or 'B', got {bad[0]!r}")
        if self.mode != "set" or self.per_channel or self.scenarios is not None or self.name not in (None, "scenario"):
            raise ValueError("path = 'scenario' takes no mode, per_channel, scenarios or name")
        self._choice_weights()
        return self

    def _ranges(self) -> None:
        if self.dist in ("uniform", "truncnormal", "loguniform") and not self.low < self.high:
            raise ValueError(f"low = {self.low!r}, high = {self.high!r}: need low < high")
        if self.dist == "loguniform" and self.low <= 0:
            raise ValueError(f"low = {self.low!r}: a log-uniform range needs 0 < low")
        if self.dist == "truncnormal":
            if self.std <= 0:
                raise ValueError(f"std = {self.std!r}: must be > 0")
            mass = math.erf((self.high - self.mean) / (self.std * math.sqrt(2))) - math.erf(
                (self.low - self.mean) / (self.std * math.sqrt(2))
            )
            if mass < 1e-9:
                raise ValueError(
                    f"[low, high] = [{self.low!r}, {self.high!r}] holds no mass of the normal distribution"
                )
        self._choice_weights()

    def _choice_weights(self) -> None:
        if self.weights is None:
            return
        if len(self.weights) != len(self.values):
            raise ValueError(f"weights has {len(self.weights)} entries, values {len(self.values)}: need one per value")
        if any(w < 0 for w in self.weights) or sum(self.weights) <= 0:
            raise ValueError(f"weights = {self.weights!r}: need weights >= 0 with a positive sum")

    @property
    def paths(self) -> list[str]:
        return [self.path] if isinstance(self.path, str) else list(self.path)

    @property
    def column(self) -> str:
        """The results column (per channel with the channel's name appended, ``d_scale_x``): the
        name, else the path, with ``_scale`` or ``_shift`` for a factor or offset (the path alone
        names the physical value beside it)."""
        if self.name:
            return self.name
        return self.paths[0] if self.mode == "set" else f"{self.paths[0]}_{self.mode}"

    def support(self) -> tuple[float, float]:
        """The smallest and largest value a draw can take."""
        if self.dist == "fixed":
            return self.value, self.value
        if self.dist in ("choice", "grid"):
            return min(self.values), max(self.values)
        return self.low, self.high


class SweepConfig(_Strict):
    """A validated sweep config (see the module docstring for the layout)."""

    name: str = "sweep"
    description: str = ""
    seed: Annotated[int, pydantic.Field(ge=0)] = 0
    n_samples: Annotated[int, pydantic.Field(ge=1)]
    preset: Literal["default", "paper"] = "default"
    dtype: Literal["float32", "float64"] = "float32"
    T: Annotated[Finite, pydantic.Field(gt=0)] = 20.0
    dt: Annotated[Finite, pydantic.Field(gt=0)] = 1e-3
    chunk_size: Annotated[int, pydantic.Field(ge=1)] | None = None
    variants: Annotated[list[Literal[tuple(VARIANTS)]], pydantic.Field(min_length=1)] = ["full"]
    gains: dict[str, Any] | None = None
    disturbance: dict[str, Any] | None = None
    sample: list[SampleEntry] = []

    @pydantic.model_validator(mode="after")
    def _whole(self) -> SweepConfig:
        if len(set(self.variants)) != len(self.variants):
            raise ValueError(f"variants = {self.variants!r}: each variant at most once")
        scenario_entries = [e for e in self.sample if e.path == SCENARIO_PATH]
        if len(scenario_entries) > 1:
            raise ValueError("at most one sample entry may have path = 'scenario'")
        if self.n_samples % self.grid_size:
            raise ValueError(
                f"n_samples = {self.n_samples}: must be a multiple of the grid size {self.grid_size} (the product of "
                "the grid entries' lengths), so every cell gets the same number of samples"
            )
        return self

    @property
    def horizon(self) -> Horizon:
        return Horizon(self.T, self.dt)

    @property
    def grid_entries(self) -> list[SampleEntry]:
        return [e for e in self.sample if e.dist == "grid"]

    @property
    def grid_size(self) -> int:
        return math.prod(len(e.values) for e in self.grid_entries)

    @property
    def scenario_entry(self) -> SampleEntry | None:
        return next((e for e in self.sample if e.path == SCENARIO_PATH), None)

    @property
    def scenarios(self) -> list[str]:
        """The scenarios samples can have, in order of first appearance."""
        entry = self.scenario_entry
        if entry is None:
            return ["A"]
        values = [entry.value] if entry.dist == "fixed" else entry.values
        return list(dict.fromkeys(values))

    def to_dict(self) -> dict:
        """The validated config with every default filled in (what the manifest stores)."""
        return self.model_dump(mode="json", exclude_none=True)

    def config_hash(self) -> str:
        """SHA-256 of the canonical JSON of the validated config (gains included, chunk_size not)."""
        # the chunk size only sets how the work is cut; a sample's results do not depend on it
        settled = {k: v for k, v in self.to_dict().items() if k != "chunk_size"}
        text = json.dumps(settled, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()
