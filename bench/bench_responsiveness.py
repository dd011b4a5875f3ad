"""How quickly the command line answers: a refusal of bad input, and a stop by signal.

    python bench/bench_responsiveness.py [--repeat 3]

The tests assert what happens (one line, exit 2; a stop on a whole step, exit 130, valid
files), never how long it takes: these figures are the timings they used to hold, measured here
instead. Each case is a fresh ``python -m atnp_sumo.run`` process:

* **refusal**: an unknown key given with ``--set``: the wall time to the one-line error;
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


def refusal_s() -> float:
    start = time.perf_counter()
    done = subprocess.run(command("scenarios/nyc", "--set", "air.agent=5"), cwd=PROJECT,
                          env=environment(), capture_output=True, text=True, timeout=600)
    assert done.returncode == 2, done.stderr
    return time.perf_counter() - start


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
    refusals = [refusal_s() for _ in range(args.repeat)]
    stops = [stop_s() for _ in range(args.repeat)]
    print("| case | median | min | max |")
    print("| --- | --- | --- | --- |")
    for name, values in (("refusal of a misspelled --set key", refusals),
                         ("SIGINT to exit (nyc, air only)", stops)):
        print(f"| {name} | {statistics.median(values):.2f} s | {min(values):.2f} s | "
              f"{max(values):.2f} s |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
