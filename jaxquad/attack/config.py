"""Attack configs (``attacks/*.toml``): the bounds of the disturbance family and the search settings.

    D = [6 numbers]      Assumption 1's bound |d_i(t)| <= D_i per channel x, y, z (m/s^2),
                         phi, theta, psi (rad/s^2), for every t
    [steps]              count, amp_max (6), onset_min, onset_max (s), rise (s)
    [sinusoids]          count, offset_max (6), amp_max (6), f_min, f_max (Hz)
    [pwc]                segments (over [0, T]), amp_max (6)
    [search]             restarts, steps, learning_rate, surrogate, seed

Every part's maximum defaults to D; the sum of the parts' maxima is then cut back to D by the
projection (:mod:`jaxquad.attack.family`). Loading is strict: an unknown key, a negative bound,
a minimum above its maximum or f_max <= 0 is a ``ValueError`` naming the key.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import jax.numpy as jnp
import numpy as np
import pydantic

from jaxquad.attack.family import Bounds
from jaxquad.io import toml_io
from jaxquad.io.gains_io import pydantic_message

NonNegative = Annotated[float, pydantic.Field(ge=0.0, allow_inf_nan=False)]
Six = Annotated[list[NonNegative], pydantic.Field(min_length=6, max_length=6)]
Count = Annotated[int, pydantic.Field(ge=0, le=64)]
SURROGATES = ("pos_ultimate_smooth", "pos_rmse_late", "pos_ultimate")


class _Strict(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid")


def _ordered(low_name: str, low: float, high_name: str, high: float | None) -> None:
    if high is not None and low > high:
        raise ValueError(f"{low_name} = {low!r} must be <= {high_name} = {high!r}")


class Steps(_Strict):
    count: Count = 1
    amp_max: Six | None = None
    onset_min: NonNegative = 0.0
    onset_max: NonNegative | None = None  # default T
    rise: Annotated[float, pydantic.Field(gt=0.0, allow_inf_nan=False)] = 0.05

    @pydantic.model_validator(mode="after")
    def _onsets(self) -> Steps:
        _ordered("onset_min", self.onset_min, "onset_max", self.onset_max)
        return self


class Sinusoids(_Strict):
    count: Count = 1
    offset_max: Six | None = None
    amp_max: Six | None = None
    f_min: NonNegative = 0.0
    f_max: Annotated[float, pydantic.Field(gt=0.0, allow_inf_nan=False)] = 1.0

    @pydantic.model_validator(mode="after")
    def _frequencies(self) -> Sinusoids:
        _ordered("f_min", self.f_min, "f_max", self.f_max)
        return self


class PiecewiseConstant(_Strict):
    segments: Count = 10
    amp_max: Six | None = None


class Search(_Strict):
    restarts: Annotated[int, pydantic.Field(ge=1)] = 8
    steps: Annotated[int, pydantic.Field(ge=1)] = 20
    learning_rate: Annotated[float, pydantic.Field(gt=0.0, allow_inf_nan=False)] = 0.05
    surrogate: Literal[SURROGATES] = "pos_ultimate_smooth"
    seed: int = 0


class AttackConfig(_Strict):
    D: Six
    steps: Steps = Steps()
    sinusoids: Sinusoids = Sinusoids()
    pwc: PiecewiseConstant = PiecewiseConstant()
    search: Search = Search()
    description: str = ""


def config_from_dict(data: dict, where: str = "attack config") -> AttackConfig:
    """Validate a mapping in the attack-config layout."""
    try:
        return AttackConfig.model_validate(data)
    except pydantic.ValidationError as error:
        raise ValueError(pydantic_message(error, where)) from None


def load_config(path: str | Path) -> AttackConfig:
    """Read and validate an attack config file."""
    return config_from_dict(toml_io.load(path, "attack config"), where=f"attack config {str(path)!r}")


def bounds(config: AttackConfig, T: float, dt: float, dtype: str = "float64", where: str = "attack config") -> Bounds:
    """The family's :class:`Bounds` for a run of T s at step dt (checks the onsets lie in [0, T]
    and that RK4 resolves f_max with at least 20 steps a period)."""
    steps, sines, pwc = config.steps, config.sinusoids, config.pwc
    onset_max = T if steps.onset_max is None else steps.onset_max
    if onset_max > T:
        raise ValueError(f"{where}: steps.onset_max = {onset_max!r}: must be <= T = {T!r} s")
    if steps.onset_min > T:
        raise ValueError(f"{where}: steps.onset_min = {steps.onset_min!r}: must be <= T = {T!r} s")
    if sines.f_max > 1.0 / (20.0 * dt):
        limit = 1.0 / (20.0 * dt)
        raise ValueError(f"{where}: sinusoids.f_max = {sines.f_max!r} Hz: must be <= 1/(20 dt) = {limit:g} Hz")

    def arr(x) -> jnp.ndarray:
        return jnp.asarray(np.asarray(x, np.float64), dtype)

    def six(x: list[float] | None) -> jnp.ndarray:
        return arr(config.D if x is None else x)

    return Bounds(
        D=arr(config.D),
        offset_max=six(sines.offset_max),
        step_amp_max=six(steps.amp_max),
        onset_min=arr(steps.onset_min),
        onset_max=arr(onset_max),
        step_rise=arr(steps.rise),
        sin_amp_max=six(sines.amp_max),
        f_min=arr(sines.f_min),
        f_max=arr(sines.f_max),
        pwc_max=six(pwc.amp_max),
        pwc_duration=arr(T / max(pwc.segments, 1)),
        steps=steps.count,
        sines=sines.count,
        segments=pwc.segments,
    )
