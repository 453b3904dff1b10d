"""Package metadata: the version, the typing marker and the licence."""

import re
import tomllib
from importlib.metadata import metadata
from pathlib import Path

import jaxquad as jq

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
