"""Packaging: ``python -m encircle``, the SPDX licence, the typed marker, the citation file."""

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import encircle

ROOT = Path(__file__).resolve().parents[1]


def test_python_dash_m_runs_the_cli():
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    out = subprocess.run([sys.executable, "-m", "encircle", "--version"], capture_output=True,
                         text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert encircle.__version__ in out.stdout


def test_python_dash_m_bad_command_is_one_line_exit_2():
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    out = subprocess.run([sys.executable, "-m", "encircle", "no-such-command"],
                         capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr


def test_license_is_an_spdx_string_shipped_with_the_package():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    proj = meta["project"]
    assert proj["license"] == "BSD-3-Clause"
    assert proj["license-files"] == ["LICENSE"]
    assert "BSD 3-Clause" in (ROOT / "LICENSE").read_text()
    assert "py.typed" in meta["tool"]["setuptools"]["package-data"]["encircle"]
    assert (ROOT / "src" / "encircle" / "py.typed").exists()


def test_citation_names_the_version_and_the_paper():
    text = (ROOT / "CITATION.cff").read_text()
    assert "cff-version: 1.2.0" in text
    assert f"version: {encircle.__version__}" in text
    assert "A Generic Formation Controller and State Observer for Multiple Unmanned Systems" in text
    for name in ("Dutta", "Qian", "Sun", "Pack"):
        assert f"family-names: {name}" in text


def test_changelog_has_unreleased_and_current_version():
    text = (ROOT / "CHANGELOG.md").read_text()
    assert "## [Unreleased]" in text
    assert f"## [{encircle.__version__}]" in text
