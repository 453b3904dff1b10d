"""The two presets of docs/model.md §6 and the two scenarios of Section 4 of the paper.

``paper`` is the controller as printed (with literal readings of what it leaves open);
``default`` adds the minimal changes that make it fly: symmetric torque limits [-10, 10],
a 45-degree tilt cap with a 2 N floor on U_z, estimate intervals around the initial
estimates, and a 5 N clip of du_pos.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad._pytree import get_path, set_path
from jaxquad.model import disturbance, reference
from jaxquad.model.adaptive_law import EstimateBounds
from jaxquad.model.attitude_loop import AttitudeGains
from jaxquad.model.command_filter import FilterGains
from jaxquad.model.disturbance import Disturbance
from jaxquad.model.params import Gains, Nominal, Params, Thresholds
from jaxquad.model.plant import Plant, PlantState
from jaxquad.model.position_loop import PositionGains
from jaxquad.model.saturation import Limits
from jaxquad.model.switches import Switches

PRESETS = ("default", "paper")
SCENARIOS = ("A", "B")


def default_dtype() -> str:
    """float64 when JAX's 64-bit mode is on (``jax_enable_x64``), else float32."""
    return "float64" if jax.config.jax_enable_x64 else "float32"


def resolve_dtype(dtype: str | jnp.dtype | None) -> jnp.dtype:
    """float32 or float64 (the latter needs ``jax.config.update('jax_enable_x64', True)``); None is
    :func:`default_dtype`."""
    if dtype is None:
        dtype = default_dtype()
    name = np.dtype(dtype).name if not isinstance(dtype, str) else dtype
    if name not in ("float32", "float64"):
        raise ValueError(f"dtype = {dtype!r}: must be float32 or float64")
    if name == "float64" and not jax.config.jax_enable_x64:
        raise ValueError("dtype = 'float64' needs 64-bit mode: call jax.config.update('jax_enable_x64', True) first")
    return jnp.dtype(name)


def _arr(x, dtype) -> jax.Array:
    return jnp.asarray(np.asarray(x, np.float64), dtype)


def table2_gains(dtype: str | jnp.dtype | None = None) -> Gains:
    """Table 2 of the paper, with the command filter of docs/model.md §5 (wn = 50, zeta = 0.9)."""
    dtype = resolve_dtype(dtype)

    def three(x):
        return _arr([x] * 3, dtype)

    return Gains(
        position=PositionGains(
            lam=three(2.0), alpha=three(20.0), c=three(2.0), h1=three(10.0), h2=three(15.0),
            gamma=_arr(0.2, dtype), o=_arr(0.5, dtype),
        ),
        attitude=AttitudeGains(
            lam=three(18.0), alpha=three(30.0), c=three(5.0), h3=three(10.0), h4=three(15.0),
            gamma=three(0.2), o=three(0.5),
        ),
        filter=FilterGains(wn=_arr(50.0, dtype), zeta=_arr(0.9, dtype)),
    )  # fmt: skip


