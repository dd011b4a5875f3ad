"""Helper processes: each in a process group of its own, the whole group stopped on SIGINT,
SIGTERM and SIGHUP, and gone with the run when the run is killed with SIGKILL.

Processes are selected by parentage only (the descendants of a process this test started, read
from /proc), never by a command-line pattern: two jobs on one machine never see each other's.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from hostile import PROJECT

from atnp_sumo.lifetime import start_helper, stop_helper

NYC = PROJECT / "scenarios" / "nyc"
pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="process groups and /proc: Linux")


def children_of() -> dict[int, list[int]]:
    """Every process's children, from /proc (pid -> child pids)."""
    tree: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", encoding="ascii", errors="replace") as handle:
                fields = handle.read().rpartition(")")[2].split()
        except OSError:
            continue
        tree.setdefault(int(fields[1]), []).append(int(entry))
    return tree


def descendants(pid: int) -> dict[int, str]:
    """The living descendants of ``pid``: pid -> the command's name (``comm``)."""
    tree, found, todo = children_of(), {}, [pid]
    while todo:
        for child in tree.get(todo.pop(), []):
            try:
                found[child] = Path(f"/proc/{child}/comm").read_text().strip()
            except OSError:
                continue
            todo.append(child)
    return found


def alive(pids) -> list[int]:
    """Those of ``pids`` still running (a zombie waiting for its parent counts as gone)."""
    living = []
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
        except OSError:
            continue
        if state != "Z":
            living.append(pid)
    return living


def wait_until(condition, timeout_s: float, step_s: float = 0.1):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(step_s)
    return condition()


def test_stopping_a_helper_ends_its_whole_group_grandchildren_included():
    proc = start_helper(["sh", "-c", "sleep 300 & sleep 300 & wait"])
    family = wait_until(lambda: [p for p, name in descendants(proc.pid).items()
                                 if name == "sleep"], 10)
    assert len(family) == 2, descendants(proc.pid)
    assert os.getpgid(proc.pid) == proc.pid  # the group's leader: a group of its own
    assert all(os.getpgid(p) == proc.pid for p in family)
    stop_helper(proc)
    assert wait_until(lambda: not alive(family), 15), alive(family)


def test_a_helper_reports_its_tools_exit_code():
    proc = start_helper(["sh", "-c", "exit 3"])
    assert proc.wait(timeout=30) == 3
    stop_helper(proc)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGHUP])
def test_a_helper_dies_with_the_process_that_started_it(tmp_path, sig):
    """The parent is killed (SIGKILL cannot be caught; SIGTERM and SIGHUP at their default
    action here): the helper and its own child go too, and write nothing afterwards."""
    marker = tmp_path / "late.txt"
    # the default action set here, not inherited: under nohup SIGHUP arrives ignored
    script = textwrap.dedent(f"""
        import signal, sys, time
        signal.signal({int(sig)}, signal.SIG_DFL) if {int(sig)} != signal.SIGKILL else None
        sys.path.insert(0, {str(PROJECT)!r})
        from atnp_sumo.lifetime import start_helper
        start_helper(["sh", "-c", "sleep 3 && echo late > {marker}"])
        print("ready", flush=True)
        time.sleep(300)
    """)
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert parent.stdout.readline().strip() == "ready"
        family = wait_until(lambda: [p for p, n in descendants(parent.pid).items()
                                     if n == "sleep"] and list(descendants(parent.pid)), 10)
        assert family
        os.kill(parent.pid, sig)
        parent.wait(timeout=30)
        assert wait_until(lambda: not alive(family), 15), alive(family)
        time.sleep(3.5)  # past the moment the helper would have written
        assert not marker.exists()
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()


