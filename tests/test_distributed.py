"""``jaxquad sweep --distributed`` as two JAX processes on this machine (a local coordinator,
gloo collectives, one CPU device each): the table is exactly the single-process one, and after
one process is killed mid-sweep the finished chunks are intact and ``--resume`` completes it."""

import signal
import socket
import subprocess
import sys
import time

import pyarrow.parquet as pq
import pytest
from helpers import env_with_devices

from jaxquad.sweep import storage

CONFIG = """
name = "dist"
seed = 5
n_samples = 24
T = 0.2
dtype = "float32"
chunk_size = 1
variants = ["full", "pd"]

[[sample]]
path = "scenario"
dist = "choice"
values = ["A", "B"]

[[sample]]
name = "mass_scale"
path = "plant.m"
mode = "scale"
dist = "uniform"
low = 0.8
high = 1.2
"""


def _port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _sweep(out: str, *extra: str) -> list[str]:
    """The CLI command of the sweep into ``out``."""
    return [sys.executable, "-m", "jaxquad", "sweep", "sweep.toml", "--out", out, "--no-plots", "--no-progress", *extra]


def _start(folder, out: str, *extra: str) -> list[subprocess.Popen]:
    """Both processes of one distributed sweep."""
    port = _port()
    procs = []
    for rank in range(2):
        env = env_with_devices(None, JAX_COORDINATOR_ADDRESS=f"localhost:{port}", JAX_NUM_PROCESSES="2",
                               JAX_PROCESS_ID=str(rank), JAX_COMPILATION_CACHE_DIR=str(folder / "cache"))  # fmt: skip
        command = _sweep(out, "--distributed", "--devices", "1", *extra)
        procs.append(subprocess.Popen(command, cwd=folder, env=env, stderr=subprocess.PIPE, text=True))
    return procs


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("dist")
    (folder / "sweep.toml").write_text(CONFIG)
    env = env_with_devices(None, JAX_COMPILATION_CACHE_DIR=str(folder / "cache"))  # as the two processes: no x64
    subprocess.run(_sweep("single"), cwd=folder, env=env, check=True, capture_output=True, timeout=600)
    return folder


def test_two_processes_give_the_single_process_table(folder):
    procs = _start(folder, "two")
    errors = [p.communicate(timeout=600)[1] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], errors
    metas = storage.chunk_meta(folder / "two")
    assert {m["process"] for m in metas} == {0, 1}  # both did work
    single = pq.read_table(folder / "single" / storage.RESULTS)
    assert pq.read_table(folder / "two" / storage.RESULTS).equals(single)


def test_a_process_killed_mid_sweep_leaves_its_chunks_and_resume_completes(folder):
    procs = _start(folder, "killed")
    chunks = folder / "killed" / storage.CHUNKS
    deadline = time.monotonic() + 300
    while not (chunks.exists() and len(list(chunks.glob("chunk_*.parquet"))) >= 2):
        assert all(p.poll() is None for p in procs) and time.monotonic() < deadline, "ended before two chunks"
        time.sleep(0.005)
    procs[1].send_signal(signal.SIGKILL)
    procs[0].send_signal(signal.SIGKILL)
    for p in procs:
        p.communicate(timeout=60)
    done = storage.done_chunks(folder / "killed")
    assert 2 <= len(done) < 24 and not (folder / "killed" / storage.RESULTS).exists()
    resumed = _start(folder, "killed", "--resume")
    errors = [p.communicate(timeout=600)[1] for p in resumed]
    assert [p.returncode for p in resumed] == [0, 0], errors
    single = pq.read_table(folder / "single" / storage.RESULTS)
    assert pq.read_table(folder / "killed" / storage.RESULTS).equals(single)
