"""Component switches for ablations, read by both loops."""

from __future__ import annotations

import jax

from jaxquad._pytree import parameter, pytree_dataclass


@pytree_dataclass
class Switches:
    """Component switches for ablations, 1 = on, 0 = off: disturbance observer (dhat used in
    the control laws (21), (38)), auxiliary systems (driven by du, (17), (35)) and adaptation
    (the estimate rates (23), (40))."""

    do: jax.Array = parameter(ge=0.0, le=1.0)
    aux: jax.Array = parameter(ge=0.0, le=1.0)
    adapt: jax.Array = parameter(ge=0.0, le=1.0)
