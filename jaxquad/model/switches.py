"""Component switches for ablations, read by both loops."""

from __future__ import annotations

import jax

from jaxquad._pytree import pytree_dataclass


@pytree_dataclass
class Switches:
    """Component switches for ablations, 1 = on, 0 = off: disturbance observer (dhat used in
    the control laws (21), (38)), auxiliary systems (driven by du, (17), (35)) and adaptation
    (the estimate rates (23), (40))."""

    do: jax.Array
    aux: jax.Array
    adapt: jax.Array
