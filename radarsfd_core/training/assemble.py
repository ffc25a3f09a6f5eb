"""Assemble a trained part (a ``decoder``, ``radar_encoder`` or ``unet``) into a model directory.

The distillations (``radarsfd train-decoder``, ``train-radar-encoder``, ``distill-unet``) end the
same way: ``RUN_DIR/best/`` (a diffusers directory plus ``val_scores.json``) and the teacher's
components become a new model directory with the part replaced or added, the best validation
threshold, provenance in ``pipeline_config.json`` and exported, self-tested ONNX graphs. A denoiser
run (``radarsfd train --assemble DIR --parts-from MODEL``) ends there too: its U-Net goes in
beside another model's parts trained against the same frozen autoencoder. This module is that one
path; each command only names its part, its class and its command.

Calibrations fitted on the teacher's outputs (per-setting thresholds, confidence maps) do not
carry over: a new part changes the outputs they were fitted on. Re-run ``radarsfd
calibrate-threshold`` / ``calibrate-confidence`` on the assembled directory.
"""

from __future__ import annotations

import json
import logging
import shutil
from dataclasses import replace
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file
from torch import nn

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.pipelines.radarsfd_pipeline import RadarSFDPipeline, load_pipeline_config, write_pipeline_config
from radarsfd_core.training.config import config_reference, deep_merge, load_config

__all__ = ["assemble_denoiser_run", "assemble_from_run", "assemble_with_component", "check_same_denoiser_setting",
           "check_same_vae"]

log = logging.getLogger(__name__)

#: the components a teacher directory may carry over into an assembled one
_TEACHER_COMPONENTS = ("vae", "unet", "scheduler", "cond_encoder", "decoder", "radar_encoder")


def _reference(path: Path) -> str:
    """A directory as provenance: as given when relative (``runs/x/best``), else its name (no machine paths)."""
    return path.as_posix() if not path.is_absolute() else path.name


def assemble_with_component(teacher_dir: str | Path, name: str, module: nn.Module, source_dir: Path,
                            out_dir: str | Path, point_threshold: float | None = None,
                            info: dict[str, Any] | None = None, export: bool = True,
                            settings: dict[str, Any] | None = None) -> Path:
    """``out_dir`` = the teacher directory's components with component ``name`` (``decoder``,
    ``radar_encoder``, ``unet``) set to ``module``, and the pipeline ``settings`` that belong to that
    component (the U-Net's ``mode``) replaced. Provenance goes to ``pipeline_config.json`` ``info[name]``;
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
        dropped = sorted({*config.point_thresholds, *config.confidence_maps})
        if dropped:
            log.warning("assemble: %s's calibrations for %s were fitted on its own outputs and are not copied; "
                        "re-run radarsfd calibrate-threshold / calibrate-confidence on %s", teacher_dir, dropped, out_dir)
        new_info = dict(config.info, **{name: dict(dict(source=_reference(source_dir), teacher=_reference(teacher_dir)),
                                                   **(info or {}))})
        config = replace(config, **(settings or {}), info=new_info, point_thresholds={}, point_thresholds_far={},
                         confidence_maps={},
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
                      overrides: dict[str, Any] | None = None, export: bool = True,
                      parts_from: str | Path | None = None) -> Path:
    """:func:`assemble_with_component` of a distillation config's teacher and its ``RUN_DIR/best``
    (loaded as ``module_cls``), at the best validation threshold unless ``threshold`` is given.
    ``command`` (``train-decoder``) names the training command in the error for an untrained run.

    ``parts_from``: put the component into that model directory's components instead of the
    teacher's (a decoder distilled against one model, shipped with another's smaller U-Net). It must
    share the teacher's frozen vae (same tensors), the latent space the component was trained in; the
    run's validation used the teacher's other parts, so validate and calibrate the result."""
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
    teacher = target = Path(config["teacher"]["path"])
    if parts_from is not None:
        target = Path(parts_from)
        check_same_vae(teacher, target, f"the teacher {teacher}")
        info.update(teacher=_reference(teacher), parts_from=_reference(target))
    return assemble_with_component(target, name, module, best, out_dir,
                                   scores["threshold"] if threshold is None else threshold, info, export)


def check_same_vae(reference: Path, other: Path, owner: str) -> None:
    """A trained part only works where the frozen autoencoder it was trained with (``reference``'s,
    named ``owner`` in the error) defines the latent: ``other``'s vae must hold the same tensors."""
    weights = Path("vae") / "diffusion_pytorch_model.safetensors"
    if not (other / "pipeline_config.json").is_file():
        raise ConfigError(f"assemble: --parts-from {other} is not a model directory (no pipeline_config.json)")
    if not (other / weights).is_file() or not _same_tensors(reference / weights, other / weights):
        raise CheckpointError(f"assemble: {other}'s vae is not {owner}'s frozen autoencoder; its parts work in "
                              "another latent space")


