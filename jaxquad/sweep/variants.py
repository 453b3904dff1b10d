"""Controller variants, evaluated on the same samples in one compiled program.

A variant is a setting of the ``switches`` leaves (1 = on, 0 = off), so all variants of a
chunk are one batch of one program:

| variant | do | aux | adapt | what it measures |
| --- | --- | --- | --- | --- |
| full | 1 | 1 | 1 | the controller of docs/model.md |
| no_do | 0 | 1 | 1 | without the disturbance observers (dhat not used in (21), (38)) |
| no_aux | 1 | 0 | 1 | without the auxiliary anti-windup systems (17), (35) |
| no_adapt | 1 | 1 | 0 | estimates frozen at ghat = 1/m0, bhat = l0/J0 |
| no_aux_no_adapt | 1 | 0 | 0 | both: separates the auxiliary systems' effect from adaptation's |
| pd | 0 | 0 | 0 | the baseline below |

``pd`` is what remains with all three off: a PD on the sliding surface of each axis
(kp = alpha c, kd = alpha + c, (21) and (38)) with the reference's feed-forward, gravity
compensation through the nominal mass m0 = 1.5 kg (25 % below the true 2 kg) and the
Coriolis compensation of the nominal inertia J0. It keeps those two compensations, so it is a
cascaded PD *with gravity and nominal-Coriolis compensation*, not a bare PD; it has no
integral action, so constant disturbances leave steady-state errors.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from jaxquad._pytree import replace
from jaxquad.model.params import Params
from jaxquad.model.switches import Switches

# A variant is a name and its values of the Switches leaves (do, aux, adapt), in that order: a new
# variant is a new row here (sweep configs accept every name of this table).
VARIANTS: dict[str, tuple[float, float, float]] = {
    "full": (1.0, 1.0, 1.0),
    "no_do": (0.0, 1.0, 1.0),
    "no_aux": (1.0, 0.0, 1.0),
    "no_adapt": (1.0, 1.0, 0.0),
    "no_aux_no_adapt": (1.0, 0.0, 0.0),
    "pd": (0.0, 0.0, 0.0),
}
_NAMES = tuple(f.name for f in dataclasses.fields(Switches))
SWITCHES = tuple(f"switches.{name}" for name in _NAMES)


def expand(leaves: list[np.ndarray], axes: list[int | None], names: list[str], variants: list[str], n: int):
    """Leaves of n samples -> leaves of n x V runs, sample-major (run r = sample r // V, variant
    r % V): batched leaves repeated per variant, the switch leaves batched with each variant's
    values. Returns (leaves, axes)."""
    table = np.asarray([VARIANTS[v] for v in variants])  # (V, 3)
    out_leaves, out_axes = [], []
    for leaf, axis, name in zip(leaves, axes, names, strict=True):
        if name in SWITCHES:
            column = table[:, SWITCHES.index(name)]
            out_leaves.append(np.tile(column, n).astype(leaf.dtype))
            out_axes.append(0)
        elif axis == 0:
            out_leaves.append(np.repeat(leaf, len(variants), axis=0))
            out_axes.append(0)
        else:
            out_leaves.append(leaf)
            out_axes.append(None)
    return out_leaves, out_axes


def with_variant(params: Params, variant: str) -> Params:
    """One (unbatched) Params with the switches of ``variant``."""
    dtype = params.switches.do.dtype
    values = zip(_NAMES, VARIANTS[variant], strict=True)
    return replace(params, switches=Switches(**{name: jnp.asarray(v, dtype) for name, v in values}))
