"""The suite's quicker XLA settings (conftest.py), in a module of their own so that conftest.py
can read them before JAX starts.

* no MLIR fusion emitters and backend optimisation level 0: LLVM's share of a compile falls
  three to four times;
* no ``reshape-mover``: on the closed loop's programs it and the algebraic simplifier undo each
  other's rewrites, so XLA's simplification pipeline never reaches its fixed point and runs to
  its iteration limit (25 rounds, then 16 more after scatter expansion, where 7 and 1 suffice
  without it); that cuts the HLO passes of a 4-sample float64 gradient program about three
  times (XLA's own pass timings) and its whole compile by about a quarter.
"""

FAST_COMPILE = [
    "--xla_cpu_use_fusion_emitters=false",
    "--xla_backend_optimization_level=0",
    "--xla_disable_hlo_passes=reshape-mover",
]
