"""The release: every committed result regenerated from one clean commit, in one command.

    python experiments/release.py [--workers 2] [--launcher fork|process] [--build DIR]
        [--only NAME ...] [--list] [--install-only]

Every sweep file ``experiments/NAME.toml`` is a release item (:data:`ITEMS`, in order), committed
as ``results/NAME/``; a sweep file that is neither listed nor in :data:`EXCLUDED` stops the
release with one line, so that a new one cannot be forgotten. The steps, in order:

1. **sweeps**: ``python -m atnp_sumo.sweep experiments/NAME.toml --output-dir BUILD/NAME
   --workers N [--launcher L]`` for each item, timed (wall seconds); a rerun at the same commit
   resumes (the sweep skips its finished runs);
2. **tables**: each item's post-processing commands (``python -m atnp_sumo.report`` where the
   sweep file has a ``[report]`` section, then the item's table scripts) on the build folder,
   which holds the runs' own files;
3. **install**: each item's ``results.csv``, ``sweep.toml``, markdown files and ``plots/`` are
   copied into ``results/NAME/`` (atomically, file by file), replacing those files only; a plot
   the new set no longer has is removed from ``results/NAME/plots/`` (only a file git tracks or
   one named like a plot);
4. **docs**: ``experiments/update_results_doc.py`` and ``experiments/findings.py`` refill
   docs/results.md's generated tables from the installed results;
5. **README**: ``python -m atnp_sumo.run scenarios/nyc`` into the build folder, and the README's
   block of what it prints ("This is what it prints") rewritten with its output;
6. **reproduce**: ``python -m atnp_sumo.reproduce results/NAME --runs 2 --seed S`` on every
   installed folder (``S`` from the commit, recorded).

Provenance: the release refuses to start unless ``git status --porcelain`` is empty (untracked
files included), and records HEAD in ``BUILD/release.json`` (machine-readable: versions, workers,
each item's run count and wall time, the reproduce verdicts) and in the committed
``results/RELEASE.md``. The default build folder is ``build/release-<short commit>`` (``build/``
is ignored by git); a build folder made at another commit is refused. Once the install has begun
the tree holds the release's own changes (results/, docs/results.md, README.md): a rerun at the
same commit then accepts those, and nothing else. Ctrl-C stops the step in flight (exit 130);
run the same command again to resume.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(PROJECT))

from atnp_sumo.files import atomic_file, atomic_write_text  # noqa: E402

#: the build folder's record of the release (one JSON object)
RECORD = "release.json"
#: the committed record of the release
RELEASE_DOC = "results/RELEASE.md"
#: the paper's three sweeps, whose wall time together issue #25 asks for
PAPER_SWEEPS = ("paper-nyc", "paper-bayarea", "paper-flight-levels")
#: what the install copies of a build folder (besides every *.md of it and plots/)
INSTALLED = ("results.csv", "sweep.toml")
PLOTS = "plots"
PLOT_NAME = re.compile(r"[\w.+-]+\.(png|svg|pdf)$")
#: the files the release changes in the work tree once it installs
RELEASE_OUTPUTS = ("results/", "docs/results.md", "README.md")
#: rows each results folder's reproduce check reruns
REPRODUCE_RUNS = 2
README_SCENARIO = "scenarios/nyc"
#: how the README names the folder of its sample run
README_FOLDER = "output/nyc"

# the placeholders of an item's commands: {dir} its build folder, {build:NAME} another item's
# build folder (its committed results folder when that item is not built in this release)
REPORT = ("-m", "atnp_sumo.report", "{dir}")


def script(name: str, *args: str) -> tuple[str, ...]:
    return (f"experiments/{name}", *args)


@dataclass(frozen=True)
class Item:
    """One release item: the sweep file experiments/NAME.toml, committed as results/NAME/."""

    name: str
    post: tuple[tuple[str, ...], ...] = ()  # commands after the sweep, run by this Python
    notes: str = ""

    @property
    def sweep_file(self) -> str:
        return f"experiments/{self.name}.toml"


FIDELITY_CONFLICTS = script("fidelity_tables.py", "--sweeps", "{dir}", "--ablation",
                            "--output", "{dir}/conflicts.md")
FIDELITY_ABLATION = script("fidelity_tables.py", "--sweeps", "--ablation", "{dir}",
                           "--output", "{dir}/ablation.md")
WIND_NOISE = script("wind_noise_tables.py", "{dir}", "--output", "{dir}/tables.md")
HOLD_RULES = script("hold_rules_tables.py", "{dir}", "--output", "{dir}/tables.md")

#: every release item, in the order they run: the paper's three sweeps first (timed together)
ITEMS: tuple[Item, ...] = (
    Item("paper-nyc", (REPORT, FIDELITY_CONFLICTS)),
    Item("paper-bayarea", (REPORT, FIDELITY_CONFLICTS)),
    Item("paper-flight-levels", (REPORT,)),
    Item("ablation-fidelity", (REPORT, FIDELITY_ABLATION)),
    Item("ablation-extra", (REPORT, FIDELITY_ABLATION)),
    Item("wait-workload", (REPORT,)),
    Item("scale", (REPORT, script("scale_tables.py", "{dir}", "--output", "{dir}/summary.md"))),
    Item("door", (script("door_tables.py", "{dir}", "--output", "{dir}/report.md"),)),
    Item("door-bayarea", (script("door_tables.py", "{dir}", "--output", "{dir}/report.md"),)),
    Item("operations", (script("operations_tables.py", "{dir}", "--output",
                               "{dir}/report.md"),)),
    Item("wind-paper", (REPORT, WIND_NOISE)),
    Item("wind", (REPORT, WIND_NOISE)),
    Item("noise-nyc", (REPORT, WIND_NOISE)),
    Item("noise-bayarea", (REPORT, WIND_NOISE)),
    Item("noise-levels", (REPORT, WIND_NOISE)),
    Item("hold-rules", (REPORT, HOLD_RULES)),
    Item("hold-rules-cap6", (REPORT, script("hold_rules_tables.py", "{build:hold-rules}",
                                            "{dir}", "--output", "{dir}/tables.md"))),
    Item("hold-throughput", (REPORT, script("hold_throughput_tables.py", "{dir}", "--output",
                                            "{dir}/tables.md"))),
)
#: sweep files that are deliberately not part of the release: name -> why
EXCLUDED: dict[str, str] = {}

DOC_COMMANDS = (script("update_results_doc.py"), script("findings.py"))


class ReleaseError(Exception):
    """A reason to stop the release, said in one line (exit 2)."""


class StoppedError(Exception):
    """Ctrl-C or SIGTERM reached a child command (exit 130; rerun to resume)."""


# --- the checks before anything runs ---------------------------------------------------------

def git(project: Path, *args: str) -> str:
    done = subprocess.run(["git", *args], cwd=project, capture_output=True, text=True)
    if done.returncode != 0:
        raise ReleaseError(f"git {' '.join(args)}: {done.stderr.strip() or 'failed'}")
    return done.stdout


def dirty_paths(project: Path) -> list[str]:
    """Every path ``git status`` reports: changed, staged, or untracked (ignored ones aside)."""
    text = git(project, "status", "--porcelain", "--untracked-files=all")
    return [line[3:].split(" -> ")[-1].strip('"') for line in text.splitlines() if line]


def check_clean(project: Path, *, release_outputs_allowed: bool) -> None:
    dirty = dirty_paths(project)
    if release_outputs_allowed:
        dirty = [p for p in dirty if not p.startswith(RELEASE_OUTPUTS)]
    if dirty:
        more = f" and {len(dirty) - 1} more" if len(dirty) > 1 else ""
        raise ReleaseError(f"the work tree is not clean ({dirty[0]}{more}): commit or stash "
                           "first, a release is made from one clean commit")


def check_items(project: Path) -> None:
    """Every experiments/*.toml is listed or excluded, and every listed one exists."""
    items, excluded = ITEMS, EXCLUDED
    listed = {item.name for item in items}
    for path in sorted((project / "experiments").glob("*.toml")):
        if path.stem not in listed and path.stem not in excluded:
            raise ReleaseError(f"{path.relative_to(project)}: a sweep file the release does not "
                               "know: add it to ITEMS (or EXCLUDED, with why) in "
                               "experiments/release.py")
    for item in items:
        if not (project / item.sweep_file).is_file():
            raise ReleaseError(f"{item.sweep_file}: listed in experiments/release.py but missing")
    for folder in sorted((project / "results").glob("*/")):
        if folder.is_dir() and folder.name not in listed and folder.name not in excluded:
            raise ReleaseError(f"results/{folder.name}: a results folder no release item makes "
                               "(its sweep file is gone?): remove it or list it")


