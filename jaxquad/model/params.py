"""The parameter pytree of one closed-loop run: every physical parameter, gain, limit,
disturbance amplitude and threshold is a leaf that can be batched or differentiated."""

from __future__ import annotations

import jax

from jaxquad._pytree import parameter, pytree_dataclass
from jaxquad.model.adaptive_law import EstimateBounds
from jaxquad.model.attitude_loop import AttitudeGains
from jaxquad.model.command_filter import FilterGains
from jaxquad.model.disturbance import Disturbance
from jaxquad.model.plant import Plant, PlantState
from jaxquad.model.position_loop import PositionGains
from jaxquad.model.reference import Reference
from jaxquad.model.saturation import Limits
from jaxquad.model.switches import Switches


@pytree_dataclass
class Gains:
    """Every controller parameter of docs/model.md §6 (the contents of a gains file, Section 9)."""

    position: PositionGains
    attitude: AttitudeGains
    filter: FilterGains


@pytree_dataclass
class Nominal:
    """The controller's nominal model (docs/model.md §6): m0 (kg), J0 (3,) (kg m^2), l0 (m).
    Initial estimates ghat(0) = 1/m0, bhat(0) = l0/J0; Coriolis terms use J0."""

    m: jax.Array = parameter(unit="kg", gt=0.0)
    J: jax.Array = parameter(unit="kg m^2", shape=(3,), gt=0.0)
    l: jax.Array = parameter(unit="m", gt=0.0)


@pytree_dataclass
class Thresholds:
    """Metric parameters of docs/model.md §8: success bounds (m, rad), the ultimate window (s),
    the divergence bound on pos_max (m), and the blow-up bound (any |state|) at which a
    sample's state is frozen so that it cannot produce non-finite numbers."""

    pos_success: jax.Array = parameter(unit="m", gt=0.0)
    yaw_success: jax.Array = parameter(unit="rad", gt=0.0)
    ultimate_window: jax.Array = parameter(unit="s", gt=0.0)
    pos_diverged: jax.Array = parameter(unit="m", gt=0.0, infinite=True)
    blowup: jax.Array = parameter(gt=0.0, infinite=True)


@pytree_dataclass
class Params:
    """All parameters of one run."""

    plant: Plant
    limits: Limits
    gains: Gains
    nominal: Nominal
    bounds: EstimateBounds
    disturbance: Disturbance
    reference: Reference
    initial: PlantState
    switches: Switches
    thresholds: Thresholds
