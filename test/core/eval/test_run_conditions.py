"""Every metrics.json records the conditions it ran under (radarsfd_core.run_conditions, one helper):
`radarsfd evaluate` (shipped model: onnxruntime, weights hash), `radarsfd bag-replay` (a tiny torch
model: no exported graphs, so no recorded hash) and `radarsfd demo`, each run for real on small inputs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from radarsfd_core.cli import main
from radarsfd_core.defaults import default_model_dir
from radarsfd_core.eval.real_sample import shipped_sample_root
from radarsfd_core.model.precision import cpu_model_name
from radarsfd_core.run_conditions import RUN_CONDITIONS_KEY

SHIPPED = default_model_dir()
KEYS = {"backend", "precision", "device", "fallback_reason", "threads", "cpu", "package_version", "python",
        "engines", "model_dir", "model_weights_sha256"}
pytestmark = pytest.mark.skipif(SHIPPED is None, reason="no shipped default model installed (models/)")


def _conditions(metrics_json: Path) -> dict:
    rec = json.loads(metrics_json.read_text())[RUN_CONDITIONS_KEY]
    assert set(rec) == KEYS, sorted(rec)
    assert rec["cpu"]["model_name"] == cpu_model_name() and isinstance(rec["cpu"]["flags"], list)
    assert rec["package_version"] and rec["python"]
    return rec


def _shipped_hashes() -> dict:
    sources = json.loads((SHIPPED / "onnx_manifest.json").read_text())["sources"]
    return {k: v for k, v in sources.items() if k.endswith(".safetensors")}


def test_evaluate_records_onnxruntime_and_the_weights_hash(tmp_path):
    out = tmp_path / "eval"
    assert main(["evaluate", "--radarhd", str(shipped_sample_root()), "--split", "test", "--every", "20",
                 "--methods", "radarsfd", "--threads", "1", "--out", str(out), "--no-progress"]) == 0
    rec = _conditions(out / "metrics.json")
    assert (rec["backend"], rec["precision"], rec["device"]) == ("onnxruntime", "float32", "cpu")
    assert rec["threads"]["requested"] == 1
    assert Path(rec["model_dir"]) == SHIPPED.resolve()
    assert rec["model_weights_sha256"] == _shipped_hashes() and rec["model_weights_sha256"]


def test_bag_replay_records_torch_and_no_hash_for_a_model_without_graphs(tmp_path):
    from radarsfd_core.model.pipelines.testing import make_tiny_pipeline
    from radarsfd_core.sim.recording import write_simulated_bag

    bag, model = tmp_path / "bag", tmp_path / "tiny"
    write_simulated_bag(bag, 2, seed=1, family="corridor")
    make_tiny_pipeline(0).save_pretrained(model)
    out = tmp_path / "replay"
    assert main(["bag-replay", str(bag), "--out", str(out), "--model", str(model), "--dtype", "float32",
                 "--torch-threads", "1", "--grid-frames", "0", "--no-progress"]) == 0
    rec = _conditions(out / "metrics.json")
    assert (rec["backend"], rec["precision"]) == ("torch", "float32")
    assert "no onnx_manifest.json" in rec["fallback_reason"]  # auto fell back: said in the record too
    assert Path(rec["model_dir"]) == model.resolve() and rec["model_weights_sha256"] is None


def test_demo_records_the_conditions_in_both_metrics_files(tmp_path):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--every", "25", "--sim-frames", "1", "--no-progress"]) == 0
    for path in (out / "real_sample" / "metrics.json", out / "real_sample" / "all_frames" / "metrics.json"):
        rec = _conditions(path)
        assert rec["backend"] == "onnxruntime" and rec["model_weights_sha256"] == _shipped_hashes()
