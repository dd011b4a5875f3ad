"""The package layout: each subpackage imports only the packages below it (as each package's
docstring says), and the public entry points are where users' scripts expect them."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "atnp_sumo"
#: the core modules, and the package's own metadata (``__version__``, ``__file__``)
CORE = {"errors", "files", "lifetime", "config", "provenance", "numpy_pin", "threads",
        "__version__"}
COMMANDS = {"run", "run_command", "scenario", "sweep", "report", "plot", "replay", "build",
            "reproduce", "api", "__init__"}
#: the top-level names of SUMO's Python packages, which only atnp_sumo.sumo may import
SUMO_PACKAGES = {"libsumo", "traci", "sumolib", "sumo", "sumo_data"}
#: package -> the packages it may import (besides itself)
ALLOWED = {
    "core": {"core"},
    "maps": {"core"},
    "air": {"core"},
    "control": {"core", "air"},
    "output": {"core"},
    "sumo": {"core", "maps", "output"},
    "runs": {"core", "maps", "air", "control", "output", "sumo"},
    "experiments": {"core", "maps", "air", "control", "output", "sumo", "runs"},
    "env": {"core", "maps", "air", "control", "output", "sumo", "runs", "experiments",
            "commands"},
}


def package_of(module: str) -> str:
    """``atnp_sumo.air.sim`` -> ``air``; a core module -> ``core``; a command -> ``commands``."""
    parts = module.split(".")
    if len(parts) == 1:
        return "commands"  # the package itself: its lazy API names
    head = parts[1]
    if head in CORE:
        return "core"
    if head in COMMANDS:
        return "commands"
    return head


def imported_modules(path: Path) -> set[str]:
    """Every ``atnp_sumo`` module a file imports, at the top or inside a function, resolving
    ``from atnp_sumo.x import y`` to ``atnp_sumo.x.y`` when ``y`` is a module."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {"atnp_sumo.__version__" if a.name == "atnp_sumo" else a.name
                      for a in node.names if a.name.split(".")[0] == "atnp_sumo"}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.split(".")[0] != "atnp_sumo":
                continue
            for alias in node.names:
                sub = node.module + "." + alias.name
                if sub == "atnp_sumo.__version__":
                    found.add(sub)
                    continue
                as_path = PACKAGE.parent / sub.replace(".", "/")
                found.add(sub if as_path.with_suffix(".py").is_file() or as_path.is_dir()
                          else node.module)
    return found


def source_modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield ".".join(parts), path


def test_the_layout_test_sees_every_package():
    packages = {package_of(name) for name, _ in source_modules()}
    assert packages == set(ALLOWED) | {"commands"}, "a new package needs a row in ALLOWED"


def test_package_classification():
    assert package_of("atnp_sumo.air.sim") == "air"
    assert package_of("atnp_sumo.config") == "core"
    assert package_of("atnp_sumo.sweep") == "commands"
    assert package_of("atnp_sumo.experiments.sweep") == "experiments"
    assert package_of("atnp_sumo") == "commands"


def test_the_import_parser_resolves_submodules(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("from atnp_sumo.air import sim\nfrom atnp_sumo.air.world import AirWorld\n"
                     "from atnp_sumo import __version__, run\n"
                     "def f():\n    import atnp_sumo.sumo.session\n")
    assert imported_modules(probe) == {"atnp_sumo.air.sim", "atnp_sumo.air.world",
                                       "atnp_sumo.sumo.session", "atnp_sumo.__version__",
                                       "atnp_sumo.run"}
    assert package_of("atnp_sumo.__version__") == "core"


def layered_modules():
    """The modules of the layered packages (the command lines and the API may use any)."""
    return [(m, p) for m, p in source_modules() if package_of(m) != "commands"]


def test_the_layers_and_the_commands_are_both_there():
    layered = {m for m, _ in layered_modules()}
    commands = {m for m, _ in source_modules()} - layered
    assert "atnp_sumo.air.sim" in layered and "atnp_sumo.sumo.session" in layered
    assert {"atnp_sumo", "atnp_sumo.run", "atnp_sumo.run_command", "atnp_sumo.api"} <= commands


@pytest.mark.parametrize("module,path", layered_modules(), ids=lambda v: str(v))
def test_imports_point_down_the_layers(module, path):
    mine = package_of(module)
    allowed = ALLOWED[mine] | {mine}
    wrong = sorted(m for m in imported_modules(path) if package_of(m) not in allowed)
    assert not wrong, f"{module} ({mine}) imports {wrong}; {mine} may import {sorted(allowed)}"


def imported_top_names(path: Path) -> set[str]:
    """The top-level package of every absolute import in a file, at the top or in a function."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_the_import_scanner_sees_imports_inside_functions(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("import numpy as np\ndef f():\n    import libsumo\n"
                     "    from traci import exceptions\n")
    assert imported_top_names(probe) == {"numpy", "libsumo", "traci"}


@pytest.mark.parametrize("module,path", list(source_modules()), ids=lambda v: str(v))
def test_only_the_sumo_package_touches_sumo(module, path):
    """libsumo, TraCI and sumolib are imported in atnp_sumo.sumo and nowhere else, the command
    lines included, so the rest is tested without SUMO."""
    used = imported_top_names(path) & SUMO_PACKAGES
    if module == "atnp_sumo.sumo" or module.startswith("atnp_sumo.sumo."):
        assert used <= SUMO_PACKAGES
    else:
        assert not used, f"{module} imports {sorted(used)}: only atnp_sumo.sumo may"


def test_every_package_says_what_it_owns_and_may_import():
    for init in PACKAGE.glob("*/__init__.py"):
        doc = ast.get_docstring(ast.parse(init.read_text()))
        assert doc and "May import" in doc, f"{init}: docstring must say what it may import"


@pytest.mark.parametrize("command", ["run", "scenario", "sweep", "report", "plot", "build",
                                     "replay", "reproduce", "config"])
def test_the_command_lines_answer_help(command):
    done = subprocess.run([sys.executable, "-m", f"atnp_sumo.{command}", "--help"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"python -m atnp_sumo.{command}" in done.stdout or command == "config"
    # the descriptions come from docstrings written for Sphinx: no reST markup on the screen
    for markup in ("``", ":mod:", ":func:", ":class:", ":meth:"):
        assert markup not in done.stdout, (command, markup)


def test_help_text_loses_only_the_markup():
    from atnp_sumo.errors import plain_text

    assert plain_text("see :mod:`atnp_sumo.control.density` and ``--set KEY=VALUE``") == \
        "see atnp_sumo.control.density and --set KEY=VALUE"
    assert plain_text(":func:`~atnp_sumo.air.conflicts.swept_pairs`") == \
        "atnp_sumo.air.conflicts.swept_pairs"
    assert plain_text("a `single` backtick stays") == "a `single` backtick stays"


def test_run_is_the_api_whichever_import_comes_first():
    code = """
import atnp_sumo.run_command as cli
from atnp_sumo import load_scenario, run
import atnp_sumo.api
assert run is atnp_sumo.api.run and callable(cli.main)
assert load_scenario is atnp_sumo.api.load_scenario
import atnp_sumo.run as entry  # the entry point: the command's names are read through it
assert entry.main is cli.main and entry.get_parser is cli.get_parser
print("ok")
"""
    for first in ("", "from atnp_sumo import run\n"):
        done = subprocess.run([sys.executable, "-c", first + code], capture_output=True,
                              text=True, timeout=120)
        assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr
