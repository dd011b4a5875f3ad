import atnp_sumo  # noqa: F401, I001  first: it pins numpy to its baseline loops (see its __init__)
from pathlib import Path

import pytest

PROJECT = Path(__file__).resolve().parents[1]


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False,
                     help="also run the slow scenario tests")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --runslow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def project_dir() -> Path:
    return PROJECT


@pytest.fixture(scope="session")
def xsd_errors():
    """``xsd_errors(path, "tripinfo_file.xsd") -> list of errors`` against SUMO's local XSDs
    (the eclipse-sumo package), with no network access."""
    xmlschema = pytest.importorskip("xmlschema")
    from atnp_sumo.sumo.binaries import xsd_dir

    cache = {}

    def check(path, schema_name):
        if schema_name not in cache:
            cache[schema_name] = xmlschema.XMLSchema(str(xsd_dir() / schema_name),
                                                     allow="sandbox")
        return [str(e).splitlines()[0] for e in cache[schema_name].iter_errors(str(path))]

    return check


def run_cli(module: str, *args, timeout: float = 600.0):
    """Run ``python -m atnp_sumo.<module> args...`` as a user would; returns CompletedProcess."""
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", f"atnp_sumo.{module}", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=PROJECT)


@pytest.fixture(scope="session")
def cli():
    return run_cli
