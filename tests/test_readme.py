"""Every ```python and ```bash block of README.md runs, at a small size: the horizons and sample
counts shrink by the substitutions below (each must apply, so a block cannot outgrow them
unnoticed), and commands write into a temporary folder. The long tuning commands and the
benchmark scripts, written as indented (unfenced) commands, run at small size in
tests/test_tune.py and tests/test_benchmarks.py."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"^```(python|bash)\n(.*?)^```", re.MULTILINE | re.DOTALL)
BLOCKS = BLOCK.findall((ROOT / "README.md").read_text())
SHORT = "jq.Horizon(0.1, 1e-3)"
# python: the 20 s defaults and sizes, spelled out small
PYTHON_SMALL = {
    "jq.simulate_metrics(params)": f"jq.simulate_metrics(params, {SHORT})",
    "jq.Horizon(20.0, 1e-3)": SHORT,
    "jq.simulate_batch(batch, in_axes)": f"jq.simulate_batch(batch, in_axes, {SHORT})",
    "jq.simulate_batch(p, in_axes)": f"jq.simulate_batch(p, in_axes, {SHORT})",
    '{"n_samples": 16, "T": 2.0}': '{"n_samples": 2, "T": 0.1}',
}
# bash: options appended per command (the sweep keeps its config's 20 s horizon, with 2 samples)
BASH_SMALL = {
    "jaxquad sweep": "--smoke --n 2 --no-plots --no-progress",
    "jaxquad simulate": "--T 0.05",
}


def _env(tmp_path: Path) -> dict:
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    env.pop("JAX_ENABLE_X64", None)  # as a user's shell: 64-bit mode off unless a block turns it on
    return env


def test_readme_has_python_and_bash_blocks_and_every_substitution_applies():
    kinds = [kind for kind, _ in BLOCKS]
    assert kinds.count("python") >= 2 and kinds.count("bash") >= 2
    python = "".join(code for kind, code in BLOCKS if kind == "python")
    assert [old for old in PYTHON_SMALL if old not in python] == []
    bash = "".join(code for kind, code in BLOCKS if kind == "bash")
    assert [command for command in BASH_SMALL if command not in bash] == []


def _small_python(code: str) -> str:
    for old, new in PYTHON_SMALL.items():
        code = code.replace(old, new)
    return code.replace('"out/', '"OUT/')


def _small_command(line: str, out: Path) -> str:
    line = re.sub(r"^python ", f"{sys.executable} ", line)
    line = re.sub(r"--out out/", f"--out {out}/", line)
    return next((f"{line} {extra}" for command, extra in BASH_SMALL.items() if line.startswith(command)), line)


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(BLOCKS)), ids=[f"{kind}{i}" for i, (kind, _) in enumerate(BLOCKS)])
def test_readme_block_runs_at_small_size(index, tmp_path):
    kind, code = BLOCKS[index]
    if kind == "python":
        commands = [[sys.executable, "-c", _small_python(code).replace("OUT/", f"{tmp_path}/")]]
    else:
        lines = [line for line in code.splitlines() if line.strip() and not line.startswith("#")]
        commands = [["bash", "-c", _small_command(line, tmp_path)] for line in lines]
    for command in commands:
        result = subprocess.run(command, cwd=ROOT, env=_env(tmp_path), capture_output=True, text=True, timeout=600)
        assert result.returncode == 0, f"{command[-1][:300]}\n{result.stdout[-1500:]}\n{result.stderr[-3000:]}"