def make(
    preset: str = "default",
    scenario: str = "A",
    dtype: str | jnp.dtype | None = None,
    gains: Gains | None = None,
) -> Params:
    """Parameters of ``scenario`` (A or B) under ``preset`` (default or paper), Table 1 plant,
    Table 2 gains unless ``gains`` is given, in ``dtype`` (by default float64 when JAX's 64-bit
    mode is on, else float32). Override anything afterwards with
    :func:`jaxquad.set_path` or ``dataclasses.replace``."""
    if preset not in PRESETS:
        raise ValueError(f"preset = {preset!r}: must be one of {', '.join(PRESETS)}")
    if scenario not in SCENARIOS:
        raise ValueError(f"scenario = {scenario!r}: must be one of {', '.join(SCENARIOS)}")
    dtype = resolve_dtype(dtype)
    nominal = Nominal(m=_arr(1.5, dtype), J=_arr([0.015, 0.015, 0.03], dtype), l=_arr(0.2, dtype))
    ghat0 = 1.0 / nominal.m
    bhat0 = nominal.l / nominal.J
    inf3 = _arr([np.inf] * 3, dtype)
    if preset == "paper":
        limits = Limits(
            thrust_min=_arr(0.0, dtype), thrust_max=_arr(30.0, dtype),
            tau_min=_arr([-10.0] * 3, dtype), tau_max=_arr([2.0] * 3, dtype),
            tilt_max=_arr(np.pi / 2, dtype), uz_min=_arr(1e-3, dtype), nu_pos=inf3, nu_att=inf3,
        )  # fmt: skip
        bounds = EstimateBounds(
            ghat_min=_arr(0.1, dtype), ghat_max=_arr(2.0, dtype),
            bhat_min=_arr([1.0] * 3, dtype), bhat_max=_arr([100.0] * 3, dtype),
        )  # fmt: skip
    else:
        limits = Limits(
            thrust_min=_arr(0.0, dtype), thrust_max=_arr(30.0, dtype),
            tau_min=_arr([-10.0] * 3, dtype), tau_max=_arr([10.0] * 3, dtype),
            tilt_max=_arr(np.pi / 4, dtype), uz_min=_arr(2.0, dtype), nu_pos=_arr([5.0] * 3, dtype), nu_att=inf3,
        )  # fmt: skip
        bounds = EstimateBounds(ghat_min=0.5 * ghat0, ghat_max=2.0 * ghat0, bhat_min=0.5 * bhat0, bhat_max=2.0 * bhat0)
    zeros = _arr([0.0] * 3, dtype)
    scenario_module = {
        "A": (reference.scenario_a, disturbance.scenario_a),
        "B": (reference.scenario_b, disturbance.scenario_b),
    }
    make_reference, make_disturbance = scenario_module[scenario]
    return Params(
        plant=Plant(m=_arr(2.0, dtype), J=_arr([0.02, 0.02, 0.04], dtype), l=_arr(0.2, dtype), g=_arr(9.8, dtype)),
        limits=limits,
        gains=table2_gains(dtype) if gains is None else jax.tree.map(lambda x: jnp.asarray(x, dtype), gains),
        nominal=nominal,
        bounds=bounds,
        disturbance=make_disturbance(dtype),
        reference=make_reference(dtype),
        initial=PlantState(p=zeros, v=zeros, eta=zeros, omega=zeros),
        switches=Switches(do=_arr(1.0, dtype), aux=_arr(1.0, dtype), adapt=_arr(1.0, dtype)),
        thresholds=Thresholds(
            pos_success=_arr(0.05, dtype),
            yaw_success=_arr(0.05, dtype),
            ultimate_window=_arr(5.0, dtype),
            pos_diverged=_arr(10.0, dtype),
            blowup=_arr(1e8, dtype),
        ),
    )


def build_params(
    preset: str = "default",
    scenario: str = "A",
    dtype: str | jnp.dtype | None = None,
    *,
    gains: Gains | None = None,
    disturbance: Disturbance | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> Params:
    """:func:`make` with a gain set, a disturbance replacing the scenario's, and ``overrides``: values
    by parameter path, e.g. ``{"plant.m": 2.4, "limits.tau_max": [5, 5, 5]}`` (a scalar fills an
    array leaf; paths as :func:`jaxquad.leaf_paths` lists them). A bad path or shape raises
    ``ValueError`` here; the values are checked where the parameters are run (``jq.simulate*``)."""
    params = make(preset, scenario, dtype, gains=gains)
    if disturbance is not None:
        params = set_path(params, "disturbance", disturbance)
    for path, value in (overrides or {}).items():
        try:
            current = get_path(params, path)
        except KeyError as error:
            raise ValueError(f"override {path} = {value!r}: {error.args[0]}") from None
        new = jnp.asarray(value, current.dtype)
        if new.shape != current.shape and new.ndim:
            raise ValueError(
                f"override {path} = {value!r}: {path} has shape {tuple(current.shape)}, got {tuple(new.shape)}"
            )
        params = set_path(params, path, jnp.broadcast_to(new, current.shape))
    return params
