"""The documentation stands alone: the API reference builds from the docstrings without a
warning (`make docs`), and the Markdown docs link only to files inside the repository."""

import re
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


SHIPPED_DOCS = ["README.md", "FINDINGS.md", *sorted(p.relative_to(ROOT).as_posix() for p in ROOT.glob("docs/*.md"))]
SHIPPED_DOCS += sorted(p.relative_to(ROOT).as_posix() for p in ROOT.glob("benchmarks/*.md"))
INTERNAL = re.compile(r"\.\./shared|SPEC\.md|SPEC Section|\bissue[ -]?\d", re.IGNORECASE)
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _anchors(path: Path) -> set[str]:
    """GitHub's heading anchors of a Markdown file."""
    out = set()
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            text = line.lstrip("#").strip().lower()
            out.add(re.sub(r"[^\w\- ]", "", text).replace(" ", "-"))
    return out


@pytest.mark.parametrize("name", SHIPPED_DOCS)
def test_docs_name_no_internal_material_and_every_link_resolves(name):
    path = ROOT / name
    text = path.read_text()
    assert not [m.group(0) for m in INTERNAL.finditer(text)], "internal references left"
    for target in LINK.findall(text):
        if target.startswith(("http://", "https://", "mailto:")):
            continue
        file, _, anchor = target.partition("#")
        linked = (path.parent / file).resolve() if file else path
        assert linked.exists(), f"{name}: broken link {target}"
        if anchor and linked.suffix == ".md":
            assert anchor in _anchors(linked), f"{name}: no heading for {target}"


def test_model_doc_numbers_its_sections_in_the_agreed_order():
    # code cites "docs/model.md §N"; the numbers must not move
    headings = re.findall(r"^## (\d+)\. (.+)$", (ROOT / "docs" / "model.md").read_text(), re.MULTILINE)
    assert headings == [
        ("1", "Plant"),
        ("2", "Reference"),
        ("3", "Disturbances"),
        ("4", "Position loop"),
        ("5", "Attitude loop"),
        ("6", "Controller parameters and presets"),
        ("7", "Initial state and integration"),
        ("8", "Metrics"),
        ("9", "Files"),
    ]


SOURCES = sorted(
    p.relative_to(ROOT).as_posix()
    for pattern in (
        "jaxquad/**/*.py",
        "notebooks/*.ipynb",
        "sweeps/*.toml",
        "tuning/*.toml",
        "attacks/*.toml",
        "gains/*.toml",
    )
    for p in ROOT.glob(pattern)
)
CITATION = re.compile(r"SPEC\.md|SPEC Section|SPEC §|SPEC:|\b[Ii]ssues? \d")


@pytest.mark.parametrize("name", SOURCES)
def test_code_configs_and_notebooks_cite_the_model_doc_not_internal_material(name):
    # docstrings, help texts, notebooks and configs cite "docs/model.md §N"
    assert not CITATION.findall((ROOT / name).read_text()), name
