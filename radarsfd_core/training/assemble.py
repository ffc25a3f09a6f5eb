"""Assemble a distilled part (a cheaper ``decoder`` or ``radar_encoder``) into a model directory.

Both distillations (``radarsfd train-decoder``, ``radarsfd train-radar-encoder``) end the same way:
``RUN_DIR/best/`` (a diffusers directory plus ``val_scores.json``) and the teacher's components
become a new model directory with the part as one more component, the best validation threshold,
provenance in ``pipeline_config.json`` and exported, self-tested ONNX graphs. This module is that
one path; each trainer only names its part, its class and its command.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path
from typing import Any

from torch import nn

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.pipelines.radarsfd_pipeline import RadarSFDPipeline, load_pipeline_config, write_pipeline_config
from radarsfd_core.training.config import config_reference, deep_merge, load_config

__all__ = ["assemble_from_run", "assemble_with_component"]

#: the components a teacher directory may carry over into an assembled one
_TEACHER_COMPONENTS = ("vae", "unet", "scheduler", "cond_encoder", "decoder", "radar_encoder")


def _reference(path: Path) -> str:
    """A directory as provenance: as given when relative (``runs/x/best``), else its name (no machine paths)."""
    return path.as_posix() if not path.is_absolute() else path.name


def assemble_with_component(teacher_dir: str | Path, name: str, module: nn.Module, source_dir: Path,
                            out_dir: str | Path, point_threshold: float | None = None,
                            info: dict[str, Any] | None = None, export: bool = True) -> Path:
    """``out_dir`` = the teacher directory's components with component ``name`` (``decoder``,
    ``radar_encoder``) set to ``module``. Provenance goes to ``pipeline_config.json`` ``info[name]``;
    the result must load, and with ``export`` its ONNX graphs are written and self-tested. On failure
    nothing is left behind. The teacher directory is only read."""
    teacher_dir, out_dir = Path(teacher_dir), Path(out_dir)
    if out_dir.resolve() == teacher_dir.resolve():
        raise ConfigError(f"assemble: the output {out_dir} is the teacher directory; choose another")
    if out_dir.exists():
        raise ConfigError(f"assemble: {out_dir} exists; remove it first")
    config = load_pipeline_config(teacher_dir)
    out_dir.mkdir(parents=True)
    try:
        for comp in _TEACHER_COMPONENTS:
            if comp != name and (teacher_dir / comp).is_dir():
                shutil.copytree(teacher_dir / comp, out_dir / comp)
        module.save_pretrained(str(out_dir / name), safe_serialization=True)
        new_info = dict(config.info, **{name: dict(info or {}, source=_reference(source_dir),
                                                   teacher=_reference(teacher_dir))})
        config = replace(config, info=new_info,
                         point_threshold=config.point_threshold if point_threshold is None else float(point_threshold))
        write_pipeline_config(out_dir, config)
        RadarSFDPipeline.from_pretrained(out_dir)  # the assembled directory loads (its parts fit the vae)
        if export:
            from radarsfd_core.model.backends.graphs import export_graphs

            export_graphs(out_dir)
    except (CheckpointError, ConfigError):
        shutil.rmtree(out_dir, ignore_errors=True)
        raise
    return out_dir


def assemble_from_run(config_path: str | Path, defaults: dict[str, Any], name: str, module_cls: type,
                      command: str, out_dir: str | Path, threshold: float | None = None,
                      overrides: dict[str, Any] | None = None, export: bool = True) -> Path:
    """:func:`assemble_with_component` of a distillation config's teacher and its ``RUN_DIR/best``
    (loaded as ``module_cls``), at the best validation threshold unless ``threshold`` is given.
    ``command`` (``train-decoder``) names the training command in the error for an untrained run."""
    config = load_config(config_path, defaults)
    config = deep_merge(config, overrides) if overrides else config
    best = Path(config["run_dir"]) / "best"
    scores_file = best / "val_scores.json"
    if not scores_file.is_file():
        raise CheckpointError(f"assemble: {best} has no val_scores.json (train first: radarsfd {command} --config {config_path})")
    scores = json.loads(scores_file.read_text())
    info = dict(config=config_reference(config_path), step=scores.get("step"),
                val={k: scores[k] for k in ("cd_mean", "cd_median", "mhd_mean", "mhd_median", "threshold", "n_frames")},
                teacher_val=scores.get("teacher"))
    module = module_cls.from_pretrained(str(best), use_safetensors=True, local_files_only=True)
    return assemble_with_component(config["teacher"]["path"], name, module, best, out_dir,
                                   scores["threshold"] if threshold is None else threshold, info, export)
