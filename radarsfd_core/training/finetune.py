"""Adapt a model to a user's own recording (``radarsfd finetune``): their room, their radar, their CPU.

The input is a folder from ``radarsfd pairs-from-bag`` (``train/`` and ``heldout/`` pair files, split by
time). What adapts best in a short CPU budget is the U-Net alone: the frozen autoencoder defines the
latent space every part shares, and the model's cheaper radar encoder and decoder keep working in it.
So the U-Net is trained (:data:`FINETUNE_RECIPE`) exactly on the path the model runs: the radar latent
comes from the model's own radar encoder, a pixel loss (when a recipe turns it on) decodes with its own
decoder, and every validation runs the whole model on the held-out part. Then, in order:

1. the best U-Net (by held-out CD + MHD) goes into a copy of the model's directory, and its ONNX graphs
   are exported and self-tested (the node's default backend), so what follows fits what the node runs;
2. its point threshold (constants and ramps) and its confidence map are fitted on the held-out part;
3. the held-out part is scored, before and after, against the radar input and CFAR, and written
   into the model card (``README.md``) and ``finetune.json``.

The work directory (``OUT.work`` unless given) holds the latent cache and checkpoints: a SIGTERM or
Ctrl-C checkpoints and exits, and the same command again resumes within the same budget. Seeded:
the same pairs, model, seed and number of steps give the same U-Net.
"""

from __future__ import annotations

import json
import logging
import shutil
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
from torch import nn
from torch.utils.data import Dataset

from radarsfd_core.errors import CheckpointError, ConfigError, DatasetError
from radarsfd_core.model.models.conditioning import radar_latent
from radarsfd_core.model.pipelines.radarsfd_pipeline import RadarSFDPipeline, load_pipeline_config, write_pipeline_config
from radarsfd_core.training.data import LatentPairDataset
from radarsfd_core.training.train_denoiser import DenoiserTrainer, pipeline_config

__all__ = ["DEFAULT_MINUTES", "FINETUNE_RECIPE", "FinetuneResult", "FinetuneTrainer", "finetune"]

log = logging.getLogger("radarsfd.finetune")

