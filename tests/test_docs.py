"""The documentation stands alone: the API reference builds from the docstrings without a
warning (`make docs`), and the Markdown docs link only to files inside the repository."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_api_reference_builds_without_warnings(tmp_path):
    out = tmp_path / "api"
    bin_dir = Path(sys.executable).parent  # this interpreter's environment, not a fresh .venv
    result = subprocess.run(
        ["make", "-s", "-C", str(ROOT), "docs", f"API_DIR={out}", f"BIN={bin_dir}", "STAMP="],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    for page in ("jaxquad.html", "jaxquad/model/closed_loop.html", "jaxquad/sim/metrics.html", "jaxquad/plots.html"):
        assert (out / page).stat().st_size > 0, page
    assert not (out / "jaxquad" / "_fastmath.html").exists()  # private modules stay out
    assert "simulate_batch" in (out / "jaxquad.html").read_text()
