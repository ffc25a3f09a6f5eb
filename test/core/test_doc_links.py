"""Every relative link in the README, docs/ and the model cards reaches a file, and its #anchor a heading.

The cards and docs cite JSON figures, plots and each other's sections; a renamed file or heading
would otherwise leave a reader at a dead link.
"""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
DOCUMENTS = [REPO_ROOT / "README.md", *sorted((REPO_ROOT / "docs").glob("*.md")),
             *sorted((REPO_ROOT / "models").glob("*/README.md"))]  # teachers/ left the tree (cf31252 has it)
_LINK = re.compile(r"\]\(([^)\s]+)\)")
_EXTERNAL = ("http://", "https://", "mailto:")


def heading_anchor(heading: str) -> str:
    """GitHub's anchor of a markdown heading: lower case, punctuation dropped, spaces -> '-'."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


@lru_cache(maxsize=None)
def anchors(doc: Path) -> frozenset[str]:
    """The anchors of ``doc``'s headings (lines starting with '#', outside fenced code); read once per file."""
    out, fenced = set(), False
    for line in doc.read_text().splitlines():
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced and line.startswith("#"):
            out.add(heading_anchor(line.lstrip("#")))
    return frozenset(out)


def dead_links(doc: Path) -> list[str]:
    """``doc``'s relative links whose file is missing, or whose #anchor names no heading of its .md target."""
    problems = []
    for target in _LINK.findall(doc.read_text()):
        if target.startswith(_EXTERNAL):
            continue
        path, _, anchor = target.partition("#")
        linked = doc.parent / path if path else doc
        if not linked.exists():
            problems.append(f"{target}: no such file")
        elif anchor and linked.suffix == ".md" and anchor not in anchors(linked):
            problems.append(f"{target}: no heading #{anchor} in {linked.name}")
    return problems


def test_heading_anchor_follows_github():
    assert heading_anchor(" 7. Which sampling setting: steps x K x threshold") == "7-which-sampling-setting-steps-x-k-x-threshold"
    assert heading_anchor("Speed (benchmark, not a test)") == "speed-benchmark-not-a-test"


def test_a_dead_link_is_found(tmp_path):
    doc = tmp_path / "card.md"
    doc.write_text("# Card\n\n## Speed\n\n[ok](#speed) [gone](missing.json) [bad anchor](#nope) [web](https://x.org/a)\n")
    assert dead_links(doc) == ["missing.json: no such file", "#nope: no heading #nope in card.md"]


@pytest.mark.parametrize("doc", DOCUMENTS, ids=lambda p: str(p.relative_to(REPO_ROOT)))
def test_document_links_resolve(doc):
    assert dead_links(doc) == []