def load_record(build: Path, head: str) -> dict:
    """The build folder's record, or a new one; a folder of another commit (or not the
    release's) is refused."""
    path = build / RECORD
    if path.is_file():
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ReleaseError(f"{path}: unreadable ({exc})") from None
        if record.get("commit") != head:
            raise ReleaseError(f"{build}: made at commit {str(record.get('commit'))[:10]}, not "
                               f"HEAD {head[:10]}: give another --build folder")
        return record
    if build.exists() and any(build.iterdir()):
        raise ReleaseError(f"{build}: exists and is not a release's build folder (no {RECORD})")
    return {"commit": head, "items": {}, "reproduce": {}}


def save_record(build: Path, record: dict) -> None:
    build.mkdir(parents=True, exist_ok=True)
    atomic_write_text(build / RECORD, json.dumps(record, indent=2) + "\n")


# --- running commands --------------------------------------------------------------------------

def expand(command: tuple[str, ...], item_dir: Path, build: Path, project: Path) -> list[str]:
    def one(arg: str) -> str:
        arg = arg.replace("{dir}", str(item_dir))
        for name in re.findall(r"\{build:([\w.-]+)\}", arg):
            built = build / name
            where = built if (built / "results.csv").is_file() else project / "results" / name
            arg = arg.replace(f"{{build:{name}}}", str(where))
        return arg
    return [sys.executable, *(one(a) for a in command)]


