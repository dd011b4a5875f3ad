"""Copy the generated tables of the paper sweeps into docs/results.md.

    python experiments/update_results_doc.py

docs/results.md marks where each table goes with ``<!-- table: results/NAME/report.md -->`` and
``<!-- end table -->``; everything between is replaced by the first markdown table of that
report (``python -m atnp_sumo.report results/NAME`` writes it), or its N-th with
``report.md#N`` (a report with a paper table set has the paper's rules first, ours second).
The discussion around the markers is written by hand.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]
DOC = PROJECT / "docs" / "results.md"
MARKER = re.compile(r"(<!-- table: (?P<path>\S+) -->\n)(.*?)(<!-- end table -->)", re.S)


def nth_table(report: Path, n: int = 1) -> str:
    lines = report.read_text(encoding="utf-8").splitlines()
    end = 0
    for _ in range(n):
        start = next(i for i in range(end, len(lines)) if lines[i].startswith("|"))
        end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")),
                   len(lines))
    return "\n".join(lines[start:end]) + "\n"


def main() -> int:
    text = DOC.read_text(encoding="utf-8")

    def fill(match: re.Match) -> str:
        path, _, index = match.group("path").partition("#")
        report = PROJECT / path
        if not report.is_file():
            sys.exit(f"error: {report}: missing (run python -m atnp_sumo.report first)")
        try:
            table = nth_table(report, int(index or 1))
        except StopIteration:
            sys.exit(f"error: {report}: has no table {index}")
        return match.group(1) + table + match.group(4)

    new, count = MARKER.subn(fill, text)
    DOC.write_text(new, encoding="utf-8")
    print(f"{DOC}: {count} tables")
    return 0


if __name__ == "__main__":
    sys.exit(main())
