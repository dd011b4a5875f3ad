"""Copy the generated tables of the paper sweeps into docs/results.md.

    python experiments/update_results_doc.py

docs/results.md marks where each table goes with ``<!-- table: results/NAME/report.md -->`` and
``<!-- end table -->``; everything between is replaced by the first markdown table of that
report (``python -m atnp_sumo.report results/NAME`` writes it). The discussion around the
markers is written by hand.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]
DOC = PROJECT / "docs" / "results.md"
MARKER = re.compile(r"(<!-- table: (?P<path>\S+) -->\n)(.*?)(<!-- end table -->)", re.S)


def first_table(report: Path) -> str:
    lines = report.read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")), len(lines))
    return "\n".join(lines[start:end]) + "\n"


def main() -> int:
    text = DOC.read_text(encoding="utf-8")

    def fill(match: re.Match) -> str:
        report = PROJECT / match.group("path")
        if not report.is_file():
            sys.exit(f"error: {report}: missing (run python -m atnp_sumo.report first)")
        return match.group(1) + first_table(report) + match.group(4)

    new, count = MARKER.subn(fill, text)
    DOC.write_text(new, encoding="utf-8")
    print(f"{DOC}: {count} tables")
    return 0


if __name__ == "__main__":
    sys.exit(main())
