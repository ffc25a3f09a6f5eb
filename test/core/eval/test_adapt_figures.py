"""The adaptation figures in docs/adapt.md and the README are docs/results/adapt.json's, to the printed digit
(benchmarks/adapt_to_new_rooms.py writes the JSON; a re-run that changes it must change the documents)."""

from __future__ import annotations

import json
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[3]
RESULTS = json.loads((REPO_ROOT / "docs" / "results" / "adapt.json").read_text())
#: the README names each user by its place and radar
README_LABELS = {"hall": "pillared hall, AWR1843 |", "outdoor": "outdoor", "cluttered": "cluttered shelves",
                 "office_iwr6843": "office, IWR6843", "hall_4min": "pillared hall, AWR1843, recorded 4 minutes"}


def pair(table: dict, method: str) -> str:
    return f"{table[method]['cd_mean']:.3f} / {table[method]['mhd_mean']:.3f}"


def row(text: str, start: str) -> str:
    rows = [line for line in text.splitlines() if line.startswith(start)]
    assert len(rows) == 1, f"expected one row starting {start!r}, found {len(rows)}"
    return rows[0].replace("*", "")


def test_adapt_md_rows_are_the_json():
    text = (REPO_ROOT / "docs" / "adapt.md").read_text()
    for user, result in RESULTS["users"].items():
        cells = [c.strip() for c in row(text, f"| `{user}` |").strip("|").split("|")]
        assert cells[3:7] == [pair(result["heldout"], m) for m in ("tuned", "default", "radar_input", "cfar")], user
        assert cells[7].startswith("yes") == result["beats_radar_input_and_default"], user
    default = RESULTS["radarhd_validation"]["default"]
    assert f"| shipped default | {default['cd_mean']:.3f} | {default['mhd_mean']:.3f} |" in text


def test_readme_rows_are_the_json():
    text = (REPO_ROOT / "README.md").read_text()
    for user, label in README_LABELS.items():
        cells = [c.strip() for c in row(text, f"| {label}").strip("|").split("|")]
        heldout = RESULTS["users"][user]["heldout"]
        assert cells[1:4] == [pair(heldout, m) for m in ("tuned", "default", "radar_input")], user
