"""Copy the generated tables of the paper sweeps into docs/results.md.

    python experiments/update_results_doc.py

docs/results.md marks where each table goes with ``<!-- table: results/NAME/report.md -->`` and
``<!-- end table -->``; everything between is replaced by the first markdown table of that
report (``python -m atnp_sumo.report results/NAME`` writes it), or its N-th with
``report.md#N`` (a report with a paper table set has the paper's rules first, ours second).
Any generated markdown file of a results folder may be named (``conflicts.md``, ``tables.md``,
...). ``<!-- text: results/NAME/FILE.md -->`` ... ``<!-- end text -->`` takes the whole file
instead (a table with its generated caption). The discussion around the markers is written by
hand; ``experiments/release.py`` regenerates every file named here.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(PROJECT))

from atnp_sumo.files import atomic_write_text  # noqa: E402

DOC = PROJECT / "docs" / "results.md"
MARKER = re.compile(r"(<!-- (?P<kind>table|text): (?P<path>\S+) -->\n)(.*?)"
                    r"(<!-- end (?P=kind) -->)", re.S)


class MarkerError(Exception):
    """A marker names a file that is missing or lacks the table asked for."""


def nth_table(report: Path, n: int = 1) -> str:
    lines = report.read_text(encoding="utf-8").splitlines()
    end = 0
    for _ in range(n):
        start = next(i for i in range(end, len(lines)) if lines[i].startswith("|"))
        end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")),
                   len(lines))
    return "\n".join(lines[start:end]) + "\n"


def fill_markers(text: str, project: Path = PROJECT) -> tuple[str, int]:
    """``text`` with every marker's content replaced by its file's, and the count of markers."""

    def fill(match: re.Match) -> str:
        path, _, index = match.group("path").partition("#")
        report = project / path
        if not report.is_file():
            raise MarkerError(f"{report}: missing (run python -m atnp_sumo.report or the "
                              "table script first)")
        if match.group("kind") == "text":
            content = report.read_text(encoding="utf-8").strip("\n") + "\n"
        else:
            try:
                content = nth_table(report, int(index or 1))
            except StopIteration:
                raise MarkerError(f"{report}: has no table {index or 1}") from None
        return match.group(1) + content + match.group(5)

    return MARKER.subn(fill, text)


def main() -> int:
    text = DOC.read_text(encoding="utf-8")
    try:
        new, count = fill_markers(text)
    except MarkerError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if new != text:
        atomic_write_text(DOC, new)
    print(f"{DOC}: {count} tables")
    return 0


if __name__ == "__main__":
    sys.exit(main())