_CHILD: list[subprocess.Popen] = []  # the command in flight, for the SIGTERM handler


def _on_sigterm(signum, frame):
    for child in _CHILD:
        child.send_signal(signal.SIGTERM)
    raise KeyboardInterrupt


def run(argv: list[str], project: Path, *, capture: bool = False,
        merge_errors: bool = False) -> subprocess.CompletedProcess:
    """One child command in the project folder. Ctrl-C reaches it too (same process group): the
    release waits for it to stop cleanly (a sweep writes its table), then stops; a second
    Ctrl-C terminates it."""
    print("$ " + " ".join(shown(a, project) for a in argv), flush=True)
    process = subprocess.Popen(argv, cwd=project, text=True,
                               stdout=subprocess.PIPE if capture else None,
                               stderr=subprocess.STDOUT if merge_errors else None)
    _CHILD.append(process)
    try:
        try:
            stdout, _ = process.communicate()
        except KeyboardInterrupt:
            try:
                process.communicate()
            except KeyboardInterrupt:
                process.terminate()
                process.communicate()
            raise StoppedError from None
    finally:
        _CHILD.remove(process)
    if process.returncode in (130, -signal.SIGINT, -signal.SIGTERM):
        raise StoppedError
    if capture and stdout:
        print(stdout, end="", flush=True)
    return subprocess.CompletedProcess(argv, process.returncode, stdout)


def shown(arg: str, project: Path) -> str:
    if arg == sys.executable:
        return "python"
    return arg.replace(str(project) + os.sep, "")


def run_count(project: Path, item: Item) -> int:
    done = subprocess.run([sys.executable, "-m", "atnp_sumo.sweep", item.sweep_file, "--list"],
                          cwd=project, capture_output=True, text=True)
    if done.returncode != 0:
        raise ReleaseError(f"{item.sweep_file}: {done.stderr.strip().splitlines()[-1]}")
    return len(done.stdout.splitlines())


