"""The suite's quicker XLA settings (conftest.py), in a module of their own so that conftest.py
can read them before JAX starts."""

FAST_COMPILE = ["--xla_cpu_use_fusion_emitters=false", "--xla_backend_optimization_level=0"]
