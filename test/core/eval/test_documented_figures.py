"""Every accuracy figure in the README and the model cards is the JSON figure it cites, to the printed digit.

A metrics table is a markdown table whose header has "CD mean". Each row's last cell cites its source:
``[name](path/to/metrics.json) `KEY` `` where KEY is a method of the file's ``methods`` or
``all_frames.METHOD`` for its ``all_frames.methods``; rows quoting a paper say ``paper`` instead.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[3]
DOCUMENTS = ["README.md", *sorted(str(p.relative_to(REPO_ROOT)) for p in (REPO_ROOT / "models").glob("*/README.md"))]
COLUMNS = ("cd_mean", "cd_median", "mhd_mean", "mhd_median")
_CITATION = re.compile(r"\[[^\]]*\]\(([^)]+\.json)\)\s*`([\w.]+)`")


def metrics_tables(text: str) -> list[tuple[list[str], list[list[str]]]]:
    """(header cells, row cells) of each markdown table whose header names "CD mean"."""
    tables, lines = [], text.splitlines()
    i = 0
    while i < len(lines):
        if lines[i].startswith("|") and "CD mean" in lines[i] and i + 1 < len(lines) and set(lines[i + 1]) <= set("|-: "):
            header = [c.strip() for c in lines[i].strip("|").split("|")]
            rows, i = [], i + 2
            while i < len(lines) and lines[i].startswith("|"):
                rows.append([c.strip() for c in lines[i].strip().strip("|").split("|")])
                i += 1
            tables.append((header, rows))
        else:
            i += 1
    return tables


def _number(cell: str) -> float | None:
    cell = cell.replace("*", "").strip()
    return float(cell) if re.fullmatch(r"\d+\.\d+", cell) else None


def _cited(doc: Path, path: str, key: str) -> dict[str, float]:
    data = json.loads((doc.parent / path).read_text())  # a markdown link is relative to its document
    if key.startswith("all_frames."):
        return data["all_frames"]["methods"][key.split(".", 1)[1]]
    return data["methods"][key]


def check_document(doc: Path) -> list[str]:
    """Problems of one document's metrics tables (empty when every figure matches its source)."""
    problems = []
    where = doc.relative_to(REPO_ROOT) if doc.is_relative_to(REPO_ROOT) else doc.name
    for header, rows in metrics_tables(doc.read_text()):
        columns = {name: header.index(label) for name, label in
                   zip(COLUMNS, ("CD mean", "CD median", "MHD mean", "MHD median")) if label in header}
        for row in rows:
            label, source = row[0], row[-1]
            if source.lower().startswith("paper"):
                continue
            m = _CITATION.search(source)
            if not m:
                problems.append(f"{where}: row {label!r} cites no JSON figures ({source!r})")
                continue
            try:
                cited = _cited(doc, m.group(1), m.group(2))
            except (OSError, KeyError, json.JSONDecodeError) as exc:
                problems.append(f"{where}: row {label!r}: cannot read {m.group(1)} `{m.group(2)}` ({exc!r})")
                continue
            for name, col in columns.items():
                shown = _number(row[col]) if col < len(row) else None
                if shown is None:
                    continue  # a blank cell: the source reports no such figure
                if f"{shown:.3f}" != f"{cited[name]:.3f}":
                    problems.append(f"{where}: row {label!r} {name}: shows {shown:.3f}, "
                                    f"{m.group(1)} `{m.group(2)}` says {cited[name]:.3f}")
    return problems


@pytest.mark.parametrize("name", DOCUMENTS)
def test_every_metrics_figure_matches_the_json_it_cites(name):
    doc = REPO_ROOT / name
    assert metrics_tables(doc.read_text()), f"{name}: no metrics table found"
    assert check_document(doc) == []


def test_a_mistyped_figure_is_caught(tmp_path):
    """The checker itself: a figure one digit off its source, and a row without a source, are both reported."""
    (tmp_path / "m.json").write_text(json.dumps({"methods": {"ours": dict.fromkeys(COLUMNS, 0.3721)}}))
    (tmp_path / "README.md").write_text(
        "| method | CD mean | CD median | MHD mean | MHD median | figures |\n|---|---|---|---|---|---|\n"
        "| ours | **0.372** | 0.372 | 0.373 | 0.372 | [m](m.json) `ours` |\n"
        "| other | 0.1 | 0.1 | 0.1 | 0.1 | measured once |\n")
    problems = check_document(tmp_path / "README.md")
    assert len(problems) == 2 and "mhd_mean: shows 0.373" in problems[0] and "cites no JSON" in problems[1]
