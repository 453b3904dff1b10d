"""Package metadata: the version, the typing marker and the licence; the package list; the
shipped configs, by name, from an installed wheel."""

import re
import subprocess
import sys
import tomllib
import zipfile
from importlib.metadata import metadata
from pathlib import Path

import pytest

import jaxquad as jq
from jaxquad import configs

ROOT = Path(__file__).resolve().parents[1]


def test_version_is_the_installed_distributions():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert jq.__version__ == project["version"]
    assert re.fullmatch(r"\d+\.\d+\.\d+\S*", jq.__version__)


def test_typing_marker_and_licence_ship_with_the_package():
    assert (Path(jq.__file__).parent / "py.typed").is_file()
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT"  # an SPDX expression, not the deprecated table
    assert "MIT License" in (ROOT / "LICENSE").read_text()
    assert metadata("jaxquad")["License-Expression"] == "MIT"


def test_every_subpackage_is_listed_for_the_wheel():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "jaxquad").rglob("__init__.py")}
    assert found | {f"jaxquad.configs.{kind}" for kind in configs.KINDS} == listed


def test_shipped_names_resolve_and_paths_pass_through(tmp_path):
    assert configs.resolve("sweeps", "default") == configs.folder("sweeps") / "default.toml"
    assert configs.resolve("gains", "recommended") == configs.folder("gains") / "recommended.toml"
    assert "robust" in configs.names("tuning") and "default" in configs.names("attacks")
    given = tmp_path / "default"  # an existing file wins over the shipped name
    given.write_text("")
    assert configs.resolve("sweeps", given) == given
    with pytest.raises(ValueError, match="no shipped sweep config of that name .*shipped: ablation"):
        configs.resolve("sweeps", "nosuch")


def _run(args, cwd, timeout=300):
    result = subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert result.returncode == 0, (args, result.stdout[-2000:], result.stderr[-3000:])
    return result.stdout


@pytest.mark.slow
def test_a_wheel_installed_outside_the_repository_runs_shipped_configs_by_name(tmp_path):
    # The wheel is built from the tree; the fresh venv gets the wheel alone (--no-deps) and sees the
    # dependencies through a path entry to this environment's site-packages (no editable finder:
    # its .pth files are not processed), so nothing is downloaded and jaxquad comes from the wheel.
    # About 30 s on 2 cores (build, install, `jaxquad list`, `jaxquad sweep default --smoke` on 2
    # samples by shipped names), so it runs in make test.
    wheels = tmp_path / "wheels"
    pip = [sys.executable, "-m", "pip"]
    _run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-q", str(ROOT), "-w", str(wheels)], tmp_path)
    (wheel,) = wheels.glob("jaxquad-*.whl")
    shipped = {n for n in zipfile.ZipFile(wheel).namelist() if n.endswith(".toml")}
    for kind in configs.KINDS:
        expected = {f"jaxquad/configs/{kind}/{p.name}" for p in (ROOT / kind).glob("*.toml")}
        assert expected and expected <= shipped, kind
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp_path)
    python = venv / "bin" / "python"
    site = _run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], tmp_path).strip()
    deps = [p for p in sys.path if p.endswith("site-packages")]
    Path(site, "deps.pth").write_text("\n".join(deps) + "\n")
    _run([*pip, "--python", str(python), "install", "-q", "--no-deps", "--no-index", str(wheel)], tmp_path)
    jaxquad = [str(venv / "bin" / "jaxquad")]
    where = _run([str(python), "-c", "import jaxquad; print(jaxquad.__file__)"], tmp_path)
    assert where.startswith(str(venv)), where
    listing = _run([*jaxquad, "list"], tmp_path)
    assert "recommended" in listing and "robust_slow_adaptation" in listing and str(venv) in listing
    sweep = [
        "sweep",
        "default",
        "--gains",
        "recommended",
        "--smoke",
        "--n",
        "2",
        "--no-plots",
        "--no-progress",
    ]
    _run([*jaxquad, *sweep, "--out", "sweep"], tmp_path)
    assert (tmp_path / "sweep" / "results.parquet").is_file()
