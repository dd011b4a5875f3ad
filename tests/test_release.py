"""experiments/release.py: the checks before a release, the install, the build record, the
README block; and experiments/update_results_doc.py's markers. Fast: a temporary git repository
stands for the project, and no sweep runs."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

PROJECT = Path(__file__).resolve().parents[1]


def load(name: str):
    spec = importlib.util.spec_from_file_location(f"experiments_{name}",
                                                  PROJECT / "experiments" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


release = load("release")
update_results_doc = load("update_results_doc")


def git(cwd: Path, *args: str) -> str:
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True,
                          text=True).stdout


@pytest.fixture
def project(tmp_path, monkeypatch):
    """A committed project with two sweep files, both release items."""
    root = tmp_path / "project"
    (root / "experiments").mkdir(parents=True)
    for name in ("alpha", "beta"):
        (root / "experiments" / f"{name}.toml").write_text(f'scenario = "{name}"\n')
    (root / ".gitignore").write_text("build/\n")
    git(root, "init", "-q")
    git(root, "-c", "user.name=t", "-c", "user.email=t@t", "add", ".")
    git(root, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "start")
    monkeypatch.setattr(release, "ITEMS", (release.Item("alpha"), release.Item("beta")))
    monkeypatch.setattr(release, "EXCLUDED", {})
    return root


def commit_all(root: Path, message: str = "more") -> None:
    git(root, "add", "-A")
    git(root, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", message)


def test_a_dirty_tree_is_refused_in_one_line_before_anything_runs(project, capsys,
                                                                  monkeypatch):
    ran = []
    monkeypatch.setattr(release, "run", lambda *a, **k: ran.append(a))
    (project / "notes.txt").write_text("untracked\n")  # an untracked file counts
    assert release.main(["--build", str(project / "build" / "r")], project) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not clean (notes.txt)" in err
    (project / "notes.txt").unlink()
    (project / "experiments" / "alpha.toml").write_text("changed\n")  # and a changed one
    assert release.main(["--build", str(project / "build" / "r")], project) == 2
    assert "experiments/alpha.toml" in capsys.readouterr().err
    assert ran == [] and not (project / "build" / "r" / release.RECORD).exists()


def test_a_sweep_file_neither_listed_nor_excluded_is_refused(project, capsys, monkeypatch):
    (project / "experiments" / "gamma.toml").write_text('scenario = "g"\n')
    commit_all(project)
    assert release.main(["--list"], project) == 2
    err = capsys.readouterr().err
    assert "experiments/gamma.toml: a sweep file the release does not know" in err
    monkeypatch.setattr(release, "EXCLUDED", {"gamma": "a scratch sweep"})
    release.check_items(project)  # excluded with a reason: accepted
    (project / "results" / "delta").mkdir(parents=True)  # nothing would regenerate it
    with pytest.raises(release.ReleaseError, match="results/delta: a results folder no release"):
        release.check_items(project)


def test_a_listed_item_without_its_sweep_file_is_refused(project):
    (project / "experiments" / "beta.toml").unlink()
    with pytest.raises(release.ReleaseError, match="beta.toml: listed .* but missing"):
        release.check_items(project)


def test_the_build_folder_of_another_commit_or_of_nobody_is_refused(project):
    head = git(project, "rev-parse", "HEAD").strip()
    build = project / "build" / "r"
    record = release.load_record(build, head)
    assert record["commit"] == head and record["items"] == {}
    record["items"]["alpha"] = {"wall_s": 12.5, "swept": True, "runs": 3}
    release.save_record(build, record)
    assert release.load_record(build, head)["items"]["alpha"]["wall_s"] == 12.5  # resumes
    with pytest.raises(release.ReleaseError, match="made at commit .* not HEAD"):
        release.load_record(build, "0" * 40)
    stranger = project / "build" / "someone-elses"
    stranger.mkdir(parents=True)
    (stranger / "data.csv").write_text("x\n")
    with pytest.raises(release.ReleaseError, match="not a release's build folder"):
        release.load_record(stranger, head)


def test_install_replaces_the_listed_files_only(project):
    target = project / "results" / "alpha"
    (target / "plots").mkdir(parents=True)
    for name, text in (("results.csv", "old"), ("report.md", "old"), ("keep.txt", "mine"),
                       ("plots/gone.png", "old"), ("plots/kept.png", "old"),
                       ("plots/notes.txt", "mine")):
        (target / name).write_text(text)
    (target / "plots" / "tracked-odd-name").write_text("old")
    commit_all(project, "results")
    (target / "plots" / "scratch.txt").write_text("not tracked, not a plot")
    built = project / "build" / "r" / "alpha"
    (built / "plots").mkdir(parents=True)
    (built / "run1").mkdir()
    (project / "scenarios" / "town").mkdir(parents=True)
    sweep_copy = '# made by the sweep\nscenario = "../../../scenarios/town"\nseeds = [1]\n'
    for name, text in (("results.csv", "new"), ("sweep.toml", sweep_copy),
                       ("report.md", f"From `{built}` (3 runs), scenario "
                                     "`../../../scenarios/town`\n"),
                       ("tables.md", "| a |\n"), ("plots/kept.png", "new"),
                       ("plots/fresh.png", "new"), ("run1/summary.json", "{}")):
        (built / name).write_text(text)
    changed = release.install(project, built, "alpha")
    assert (target / "results.csv").read_text() == "new"
    # the copy names the base scenario from where it is committed (reproduce reads it there)
    assert (target / "sweep.toml").read_text() == sweep_copy.replace("../../../", "../../")
    assert (target / "report.md").read_text() == ("From `results/alpha` (3 runs), scenario "
                                                  "`../../scenarios/town`\n")
    assert (target / "tables.md").read_text() == "| a |\n"
    assert sorted(p.name for p in (target / "plots").iterdir()) == [
        "fresh.png", "kept.png", "scratch.txt"]  # tracked files go (git keeps them)
    assert (target / "plots" / "kept.png").read_text() == "new"
    assert (target / "keep.txt").read_text() == "mine"  # not a release file: untouched
    assert not (target / "run1").exists()  # the runs' own files stay in the build folder
    assert "results/alpha/plots/gone.png" in changed
    assert "results/alpha/plots/tracked-odd-name" in changed  # tracked: the release's own
    assert not any(p.name.startswith(".") for p in target.iterdir())  # no temporary left


def test_install_refuses_a_build_folder_without_its_table(project):
    built = project / "build" / "r" / "alpha"
    built.mkdir(parents=True)
    (built / "sweep.toml").write_text("x")
    with pytest.raises(release.ReleaseError, match="results.csv: missing"):
        release.install(project, built, "alpha")
    assert not (project / "results" / "alpha" / "sweep.toml").exists()


def test_list_names_every_item_with_its_runs_and_commands(project, capsys, monkeypatch):
    monkeypatch.setattr(release, "run_count", lambda project, item: len(item.name))
    monkeypatch.setattr(release, "ITEMS", (release.Item("alpha", (release.REPORT,)),
                                           release.Item("beta")))
    assert release.main(["--list", "--build", str(project / "b")], project) == 0
    out = capsys.readouterr().out
    assert "alpha: 5 runs" in out and "beta: 4 runs" in out and "2 items, 9 runs" in out
    assert "python -m atnp_sumo.report b/alpha\n" in out


def test_the_whole_release_in_order_with_the_commands_stubbed(project, monkeypatch, capsys):
    """Sweeps, tables, install, docs, README block, reproduce; a rerun resumes; the record and
    results/RELEASE.md hold the commit, the run counts and the wall times."""
    (project / "README.md").write_text("Intro\n\nThis is what it prints:\n\n```\nold\n"
                                       "  files in output/nyc\n```\n\nAfter.\n")
    commit_all(project, "readme")
    head = git(project, "rev-parse", "HEAD").strip()
    build = project / "build" / "r"
    calls = []

    def fake_run(argv, project_dir, *, capture=False, merge_errors=False):
        calls.append(argv[1:])
        out = ""
        if argv[1:3] == ["-m", "atnp_sumo.sweep"]:
            folder = Path(argv[argv.index("--output-dir") + 1])
            folder.mkdir(parents=True, exist_ok=True)
            (folder / "results.csv").write_text("run_id\nx\n")
            (folder / "sweep.toml").write_text('scenario = "../../x"\n')
        elif argv[1:3] == ["-m", "atnp_sumo.run"]:
            folder = Path(argv[argv.index("--output-dir") + 1])
            out = f"nyc (both): 40 agents\n  wall time  3 s\n  files in {folder}\n"
        elif argv[1:3] == ["-m", "atnp_sumo.reproduce"]:
            out = "identical a\nidentical b\n2 of 2 rows identical\n"
        return subprocess.CompletedProcess(argv, 0, out)

    monkeypatch.setattr(release, "run", fake_run)
    monkeypatch.setattr(release, "run_count", lambda project, item: 3)
    assert release.main(["--build", str(build)], project) == 0
    kinds = [c[1] if c[0] == "-m" else c[0] for c in calls]
    assert kinds == ["atnp_sumo.sweep", "atnp_sumo.sweep", "experiments/update_results_doc.py",
                     "experiments/findings.py", "atnp_sumo.run", "atnp_sumo.reproduce",
                     "atnp_sumo.reproduce"]
    assert (project / "results" / "beta" / "results.csv").read_text() == "run_id\nx\n"
    readme = (project / "README.md").read_text()
    assert "```\nnyc (both): 40 agents\n  wall time  3 s\n  files in output/nyc\n```\n" in readme
    assert readme.endswith("After.\n")
    record = json.loads((build / release.RECORD).read_text())
    assert record["commit"] == head and record["items"]["alpha"]["runs"] == 3
    assert record["reproduce"]["beta"]["seed"] == release.reproduce_seed(head)
    doc = (project / "results" / "RELEASE.md").read_text()
    assert head in doc and "| `results/alpha` | 3 |" in doc and "2 of 2 rows identical" in doc
    # the tree now holds the release's changes: a rerun accepts them and runs nothing again
    calls.clear()
    assert release.main(["--build", str(build)], project) == 0
    assert not any(c[:2] == ["-m", "atnp_sumo.sweep"] for c in calls)
    assert not any(c[:2] == ["-m", "atnp_sumo.reproduce"] for c in calls)
    # but another change, or an item still to sweep, needs the clean commit
    (project / "stray.txt").write_text("x")
    assert release.main(["--build", str(build)], project) == 2
    assert "not clean (stray.txt)" in capsys.readouterr().err


def test_the_readme_block_is_what_the_run_printed_and_the_test_still_compares_it():
    readme = (PROJECT / "README.md").read_text()
    block = readme.split(release.README_MARK, 1)[1].split("```\n", 2)[1]
    printed = block.replace("output/nyc", "/tmp/b/readme-nyc").replace("30.7 s", "12.0 s")
    new = release.readme_with_block(readme, printed, "/tmp/b/readme-nyc")
    assert new.replace("12.0 s", "30.7 s") == readme  # only the machine's figures moved
    new_block = new.split(release.README_MARK, 1)[1].split("```\n", 2)[1]
    assert "files in output/nyc" in new_block
    with pytest.raises(release.ReleaseError, match="no 'This is what it prints'"):
        release.readme_with_block("no sample here\n", printed, "/tmp")


def test_markers_take_a_table_or_a_whole_generated_file(tmp_path):
    (tmp_path / "results" / "s").mkdir(parents=True)
    (tmp_path / "results" / "s" / "conflicts.md").write_text(
        "**s** (over 3 seeds)\n\n| a | b |\n|--|--|\n| 1 | 2 |\n\n")
    (tmp_path / "results" / "s" / "report.md").write_text(
        "# R\n\n| x |\n|--|\n| 1 |\n\ntext\n\n| y |\n|--|\n| 2 |\n")
    doc = ("Hand-written.\n<!-- text: results/s/conflicts.md -->\nold\n<!-- end text -->\n"
           "between\n<!-- table: results/s/report.md#2 -->\nold\n<!-- end table -->\nend\n")
    new, count = update_results_doc.fill_markers(doc, tmp_path)
    assert count == 2
    assert new == ("Hand-written.\n<!-- text: results/s/conflicts.md -->\n**s** (over 3 seeds)"
                   "\n\n| a | b |\n|--|--|\n| 1 | 2 |\n<!-- end text -->\nbetween\n"
                   "<!-- table: results/s/report.md#2 -->\n| y |\n|--|\n| 2 |\n"
                   "<!-- end table -->\nend\n")
    assert update_results_doc.fill_markers(new, tmp_path)[0] == new  # a fixed point
    # a marker must end with its own kind
    mixed = "<!-- text: results/s/conflicts.md -->\nold\n<!-- end table -->\n"
    assert update_results_doc.fill_markers(mixed, tmp_path) == (mixed, 0)
    with pytest.raises(update_results_doc.MarkerError, match="missing"):
        update_results_doc.fill_markers("<!-- text: results/t/x.md -->\n<!-- end text -->",
                                        tmp_path)
    with pytest.raises(update_results_doc.MarkerError, match="has no table 3"):
        update_results_doc.fill_markers(
            "<!-- table: results/s/report.md#3 -->\n<!-- end table -->", tmp_path)


def test_the_committed_doc_markers_all_resolve():
    """Every marker of docs/results.md names a committed file with the table it asks for."""
    text = (PROJECT / "docs" / "results.md").read_text(encoding="utf-8")
    new, count = update_results_doc.fill_markers(text)
    assert count >= 10


def test_a_partial_release_says_which_folders_it_did_not_make(monkeypatch):
    """--only over some items, or a release stopped part way: RELEASE.md names what it made and
    what it did not, and never reads as a whole release."""
    monkeypatch.setattr(release, "ITEMS", (release.Item("alpha"), release.Item("beta"),
                                           release.Item("gamma")))
    record = {"commit": "c0ffee", "workers": 2, "started": "today", "reproduce": {},
              "items": {"alpha": {"runs": 3, "wall_s": 10.0, "swept": True},
                        "beta": {"runs": 4, "wall_s": 5.0, "swept": False}}}
    doc = release.release_doc(record)
    assert "Every committed result" not in doc
    assert "| `results/alpha` | 3 |" in doc and "| `results/beta`" not in doc
    assert "`results/beta`, `results/gamma`." in doc
    record["items"]["beta"]["swept"] = True
    record["items"]["gamma"] = {"runs": 1, "wall_s": 1.0, "swept": True}
    whole = release.release_doc(record)
    assert whole.count("Every committed result in `results/` was made") == 1
    assert "Not (yet)" not in whole


def test_the_launcher_reaches_every_sweep_and_the_release_doc(project, monkeypatch):
    build = project / "build" / "r"
    sweeps = []

    def fake_run(argv, project_dir, *, capture=False, merge_errors=False):
        if argv[1:3] == ["-m", "atnp_sumo.sweep"]:
            sweeps.append(argv)
            folder = Path(argv[argv.index("--output-dir") + 1])
            folder.mkdir(parents=True, exist_ok=True)
            (folder / "results.csv").write_text("run_id\nx\n")
            (folder / "sweep.toml").write_text('scenario = "../../x"\n')
        out = "2 of 2 rows identical\n" if argv[1:3] == ["-m", "atnp_sumo.reproduce"] else ""
        return subprocess.CompletedProcess(argv, 0, out)

    monkeypatch.setattr(release, "run", fake_run)
    monkeypatch.setattr(release, "run_count", lambda project, item: 3)
    monkeypatch.setattr(release, "readme_step", lambda *args: None)
    assert release.main(["--build", str(build), "--launcher", "fork"], project) == 0
    assert len(sweeps) == 2
    assert all(argv[argv.index("--launcher") + 1] == "fork" for argv in sweeps)
    assert json.loads((build / release.RECORD).read_text())["launcher"] == "fork"
    doc = (project / "results" / "RELEASE.md").read_text()
    assert "release.py --workers 2 --launcher fork` from clean commit" in doc
