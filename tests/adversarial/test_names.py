"""Names that are not what they seem: a scenario given as ``.`` from inside its folder, output
folders ``~`` or starting with ``-``, a dangling symbolic link as the output folder, a FIFO or
a device as ``scenario.toml``. Each behaves correctly or gets one exact line."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from hostile import PROJECT, SMALL, assert_one_line_error, run_in_process, scenario_text

NYC = PROJECT / "scenarios" / "nyc"
ALONE = ("--agents", "3", "--vertiports", "4", "--passengers", "9", "--quiet", "--mode", "air",
         "--set", "sumo.enabled=false")


def test_a_scenario_given_as_dot_from_inside_its_folder(tmp_path):
    folder = tmp_path / "harbour"
    folder.mkdir()
    (folder / "scenario.toml").write_text(scenario_text())
    done = subprocess.run([sys.executable, "-m", "atnp_sumo.run", ".", *ALONE], cwd=folder,
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(PROJECT)})
    assert done.returncode == 0, done.stderr
    out = folder / "output" / "harbour"  # named by the folder, not by ""
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "complete"
    assert (out / "vertiports.csv").is_file()


@pytest.mark.parametrize("command", ["run", "replay", "plot"])
@pytest.mark.parametrize("name, needle", [("~", "'~'"), ("~/x", "'~'"), ("-rf", "'-'"),
                                          ("-", "'-'")])
def test_output_folders_named_tilde_or_dash_get_one_line(tmp_path, monkeypatch, command,
                                                         name, needle):
    monkeypatch.chdir(tmp_path)
    target = NYC if command == "run" else tmp_path
    extra = SMALL if command == "run" else ()
    code, _, err = run_in_process(command, [target, f"--output-dir={name}", *extra])
    assert_one_line_error(code, err, "--output-dir", needle)
    assert sorted(os.listdir(tmp_path)) == []


def test_a_dash_folder_is_written_when_named_as_a_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = run_in_process("run", [NYC, "--output-dir=./-rf", *ALONE])
    assert code == 0, err
    assert (tmp_path / "-rf" / "summary.json").is_file()


def test_a_dangling_symlink_as_the_output_folder_is_refused(tmp_path):
    link = tmp_path / "out"
    os.symlink(tmp_path / "nowhere" / "deeper", link)
    code, _, err = run_in_process("run", [NYC, "--output-dir", link, *ALONE])
    assert_one_line_error(code, err, "--output-dir", "symbolic link to nothing")
    assert not (tmp_path / "nowhere").exists()
    assert link.is_symlink()


def test_a_symlink_to_a_folder_as_the_output_folder_is_followed(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    os.symlink(real, tmp_path / "out")
    code, _, err = run_in_process("run", [NYC, "--output-dir", tmp_path / "out", *ALONE])
    assert code == 0, err
    assert (real / "summary.json").is_file()


@pytest.mark.parametrize("kind", ["fifo", "device", "socket"])
def test_a_fifo_or_a_device_as_scenario_toml_is_one_line_and_never_opened(tmp_path, kind):
    folder = tmp_path / "odd"
    folder.mkdir()
    target = folder / "scenario.toml"
    if kind == "fifo":
        os.mkfifo(target)
    elif kind == "device":
        os.symlink("/dev/zero", target)  # would never end
    else:
        import socket

        server = socket.socket(socket.AF_UNIX)
        server.bind(str(target))
    # a subprocess with a timeout: opening a FIFO would block for ever
    done = subprocess.run([sys.executable, "-m", "atnp_sumo.run", str(folder), *SMALL],
                          capture_output=True, text=True, timeout=120, cwd=PROJECT)
    assert_one_line_error(done.returncode, done.stderr, "scenario.toml", "not a regular file")


def test_a_fifo_as_a_sweep_file_is_one_line(tmp_path):
    sweep = tmp_path / "s.toml"
    os.mkfifo(sweep)
    done = subprocess.run([sys.executable, "-m", "atnp_sumo.sweep", str(sweep), "--list"],
                          capture_output=True, text=True, timeout=120, cwd=PROJECT)
    assert_one_line_error(done.returncode, done.stderr, "s.toml")


def test_a_huge_scenario_toml_is_refused_before_it_is_read(tmp_path):
    folder = tmp_path / "big"
    folder.mkdir()
    with open(folder / "scenario.toml", "wb") as handle:
        handle.truncate(64 * 2**20)  # sparse: 64 MB claimed, none of it on disk
    code, _, err = run_in_process("run", [folder, *SMALL])
    assert_one_line_error(code, err, "scenario.toml", "larger than")
