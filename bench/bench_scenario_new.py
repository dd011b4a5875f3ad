"""How long ``python -m atnp_sumo.scenario new`` takes: a 20 km network with its traffic, and the
OpenStreetMap import of West Oakland (target: under 30 s for the 20 km network).

    python bench/bench_scenario_new.py [--spacing-m 250] [--keep DIR]

The 20 km city is a geo-referenced netgenerate grid over Berlin (UTM 33N, junctions every
``--spacing-m``), with 15 minutes of randomTrips traffic and a ``.sumocfg``: ``scenario new
--sumocfg`` on it, as a user runs it (a fresh Python process). Then ``scenario new --osm-file``
on ../shared/data/osm/West-Oakland.osm.bz2 (skipped when absent), and the netconvert import
alone. Each figure: wall time, and the CPU time of the process (the wall time on a busy machine
is the CPU time plus the wait for a core). The per-step times come from the command's report.
"""

from __future__ import annotations

import argparse
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(PROJECT))

BERLIN_UTM = "+proj=utm +zone=33 +ellps=WGS84 +datum=WGS84 +units=m +no_defs"
WEST_OAKLAND = PROJECT.parent / "shared" / "data" / "osm" / "West-Oakland.osm.bz2"


def timed(args: list[str]) -> tuple[float, float, str]:
    """(wall s, CPU s of the child, its stdout) of ``python -m atnp_sumo.<args>``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True,
                          cwd=PROJECT)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed: {done.stderr.strip()}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, done.stdout


def steps(stdout: str) -> str:
    match = re.search(r"times: (.*)", stdout)
    return match.group(1) if match else ""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--spacing-m", type=float, default=250.0)
    parser.add_argument("--keep", help="build in this folder (default: a temporary one)")
    args = parser.parse_args()

    from atnp_sumo.sumo.binaries import run_tool
    from atnp_sumo.sumo.usernet import write_georeferenced_grid

    with tempfile.TemporaryDirectory(prefix="bench-new-") as scratch:
        work = Path(args.keep or scratch)
        work.mkdir(parents=True, exist_ok=True)
        user = work / "berlin"
        user.mkdir(exist_ok=True)
        net = user / "berlin.net.xml"
        start = time.perf_counter()
        write_georeferenced_grid(net, proj=BERLIN_UTM, origin=(380000.0, 5810000.0),
                                 size_m=(20000.0, 20000.0), spacing_m=args.spacing_m)
        run_tool(["randomTrips.py", "-n", net, "-r", user / "berlin.rou.xml", "-o",
                  user / "berlin.trips.xml", "-e", "900", "-p", "1", "--seed", "7"],
                 what="random traffic")
        (user / "berlin.sumocfg").write_text(
            "<configuration><input><net-file value=\"berlin.net.xml\"/>"
            "<route-files value=\"berlin.rou.xml\"/></input></configuration>\n")
        edges = net.read_text().count("<edge id=") - net.read_text().count('function="internal"')
        print(f"20 km city: {edges:,} edges, junctions every {args.spacing_m:g} m, 900 cars "
              f"(made in {time.perf_counter() - start:.1f} s)")
        wall, cpu, out = timed(["atnp_sumo.scenario", "new", str(work / "berlin-air"),
                                "--sumocfg", str(user / "berlin.sumocfg")])
        print(f"scenario new --sumocfg, 20 x 20 km: {wall:.1f} s wall, {cpu:.1f} s CPU "
              f"(target < 30 s); steps [s]: {steps(out)}")
        if WEST_OAKLAND.is_file():
            wall, cpu, out = timed(["atnp_sumo.scenario", "new", str(work / "west-oakland"),
                                    "--osm-file", str(WEST_OAKLAND), "--vertiports", "3"])
            print(f"scenario new --osm-file West-Oakland.osm.bz2: {wall:.1f} s wall, "
                  f"{cpu:.1f} s CPU; steps [s]: {steps(out)}")
            from atnp_sumo.sumo.usernet import import_osm_utm

            (work / "osm").mkdir(exist_ok=True)
            start = time.perf_counter()
            import_osm_utm(WEST_OAKLAND, work / "osm" / "wo.net.xml", work / "osm")
            print(f"netconvert import alone: {time.perf_counter() - start:.2f} s wall")
        else:
            print(f"{WEST_OAKLAND} is absent: no OSM figure")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
