"""A library leaves its host's process alone: no working folder changed, no environment
variable set, no matplotlib backend chosen for it, no exit that skips the host's finalizers."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PROJECT = Path(__file__).resolve().parents[1]
PACKAGE = PROJECT / "atnp_sumo"


def _calls(path: Path, skip: frozenset[str] = frozenset()) -> set[str]:
    """Dotted names of every call and every assignment target in a file
    (``os.chdir``, ``os.environ.setdefault``, ``os.environ[...]`` as ``os.environ[]``), the
    bodies of the functions named in ``skip`` left out."""

    def dotted(node) -> str:
        if isinstance(node, ast.Name):
            return node.id
        if isinstance(node, ast.Attribute):
            return f"{dotted(node.value)}.{node.attr}"
        if isinstance(node, ast.Subscript):
            return f"{dotted(node.value)}[]"
        return "?"

    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef) and node.name in skip:
            node.body = []
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            found.add(dotted(node.func))
        elif isinstance(node, ast.Assign | ast.AugAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            found |= {dotted(t) for t in targets}
    return found


#: what changes the host's process, and what to do instead
FORBIDDEN = {
    "os.chdir": "pass cwd= to the child",
    "os.environ[]": "pass env= to the child",
    "os.environ.setdefault": "pass env= to the child",
    "os.environ.update": "pass env= to the child",
    "os.putenv": "pass env= to the child",
    "matplotlib.use": "draw on a Figure with a canvas of its own",
    "os._exit": "return the exit code; sys.exit runs the finalizers",
}

#: functions that only ever run in a process of their own, forked for a run: there, becoming
#: what ``python -m atnp_sumo.run`` would be (its folder, its environment) is the job
CHILD_ONLY = {"atnp_sumo/experiments/sweep_launch.py": frozenset({"_child"})}
#: functions that set a variable only for the length of one import and remove it after, the
#: environment as it was (tests/test_numpy_pin.py checks the host's environment after it)
FOR_ONE_IMPORT = {"atnp_sumo/numpy_pin.py": frozenset({"pin_numpy"})}


def test_the_scanner_sees_calls_and_assignments(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("import os\nos.chdir('x')\nos.environ['A'] = '1'\n"
                     "def f():\n    os.environ.setdefault('B', '2')\n")
    assert {"os.chdir", "os.environ[]", "os.environ.setdefault"} <= _calls(probe)
    assert "os.environ.setdefault" not in _calls(probe, frozenset({"f"}))
    assert "os.chdir" in _calls(probe, frozenset({"f"}))  # only f's body is left out


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")),
                         ids=lambda p: str(p.relative_to(PROJECT)))
def test_no_module_changes_the_host_process(path):
    name = path.relative_to(PROJECT).as_posix()
    skip = CHILD_ONLY.get(name, frozenset()) | FOR_ONE_IMPORT.get(name, frozenset())
    wrong = {name: FORBIDDEN[name] for name in _calls(path, skip) if name in FORBIDDEN}
    assert not wrong, f"{path.relative_to(PROJECT)}: {wrong}"


def test_drawing_a_figure_chooses_no_backend_and_leaves_pyplot_unloaded(tmp_path):
    code = f"""
import sys
import numpy as np
from atnp_sumo.output.plots import plot_comparison
plot_comparison({str(tmp_path / "c.png")!r}, {{"air": (np.array([10.0, 20.0]),
                np.array([100.0, 200.0])), "ground": (np.array([30.0]), np.array([300.0]))}},
                title="t")
import matplotlib
assert "matplotlib.pyplot" not in sys.modules, "pyplot was imported"
# the host's choice (here none: rcParams still holds matplotlib's 'auto' sentinel) stands
assert matplotlib.rcParams._get("backend") is matplotlib.rcsetup._auto_backend_sentinel
print(open({str(tmp_path / "c.png")!r}, "rb").read(8) == b"\\x89PNG\\r\\n\\x1a\\n")
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, cwd=PROJECT, env={"PATH": "/usr/bin:/bin",
                                                         "PYTHONPATH": str(PROJECT)})
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "True"
