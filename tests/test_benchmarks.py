"""Every benchmark script's ``main()`` runs at a tiny size (``--smoke``: horizons of 0.05 s, a
few samples), so none can rot; the numbers at that size mean nothing and no timing is checked.
Each script is a group of its own (conftest.py), so the pytest-xdist workers share them out."""

import subprocess
import sys
from pathlib import Path

import pytest
from helpers import env_with_devices

ROOT = Path(__file__).resolve().parents[1]
SMOKED = ["attack_vs_random", "compare", "compile_times", "gradient_cost", "gradient_profile", "roofline",
          "throughput", "tune_adaptation", "tune_adversarial", "tune_estimators", "tune_failures", "tune_landscape",
          "tune_methods"]  # fmt: skip
# One CPU device, as every process of the suite (conftest.py): on a CPU each device compiles its own
# copy of a program, which would double the compile time of a smoke run.


def test_every_benchmark_script_is_run_here():
    scripts = {p.stem for p in (ROOT / "benchmarks").glob("*.py") if "def main(" in p.read_text()}
    assert scripts == set(SMOKED)


@pytest.mark.slow
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xdist_group(f"benchmark {n}")) for n in SMOKED])
def test_benchmark_runs_at_a_tiny_size(name, tmp_path):
    run = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / f"{name}.py"), "--smoke"],
        cwd=ROOT, env=env_with_devices(1, TMPDIR=str(tmp_path)), capture_output=True, text=True,
        timeout=900,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-4000:]
