"""The shipped models' pipeline_config.json: valid through PipelineConfig, provenance the repository can resolve."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from radarsfd_core.model.pipelines.radarsfd_pipeline import load_pipeline_config
from radarsfd_core.training.config import config_reference

REPO = Path(__file__).resolve().parents[3]
SHIPPED = sorted(p.parent for p in (REPO / "models").glob("*/pipeline_config.json"))
# the parts a model records the training config of, besides its own (info.config)
PARTS = ("unet", "decoder", "radar_encoder")


def recorded_configs(info: dict[str, Any]) -> dict[str, str]:
    """Every training config a model's ``info`` names: ``config`` and each part's ``<part>.config``."""
    out = {"config": info.get("config")}
    out.update({f"{part}.config": info[part].get("config") for part in PARTS if isinstance(info.get(part), dict)})
    return out


@pytest.mark.skipif(not SHIPPED, reason="no shipped model under models/")
@pytest.mark.parametrize("model_dir", SHIPPED, ids=lambda p: p.name)
def test_every_recorded_training_config_is_a_recipe_of_this_repository(model_dir):
    """A user rebuilding a shipped model follows the configs its provenance names: each one must be a
    recipe under recipes/, named relative to the repository root."""
    refs = recorded_configs(load_pipeline_config(model_dir).info)
    assert refs["config"], f"{model_dir.name}: no info.config"
    for key, ref in refs.items():
        assert ref, f"{model_dir.name}: info.{key} is empty"
        assert not Path(ref).is_absolute(), f"{model_dir.name}: info.{key} is an absolute path {ref!r}"
        assert Path(ref).parts[0] == "recipes", f"{model_dir.name}: info.{key} {ref!r} is not under recipes/"
        assert (REPO / ref).is_file(), f"{model_dir.name}: info.{key} {ref!r} is not a file of the repository"


def test_the_default_records_each_parts_recipe():
    """The default was assembled from four trained parts: all four configs are recorded."""
    from radarsfd_core.defaults import DEFAULT_MODEL_NAME

    model_dir = REPO / "models" / DEFAULT_MODEL_NAME
    if not model_dir.is_dir():
        pytest.skip("the default model is not in this checkout")
    assert set(recorded_configs(load_pipeline_config(model_dir).info)) == {"config", *(f"{p}.config" for p in PARTS)}


def test_config_reference_is_repo_relative_or_a_name(tmp_path, monkeypatch):
    monkeypatch.chdir(REPO)
    assert config_reference(REPO / "recipes" / "debug.yaml") == "recipes/debug.yaml"
    assert config_reference(tmp_path / "runs" / "local.yaml") == "local.yaml"
    assert config_reference(None) is None