FINETUNE_RECIPE = Path(__file__).resolve().parents[1] / "data" / "finetune.yaml"
#: the default wall-time budget of the training, minutes (latent cache included)
DEFAULT_MINUTES = 20.0
#: what a share of RadarHD pairs is when ``--radarhd`` is given
DEFAULT_RADARHD_SHARE = 0.25
#: the held-out scoring and calibration look at every n-th held-out frame
HELDOUT_EVERY = 2
#: threshold candidates fitted on the held-out part: constants and the far ends of ramps
CALIBRATION_THRESHOLDS = (0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
CALIBRATION_FAR_THRESHOLDS = (0.3, 0.5, 0.7, 0.9)


#: (recipe section, setting) the recipe must share with the base model: its U-Net is trained under them
_SHARED_WITH_BASE = (("model", "conditioning"), ("model", "alignment"), ("schedule", "prediction_type"),
                     ("inference", "init_noise"))


class FinetuneResult(NamedTuple):
    """What a fine-tune made: the model directory, its report, or why it stopped early."""

    model_dir: Path | None  # None when the run was interrupted (rerun the command to resume)
    report: dict[str, Any]
    stopped_by: str | None


class FinetuneTrainer(DenoiserTrainer):
    """The denoiser trainer on a base model's own parts: its radar encoder for the radar latents, its
    decoder for the pixel loss and the validation pipeline, its scheduler."""

    progress_label = "finetune"

    def __init__(self, config_path: str | Path, base_model: str | Path, resume: bool = False, progress: bool = True,
                 overrides: dict[str, Any] | None = None):
        super().__init__(config_path, resume, progress, overrides)
        base = RadarSFDPipeline.from_pretrained(base_model, device=self.device, dtype="float32", channels_last=False)
        self.base_model = Path(base_model)
        self.base_config = base.config
        self.radar_encoder = None if base.radar_encoder is None else base.radar_encoder.eval().requires_grad_(False)
        self.decoder = None if base.decoder is None else base.decoder.eval().requires_grad_(False)
        self.base_scheduler = base.scheduler
        self.objective.decoder = self.decoder
        self.radar_z: np.ndarray | None = None
        for section, key in _SHARED_WITH_BASE:
            if getattr(self.base_config, key) != self.config[section][key]:
                raise ConfigError(f"finetune: the recipe's {section}.{key} differs from {base_model}'s "
                                  f"({getattr(self.base_config, key)!r})")

    def prepare(self) -> bool:
        """The latent cache, then the radar latents of the model's own radar encoder (fast: one small
        convolution per pair), which replace the vae-encoded ones the cache holds."""
        if not super().prepare():
            return False
        self.radar_z = self._radar_latents()
        return True

    @torch.no_grad()
    def _radar_latents(self) -> np.ndarray:
        out = []
        for start in range(0, len(self.train_pairs), 64):
            radars = [self.train_pairs.load(i)[0] for i in range(start, min(start + 64, len(self.train_pairs)))]
            bev = torch.from_numpy(np.stack(radars).astype(np.float32) / 255.0)[:, None].to(self.device)
            out.append(radar_latent(self.vae, bev, self.config["model"]["alignment"],
                                    encoder=self.radar_encoder).float().cpu().numpy())
        return np.concatenate(out)

    def build_dataset(self) -> Dataset:
        if self.latent_cache is None or self.radar_z is None:
            raise ConfigError("finetune: needs the latent cache (latent_cache.enabled: true)")
        return LatentPairDataset(self.train_pairs, self.radar_z, self.latent_cache["lidar_z"],
                                 self.config["data"]["lidar_target"], self.needs_images)

    def _resume_from_latest(self) -> None:
        """Resume, and keep the whole run within one budget: the time the interrupted runs trained counts."""
        super()._resume_from_latest()
        if self.stop.max_s is not None and self.elapsed_before_s:
            self.stop.max_s = max(0.0, self.stop.max_s - self.elapsed_before_s)

    def ema_pipeline(self) -> RadarSFDPipeline:
        modules = self.ema_copies()
        return RadarSFDPipeline(self.vae, modules["unet"], self.base_scheduler,
                                pipeline_config(self.config, self.base_scheduler), device=self.device, dtype="float32",
                                channels_last=self.settings["channels_last"], decoder=self.decoder,
                                radar_encoder=self.radar_encoder)


def check_pairs_folder(pairs: Path) -> dict[str, Any]:
    """The manifest of a ``radarsfd pairs-from-bag`` folder, with both parts present (DatasetError otherwise)."""
    from radarsfd_core.io.datasets.bag_pairs import HELDOUT_DIR, MANIFEST, TRAIN_DIR, read_bag_pairs_manifest
    from radarsfd_core.io.datasets.pair_files import list_pair_files

    if not (pairs / MANIFEST).is_file():
        raise DatasetError(f"--pairs {pairs}: no {MANIFEST}; make the folder with radarsfd pairs-from-bag")
    manifest = read_bag_pairs_manifest(pairs)
    list_pair_files(pairs / TRAIN_DIR, f"--pairs {pairs}: training part")
    list_pair_files(pairs / HELDOUT_DIR, f"--pairs {pairs}: held-out part")
    return manifest


def _recipe_overrides(pairs: Path, base: Path, work: Path, minutes: float, seed: int, threads: int | None,
                      radarhd: str | Path | None, radarhd_share: float, device: str) -> dict[str, Any]:
    from radarsfd_core.io.datasets.bag_pairs import HELDOUT_DIR, TRAIN_DIR

    data: dict[str, Any] = {"npz_dir": str(pairs / TRAIN_DIR), "val_npz_dir": str(pairs / HELDOUT_DIR)}
    if radarhd is not None:
        data.update(radarhd_share=float(radarhd_share), root=None if radarhd is True else str(radarhd))
    return {"run_dir": str(work), "seed": int(seed), "data": data,
            "autoencoder": {"path": str(base / "vae")},
            "model": {"unet": {"pretrained_path": str(base / "unet")}},
            "training": {"max_minutes": float(minutes), "threads": threads, "device": device}}


def finetune(pairs: str | Path, out: str | Path, base_model: str | Path | None = None,
             minutes: float = DEFAULT_MINUTES, seed: int = 0, radarhd: str | Path | bool | None = None,
             radarhd_share: float = DEFAULT_RADARHD_SHARE, work_dir: str | Path | None = None,
             threads: int | None = None, device: str = "auto", progress: bool = True,
             max_steps: int | None = None, recipe: str | Path = FINETUNE_RECIPE) -> FinetuneResult:
    """Fine-tune ``base_model`` (default: the shipped model) on ``pairs`` and write model directory ``out``
    (module docstring). ``radarhd``: also train on RadarHD pairs (True: the default clone, or its root),
    ``radarhd_share`` of the training pairs. ``max_steps`` caps the steps (tests, reproducible runs).
    ``recipe``: another training recipe (a YAML that may take ``base:`` the shipped one)."""
    from radarsfd_core.defaults import resolve_model_dir
    from radarsfd_core.training.config import DENOISER_DEFAULTS, deep_merge, load_config

    t0 = time.monotonic()
    pairs, out = Path(pairs), Path(out)
    base = resolve_model_dir(base_model)
    if out.exists():
        raise ConfigError(f"--out {out} exists; choose a new model directory")
    if not minutes > 0:
        raise ConfigError(f"--minutes: expected a positive number, got {minutes}")
    manifest = check_pairs_folder(pairs)
    work = Path(work_dir) if work_dir is not None else out.with_name(out.name + ".work")
    overrides = _recipe_overrides(pairs, base, work, minutes, seed, threads, radarhd, radarhd_share, device)
    if max_steps is not None:
        overrides["training"]["max_steps"] = int(max_steps)
    resume = (work / "checkpoints" / "latest").is_file()
    if resume:
        previous = json.loads((work / "config.json").read_text())
        wanted = deep_merge(load_config(recipe, DENOISER_DEFAULTS), overrides)
        for key in ("data", "seed", "model"):
            if previous.get(key) != json.loads(json.dumps(wanted[key], default=str)):
                raise ConfigError(f"finetune: {work} holds an interrupted run with other {key} settings; "
                                  f"remove it or give another --work-dir")
        log.info("resuming the interrupted fine-tune in %s", work)
    trainer = FinetuneTrainer(recipe, base, resume=resume, progress=progress, overrides=overrides)
    summary = trainer.run()
    stopped = summary.get("stopped_by")
    if stopped not in (None, "max_minutes"):
        return FinetuneResult(None, {"stopped_by": stopped, "work_dir": str(work), "step": summary.get("step")}, stopped)
    train_s = time.monotonic() - t0
    model_dir = _assemble(work / "best", base, out, trainer.config, manifest)
    try:
        calibration = _calibrate(model_dir, pairs, progress)
        scores = _score_heldout(pairs, base, model_dir, progress)
    except Exception:
        shutil.rmtree(model_dir, ignore_errors=True)
        raise
    report = _report(pairs, base, model_dir, manifest, trainer, summary, calibration, scores, minutes, train_s,
                     time.monotonic() - t0, radarhd, radarhd_share)
    (model_dir / "finetune.json").write_text(json.dumps(report, indent=2) + "\n")
    from radarsfd_core.training.finetune_card import write_finetune_card

    write_finetune_card(model_dir, report)
    return FinetuneResult(model_dir, report, stopped)


def _assemble(best: Path, base: Path, out: Path, config: dict[str, Any], manifest: dict[str, Any]) -> Path:
    """``out`` = ``base``'s directory with the run's best U-Net; the base's calibrations are dropped
    (they were fitted on its outputs), the provenance recorded."""
    from diffusers import UNet2DConditionModel

    from radarsfd_core.training.assemble import assemble_with_component
    from radarsfd_core.training.checkpoint import module_tensors, tensors_sha256

    if not (best / "pipeline_config.json").is_file():
        raise CheckpointError(f"finetune: {best} was never written (no validation ran); give more --minutes")
    run_cfg = load_pipeline_config(best)
    unet = UNet2DConditionModel.from_pretrained(str(best / "unet"), use_safetensors=True, local_files_only=True)
    info = dict(recipe="radarsfd_core/data/finetune.yaml", step=run_cfg.info.get("step"), val=run_cfg.info.get("val"),
                weights_sha256=tensors_sha256(module_tensors({"unet": unet})),
                pairs=dict(bags=manifest.get("bags"), radar_config=(manifest.get("radar_config") or {}).get("name")))
    # exported here, before calibration: the threshold and the confidence map are fitted on what the node runs
    model_dir = assemble_with_component(base, "unet", unet, best, out, run_cfg.point_threshold, info, export=True)
    cfg = load_pipeline_config(model_dir)
    write_pipeline_config(model_dir, replace(cfg, point_threshold_far=None, num_inference_steps=1, ensemble_size=1))
    return model_dir


def _calibrate(model_dir: Path, pairs: Path, progress: bool) -> dict[str, Any]:
    """Threshold (constants and ramps, CD + MHD) and confidence map, both fitted on the held-out part."""
    from radarsfd_core.eval.confidence_calibration import calibrate_confidence
    from radarsfd_core.eval.threshold_calibration import calibrate_point_threshold
    from radarsfd_core.io.datasets.bag_pairs import HELDOUT_DIR

    held = pairs / HELDOUT_DIR
    thr = calibrate_point_threshold(model_dir, None, CALIBRATION_THRESHOLDS, every=HELDOUT_EVERY, write=True,
                                    progress=progress, criterion="cd+mhd", far_thresholds=CALIBRATION_FAR_THRESHOLDS,
                                    pairs=held)
    result: dict[str, Any] = {"point_threshold": thr.threshold, "point_threshold_far": thr.threshold_far,
                              "frames": thr.frames}
    try:
        conf = calibrate_confidence(model_dir, None, every=HELDOUT_EVERY, write=True, progress=progress,
                                    range_bands=10, pairs=held)
        result["confidence_ece_heldout"] = {"raw": conf.ece_raw_heldout, "calibrated": conf.ece_calibrated_heldout}
    except ConfigError as err:  # too few points or stretches to cross-check a map: the raw confidence stays
        log.warning("confidence map not fitted: %s", err)
        result["confidence_map"] = f"not fitted: {err}"
    return result


def _score_heldout(pairs: Path, base: Path, model_dir: Path, progress: bool) -> dict[str, Any]:
    """RadarHD-protocol figures on the held-out part: radar input, CFAR, the base model, the tuned one."""
    from radarsfd_core.eval.evaluate import baseline_methods, evaluate_pair_files, model_method
    from radarsfd_core.frame_processing import FrameProcessor
    from radarsfd_core.io.datasets.bag_pairs import HELDOUT_DIR

    methods: dict[str, Any] = baseline_methods()
    for name, directory in (("before", base), ("after", model_dir)):
        methods[name] = model_method(FrameProcessor(directory, backend="onnxruntime"))
    result = evaluate_pair_files(pairs / HELDOUT_DIR, methods, every=HELDOUT_EVERY, progress=progress)
    return {"frames": len(result.frames), "every": HELDOUT_EVERY, "methods": result.summary}


def _report(pairs, base, model_dir, manifest, trainer, summary, calibration, scores, minutes, train_s, total_s,
            radarhd, radarhd_share) -> dict[str, Any]:
    from radarsfd_core.run_conditions import run_conditions

    counts = manifest.get("counts", {})
    return {
        "model": model_dir.name,
        "base_model": base.name,
        "pairs": {"folder": pairs.name, "bags": manifest.get("bags"), "recording_s": manifest.get("duration_s"),
                  "radar_config": (manifest.get("radar_config") or {}).get("name"), "counts": counts,
                  "train_pairs_used": len(trainer.train_pairs)},
        "radarhd_share": radarhd_share if radarhd is not None else 0.0,
        "budget_minutes": minutes,
        "training": {"steps": summary.get("step"), "best_step": (trainer.run_dir / "best").is_dir() and
                     load_pipeline_config(trainer.run_dir / "best").info.get("step"),
                     "seconds": round(train_s, 1), "device": str(trainer.device), "threads": torch.get_num_threads(),
                     "weights_sha256": summary.get("weights_sha256"), "resumed_from": summary.get("resumed_from")},
        "total_seconds": round(total_s, 1),
        "calibration": calibration,
        "heldout": scores,
        "run_conditions": run_conditions(None),
    }
