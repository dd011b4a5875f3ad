"""The SUMO release the project is pinned to, and the quirks of it the tests rely on
(tests/sumo_release.py): each must still hold for the installed SUMO."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
import sumo_release

from atnp_sumo.sumo import release

PROJECT = Path(__file__).resolve().parents[2]


def test_every_sumo_package_is_pinned_to_the_release_and_installed_at_it():
    assert release.SUPPORTED == sumo_release.RELEASE
    deps = tomllib.loads((PROJECT / "pyproject.toml").read_text())["project"]["dependencies"]
    for name in release.PACKAGES:
        assert f"{name}=={sumo_release.RELEASE}" in deps, name
    assert release.installed_versions() == dict.fromkeys(release.PACKAGES,
                                                         sumo_release.RELEASE)
    assert release.release_warning() is None


def test_mixed_releases_are_one_line_and_absent_packages_are_not_counted():
    same = dict.fromkeys(release.PACKAGES, "1.28.0")
    assert release.mismatch(same) is None
    assert release.mismatch({**same, "sumolib": None}) is None
    line = release.mismatch({**same, "eclipse-sumo": "1.29.0"})
    assert line.startswith("warning: ") and "\n" not in line
    assert "eclipse-sumo 1.29.0" in line and "libsumo 1.28.0" in line
    assert "1.28.0" in line.split(";")[1]  # what to install


def test_the_run_command_warns_at_start_up_when_the_releases_differ(monkeypatch, capsys):
    from atnp_sumo import run_command

    line = release.mismatch({**dict.fromkeys(release.PACKAGES, "1.28.0"),
                             "eclipse-sumo": "1.29.0"})
    monkeypatch.setattr(release, "release_warning", lambda: line)
    assert run_command.main([str(PROJECT / "scenarios" / "nowhere")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0] == line and err[1].startswith("error: ")


def test_the_undeclared_attributes_are_still_undeclared():
    xmlschema = pytest.importorskip("xmlschema")
    from atnp_sumo.sumo.binaries import xsd_dir

    for schema_name, element, attribute in sumo_release.UNDECLARED_ATTRIBUTES:
        schema = xmlschema.XMLSchema(str(xsd_dir() / schema_name), allow="sandbox")
        found = [e for e in schema.iter_components(xmlschema.XsdElement)
                 if e.local_name == element]
        assert found, (schema_name, element)
        for declared in found:
            assert attribute not in declared.attributes, (
                f"{schema_name} now declares {element}@{attribute}: drop the workaround")


def test_the_schemas_that_did_not_load_still_do_not():
    xmlschema = pytest.importorskip("xmlschema")
    from atnp_sumo.sumo.binaries import xsd_dir

    for schema_name in sumo_release.SCHEMAS_THAT_DO_NOT_LOAD:
        with pytest.raises(xmlschema.XMLSchemaException):
            xmlschema.XMLSchema(str(xsd_dir() / schema_name), allow="sandbox")
