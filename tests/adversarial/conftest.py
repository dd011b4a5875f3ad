"""The adversarial suite's fixtures; its helpers are in hostile.py, imported by name."""

from __future__ import annotations

from pathlib import Path

import pytest
from hostile import scenario_text


@pytest.fixture
def make_scenario(tmp_path):
    """``make_scenario(text=None, **sections) -> folder`` holding a scenario.toml."""
    count = [0]

    def make(text: str | None = None, **sections) -> Path:
        count[0] += 1
        folder = tmp_path / f"scenario{count[0]}"
        folder.mkdir()
        (folder / "scenario.toml").write_text(text if text is not None
                                              else scenario_text(**sections))
        return folder

    return make
