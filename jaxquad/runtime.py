"""How JAX runs on this machine: the number of CPU devices and the persistent compilation cache.

:func:`configure` is what every entry point (the ``jaxquad`` command line, the notebooks, the
benchmarks) calls before JAX's first computation. On a CPU, XLA runs a program on one core
unless it is told to split the host into several devices; ``jq.simulate_batch`` splits a batch
over ``jax.local_devices()``, so one device per core uses the whole machine. The cache stores
every compiled program on disk, so a second identical command does not compile again.

Environment:
    XLA_FLAGS with --xla_force_host_platform_device_count   the device count (left as it is)
    JAXQUAD_CACHE_DIR     the cache folder (default: $XDG_CACHE_HOME/jaxquad or ~/.cache/jaxquad;
                          JAX's own JAX_COMPILATION_CACHE_DIR, when set, wins)
    JAXQUAD_NO_CACHE=1    no persistent cache (as ``--no-cache``)
"""

import os
from pathlib import Path

import jax

_FORCE_FLAG = "xla_force_host_platform_device_count"


def cache_dir() -> Path:
    """The persistent compilation cache folder (``JAXQUAD_CACHE_DIR`` or the user's cache directory)."""
    if "JAXQUAD_CACHE_DIR" in os.environ:
        return Path(os.environ["JAXQUAD_CACHE_DIR"]).expanduser()
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "jaxquad"


def configure(devices: int | None = None, cache: bool = True) -> None:
    """Ask for ``devices`` CPU devices (default: one per core, unless ``XLA_FLAGS`` sets the count)
    and turn on the persistent compilation cache unless ``cache`` is False or ``JAXQUAD_NO_CACHE``
    is set. Call before JAX's first computation; a ValueError when it is too late to change the
    device count."""
    if devices is not None and devices < 1:
        raise ValueError(f"--devices {devices}: must be a positive integer")
    from jax._src import xla_bridge

    forced = _FORCE_FLAG in os.environ.get("XLA_FLAGS", "")
    count = devices or (None if forced else os.cpu_count() or 1)
    if count is not None and jax.config.jax_num_cpu_devices != count:
        if xla_bridge.backends_are_initialized():
            if devices is not None:
                raise ValueError(f"--devices {devices}: JAX is already running; set it before the first computation")
        else:
            if forced:
                flags = [f for f in os.environ["XLA_FLAGS"].split() if _FORCE_FLAG not in f]
                os.environ["XLA_FLAGS"] = " ".join(flags)
            jax.config.update("jax_num_cpu_devices", count)
    if cache and os.environ.get("JAXQUAD_NO_CACHE", "") in ("", "0"):
        folder = Path(jax.config.jax_compilation_cache_dir or cache_dir())  # JAX_COMPILATION_CACHE_DIR wins
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError:
            return  # an unwritable cache folder only costs compile time
        jax.config.update("jax_compilation_cache_dir", str(folder))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def describe() -> dict[str, object]:
    """What ran: platform, device count and kind, and the cache folder (None when off)."""
    devices = jax.local_devices()
    return {
        "platform": devices[0].platform,
        "devices": len(devices),
        "device_kind": devices[0].device_kind,
        "processes": jax.process_count(),
        "compilation_cache": jax.config.jax_compilation_cache_dir,
    }
