"""How quickly the command line answers: a refusal of bad input, and a stop by signal.

    python bench/bench_responsiveness.py [--repeat 3]

The tests assert what happens (one line, exit 2; a stop on a whole step, exit 130, valid
files), never how long it takes: these figures are the timings they used to hold, measured here
instead. Each case is a fresh ``python -m atnp_sumo.run`` process:

* **refusal**: an unknown key given with ``--set``: the wall time to the one-line error;
* **absurd size**: ``--agents 1000000000``, refused before anything is built or claimed;
* **absurd raster**: a population raster whose header claims 10^9 x 10^9 cells, refused before
  allocating (the tests' test_faults.py case);
* **no display**: ``--gui`` with no ``DISPLAY``: sumo-gui's one-line error;
* **stop**: ``scenarios/nyc`` (air only, the paper's controller), SIGINT at the progress line's
  second redraw (the run is stepping); the wall time from the signal to the exit.

Figures, not asserts: these machines are shared and noisy.
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]


def command(*args: str) -> list[str]:
    return [sys.executable, "-m", "atnp_sumo.run", *args]


def environment() -> dict:
    return {**os.environ, "PYTHONPATH": os.pathsep.join(
        filter(None, [str(PROJECT), os.environ.get("PYTHONPATH")]))}


def refused_s(*args: str, env: dict | None = None) -> float:
    """The wall time of ``python -m atnp_sumo.run args`` to its one-line error (exit 2)."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        done = subprocess.run(command(*args, "--output-dir", str(Path(tmp) / "out")),
                              cwd=PROJECT, env=env or environment(), capture_output=True,
                              text=True, timeout=600)
        elapsed = time.perf_counter() - start
        assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
        return elapsed


def refusal_s() -> float:
    return refused_s("scenarios/nyc", "--set", "air.agent=5")


def absurd_size_s() -> float:
    return refused_s("scenarios/nyc", "--agents", str(10**9))


def absurd_raster_s() -> float:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "big.asc").write_text(f"ncols {10**9}\nnrows {10**9}\nxllcorner -74.3\n"
                                        "yllcorner 40.5\ncellsize 1e-9\nNODATA_value -9999\n"
                                        "1 2 3\n")
        (folder / "scenario.toml").write_text(
            f'region = "nyc"\nnetworks_dir = "{PROJECT / "networks"}"\nmode = "air"\n'
            '[map]\npopulation = "big.asc"\n')
        return refused_s(str(folder))


def no_display_s() -> float:
    env = {k: v for k, v in environment().items() if k != "DISPLAY"}
    return refused_s("scenarios/nyc", "--mode", "air", "--gui", env=env)


def stop_s() -> float:
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.Popen(command("scenarios/nyc", "--mode", "air", "--output-dir",
                                        str(Path(tmp) / "out")), cwd=PROJECT,
                                env=environment(), stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE)  # bytes: text mode turns \r into \n
        redraws = 0
        while redraws < 2:  # the progress line, redrawn with \r twice a second
            chunk = proc.stderr.read(1)
            if not chunk:
                raise RuntimeError("the run ended before it was stepping")
            redraws += chunk == b"\r"
        proc.send_signal(signal.SIGINT)
        sent = time.perf_counter()
        proc.stderr.read()
        code = proc.wait(timeout=600)
        assert code == 130, code
        return time.perf_counter() - sent


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    cases = (("refusal of a misspelled --set key", refusal_s),
             ("refusal of --agents 1000000000", absurd_size_s),
             ("refusal of a 10^9 x 10^9 population raster", absurd_raster_s),
             ("--gui without a display: the one-line error", no_display_s),
             ("SIGINT to exit (nyc, air only)", stop_s))
    print("| case | median | min | max |")
    print("| --- | --- | --- | --- |")
    for name, case in cases:
        values = [case() for _ in range(args.repeat)]
        print(f"| {name} | {statistics.median(values):.2f} s | {min(values):.2f} s | "
              f"{max(values):.2f} s |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
