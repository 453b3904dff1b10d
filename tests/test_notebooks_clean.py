"""Notebooks are stored without outputs (nbstripout): what git holds is code and text only.

Strip a notebook before committing it with ``.venv/bin/nbstripout notebooks/NAME.ipynb``.
"""

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).parents[1] / "notebooks").glob("*.ipynb"))
NBSTRIPOUT = Path(sys.executable).with_name("nbstripout")


def _dirty_cells(path: Path) -> list[int]:
    """Indices of the code cells that carry outputs or an execution count."""
    cells = json.loads(path.read_text())["cells"]
    return [i for i, c in enumerate(cells) if c["cell_type"] == "code" and (c["outputs"] or c["execution_count"])]


def _verify(paths: list[Path]) -> subprocess.CompletedProcess:
    return subprocess.run([str(NBSTRIPOUT), "--verify", *map(str, paths)], capture_output=True, text=True)


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 4


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_no_outputs_or_execution_counts(path):
    assert _dirty_cells(path) == [], f"{path.name}: strip it with nbstripout"


def test_nbstripout_verify_passes():
    result = _verify(NOTEBOOKS)
    assert result.returncode == 0, f"nbstripout --verify: {result.stdout}{result.stderr}"


def test_checks_catch_an_executed_notebook(tmp_path):
    """The two checks fail on a copy with an output and an execution count."""
    copy = tmp_path / NOTEBOOKS[0].name
    shutil.copy(NOTEBOOKS[0], copy)
    nb = json.loads(copy.read_text())
    first = next(i for i, c in enumerate(nb["cells"]) if c["cell_type"] == "code")
    nb["cells"][first]["execution_count"] = 1
    nb["cells"][first]["outputs"] = [{"output_type": "stream", "name": "stdout", "text": ["hello\n"]}]
    copy.write_text(json.dumps(nb, indent=1))
    assert _dirty_cells(copy) == [first]
    assert _verify([copy]).returncode != 0


INTERNAL = ("runner", "storage", "report", "variants", "sampling", "loading", "columns")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebooks_use_only_the_public_names(path):
    # the study internals stay out of the notebooks: jaxquad.sweep's exports, the pipelines' run
    code = "\n".join("".join(c["source"]) for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "code")
    used = {m for m in INTERNAL if f"jaxquad.sweep.{m}" in code or f"sweep import {m}" in code}
    assert not used, f"{path.name} imports jaxquad.sweep internals: {sorted(used)}"
    assert not re.findall(r"\w\._[a-z]\w*", code), f"{path.name} uses a private name"
