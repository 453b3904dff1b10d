"""A batch from values by parameter path: only the named leaves carry a batch axis."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp

from jaxquad._pytree import get_path, leaf_paths, set_path
from jaxquad.model.params import Params


def batch(params: Params, values: Mapping[str, Any]) -> tuple[Params, Params]:
    """``params`` with each leaf named in ``values`` replaced by its n values, stacked on a
    leading axis; returns (params, in_axes) for :func:`jaxquad.simulate_batch` or ``jax.vmap``.

    Keys are leaf paths as :func:`jaxquad.leaf_paths` names them (``"plant.m"``,
    ``"limits.tau_max"``); each value holds n entries of the leaf's shape, or n scalars that fill
    an array leaf, in the leaf's units. ``jq.batch(p, {"plant.m": [1.8, 2.0]})`` is
    ``jq.stack`` of the two single runs. An unknown path, a path that is not a leaf, unequal
    numbers of values or a wrong shape raise ``ValueError`` naming the path."""
    if not values:
        raise ValueError("batch: no values given (a mapping of leaf path -> n values)")
    leaves = set(leaf_paths(params))
    stacked, lengths = {}, {}
    for path, value in values.items():
        if path not in leaves:
            try:
                get_path(params, path)
                reason = "is not a leaf; name the leaves themselves (jq.leaf_paths lists them)"
            except (KeyError, IndexError, ValueError):
                reason = "no such parameter (jq.leaf_paths lists the paths)"
            raise ValueError(f"batch: {path}: {reason}")
        current = get_path(params, path)
        new = jnp.asarray(value, current.dtype)
        if new.ndim == 1 and current.ndim:
            new = jnp.broadcast_to(new[:, None], (new.shape[0], *current.shape))
        if new.ndim == 0 or new.shape[1:] != current.shape:
            expected = "(n,)" if not current.ndim else f"(n, {', '.join(map(str, current.shape))})"
            raise ValueError(f"batch: {path}: expected an array of shape {expected}, got shape {tuple(new.shape)}")
        stacked[path], lengths[path] = new, new.shape[0]
    if len(set(lengths.values())) > 1:
        counts = ", ".join(f"{path}: {n}" for path, n in lengths.items())
        raise ValueError(f"batch: every path needs the same number of values, got {counts}")
    in_axes = jax.tree.map(lambda _: None, params)
    for path, new in stacked.items():
        params = set_path(params, path, new)
        in_axes = set_path(in_axes, path, 0)
    return params, in_axes
