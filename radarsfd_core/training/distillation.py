"""What the three distillations share (``radarsfd train-decoder``, ``train-radar-encoder``,
``distill-unet``): one part of a frozen teacher pipeline is replaced by a cheaper student.

:class:`ComponentDistiller` is that common shell on :class:`~radarsfd_core.training.trainer.Trainer`:
the teacher loaded in float32, the train / validation pairs, the teacher scored once on the
validation frames (``RUN_DIR/teacher_val.json``), validation of the student in place of the
teacher's part, and the student saved as ``RUN_DIR/best`` (with ``val_scores.json``) and
``RUN_DIR/final``. A distiller names its :attr:`~ComponentDistiller.component` and supplies the
model, the data and the loss.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from torch import nn
from torch.utils.data import Dataset

from radarsfd_core.errors import ConfigError
from radarsfd_core.model.pipelines.radarsfd_pipeline import RadarSFDPipeline
from radarsfd_core.training.data import PairSource, make_sources
from radarsfd_core.training.trainer import Trainer
from radarsfd_core.training.validation import ValResult, validate

__all__ = ["ComponentDistiller", "RadarBevs", "load_pretrained_student"]

#: the pipeline parts a student may replace
COMPONENTS = ("decoder", "radar_encoder", "unet")


class RadarBevs(Dataset):
    """The radar BEVs of a pair source as ``[1,256,64]`` float 0..1 (the lidar is not needed)."""

    def __init__(self, source: PairSource):
        self.source = source

    def __len__(self) -> int:
        return len(self.source)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        radar = self.source.load(i)[0]
        return {"radar": torch.from_numpy(radar.astype(np.float32) / 255.0)[None], "index": torch.tensor(i)}


class ComponentDistiller(Trainer):
    """A student for the teacher pipeline's part :attr:`component`, trained in float32."""

    #: the teacher part the student replaces (one of :data:`COMPONENTS`)
    component = ""

    def __init__(self, config_path: str | Path, resume: bool = False, progress: bool = True,
                 overrides: dict[str, Any] | None = None):
        super().__init__(config_path, resume, progress, overrides)
        if self.component not in COMPONENTS:
            raise TypeError(f"{type(self).__name__}.component: expected one of {COMPONENTS}, got {self.component!r}")
        if self.settings["autocast"] != "none":
            raise ConfigError(f"training.autocast: {self.progress_label} distillation runs in float32 (set 'none')")
        self.teacher_dir = Path(self.config["teacher"]["path"])
        self.teacher = RadarSFDPipeline.from_pretrained(self.teacher_dir, device=self.device, dtype="float32",
                                                        channels_last=self.settings["channels_last"])
        self.train_pairs, self.val_pairs = make_sources(self.config["data"])

    # -- what most distillers share (the decoder's overrides them) -------------------------------
    def prepare(self) -> bool:
        self.score_teacher_once()
        return True

    def build_dataset(self) -> Dataset:
        """The radar BEVs of the training pairs: the teacher computes the targets in the loop."""
        return RadarBevs(self.train_pairs)

    def require_zero_init_noise(self) -> None:
        """A distilled single step starts from x_T = 0: a diffusion teacher must sample from zeros."""
        cfg = self.teacher.config
        if cfg.mode == "diffusion" and cfg.init_noise != "zero":
            raise ConfigError(f"teacher {self.teacher_dir}: init_noise {cfg.init_noise!r}; the distilled single step "
                              f"starts from x_T = 0 (init_noise 'zero')")

    # -- the teacher ---------------------------------------------------------------------------
    def pipeline_with(self, student: nn.Module | None) -> RadarSFDPipeline:
        """The teacher pipeline with ``student`` as its :attr:`component` (``None``: the teacher itself)."""
        t = self.teacher
        if student is None:
            return t
        parts = dict(unet=t.unet, decoder=t.decoder, radar_encoder=t.radar_encoder)
        parts[self.component] = student
        return RadarSFDPipeline(t.vae, parts["unet"], t.scheduler, t.config, t.cond_encoder, device=self.device,
                                dtype="float32", channels_last=t.channels_last, decoder=parts["decoder"],
                                radar_encoder=parts["radar_encoder"])

    def score_teacher_once(self) -> None:
        """Score the teacher on the validation frames unless ``RUN_DIR/teacher_val.json`` holds it already;
        :attr:`teacher_val` is that score without the per-threshold table."""
        teacher_file = self.run_dir / "teacher_val.json"
        if not teacher_file.is_file():
            result = self.score(None)
            teacher_file.write_text(json.dumps(dict(result, teacher=str(self.teacher_dir)), indent=2))
        self.teacher_val = {k: v for k, v in json.loads(teacher_file.read_text()).items() if k != "per_threshold"}

    # -- validation ----------------------------------------------------------------------------
    @torch.no_grad()
    def score(self, student: nn.Module | None) -> ValResult:
        """The validation frames through :meth:`pipeline_with` ``student`` (1 step, K = 1, seed 0), scored
        with the RadarHD protocol over the threshold sweep."""
        pipe = self.pipeline_with(student)
        vcfg = self.config["validation"]
        return validate(lambda radar: pipe(radar, steps=1, samples=1, seed=0).bev, self.val_pairs,
                        vcfg["thresholds"], int(vcfg["batch_size"]), criterion=vcfg["criterion"])

    def run_validation(self) -> tuple[ValResult, nn.Module]:
        student = self.ema_copies()[self.component]
        return self.score(student), student

    def save_best(self, student: nn.Module, result: ValResult) -> None:
        best = self.run_dir / "best"
        student.save_pretrained(str(best), safe_serialization=True)
        (best / "val_scores.json").write_text(json.dumps(dict(result, step=self.step, teacher=self.teacher_val),
                                                         indent=2))

    def save_final(self) -> None:
        self.ema_copies()[self.component].save_pretrained(str(self.run_dir / "final"), safe_serialization=True)
        self.summary.update(final=str(self.run_dir / "final"), teacher_val=self.teacher_val)
        best_scores = self.run_dir / "best" / "val_scores.json"
        if best_scores.is_file():
            self.summary["best_val"] = {k: v for k, v in json.loads(best_scores.read_text()).items()
                                        if k != "per_threshold"}


def load_pretrained_student(path: str | Path | None, load: Callable[[Path], Any], preset_config: Any,
                            kind: str) -> Any:
    """An earlier student to continue from (``model.init: pretrained``; a new loss weight, lr or
    teacher needs a new run, not ``--resume``). ``load`` reads the ``kind`` directory (``"decoder"``,
    ``"U-Net"``); its architecture must be the configured preset's (``preset_config``), so the run's
    ``model.preset`` says what it trains."""
    if path is None:
        raise ConfigError("model.pretrained_path: required when model.init is 'pretrained'")
    folder = Path(path)
    if not (folder / "config.json").is_file():
        raise ConfigError(f"model.pretrained_path: {folder} is not a {kind} directory (no config.json)")
    student = load(folder)
    differing = _preset_differences(student.config, preset_config)
    if differing:
        raise ConfigError(f"model.pretrained_path: {folder} is not the configured preset; it differs in {differing}")
    return student


def _preset_differences(student_config: Any, preset_config: Any) -> list[str]:
    """The architecture keys where a loaded student's config differs from the configured preset's."""
    def plain(value: Any) -> Any:
        return list(value) if isinstance(value, (list, tuple)) else value
    return sorted(k for k, v in preset_config.items()
                  if not k.startswith("_") and plain(student_config.get(k)) != plain(v))
