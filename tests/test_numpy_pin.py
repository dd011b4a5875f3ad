"""Same seed, same bytes on another machine: numpy's CPU-specific loops are kept out.

numpy picks SIMD loops for its elementary functions when it is imported; on an AVX-512 machine
its ``arctan2``, ``arcsin`` and ``exp`` give other last bits than the C library's, which once
made the committed results differ there. Importing :mod:`atnp_sumo` before numpy pins numpy to
its baseline loops (``NPY_ENABLE_CPU_FEATURES``); a run in a process where numpy came first
with its SIMD loops says so."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import pytest

PROBE = """
import json, math, sys
first = sys.argv[1]
if first == "numpy":
    import numpy
import atnp_sumo
import numpy as np
from atnp_sumo.numpy_pin import child_environment, numpy_dispatch, numpy_dispatch_warning
rng = np.random.default_rng(0)
a, b = rng.uniform(-1e4, 1e4, 20_000), rng.uniform(-1e4, 1e4, 20_000)
u, e = rng.uniform(-1.0, 1.0, 20_000), rng.uniform(-40.0, 5.0, 20_000)
same = {
    "arctan2": np.arctan2(a, b).tolist() == [math.atan2(p, q) for p, q in zip(a, b)],
    "arcsin": np.arcsin(u).tolist() == [math.asin(v) for v in u],
    "exp": np.exp(e).tolist() == [math.exp(v) for v in e],
}
print(json.dumps({"dispatch": numpy_dispatch(), "warning": numpy_dispatch_warning(),
                  "same": same, "setting": __import__("os").environ.get(
                      "NPY_ENABLE_CPU_FEATURES"), "child": child_environment()}))
"""


def probe(first: str, **env) -> dict:
    clean = {k: v for k, v in os.environ.items() if not k.startswith("NPY_")}
    done = subprocess.run([sys.executable, "-c", PROBE, first], capture_output=True, text=True,
                          env={**clean, **env}, check=True)
    return json.loads(done.stdout)


def test_imported_first_the_package_gives_numpy_the_c_librarys_bits():
    pinned = probe("atnp_sumo")
    assert pinned["dispatch"] == [] and pinned["warning"] is None
    assert pinned["setting"] is None  # the host's environment as it was: set for numpy only
    assert pinned["child"] == {"NPY_ENABLE_CPU_FEATURES": "X86_V2"} or \
        platform.machine().lower() not in ("x86_64", "amd64")
    # numba's kernels call the C library: numpy's loops must give the same bits
    assert pinned["same"] == {"arctan2": True, "arcsin": True, "exp": True}


def test_numpy_imported_first_with_its_simd_loops_is_named_in_a_warning():
    late = probe("numpy")
    assert late["setting"] is None  # nothing set: too late to pin
    if not late["dispatch"]:
        pytest.skip("this machine has none of numpy's CPU-specific targets")
    assert late["warning"].startswith("warning: numpy was imported before atnp_sumo")
    assert " ".join(late["dispatch"]) in late["warning"]


def test_a_users_own_setting_is_kept():
    own = probe("atnp_sumo", NPY_DISABLE_CPU_FEATURES="")
    assert own["setting"] is None  # not overridden by the package's baseline
    assert own["child"] == {}
    chosen = probe("atnp_sumo", NPY_ENABLE_CPU_FEATURES="X86_V2")
    assert chosen["setting"] == "X86_V2"  # kept, and inherited by the children as it is
    assert chosen["child"] == {}


def test_numpy_imported_first_asks_nothing_of_the_children():
    assert probe("numpy")["child"] == {}


def test_a_run_notes_numpys_simd_loops(monkeypatch, tmp_path, project_dir):
    from atnp_sumo import load_scenario, numpy_pin, run

    monkeypatch.setattr(numpy_pin, "numpy_dispatch", lambda: ["X86_V4"])
    notes = []
    scenario = load_scenario(project_dir / "scenarios" / "nyc")
    small = {"air.agents": 2, "demand.time_cap_s": 20.0}
    run(scenario, overrides=small, sumo=False, output_dir=tmp_path / "run", notify=notes.append)
    assert any("numpy was imported before atnp_sumo" in line and "X86_V4" in line
               for line in notes)
    monkeypatch.setattr(numpy_pin, "numpy_dispatch", lambda: [])
    quiet = []
    run(scenario, overrides=small, sumo=False, output_dir=tmp_path / "again",
        notify=quiet.append)
    assert not any("numpy" in line for line in quiet)
