"""Packaging metadata, the shipped example files and the reported version.

The build itself (sdist and wheel, installed into a fresh venv and smoke-tested) is
``make dist-check`` (tools/dist_check.sh), run by CI (.ci/run).
"""

from __future__ import annotations

import re
import tomllib
from importlib.metadata import version
from pathlib import Path

import pytest

import pwlreduce
from pwlreduce import cli
from pwlreduce.cli.examples import main
from pwlreduce.errors import ParameterError
from pwlreduce.examples import copy_examples, example_names, example_path
from pwlreduce.files.system_file import read_system_file

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def test_project_metadata():
    assert PROJECT["readme"] == "README.md"
    assert PROJECT["license"] == "MIT"
    assert "MIT License" in (ROOT / "LICENSE").read_text()
    assert "the pwlreduce developers" in (ROOT / "LICENSE").read_text()
    assert any(c.startswith("Programming Language :: Python :: 3.11") for c in PROJECT["classifiers"])
    for url in PROJECT.get("urls", {}).values():  # no placeholders
        assert not re.search(r"example\.(com|org)|TODO|XXX|<", url), url
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    for name in ("test", "docs", "dist", "lint"):
        assert all(re.search(r">=\d", req) for req in extras[name]), f"extra {name!r} needs lower bounds"


def test_version_is_the_installed_distributions(capsys):
    assert pwlreduce.__version__ == version("pwlreduce") == PROJECT["version"]
    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"pwlreduce {PROJECT['version']}"


def test_example_files_are_package_data():
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert setuptools["package-data"]["pwlreduce.examples"] == ["*.toml"]
    assert example_names() == ["clearance.toml", "mixed_switch.toml", "quarter_car.toml", "quarter_car_bump.toml"]
    for name in example_names():
        path = example_path(name)
        assert path.is_file() and path.parent.name == "examples"
        assert read_system_file(path).build().n_states >= 3
        link = ROOT / "examples" / name  # the checkout's examples/ links to the package data
        assert link.resolve() == path.resolve()


def test_example_path_rejects_unknown_names():
    with pytest.raises(
        ParameterError,
        match="name must be one of clearance.toml, mixed_switch.toml, quarter_car.toml, quarter_car_bump.toml; got 'nope.toml'",
    ):
        example_path("nope.toml")


def test_copy_examples_and_the_module_command(tmp_path, capsys):
    [copied] = copy_examples(["quarter_car.toml"], tmp_path)
    assert copied == tmp_path / "quarter_car.toml"
    assert copied.read_text() == example_path("quarter_car.toml").read_text()
    assert main([]) == 0
    assert capsys.readouterr().out.split() == example_names()
    assert main(["mixed_switch.toml", "--to", str(tmp_path)]) == 0
    assert (tmp_path / "mixed_switch.toml").is_file()
    assert main(["missing.toml", "--to", str(tmp_path)]) == 2
    assert capsys.readouterr().err.startswith("pwlreduce.examples: error: example_path: name must be one of")
