"""Frozen dataclasses registered as JAX pytrees: the one container type of jaxquad."""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

import jax

T = TypeVar("T")


def static_field(**kwargs: Any) -> Any:
    """A dataclass field that is static (part of the treedef): flags, callables, sizes."""
    return dataclasses.field(metadata={"static": True}, **kwargs)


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