# --- the steps ---------------------------------------------------------------------------------

def sweep_step(project: Path, build: Path, item: Item, workers: int, record: dict,
               launcher: str | None = None) -> None:
    entry = record["items"].setdefault(item.name, {"wall_s": 0.0})
    if entry.get("swept"):
        print(f"{item.name}: swept already ({entry['runs']} runs, {entry['wall_s']:.0f} s)")
        return
    entry["runs"] = run_count(project, item)
    started = time.perf_counter()
    # the launcher changes how runs start, not what they compute (docs/experiments.md)
    how = ["--launcher", launcher] if launcher else []
    try:
        done = run([sys.executable, "-m", "atnp_sumo.sweep", item.sweep_file, "--output-dir",
                    str(build / item.name), "--workers", str(workers), *how], project)
    finally:  # an interrupted attempt's time counts too: the resumed one skips its runs
        entry["wall_s"] = round(entry["wall_s"] + time.perf_counter() - started, 1)
        save_record(build, record)
    if done.returncode != 0:
        raise ReleaseError(f"{item.name}: the sweep failed (exit {done.returncode}; see "
                           f"{build / item.name}/logs)")
    entry["swept"] = True
    save_record(build, record)


def tables_step(project: Path, build: Path, item: Item, record: dict) -> None:
    for command in item.post:
        done = run(expand(command, build / item.name, build, project), project,
                   capture=True)
        if done.returncode != 0:
            raise ReleaseError(f"{item.name}: {' '.join(command)} failed "
                               f"(exit {done.returncode})")
    record["items"][item.name]["tables"] = True
    save_record(build, record)


def tracked(project: Path, folder: Path) -> set[str]:
    text = git(project, "ls-files", "--", str(folder.relative_to(project)))
    return {str(project / line) for line in text.splitlines()}


def copy_atomic(source: Path, target: Path, replace: tuple[tuple[str, str], ...] = ()) -> None:
    if source.suffix == ".md" and replace:
        text = source.read_text(encoding="utf-8")
        for old, new in replace:
            if old:
                text = text.replace(old, new)
        atomic_write_text(target, text)
        return
    with atomic_file(target) as tmp:
        shutil.copyfile(source, tmp)


def install(project: Path, built: Path, name: str) -> list[str]:
    """Copy one item's build folder into results/NAME/: results.csv, sweep.toml, every
    markdown file and plots/, replacing those files only. Returns the paths written or removed
    (relative to the project)."""
    target = project / "results" / name
    for required in INSTALLED:
        if not (built / required).is_file():
            raise ReleaseError(f"{built / required}: missing, nothing of {name} installed")
    # the tables name the build folder they were made from, and the scenario from there: the
    # committed copy names its own folder
    copy, written, relative = relocated_sweep_copy(
        (built / "sweep.toml").read_text(encoding="utf-8"), built, target)
    target.mkdir(parents=True, exist_ok=True)
    changed = []
    replace = ((f"`{written}`", f"`{relative}`"), (str(built), f"results/{name}"))
    if built.is_relative_to(project):
        replace += ((str(built.relative_to(project)), f"results/{name}"),)
    atomic_write_text(target / "sweep.toml", copy)
    changed.append(str((target / "sweep.toml").relative_to(project)))
    for source in [built / "results.csv", *sorted(built.glob("*.md"))]:
        copy_atomic(source, target / source.name, replace)
        changed.append(str((target / source.name).relative_to(project)))
    new_plots = built / PLOTS
    old_plots = target / PLOTS
    keep = set()
    if new_plots.is_dir():
        old_plots.mkdir(exist_ok=True)
        for source in sorted(new_plots.iterdir()):
            if source.is_file() and not source.is_symlink():
                copy_atomic(source, old_plots / source.name)
                keep.add(source.name)
                changed.append(str((old_plots / source.name).relative_to(project)))
    if old_plots.is_dir():
        ours = tracked(project, old_plots)
        for old in sorted(old_plots.iterdir()):
            if old.name in keep or not old.is_file() or old.is_symlink():
                continue
            if str(old) in ours or PLOT_NAME.match(old.name):
                old.unlink()
                changed.append(str(old.relative_to(project)))
    return changed


