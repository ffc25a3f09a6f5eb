"""The several-radars figures in docs/ros.md are docs/results/multi_radar.json's, to the printed digit
(benchmarks/multi_radar.py writes the JSON; a re-run that changes it must change the document)."""

from __future__ import annotations

import json
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
RESULTS = json.loads((REPO / "docs" / "results" / "multi_radar.json").read_text())
DOC = (REPO / "docs" / "ros.md").read_text()


def model_rows() -> list[str]:
    return [f"| {r['threads']} | {r['radars']} | {r['model_ms_per_frame']:.2f} | {r['model_cost_vs_one_radar']:.2f} | "
            f"{r['cpu_ms_per_frame']:.2f} | {r['cpu_cost_vs_one_radar']:.2f} |" for r in RESULTS["model"]["rows"]]


def node_rows() -> list[str]:
    rows = []
    for key in sorted(k for k in RESULTS if k.startswith("node_threads_")):
        for r in RESULTS[key]["rows"]:
            per_frame = 1e3 * r["node_cpu_share"] / (r["rate_hz"] * r["radars"])
            rows.append(f"| {r['radars']} x {r['rate_hz']:g} Hz | {r['phase']} | {r['torch_threads']} | "
                        f"{r['processed']} / {r['published']} | {r['node_cpu_share']:.2f} | {per_frame:.1f} | "
                        f"{r['latency_ms_p50']:.0f} | {r['batch_size_mean']:.2f} |")
    return rows


def test_model_table_is_the_json():
    missing = [row for row in model_rows() if row not in DOC]
    assert not missing, missing


def test_node_table_is_the_json():
    assert len(node_rows()) >= 5
    missing = [row for row in node_rows() if row not in DOC]
    assert not missing, missing
