"""The set-up promises: README commands, CI, and a core that needs no SUMO."""

import os
import re
import subprocess
import sys
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]


def readme_commands() -> list[str]:
    text = (PROJECT / "README.md").read_text()
    setup = text.split("## Set-up", 1)[1].split("\n## ", 1)[0]
    return [line.strip() for line in setup.splitlines() if line.startswith("    ")]


def test_readme_opens_with_the_two_setup_commands():
    commands = readme_commands()
    assert len(commands) == 2
    assert commands[0].endswith("python -m atnp_sumo.run scenarios/nyc")
    assert "pytest" in commands[1] and "[test]" in commands[1]


def test_ci_runs_the_readme_test_command():
    ci = (PROJECT / ".ci" / "run").read_text()
    match = re.search(r'^TEST_COMMAND="(.*)"$', ci, re.MULTILINE)
    assert match and match.group(1) == readme_commands()[1]


def test_the_test_command_runs_every_test_on_every_core():
    words = readme_commands()[1].split("pytest", 1)[1].split()
    assert "--runslow" in words  # the slow tests too: nothing is left out of CI
    assert words[words.index("-n") + 1] == "auto"  # pytest-xdist, one worker per core
    # a file's tests on one worker: its module fixtures (a SUMO run each) are made once
    assert words[words.index("--dist") + 1] == "loadfile"


def test_the_air_core_imports_and_runs_without_sumo():
    # A child process where importing any SUMO module fails and SUMO_HOME is unset.
    code = """
import builtins, sys
real = builtins.__import__
def guarded(name, *args, **kwargs):
    if name.split('.')[0] in {'libsumo', 'traci', 'sumolib', 'sumo'}:
        raise ImportError('no SUMO here: ' + name)
    return real(name, *args, **kwargs)
builtins.__import__ = guarded
import atnp_sumo, atnp_sumo.air.sim, atnp_sumo.runs.airrun, atnp_sumo.air.metrics
import atnp_sumo.control.registry, atnp_sumo.maps.vertiport_map, atnp_sumo.config
import atnp_sumo.output.tripinfo, atnp_sumo.sumo, atnp_sumo.runs.pipeline, atnp_sumo.api
import importlib, pkgutil, atnp_sumo.control  # every controller (the registry loads them lazily)
for module in pkgutil.iter_modules(atnp_sumo.control.__path__, "atnp_sumo.control."):
    importlib.import_module(module.name)
from atnp_sumo import load_scenario, run
result = run(load_scenario("scenarios/nyc"), overrides={"air.agents": 2, "demand.passengers": 4,
             "control.trajectory": "greedy", "control.flight_level": "single"}, sumo=False)
assert result.summary["air"]["passengers_delivered"] == 4
print('ok')
"""
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(PROJECT)}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          cwd=PROJECT)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"


def test_a_greedy_air_run_does_not_load_what_it_does_not_use():
    # The run's fixed cost (issue #25): an air-only greedy run never needs scipy.optimize (the
    # Hungarian solver of first-dispatch and Murty) nor sumolib (network parsing).
    code = """
import sys
from atnp_sumo import load_scenario, run
result = run(load_scenario("scenarios/nyc"), overrides={"air.agents": 2, "demand.passengers": 4,
             "control.assignment": "greedy", "control.trajectory": "greedy",
             "control.flight_level": "single"}, sumo=False)
assert result.summary["air"]["passengers_delivered"] == 4
print(sorted(m for m in ("scipy.optimize", "sumolib") if m in sys.modules))
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=PROJECT, env={**os.environ, "PYTHONPATH": str(PROJECT)})
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "[]"
