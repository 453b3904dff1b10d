"""Strict JAX for the whole suite: float64 available, no implicit rank or dtype promotion.

One persistent compilation cache serves every process of a run: both pytest-xdist workers, the
subprocesses the tests start (the CLI, the benchmark scripts, a second device count) and the
notebook kernels, which inherit it through the environment. A program compiles once per run
however many processes and jit wrappers build it (most of the suite's time is XLA compiling on
a CPU), and once per checkout while its source and JAX stay the same; the cache key holds the
program, the JAX version and the flags, so a stale entry is never used. Set
JAX_COMPILATION_CACHE_DIR to place it elsewhere.

The suite also compiles with quicker XLA settings (tests/fast_compile.py: no MLIR fusion
emitters, backend optimisation level 0, no reshape-mover pass), which compile the closed loop's
programs three to four times faster (a 64-sample float32 gradient: 3.7 s against 14.1 s on a
2-core EPYC, before the reshape-mover setting took a fifth more off the gradients) and run them
about twice as slowly: the suite's runs are short and its time is almost all compiling. The
benchmarks, the CLI and the notebooks outside the suite keep XLA's defaults; bit-for-bit tests
compare programs compiled alike, and the float32 rounding check runs a user's program at the
defaults (helpers.float32_metrics_at_xla_defaults). JAXQUAD_TEST_XLA_DEFAULTS=1 runs the whole
suite at the defaults.

Every process of the suite runs on one CPU device unless its test asks for more
(helpers.env_with_devices): on a CPU each device compiles its own copy of a program, so the
command line's one device per core would double the compile time of every CLI test and
notebook. Several devices are tested on purpose: test_sweep_cli.py (2), test_gradients.py (2)
and test_distributed.py (2 processes, the command line's own count).
"""

import os
from pathlib import Path

_MIN_TIME, _MIN_SIZE = "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"
CACHE = {
    "JAX_COMPILATION_CACHE_DIR": str(Path(__file__).resolve().parents[1] / ".pytest_cache" / "jax"),
    _MIN_TIME: "0",  # every program, not only those compiling for over a second
    _MIN_SIZE: "0",
}
for _name, _value in CACHE.items():
    os.environ.setdefault(_name, _value)  # for the subprocesses and notebook kernels
from fast_compile import FAST_COMPILE  # noqa: E402

_flags = os.environ.get("XLA_FLAGS", "").split()  # set before JAX starts, inherited
if os.environ.get("JAXQUAD_TEST_XLA_DEFAULTS", "") in ("", "0"):
    _flags += [f for f in FAST_COMPILE if f not in _flags]
if not any("xla_force_host_platform_device_count" in f for f in _flags):
    _flags.append("--xla_force_host_platform_device_count=1")
os.environ["XLA_FLAGS"] = " ".join(_flags)

import jax  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update("jax_numpy_dtype_promotion", "strict")
# and for this process, whose jax may have read the environment before this file set it
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
jax.config.update("jax_persistent_cache_min_compile_time_secs", float(os.environ[_MIN_TIME]))
jax.config.update("jax_persistent_cache_min_entry_size_bytes", int(os.environ[_MIN_SIZE]))


def pytest_collection_modifyitems(items):
    """Under ``--dist loadgroup`` (make test) a test file runs on one worker, so its module fixtures
    are built once, unless a test names a group of its own (``pytest.mark.xdist_group``): the
    benchmark scripts, each in its own group, spread over the workers."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))


@pytest.fixture(scope="session")
def horizon20():
    import jaxquad as jq

    return jq.Horizon(20.0, 1e-3)