SCENARIO_LINE = re.compile(r'^(\s*scenario\s*=\s*)("[^"\n]*")', re.MULTILINE)


def relocated_sweep_copy(text: str, built: Path, target: Path) -> tuple[str, str, str]:
    """The sweep's copy with its base scenario's path made relative to ``target`` (the sweep
    wrote it relative to the build folder): ``python -m atnp_sumo.reproduce results/NAME``
    loads the scenario from there. Returns the copy, the old path and the new one."""
    import tomllib

    try:
        written = tomllib.loads(text)["scenario"]
        scenario = (built / written).resolve()
        match = SCENARIO_LINE.search(text)
        if match is None:
            raise KeyError("scenario")
        relative = Path(os.path.relpath(scenario, target.resolve())).as_posix()
        copy = text[:match.start(2)] + json.dumps(relative) + text[match.end(2):]
        if (target / tomllib.loads(copy)["scenario"]).resolve() != scenario:
            raise KeyError("scenario")
    except (tomllib.TOMLDecodeError, KeyError, TypeError) as exc:
        raise ReleaseError(f"{built / 'sweep.toml'}: cannot point its scenario at "
                           f"{target} ({exc})") from None
    return copy, written, relative


FENCE = "```\n"
README_MARK = "This is what it prints"


def readme_with_block(readme: str, printed: str, folder: str) -> str:
    """The README with its sample block (the first fenced block after "This is what it
    prints") replaced by what the run printed, the folder line naming README_FOLDER."""
    if README_MARK not in readme:
        raise ReleaseError(f"README.md: no {README_MARK!r} paragraph")
    before, after = readme.split(README_MARK, 1)
    parts = after.split(FENCE, 2)
    if len(parts) < 3:
        raise ReleaseError("README.md: no fenced block after the sample paragraph")
    lines = [line.rstrip().replace(folder, README_FOLDER)
             for line in printed.strip("\n").splitlines()]
    return before + README_MARK + parts[0] + FENCE + "\n".join(lines) + "\n" + FENCE + parts[2]


def readme_step(project: Path, build: Path, record: dict) -> None:
    folder = build / "readme-nyc"
    # the run's own folder of an earlier attempt: --overwrite removes only what that run wrote
    overwrite = ["--overwrite"] if folder.exists() else []
    done = run([sys.executable, "-m", "atnp_sumo.run", README_SCENARIO, "--output-dir",
                str(folder), *overwrite], project, capture=True)
    if done.returncode != 0:
        raise ReleaseError(f"python -m atnp_sumo.run {README_SCENARIO}: exit {done.returncode}")
    readme = project / "README.md"
    shown_folder = str(folder.relative_to(project)) if folder.is_relative_to(project) \
        else str(folder)
    printed = done.stdout.replace(str(folder), shown_folder)
    atomic_write_text(readme, readme_with_block(readme.read_text(encoding="utf-8"), printed,
                                                shown_folder))
    record["readme"] = {"command": f"python -m atnp_sumo.run {README_SCENARIO}",
                        "printed": printed.strip("\n").splitlines()}
    save_record(build, record)


def reproduce_seed(head: str) -> int:
    """The seed of the rows drawn for the reproduce check: fixed by the commit."""
    return int(head[:6], 16)


def reproduce_step(project: Path, build: Path, item: Item, record: dict, seed: int) -> bool:
    entry = record["reproduce"].get(item.name)
    if entry and entry.get("exit") == 0:
        print(f"{item.name}: reproduced already")
        return True
    done = run([sys.executable, "-m", "atnp_sumo.reproduce", f"results/{item.name}",
                "--runs", str(REPRODUCE_RUNS), "--seed", str(seed)], project, capture=True,
               merge_errors=True)  # its error line goes into the record too
    lines = (done.stdout or "").strip().splitlines()
    record["reproduce"][item.name] = {"exit": done.returncode, "seed": seed, "lines": lines}
    save_record(build, record)
    return done.returncode == 0