def test_ffmpeg_dies_with_the_animation_that_started_it(tmp_path):
    from atnp_sumo.output.animation import ffmpeg_exe

    if ffmpeg_exe() is None:
        pytest.skip("no ffmpeg from imageio-ffmpeg")
    script = textwrap.dedent(f"""
        import sys, time
        import numpy as np
        sys.path.insert(0, {str(PROJECT)!r})
        from pathlib import Path
        from atnp_sumo.output.animation import _Mp4
        writer = _Mp4(Path({str(tmp_path / "a.mp4.tmp")!r}), 12)
        writer.append(np.zeros((64, 64, 4), np.uint8))
        print("ready", flush=True)
        time.sleep(300)
    """)
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert parent.stdout.readline().strip() == "ready"
        family = wait_until(lambda: [p for p, n in descendants(parent.pid).items()
                                     if n == "ffmpeg" or n.startswith("ffmpeg")], 10)
        assert family, descendants(parent.pid)
        parent.kill()
        parent.wait(timeout=30)
        assert wait_until(lambda: not alive(family), 15), alive(family)
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()


def _run_with_background_traffic(out: Path) -> subprocess.Popen:
    """A run whose randomTrips.py and duarouter work for a while before the first step."""
    return subprocess.Popen(
        [sys.executable, "-m", "atnp_sumo.run", str(NYC), "--output-dir", str(out),
         "--agents", "3", "--passengers", "9", "--vertiports", "4", "--quiet", "--mode", "both",
         "--set", "ground.background_vehicles_per_hour=3000",
         "--set", "demand.time_cap_s=20000"],
        cwd=PROJECT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    return {p.name: (p.stat().st_size, p.stat().st_mtime_ns) for p in folder.iterdir()
            if p.is_file()}


def test_a_run_killed_while_randomtrips_and_duarouter_work_takes_them_along(tmp_path):
    out = tmp_path / "out"
    run = _run_with_background_traffic(out)
    try:
        # randomTrips.py is a Python process under its guard; duarouter is its child
        family = wait_until(lambda: (lambda d: d if "duarouter" in d.values() else None)(
            descendants(run.pid)), 240, step_s=0.05)
        assert family, f"duarouter never ran: {run.poll()} {descendants(run.pid)}"
        run.kill()  # SIGKILL: nothing of the run's can react
        run.wait(timeout=30)
        assert wait_until(lambda: not alive(family), 15), {p: family[p] for p in alive(family)}
        before = _snapshot(out)
        time.sleep(2.0)
        assert _snapshot(out) == before  # nothing was written after the run died
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()


def test_sighup_while_the_sumo_tools_work_stops_them_and_the_run(tmp_path):
    """SIGHUP (the terminal closed) as SIGTERM; SIGTERM and SIGINT while loading are
    test_signals.py's."""
    out = tmp_path / "out"
    run = _run_with_background_traffic(out)
    try:
        family = wait_until(lambda: (lambda d: d if "duarouter" in d.values() else None)(
            descendants(run.pid)), 240, step_s=0.05)
        assert family, f"duarouter never ran: {run.poll()}"
        run.send_signal(signal.SIGHUP)
        _, err = run.communicate(timeout=60)
        assert run.returncode == 130, err
        assert "stopped by a signal before the first step" in err and "Traceback" not in err
        assert not alive(family), {p: family[p] for p in alive(family)}
        assert not out.exists() or not any(out.iterdir())  # nothing simulated: nothing kept
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()


def test_the_dask_workers_a_sweep_starts_die_with_it(tmp_path):
    """--dask-local: the workers go when the sweep is killed with SIGKILL. The sweep's preload
    asks Linux for it (PR_SET_PDEATHSIG); Dask 2026.11 ends orphaned workers by itself too, so
    this holds the promise, whichever of the two keeps it."""
    pytest.importorskip("dask.distributed")
    script = tmp_path / "cluster.py"  # a file: Dask spawns its workers from the main module
    script.write_text(textwrap.dedent(f"""
        import os, sys, time
        sys.path.insert(0, {str(PROJECT)!r})
        from dask.distributed import Client, LocalCluster
        if __name__ == "__main__":
            cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address=None,
                                   preload=["atnp_sumo.experiments.dask_worker"])
            client = Client(cluster)
            print(" ".join(map(str, client.run(os.getpid).values())), flush=True)
            time.sleep(300)
    """))
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE,
                              stderr=subprocess.DEVNULL, text=True)
    try:
        workers = [int(p) for p in parent.stdout.readline().split()]
        assert len(workers) == 2 and set(workers) <= set(descendants(parent.pid))
        parent.kill()
        parent.wait(timeout=30)
        assert wait_until(lambda: not alive(workers), 15), alive(workers)
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
