"""Frozen dataclasses registered as JAX pytrees: the one container type of jaxquad, and the
:class:`Spec` each parameter field carries (unit, shape, bounds, equation)."""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, TypeVar

import jax

T = TypeVar("T")


def static_field(**kwargs: Any) -> Any:
    """A dataclass field that is static (part of the treedef): flags, callables, sizes."""
    return dataclasses.field(metadata={"static": True}, **kwargs)


@dataclasses.dataclass(frozen=True)
class Spec:
    """What a parameter field holds and may hold, stated once on the field: its unit, its shape
    per sample where a file fixes it ((3,) per axis, () scalar), its bounds (``gt``/``ge`` below,
    ``le`` above, ``above``/``at_least`` a sibling field), whether +inf is allowed (meaning "no
    limit"), why (the condition and its equation number, or what a special value means), and the
    equation that defines it. The checks, the file schemas, the tuner's ranges and the error
    messages are derived from it (:mod:`jaxquad.model.validation`)."""

    unit: str = ""
    shape: tuple[int, ...] | None = None
    gt: float | None = None
    ge: float | None = None
    le: float | None = None
    above: str | None = None
    at_least: str | None = None
    infinite: bool = False
    why: str = ""
    equation: str = ""


def parameter(**spec: Any) -> Any:
    """A pytree leaf field with its :class:`Spec` as metadata, e.g. ``m: jax.Array = parameter(unit="kg", gt=0.0)``."""
    return dataclasses.field(metadata={"spec": Spec(**spec)})


def leaf_specs(tree: Any) -> dict[str, Spec]:
    """The :class:`Spec` of every leaf field that declares one, by dotted path (as :func:`leaf_paths`
    names them), for a tree of pytree dataclasses or for such a dataclass type."""
    out: dict[str, Spec] = {}

    def walk(node: Any, prefix: str) -> None:
        hints = typing.get_type_hints(node) if isinstance(node, type) else {}
        for f in dataclasses.fields(node):
            child = hints.get(f.name) if isinstance(node, type) else getattr(node, f.name)
            if dataclasses.is_dataclass(child):
                walk(child, f"{prefix}{f.name}.")
            elif "spec" in f.metadata:
                out[prefix + f.name] = f.metadata["spec"]

    walk(tree, "")
    return out


def pytree_dataclass(cls: type[T]) -> type[T]:
    """Make ``cls`` a frozen dataclass whose fields are pytree leaves unless marked static."""
    cls = dataclasses.dataclass(frozen=True)(cls)
    fields = dataclasses.fields(cls)
    data = [f.name for f in fields if not f.metadata.get("static", False)]
    meta = [f.name for f in fields if f.metadata.get("static", False)]
    return jax.tree_util.register_dataclass(cls, data_fields=data, meta_fields=meta)


replace = dataclasses.replace


def _split(path: str) -> tuple[list[str], tuple[int, ...] | None]:
    """'a.b.c[1,0]' -> (['a', 'b', 'c'], (1, 0))."""
    index = None
    if path.endswith("]") and "[" in path:
        path, _, inner = path[:-1].partition("[")
        index = tuple(int(i) for i in inner.split(","))
    return path.split("."), index


def get_path(tree: Any, path: str) -> Any:
    """The node at a dotted path such as ``plant.m`` or ``limits.tau_max[1]``."""
    names, index = _split(path)
    node = tree
    for i, name in enumerate(names):
        if not dataclasses.is_dataclass(node) or name not in {f.name for f in dataclasses.fields(node)}:
            raise KeyError(f"{'.'.join(names[: i + 1])}: no such parameter")
        node = getattr(node, name)
    return node if index is None else node[index]


def set_path(tree: T, path: str, value: Any) -> T:
    """A copy of ``tree`` with the node at ``path`` replaced (an indexed leaf gets ``.at[].set``)."""
    names, index = _split(path)
    get_path(tree, ".".join(names))  # raises KeyError on a bad path
    if index is not None:
        value = get_path(tree, ".".join(names)).at[index].set(value)

    def rebuild(node: Any, rest: list[str]) -> Any:
        child = getattr(node, rest[0])
        return replace(node, **{rest[0]: value if len(rest) == 1 else rebuild(child, rest[1:])})

    return rebuild(tree, names)


def leaf_paths(tree: Any) -> list[str]:
    """Dotted names of every leaf, in flattening order."""
    flat, _ = jax.tree_util.tree_flatten_with_path(tree)
    return [jax.tree_util.keystr(path, simple=True, separator=".") for path, _ in flat]