#: pipeline settings a denoiser run and the model lending it parts must share (``mode``, diffusion or
#: regressor, is the U-Net's own and comes with it: the parts encode and decode the same latents either way)
_SHARED_SETTINGS = ("conditioning", "alignment", "prediction_type", "init_noise")


def check_same_denoiser_setting(reference: Path, other: Path, owner: str | None = None) -> None:
    """Two model directories whose U-Nets must be interchangeable (a run's U-Net among another
    model's parts, or two U-Nets interpolated) share the pipeline settings a U-Net is trained under
    and the scheduler; ``owner`` names ``reference`` in the errors."""
    owner = owner or str(reference)
    ref_cfg, other_cfg = load_pipeline_config(reference), load_pipeline_config(other)
    for key in _SHARED_SETTINGS:
        if getattr(ref_cfg, key) != getattr(other_cfg, key):
            raise ConfigError(f"assemble: {key} differs between {owner} ({getattr(ref_cfg, key)!r}) and "
                              f"{other} ({getattr(other_cfg, key)!r})")
    schedulers = [{k: v for k, v in json.loads((d / "scheduler" / "scheduler_config.json").read_text()).items()
                   if not k.startswith("_")} for d in (reference, other)]
    if schedulers[0] != schedulers[1]:
        raise ConfigError(f"assemble: {owner}'s scheduler differs from {other}'s")


def _same_tensors(a: Path, b: Path) -> bool:
    """Whether two safetensors files hold the same tensors (names, shapes, values)."""
    ta, tb = load_file(str(a)), load_file(str(b))
    return ta.keys() == tb.keys() and all(ta[k].shape == tb[k].shape and torch.equal(ta[k], tb[k]) for k in ta)


def assemble_denoiser_run(config_path: str | Path, defaults: dict[str, Any], parts_from: str | Path,
                          out_dir: str | Path, threshold: float | None = None,
                          overrides: dict[str, Any] | None = None, export: bool = True) -> Path:
    """A model directory = ``parts_from``'s components (its decoder, radar encoder) with a denoiser
    run's ``RUN_DIR/best`` U-Net, at the run's validation threshold unless ``threshold`` is given.

    The parts only fit a U-Net trained in the same latent space: the run's frozen autoencoder must be
    ``parts_from``'s (same tensors) and its scheduler and pipeline settings the same, else a named
    error. The run's validation used the vae's own encoder and decoder, so validate the result."""
    from diffusers import UNet2DConditionModel

    config = load_config(config_path, defaults)
    config = deep_merge(config, overrides) if overrides else config
    best, parts_from = Path(config["run_dir"]) / "best", Path(parts_from)
    if not (best / "pipeline_config.json").is_file():
        raise CheckpointError(f"assemble: {best} has no pipeline_config.json (train first: radarsfd train --config {config_path})")
    run_cfg = load_pipeline_config(best)
    check_same_denoiser_setting(best, parts_from, "the run")
    check_same_vae(best, parts_from, "the run")
    unet = UNet2DConditionModel.from_pretrained(str(best / "unet"), use_safetensors=True, local_files_only=True)
    info = dict(config=config_reference(config_path), step=run_cfg.info.get("step"), val=run_cfg.info.get("val"))
    return assemble_with_component(parts_from, "unet", unet, best, out_dir,
                                   run_cfg.point_threshold if threshold is None else threshold, info, export,
                                   settings={"mode": run_cfg.mode})
