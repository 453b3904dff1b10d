"""The names and units of a sweep's result columns: per-channel sampled values by channel
(``d_scale_x`` ... ``d_scale_psi``, ``Jxy_scale``), physical values by parameter path
(``plant.m``, ``disturbance.step_amp[2,0]``), and every metric's unit."""

from __future__ import annotations

import dataclasses

from jaxquad import plots
from jaxquad._pytree import leaf_specs
from jaxquad.model.params import Params
from jaxquad.sim.metrics import Metrics

_SPECS = leaf_specs(Params)

# Names of the leading-axis channels of per-channel paths, by path prefix (first match wins).
CHANNEL_NAMES = (
    ("disturbance.", plots.CHANNELS),
    ("gains.position.", plots.AXES),
    ("limits.nu_pos", plots.AXES),
    ("initial.p", plots.AXES),
    ("initial.v", plots.AXES),
    ("plant.J", ("Jx", "Jy", "Jz")),
    ("nominal.J", ("Jx", "Jy", "Jz")),
    ("gains.attitude.", plots.ANGLES),
    ("limits.tau_", plots.ANGLES),
    ("limits.nu_att", plots.ANGLES),
    ("bounds.bhat_", plots.ANGLES),
    ("initial.eta", plots.ANGLES),
    ("initial.omega", plots.ANGLES),
)
MODE_WORDS = {"set": "value of", "scale": "factor on the nominal", "shift": "offset from the nominal"}
# Units of set or shifted values by leaf (a factor is dimensionless); amplitudes by channel.
UNITS = {
    "plant.m": "kg", "plant.J": "kg m^2", "plant.l": "m", "plant.g": "m/s^2", "nominal.m": "kg",
    "nominal.J": "kg m^2", "nominal.l": "m", "step_onset": "s", "step_rise": "s", "sin_omega": "rad/s",
    "sin_phase": "rad", "pwc_duration": "s", "limits.thrust": "N", "limits.tau": "N m", "limits.tilt_max": "rad",
    "limits.uz_min": "N", "limits.nu_pos": "N", "limits.nu_att": "N m", "initial.p": "m", "initial.v": "m/s",
    "initial.eta": "rad", "initial.omega": "rad/s",
}  # fmt: skip
AMPLITUDES = ("disturbance.offset", "disturbance.step_amp", "disturbance.sin_amp", "disturbance.pwc_values")


def channel_name(path: str, k: int) -> str:
    """The name of channel k of a per-channel path (``disturbance.*``: x, y, z, phi, theta,
    psi), or ``[k]`` where the path has no named channels."""
    names = next((n for prefix, n in CHANNEL_NAMES if path.startswith(prefix)), ())
    return names[k] if k < len(names) else f"[{k}]"


def paths_text(paths: list[str]) -> str:
    """Tied paths in short form: several disturbance amplitudes -> "disturbance amplitudes"; three or
    more under one parent, a.x, a.y, a.z -> a.{x, y, z}."""
    if len(paths) > 1 and all(p in AMPLITUDES for p in paths):
        return "disturbance amplitudes"
    heads = {p.rpartition(".")[0] for p in paths}
    if len(paths) > 2 and len(heads) == 1 and "" not in heads:
        return f"{heads.pop()}.{{{', '.join(p.rpartition('.')[2] for p in paths)}}}"
    return ", ".join(paths)


def unit(path: str, k: int | None = None) -> str:
    """The unit of a value at ``path`` (channel ``k`` for disturbance amplitudes), or "" when unknown."""
    if path.startswith(AMPLITUDES):
        return "" if k is None else plots.ACCELERATION_UNITS[k]
    return next((u for key, u in UNITS.items() if key in path), "")


def channel_column(column: str, path: str, k: int) -> str:
    """The result column of channel k of a per-channel entry: ``column_<channel>`` (``d_scale_x``),
    or ``column[k]`` where the path has no named channels."""
    name = channel_name(path, k)
    return f"{column}[{k}]" if name.startswith("[") else f"{column}_{name}"


def entry_columns(config) -> dict:
    """Every sampled column a sweep ``config`` can write -> (its entry, channel index or None)."""
    known = {}
    for entry in config.sample:
        if entry.path == "scenario":
            continue
        known[entry.column] = (entry, None)
        if entry.per_channel:
            known |= {channel_column(entry.column, entry.paths[0], k): (entry, k) for k in range(len(plots.CHANNELS))}
    return known


def path_column(path: str, index: tuple[int, ...]) -> str:
    """The column of one parameter element, named as ``jq.get_path`` takes it: ``plant.J[0]``."""
    return f"{path}[{','.join(map(str, index))}]" if index else path


def element_unit(path: str, index: tuple[int, ...]) -> str:
    """The unit of one parameter element: its field's spec, else :func:`unit` (channel = first
    index for disturbance amplitudes); "" where neither states one (the gains)."""
    return _SPECS[path].unit if path in _SPECS and _SPECS[path].unit else unit(path, index[0] if index else None)


# Units of the metric columns (docs/model.md §8); V mixes the squared SI errors of both loops.
METRIC_UNITS = {
    "pos_rmse": "m", "yaw_rmse": "rad", "pos_ultimate": "m", "yaw_ultimate": "rad", "pos_max": "m", "yaw_max": "rad",
    "pos_rmse_late": "m", "pos_ultimate_smooth": "m", "du_pos_rms": "N", "du_att_rms": "N m", "kappa": "1/s",
    "kappa_prime": "1/s", "nu_pos": "N", "nu_att": "N m", "V0": "mixed (sum of squared SI errors)",
    "V_max": "mixed (sum of squared SI errors)", "V_final": "mixed (sum of squared SI errors)",
    "C": "V units per s", "C_required_kappa": "V units per s", "C_required_kappa_prime": "V units per s",
}  # fmt: skip


def metric_unit(column: str) -> str:
    """The unit of a metric column ("1" for fractions, "bool" for flags)."""
    base = column.partition("[")[0]
    if base not in {f.name for f in dataclasses.fields(Metrics)}:
        raise KeyError(column)
    if base in METRIC_UNITS:
        return METRIC_UNITS[base]
    return "1" if base.endswith("fraction") else "bool"


def column_units(config, columns: list[str]) -> dict[str, str]:
    """The unit of every result column of a sweep ``config``: sampled factors "1", sampled values
    and offsets their parameter's unit, physical values (named by path) theirs, metrics
    :func:`metric_unit`; ``sample``, ``variant`` and ``scenario`` are labels; "" where the
    parameter states none (the gains, in the SI units of docs/model.md §6)."""
    known = entry_columns(config)
    out = {}
    for column in columns:
        if column in ("sample", "variant", "scenario"):
            out[column] = "label"
        elif column in known:
            entry, k = known[column]
            out[column] = "1" if entry.mode == "scale" else element_unit(entry.paths[0].partition("[")[0], (k or 0,))
        elif "." in column:
            path, _, index = column.partition("[")
            out[column] = element_unit(path, tuple(int(i) for i in index.rstrip("]").split(",")) if index else ())
        else:
            out[column] = metric_unit(column)
    return out
