"""Helpers of the adversarial suite: hostile scenarios, and the checks of the README's promises.

An importable module (``from hostile import ...``), not the conftest: which conftest.py
``import conftest`` finds depends on the files pytest was given and their order.

The promises (docs/reliability.md): bad input gets one line naming the file, key and value, exit
code 2 and no traceback; nothing the user had is lost; a stopped run leaves valid files; the
same seed gives the same bytes.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[2]
NETWORKS = PROJECT / "networks"
#: a small air-only run (it does not start SUMO: none of its outputs needs SUMO running)
SMALL = ("--agents", "3", "--vertiports", "4", "--passengers", "9", "--quiet", "--mode", "air",
         "--set", "control.trajectory=greedy", "--set", "control.flight_level=single")


def scenario_text(**sections) -> str:
    """A scenario.toml on the real NYC region, with ``sections`` ({"air": {"agents": 3}}, or
    top-level keys as plain values) written as TOML, unchecked: hostile values welcome."""
    import json

    top = {"region": "nyc", "networks_dir": str(NETWORKS)}
    tables: dict[str, dict] = {}
    for key, value in sections.items():
        if isinstance(value, dict):
            tables[key] = value
        else:
            top[key] = value

    def toml(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, float) and v != v:
            return "nan"
        if isinstance(v, float) and v in (float("inf"), float("-inf")):
            return "inf" if v > 0 else "-inf"
        return repr(v) if not isinstance(v, list | dict) else json.dumps(v)

    lines = [f"{k} = {toml(v)}" for k, v in top.items()]
    for name, keys in tables.items():
        lines.append(f"[{name}]")
        lines += [f"{k} = {toml(v)}" for k, v in keys.items()]
    return "\n".join(lines) + "\n"


def run_in_process(module: str, argv: list) -> tuple[int, str, str]:
    """``python -m atnp_sumo.<module> argv`` in this process (fast: no interpreter start);
    returns (exit code, stdout, stderr). A traceback escaping main() fails the test."""
    import importlib

    # the run command's code is in run_command (importing atnp_sumo.run would bind that module
    # over the package's run, the API's function, in this process)
    name = {"run": "run_command"}.get(module, module)
    main = importlib.import_module(f"atnp_sumo.{name}").main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:  # argparse
            code = exc.code
    return code, out.getvalue(), err.getvalue()


def run_subprocess(module: str, *args, timeout: float = 300.0, env: dict | None = None):
    return subprocess.run([sys.executable, "-m", f"atnp_sumo.{module}", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=PROJECT,
                          env={**os.environ, **(env or {})})


def assert_one_line_error(code: int, stderr: str, *fragments: str) -> None:
    """Exit code 2, one line on stderr starting ``error:`` that holds every fragment, and no
    traceback."""
    assert code == 2, f"exit code {code}: {stderr}"
    assert "Traceback" not in stderr, stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), stderr
    for fragment in fragments:
        assert fragment in lines[0], f"{fragment!r} not in {lines[0]!r}"


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file below ``folder`` with its bytes, to show nothing was touched."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}
