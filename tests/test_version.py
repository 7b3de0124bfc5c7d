"""The version is written once, in ``terl/_version.py`` (re-exported as ``terl.__version__``); the installed metadata reads it
(pyproject's dynamic version) and CITATION.cff must repeat it."""

import re
from importlib.metadata import version
from pathlib import Path

import terl

ROOT = Path(__file__).resolve().parents[1]


def test_installed_metadata_is_the_package_version():
    assert version("terl") == terl.__version__


def test_citation_cff_has_the_package_version():
    text = (ROOT / "CITATION.cff").read_text()
    assert re.search(r"^version: (\S+)$", text, re.M).group(1) == terl.__version__


def test_pyproject_reads_the_version_from_the_package():
    text = (ROOT / "pyproject.toml").read_text()
    assert 'dynamic = ["version"]' in text and 'attr = "terl._version.__version__"' in text
    assert not re.search(r'^version\s*=\s*"', text, re.M)  # no second literal
