"""The shipped models' and kept teachers' pipeline_config.json: valid through PipelineConfig, provenance the repository can resolve."""

from __future__ import annotations

from pathlib import Path

import pytest

from radarsfd_core.model.pipelines.radarsfd_pipeline import load_pipeline_config
from radarsfd_core.training.config import config_reference

REPO = Path(__file__).resolve().parents[3]
# the shipped models and the teachers kept beside them (teachers/): both must name a config of this repository
SHIPPED = sorted(p.parent for folder in ("models", "teachers") for p in (REPO / folder).glob("*/pipeline_config.json"))


@pytest.mark.skipif(not SHIPPED, reason="no shipped model under models/")
@pytest.mark.parametrize("model_dir", SHIPPED, ids=lambda p: p.name)
def test_training_config_is_a_file_of_this_repository(model_dir):
    info = load_pipeline_config(model_dir).info
    ref = info["config"]
    assert not Path(ref).is_absolute(), f"{model_dir.name}: absolute config path {ref!r}"
    assert (REPO / ref).is_file(), f"{model_dir.name}: {ref!r} is not a file of the repository"


def test_config_reference_is_repo_relative_or_a_name(tmp_path, monkeypatch):
    monkeypatch.chdir(REPO)
    assert config_reference(REPO / "config" / "train_debug.yaml") == "config/train_debug.yaml"
    assert config_reference(tmp_path / "runs" / "local.yaml") == "local.yaml"
    assert config_reference(None) is None
