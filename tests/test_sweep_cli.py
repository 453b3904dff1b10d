"""``jaxquad sweep`` end to end in subprocesses on 2 (virtual) devices: the run on 2 devices in
chunks of 3 gives the table of one device in chunks of 7 bit for bit, and a run stopped by
Ctrl-C (SIGINT) or ``kill -9`` and resumed ends with exactly the table of an uninterrupted run.
The subprocesses share a persistent compilation cache, so only the first compiles."""

import signal
import subprocess
import sys
import time

import jax
import pyarrow.parquet as pq
import pytest
from helpers import env_with_devices

from jaxquad.sweep import load_config, storage
from jaxquad.sweep.runner import run_sweep

# 34 chunks of 3 samples x 5 variants (the last one padded); every 5th sample blows up
CONFIG = """
name = "cli"
seed = 11
n_samples = 100
T = 0.5
dtype = "float64"
chunk_size = 3
variants = ["full", "no_do", "no_aux", "no_adapt", "pd"]

[[sample]]
path = "scenario"
dist = "grid"
values = ["A", "B"]

[[sample]]
name = "lam_scale"
path = "gains.attitude.lam"
mode = "scale"
dist = "grid"
values = [1.0, 1.0, 1.0, 1.0, 5000.0]

[[sample]]
name = "mass_scale"
path = "plant.m"
mode = "scale"
dist = "uniform"
low = 0.8
high = 1.2
"""


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cli")
    (folder / "sweep.toml").write_text(CONFIG)
    return folder


def _env(workdir):
    return env_with_devices(
        2, JAX_COMPILATION_CACHE_DIR=str(workdir / "jax_cache"), JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0"
    )


def _sweep(workdir, *args):
    command = [sys.executable, "-m", "jaxquad", "sweep", "sweep.toml", "--no-plots", *args]
    return subprocess.run(command, cwd=workdir, env=_env(workdir), capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def uninterrupted(workdir):
    run = _sweep(workdir, "--out", "whole")
    assert run.returncode == 0, run.stderr
    assert "100/100" in run.stderr and "sample-steps/s" in run.stderr  # the progress bar
    return pq.read_table(workdir / "whole" / storage.RESULTS)


def _interrupt(workdir, out: str, sig: int) -> subprocess.CompletedProcess:
    """Start a sweep, send ``sig`` once its first chunk file exists, wait for it to stop."""
    # the child restores Python's SIGINT handler itself: a shell starts background jobs (CI
    # runners, `make test &`) with SIGINT ignored, and Python then never raises KeyboardInterrupt
    restore = "import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
    restore += "sys.argv = ['jaxquad', *sys.argv[1:]]; runpy.run_module('jaxquad', run_name='__main__')"
    command = [sys.executable, "-c", restore, "sweep", "sweep.toml", "--no-plots", "--out", out]
    proc = subprocess.Popen(command, cwd=workdir, env=_env(workdir), stderr=subprocess.PIPE, text=True)
    chunks = workdir / out / storage.CHUNKS
    deadline = time.monotonic() + 300
    while not (chunks.exists() and any(chunks.glob("chunk_*.parquet"))):
        assert proc.poll() is None and time.monotonic() < deadline, "the sweep ended before its first chunk"
        time.sleep(0.005)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=300)
    return subprocess.CompletedProcess(command, proc.returncode, "", err)


def test_sharded_run_on_2_devices_agrees_with_one_device(workdir, uninterrupted):
    metas = storage.chunk_meta(workdir / "whole")
    assert len(metas) == 34 and all(m["devices"] == 2 for m in metas)
    assert len(jax.devices()) == 1
    config = load_config(workdir / "sweep.toml")
    run_sweep(config.model_copy(update={"chunk_size": 7}), workdir / "one", progress=False)
    one = pq.read_table(workdir / "one" / storage.RESULTS)
    assert one.column_names == uninterrupted.column_names and one.num_rows == 500
    assert one.equals(uninterrupted)  # every value bit for bit, whatever the chunk size and device count


def test_ctrl_c_then_resume_gives_exactly_the_uninterrupted_table(workdir, uninterrupted):
    stopped = _interrupt(workdir, "sigint", signal.SIGINT)
    assert stopped.returncode == 130, stopped.stderr
    assert "interrupted" in stopped.stderr and "--resume" in stopped.stderr
    assert 0 < len(storage.done_chunks(workdir / "sigint")) < 34
    assert not (workdir / "sigint" / storage.RESULTS).exists()
    resumed = _sweep(workdir, "--out", "sigint", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert pq.read_table(workdir / "sigint" / storage.RESULTS).equals(uninterrupted)


def test_kill_9_then_resume_gives_exactly_the_uninterrupted_table(workdir, uninterrupted):
    killed = _interrupt(workdir, "killed", signal.SIGKILL)
    assert killed.returncode == -signal.SIGKILL
    done = storage.done_chunks(workdir / "killed")
    assert 0 < len(done) < 34
    stale = workdir / "killed" / storage.CHUNKS / f".chunk_{max(done) + 1:06d}.parquet.4242.tmp"
    stale.write_bytes(b"PAR1 half a file")  # what a kill in the middle of a write leaves
    again = _sweep(workdir, "--out", "killed")
    assert again.returncode == 2 and "holds a sweep: pass --resume" in again.stderr
    changed = _sweep(workdir, "--out", "killed", "--resume", "--seed", "12")
    assert changed.returncode == 2 and "the config changed" in changed.stderr
    assert len(changed.stderr.strip().splitlines()) == 1
    resumed = _sweep(workdir, "--out", "killed", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert not stale.exists()
    assert pq.read_table(workdir / "killed" / storage.RESULTS).equals(uninterrupted)