# --- the record ----------------------------------------------------------------------------------

def versions(build: Path, items: list[Item]) -> dict:
    """Python, numpy, SUMO and the rest as one run of the release recorded them (its
    summary.json's provenance)."""
    for item in items:
        for summary in sorted((build / item.name).glob("*/summary.json"))[:1]:
            try:
                provenance = json.loads(summary.read_text(encoding="utf-8"))["provenance"]
            except (OSError, ValueError, KeyError, TypeError):
                continue
            found = {"python": provenance.get("python"), "atnp_sumo": provenance.get("version"),
                     "platform": provenance.get("platform")}
            found.update(provenance.get("packages") or {})
            return {key: value for key, value in found.items() if value is not None}
    return {"python": platform.python_version()}


def paper_wall_s(record: dict) -> float | None:
    times = [record["items"].get(name, {}).get("wall_s") for name in PAPER_SWEEPS]
    return round(sum(times), 1) if all(t is not None for t in times) else None


def launcher_flag(record: dict) -> str:
    # the release command's --launcher, as it was given
    return f" --launcher {record['launcher']}" if record.get("launcher") else ""


def release_doc(record: dict) -> str:
    made = [name for name, entry in record["items"].items() if entry.get("swept")]
    missing = [item.name for item in ITEMS if item.name not in made]
    what = ("Every committed result in `results/` was" if not missing else
            "The results folders in the table below were")
    lines = ["# The release", "",
             f"{what} made by `python experiments/release.py "
             f"--workers {record['workers']}{launcher_flag(record)}` from clean commit "
             f"`{record['commit']}`, started "
             f"{record['started']}. The machine-readable record is the build folder's "
             f"`{RECORD}`."]
    if missing:  # a partial release must not read as a whole one
        lines += ["", "Not (yet) made by this release, so still the results of the commits "
                      "their own `results.csv` names: "
                      + ", ".join(f"`results/{name}`" for name in missing) + "."]
    lines.append("")
    for key, value in record.get("versions", {}).items():
        lines.append(f"- {key}: `{value}`")
    paper = paper_wall_s(record)
    if paper is not None:
        lines += ["", f"**The paper's three sweeps** ({', '.join(PAPER_SWEEPS)}) on "
                      f"{record['workers']} workers: {paper:,.0f} s of wall time "
                      f"({paper / 60:.1f} min)."]
    lines += ["", "| results folder | runs | sweep wall time [s] | reproduce (2 random rows) |",
              "| --- | --- | --- | --- |"]
    for name in made:
        entry = record["items"][name]
        verdict = record["reproduce"].get(name)
        if verdict is None:
            check = "not run"
        else:
            last = verdict["lines"][-1] if verdict["lines"] else f"exit {verdict['exit']}"
            check = f"{last} (seed {verdict['seed']})"
        lines.append(f"| `results/{name}` | {entry.get('runs', '-')} | "
                     f"{entry.get('wall_s', 0):,.0f} | {check} |")
    return "\n".join(lines) + "\n"


# --- the command ---------------------------------------------------------------------------------

def get_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python experiments/release.py",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2, help="runs at once (default 2)")
    parser.add_argument("--launcher", choices=("fork", "process"),
                        help="how the sweeps start their runs (default: the sweep's; fork "
                             "saves an interpreter start per run, the same results)")
    parser.add_argument("--build", type=Path,
                        help="build folder (default build/release-<short commit>)")
    parser.add_argument("--only", nargs="+", metavar="NAME",
                        help="these items only (the docs and README steps still run)")
    parser.add_argument("--list", action="store_true",
                        help="print the items, their run counts and commands, run nothing")
    parser.add_argument("--install-only", action="store_true",
                        help="skip the sweeps: tables, install, docs, README, reproduce from the "
                             "build folder as it is")
    return parser


