"""The arithmetic floor of the metrics-only rollout against a roofline measured on this machine.

    python benchmarks/roofline.py [--quick] [--batch B] [--devices N]

1. XLA's cost analysis of one compiled step of the fast path (``jaxquad.sim.rollout._step`` on the
   batch-minor layout, the body of the scan): flops, transcendentals and bytes accessed per
   sample-step. The whole rollout is not analysed: XLA counts a while loop's body once. XLA
   counts each fused op at its full shape, ops on the whole (40, B) state that a fusion only
   slices included, so its flops overstate the arithmetic done (benchmarks/RESULTS.md).
2. The measured rate of ``jq.simulate_batch`` at that batch, hence the achieved GFLOP/s.
3. Two ceilings measured in the same run, each split over the same JAX CPU devices: a large
   matrix product (the machine's peak through XLA/Eigen) and an elementwise kernel of chained
   multiply-adds in one fusion (the best XLA's loop code reaches on arithmetic like ours).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

CHAIN = 128  # multiply-adds per element in the elementwise ceiling (256 flops, compute bound)


def _cost(compiled) -> dict[str, float]:
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return {k: float(cost.get(k, 0.0)) for k in ("flops", "transcendentals", "bytes accessed")}


def _best(fn, repeats: int) -> float:
    import jax

    jax.block_until_ready(fn())
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - start)
    return best


def step_cost(size: int, dtype: str) -> dict[str, dict[str, float]]:
    """Cost analysis per sample of one RK4 step with its metrics update ("step"), and of its
    parts: one evaluation of the closed-loop vector field and one metrics update."""
    import jax
    import jax.numpy as jnp

    import jaxquad as jq
    from jaxquad.model import closed_loop
    from jaxquad.sim import layout, metrics, rollout

    horizon = jq.Horizon(2.0, 1e-3)
    params, axes = _common.monte_carlo_batch(size, dtype)
    n = horizon.n_steps
    with jax.numpy_rank_promotion("allow"):
        p = layout.to_batch_minor(params, axes)
        carry = rollout._initial_carry(p, horizon, (size,))
        flat = rollout._flat(p, (size,))
        x, acc, _, inputs = carry
        state = flat.unravel(x)
        _, out = closed_loop.field(state, inputs[0], p)
        parts = {
            "step": (lambda p, c: rollout._step(p, horizon, c, jnp.asarray(0)), (p, carry)),
            "vector field": (lambda p, x, u: closed_loop.field(flat.unravel(x), u, p), (p, x, inputs[0])),
            "metrics update": (
                lambda p, a, s, o: metrics.update(a, jnp.asarray(0), s, o, p, n, horizon.dt),
                (p, acc, state, out),
            ),
        }
        return {
            name: {k: v / size for k, v in _cost(jax.jit(f).lower(*a).compile()).items()}
            for name, (f, a) in parts.items()
        }


def matmul_ceiling(n: int, dtype: str, repeats: int) -> float:
    """GFLOP/s of one (n, n) @ (n, n) product per device, all devices at once."""
    import jax
    import jax.numpy as jnp
    from jax.sharding import NamedSharding, PartitionSpec

    mesh = jax.make_mesh((len(jax.devices()),), ("d",))
    shape = (len(jax.devices()), n, n)
    a = jax.device_put(jnp.ones(shape, dtype) * 0.5, NamedSharding(mesh, PartitionSpec("d")))
    f = jax.jit(lambda x: jnp.einsum("bij,bjk->bik", x, x))
    return 2.0 * n**3 * shape[0] / _best(lambda: f(a), repeats) / 1e9


def fma_ceiling(elements: int, dtype: str, chains: int, repeats: int) -> tuple[float, float]:
    """(GFLOP/s, XLA-counted flops per element) of CHAIN multiply-adds y = y * a + b per element in
    one fusion, as ``chains`` independent chains (1: each waits for the last; 8: room for the
    instruction-level parallelism that the closed loop's many independent rows have)."""
    import jax
    import jax.numpy as jnp
    from jax.sharding import NamedSharding, PartitionSpec

    mesh = jax.make_mesh((len(jax.devices()),), ("d",))
    x = jax.device_put(jnp.linspace(0.0, 1.0, elements, dtype=dtype), NamedSharding(mesh, PartitionSpec("d")))

    def chain(x):
        ys = [x + jnp.asarray(j, dtype) for j in range(chains)]
        for i in range(CHAIN // chains):
            ys = [
                y * jnp.asarray(0.999 - 1e-4 * j, dtype) + jnp.asarray(1e-3 * (i + 1), dtype) for j, y in enumerate(ys)
            ]
        return sum(ys[1:], ys[0])

    f = jax.jit(chain)
    counted = _cost(f.lower(x).compile())["flops"] * len(jax.devices()) / elements  # the analysis is per device
    return 2.0 * CHAIN * elements / _best(lambda: f(x), repeats) / 1e9, counted


def main() -> None:
    parser = _common.parser(__doc__, "0.5 s horizon and smaller ceilings", smoke="batch 8, T = 0.05 s, tiny ceilings")
    parser.add_argument("--batch", type=int, default=4096)
    args = parser.parse_args()
    _common.start(args)

    import jax

    import jaxquad as jq

    if args.smoke:
        args.batch = 8
    horizon = jq.Horizon(_common.SMOKE_T if args.smoke else 0.5 if args.quick else 2.0, 1e-3)
    n_matmul, n_fma = (64, 1 << 12) if args.smoke else (1024, 1 << 20) if args.quick else (2048, 1 << 22)
    print(f"# fast path at batch {args.batch}, T = {horizon.T} s; ceilings: {len(jax.devices())} devices at once")
    costs, rows, ceilings = [], [], []
    for dtype in ("float32", "float64"):
        parts = step_cost(args.batch, dtype)
        for name, cost in parts.items():
            costs.append([dtype, name, *(f"{cost[k]:.0f}" for k in ("flops", "transcendentals", "bytes accessed"))])
        params, axes = _common.monte_carlo_batch(args.batch, dtype)
        _, run, _ = _common.timed(lambda p=params, a=axes: jq.simulate_batch(p, a, horizon), args.repeats)
        rate = args.batch * horizon.n_steps / run
        matmul = matmul_ceiling(n_matmul, dtype, args.repeats)
        serial, counted = fma_ceiling(n_fma, dtype, 1, args.repeats)
        parallel, _ = fma_ceiling(n_fma, dtype, 8, args.repeats)
        flops = parts["step"]["flops"]
        achieved = flops * rate / 1e9
        ceilings.append([dtype, f"{matmul:.0f}", f"{serial:.1f}", f"{parallel:.1f}", f"{counted:.0f}"])
        rows.append([dtype, f"{flops:.0f}", f"{rate:.3g}", f"{achieved:.2f}", f"{achieved / parallel:.0%}",
                     f"{parallel * 1e9 / flops:.3g}", f"{flops * 5e6 / 1e9:.1f}"])  # fmt: skip
        print(f"# {dtype} done", flush=True)
    print()
    print("XLA cost analysis per sample-step (flops count every elementwise op, compares and selects included):")
    print(_common.table(["dtype", "part", "flops", "transcendentals", "bytes accessed"], costs))
    print()
    print(f"Ceilings measured in this run ({CHAIN} multiply-adds per element, one fusion):")
    headers = ["dtype", "matmul GFLOP/s", "FMA, 1 chain GFLOP/s", "FMA, 8 chains GFLOP/s", "XLA flops per element"]
    print(_common.table(headers, ceilings))
    print()
    print("Achieved by the fast path against the 8-chain FMA ceiling:")
    headers = ["dtype", "flops per sample-step", "sample-steps/s", "achieved GFLOP/s", "of ceiling",
               "sample-steps/s at ceiling", "GFLOP/s needed for 5e6"]  # fmt: skip
    print(_common.table(headers, rows))


if __name__ == "__main__":
    main()
