"""The discrete adjoint of the rollout: reverse-mode gradients in bounded memory, a step at a time.

The rollout is the map c_{k+1} = step(theta, c_k, k) for k = 0..N-1 on the carry c = (x, acc,
frozen) (state, metrics accumulated so far, frozen flags). Its vector-Jacobian product is the
reverse recursion

    lam_k = (d step_k / d c_k)^T lam_{k+1},    g += (d step_k / d theta)^T lam_{k+1},

which :func:`rollout` runs as a reverse ``lax.scan`` applying ``jax.vjp`` of one step to the
stored carry of that step. One step's residuals live only inside one iteration (in cache), where
``jax.grad`` through a scan would store all of them for every step; the carries come from the
forward pass (every carry when they fit ``memory`` bytes, otherwise one every ``segment`` steps,
each segment recomputed by the fast forward before its reverse pass).

Three things keep the reverse step close to the cost of a forward step:

* only the parameter leaves being differentiated get cotangents (``symbolic_zeros``), and a
  shared leaf among them (trailing batch axis 1) is broadcast to one copy per sample, so each
  step's cotangent is elementwise in the batch and summed over it once, at the end;
* only the accumulator fields whose final cotangent is nonzero, and the fields those read
  (``metrics.READS``), are differentiated: the Lyapunov bound check costs nothing in a tuning
  gradient that does not use it;
* the frozen flags of the next step are read from the stored carries rather than recomputed.

A frozen sample keeps its state (``x_{k+1} = x_k``, as in the forward pass); its reverse step is
evaluated at the initial state instead of its last finite one and contributes nothing to the
parameters, so the infinities of its blow-up cannot reach the gradient (``0 * inf``) of the batch.

``truncate`` = s > 0 zeroes the state's cotangent every s steps (truncated backpropagation).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from jax.custom_derivatives import SymbolicZero

from jaxquad.sim import metrics

# Bytes of stored carries allowed before the forward pass stores only checkpoints (jq.simulate_batch
# splits it over the devices it shards a batch over): 256 runs x 20 s fit, and storing them is about
# 11 % faster than recomputing segments (RESULTS.md §0m).
MEMORY = 1 << 31

Carry = tuple[jax.Array, Any, jax.Array]  # (x, accumulator, frozen)
Forward = Callable[[Any, Carry, jax.Array, bool], tuple[Carry, Any]]
# (params, carry, ks, store) -> (carry after steps ks, the carry entering each step if store else None)
Step = Callable[[Any, jax.Array, Any, jax.Array], tuple[jax.Array, Any]]
# (params, x_k, acc_k, k) -> (x_{k+1} before freezing, acc_{k+1})


@jax.tree_util.register_static
@dataclasses.dataclass(frozen=True)
class _Perturbed:
    """Which parameter leaves are differentiated (static data carried from fwd to bwd)."""

    mask: tuple[bool, ...]


def segment_length(n: int, carry_bytes: int, memory: int = MEMORY) -> int:
    """Steps per stored checkpoint: n (store every carry) when n carries fit ``memory``, else the
    divisor of n nearest sqrt(n) (O(sqrt n) carries), or n when n has no divisor in between."""
    if n * carry_bytes <= memory:
        return n
    divisors = [d for d in range(2, n) if n % d == 0]
    return min(divisors, key=lambda d: abs(d - math.sqrt(n))) if divisors else n


def rollout(
    params: Any, carry: Carry, n: int, forward: Forward, step: Step, truncate: int = 0, memory: int = MEMORY
) -> Carry:
    """The carry after ``n`` steps, ``forward(params, carry, jnp.arange(n), False)[0]``, differentiable in
    ``params`` and ``carry`` through the discrete adjoint of ``step`` (which must give the same
    map as ``forward`` for a sample that is not frozen); ``truncate`` > 0 cuts the state's
    cotangent every ``truncate`` steps (``truncate`` >= ``n`` cuts nothing: the untruncated program)."""
    truncate = truncate if truncate < n else 0
    leaves, treedef = jax.tree.flatten(params)
    # JAX may trace fwd and bwd after this call returns: trace them under the caller's rank promotion.
    same_promotion = jax.numpy_rank_promotion(jax.config.jax_numpy_rank_promotion)
    carry_bytes = sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(carry))
    segment = segment_length(n, carry_bytes, memory)

    def rebuild(flat: list[jax.Array]) -> Any:
        return jax.tree.unflatten(treedef, flat)

    @jax.custom_vjp
    @same_promotion
    def run(flat: list[jax.Array], carry: Carry) -> Carry:
        return forward(rebuild(flat), carry, jnp.arange(n), False)[0]

    @same_promotion
    def fwd(flat, carry):
        mask = tuple(bool(x.perturbed) for x in flat)
        flat = [x.value for x in flat]
        carry = jax.tree.map(lambda x: x.value, carry, is_leaf=lambda x: hasattr(x, "perturbed"))
        p = rebuild(flat)
        if segment == n:  # store every carry
            final, stored = forward(p, carry, jnp.arange(n), True)
        else:  # store the carry entering each segment
            ks = jnp.arange(n).reshape(n // segment, segment)
            final, stored = jax.lax.scan(lambda c, k: (forward(p, c, k, False)[0], c), carry, ks)
        return final, (flat, stored, final[2], _Perturbed(mask))

    @same_promotion
    def bwd(res, ct):
        flat, stored, frozen_final, perturbed = res
        x_final = stored[0]
        ct_x, ct_acc, _ = ct
        batch = x_final.shape[2:]  # (segments, 40, *batch)
        size = math.prod(batch)
        acc_like = jax.tree.map(lambda s: s[0], stored[1])
        names = _needed(ct_acc)
        ct_x = jnp.zeros(x_final.shape[1:], x_final.dtype) if isinstance(ct_x, SymbolicZero) else ct_x
        ct_acc = {f: _instantiate(getattr(ct_acc, f), getattr(acc_like, f)) for f in names}
        # Differentiated leaves, a shared one broadcast to one copy per sample (summed at the end).
        diff = [i for i, on in enumerate(perturbed.mask) if on]
        shared = [bool(batch) and flat[i].shape[-1:] == (1,) and size > 1 for i in diff]
        copies = [
            jnp.broadcast_to(flat[i], flat[i].shape[:-1] + batch) if s else flat[i]
            for i, s in zip(diff, shared, strict=True)
        ]

        x_safe = stored[0][0]  # the initial state: a frozen sample's reverse steps are evaluated there

        def one_step(carry_ct, inputs):
            ct_x, ct_acc, g = carry_ct
            x, acc, frozen_next, k = inputs

            def f(dp, x, acc_part):
                full = list(flat)
                for i, v in zip(diff, dp, strict=True):
                    full[i] = v
                at = jnp.where(frozen_next, x_safe, x)
                new_x, new_acc = step(rebuild(full), at, dataclasses.replace(acc, **acc_part), k)
                return jnp.where(frozen_next, x, new_x), {name: getattr(new_acc, name) for name in names}

            _, vjp = jax.vjp(f, copies, x, {name: getattr(acc, name) for name in names})
            dg, ct_x, ct_acc = vjp((ct_x, ct_acc))
            dg = [jnp.where(frozen_next, jnp.zeros_like(d), d) for d in dg]
            if truncate > 0:
                ct_x = jnp.where((k > 0) & (k % truncate == 0), jnp.zeros_like(ct_x), ct_x)
            return (ct_x, ct_acc, [a + b for a, b in zip(g, dg, strict=True)]), None

        def reverse(carry_ct, segment_inputs):
            c, frozen_end, k0 = segment_inputs
            ks = k0 + jnp.arange(segment)
            carries = forward(rebuild(flat), c, ks, True)[1]  # recomputed from the segment's checkpoint
            frozen_next = jnp.concatenate([carries[2][1:], frozen_end[None]])
            carry_ct, _ = jax.lax.scan(one_step, carry_ct, (carries[0], carries[1], frozen_next, ks), reverse=True)
            return carry_ct, None

        g0 = [jnp.zeros_like(v) for v in copies]
        frozen_ends = jnp.concatenate([stored[2][1:], frozen_final[None]])
        if segment == n:  # every carry stored: one reverse scan over steps
            carry_ct, _ = jax.lax.scan(
                one_step, (ct_x, ct_acc, g0), (stored[0], stored[1], frozen_ends, jnp.arange(n)), reverse=True
            )
        else:
            starts = jnp.arange(0, n, segment)
            carry_ct, _ = jax.lax.scan(reverse, (ct_x, ct_acc, g0), (stored, frozen_ends, starts), reverse=True)
        ct_x, ct_acc, g = carry_ct
        grads: list[Any] = [None] * len(flat)
        for i, s, gi in zip(diff, shared, g, strict=True):
            grads[i] = jnp.sum(gi, axis=-1, keepdims=True) if s else gi
        ct_acc0 = dataclasses.replace(jax.tree.map(jnp.zeros_like, acc_like), **ct_acc)
        return grads, (ct_x, ct_acc0, None)

    run.defvjp(fwd, bwd, symbolic_zeros=True)
    return run(leaves, carry)


def _needed(ct_acc: Any) -> tuple[str, ...]:
    """Accumulator fields with a nonzero final cotangent, and those their updates read."""
    names = {f.name for f in dataclasses.fields(ct_acc) if not isinstance(getattr(ct_acc, f.name), SymbolicZero)}
    for name in list(names):
        names.update(metrics.READS.get(name, ()))
    return tuple(sorted(names))


def _instantiate(ct: Any, like: jax.Array) -> jax.Array:
    return jnp.zeros_like(like) if isinstance(ct, SymbolicZero) else ct