def selected(only: list[str] | None) -> list[Item]:
    if not only:
        return list(ITEMS)
    names = {item.name for item in ITEMS}
    for name in only:
        if name not in names:
            raise ReleaseError(f"--only {name}: not a release item (see --list)")
    return [item for item in ITEMS if item.name in only]


def list_items(project: Path, items: list[Item], build: Path, workers: int) -> None:
    total = 0
    for item in items:
        runs = run_count(project, item)
        total += runs
        print(f"{item.name}: {runs} runs")
        print(f"    python -m atnp_sumo.sweep {item.sweep_file} --output-dir {build / item.name}"
              f" --workers {workers}")
        for command in item.post:
            print("    " + " ".join(shown(a, project)
                                    for a in expand(command, build / item.name, build, project)))
    for name, why in EXCLUDED.items():
        print(f"{name}: excluded ({why})")
    print(f"{len(items)} items, {total} runs; then: "
          + "; ".join(" ".join(c) for c in DOC_COMMANDS)
          + f"; python -m atnp_sumo.run {README_SCENARIO} (README block); python -m "
            f"atnp_sumo.reproduce results/NAME --runs {REPRODUCE_RUNS} for each item")


def release(args, project: Path) -> int:
    if args.workers < 1:
        raise ReleaseError(f"--workers {args.workers}: must be >= 1")
    check_items(project)
    items = selected(args.only)
    head = git(project, "rev-parse", "HEAD").strip()
    build = (args.build or project / "build" / f"release-{head[:10]}").absolute()
    if args.list:
        list_items(project, items, build, args.workers)
        return 0
    record = load_record(build, head)
    # once installed, the tree holds the release's own changes; a sweep still to run must
    # start from the clean commit all the same (its rows record the tree's state)
    to_sweep = [] if args.install_only else [
        item for item in items if not record["items"].get(item.name, {}).get("swept")]
    check_clean(project, release_outputs_allowed=bool(record.get("installing")) and not to_sweep)
    record.setdefault("started", datetime.datetime.now(datetime.UTC).strftime(
        "%Y-%m-%d %H:%M UTC"))
    record["workers"] = args.workers
    if args.launcher:
        record["launcher"] = args.launcher
    save_record(build, record)
    if not args.install_only:
        for item in items:
            sweep_step(project, build, item, args.workers, record, args.launcher)
    paper = paper_wall_s(record)
    record["paper_sweeps_wall_s"] = paper
    if paper is not None:
        print(f"the paper's three sweeps on {args.workers} workers: {paper:,.0f} s "
              f"({paper / 60:.1f} min)")
    for item in items:
        if not record["items"].get(item.name, {}).get("swept"):
            raise ReleaseError(f"{build / item.name}: not swept to the end (run without "
                               "--install-only first)")
        tables_step(project, build, item, record)
    record["installing"] = True
    save_record(build, record)
    for item in items:
        changed = install(project, build / item.name, item.name)
        print(f"installed results/{item.name}: {len(changed)} files")
    for command in DOC_COMMANDS:
        done = run(expand(command, build, build, project), project)
        if done.returncode != 0:
            raise ReleaseError(f"{' '.join(command)} failed (exit {done.returncode})")
    readme_step(project, build, record)
    record["versions"] = versions(build, items)
    seed = reproduce_seed(head)
    failed = [item.name for item in items
              if not reproduce_step(project, build, item, record, seed)]
    atomic_write_text(project / RELEASE_DOC, release_doc(record))
    print(f"{RELEASE_DOC}: written; the build record: {build / RECORD}")
    if failed:
        print(f"reproduce differs or failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


def main(argv=None, project: Path = PROJECT) -> int:
    args = get_parser().parse_args(argv)
    signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return release(args, project)
    except ReleaseError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except (StoppedError, KeyboardInterrupt):
        print("\ninterrupted: run the same command again to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
