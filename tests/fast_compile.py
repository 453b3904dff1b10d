"""The suite's quicker XLA settings (conftest.py), in a module of their own so that conftest.py
can read them before JAX starts."""

FAST_COMPILE = [
    "--xla_cpu_use_fusion_emitters=false",
    "--xla_backend_optimization_level=0",
    # reshape-mover and the algebraic simplifier undo each other's rewrites, so XLA's simplification
    # pipeline runs to its iteration limit on the closed loop's gradients (benchmarks/RESULTS.md §0h)
    "--xla_disable_hlo_passes=reshape-mover",
]
