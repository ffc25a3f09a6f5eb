"""Distil a cheaper decoder (:class:`PixelShuffleDecoder`) against a model's frozen latent.

The teacher is a pipeline directory (``teacher.path``): its vae encoder and U-Net stay frozen and
define the latent; the student learns to reproduce the teacher's *decoder* output on the latents
that matter (:mod:`.decoder_latents`, computed once):

- ``lidar_z``: the frozen encoder's latents of the training lidar BEVs;
- ``pred_z``: the latents the teacher U-Net predicts from radar in one step (what inference decodes);

    L = w_lidar * L1(S(c(lidar_z)), T(c(lidar_z))) + w_pred * L1(S(c(pred_z)), T(c(pred_z)))
        [+ w_target * L1(S(c(lidar_z)), lidar target crop)]

with ``c`` a random ``latent_crop`` window (the same for student S and teacher T, both fully
convolutional) and T the teacher's decoder run on that crop. Validation decodes the teacher U-Net's
latents of the validation frames (1 step, K = 1, seed 0: the pipeline's own single-step output)
with the student and scores them with the RadarHD protocol and a threshold sweep; the teacher's
decoder is scored once on the same frames (``RUN_DIR/teacher_val.json``) for comparison.
``RUN_DIR/best/`` is the best student by validation CD (diffusers dir). :func:`assemble_model_dir`
turns a teacher directory and a student into a model directory with a ``decoder/`` component.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.utils.data import Dataset

from radarsfd_core.errors import ConfigError, DatasetError
from radarsfd_core.model.models.conditioning import decode_latent
from radarsfd_core.model.models.pixel_shuffle_decoder import (
    DECODER_PRESETS, PixelShuffleDecoder, build_decoder, check_decoder_fits,
)
from radarsfd_core.training.assemble import assemble_from_run as assemble_run
from radarsfd_core.training.assemble import assemble_with_component
from radarsfd_core.training.config import DECODER_DEFAULTS
from radarsfd_core.training.data import PairSource, lidar_to_target
from radarsfd_core.training.decoder_latents import DecoderLatents, build_decoder_latents
from radarsfd_core.training.distillation import ComponentDistiller, load_pretrained_student
from radarsfd_core.training.validation import ValResult, score_thresholds

__all__ = ["DecoderTrainer", "DistillationLatents", "assemble_from_run", "assemble_model_dir", "train_decoder",
           "weighted_l1"]


class DistillationLatents(Dataset):
    """Both cached latents of a pair (+ the lidar target image when the target loss needs it)."""

    def __init__(self, latents: DecoderLatents, source: PairSource, lidar_target: str, need_images: bool):
        if len(latents["pred_z"]) != len(source):
            raise DatasetError(f"decoder latents: {len(latents['pred_z'])} latents for {len(source)} pairs")
        self.latents, self.source, self.lidar_target, self.need_images = latents, source, lidar_target, need_images

    def __len__(self) -> int:
        return len(self.source)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        item = {kind: torch.from_numpy(np.asarray(self.latents[kind][i], dtype=np.float32)) for kind in ("lidar_z", "pred_z")}
        item["index"] = torch.tensor(i)
        if self.need_images:
            item["lidar"] = torch.from_numpy(lidar_to_target(self.source.load(i)[1], self.lidar_target))[None]
        return item


def _load_decoder(folder: Path) -> PixelShuffleDecoder:
    return PixelShuffleDecoder.from_pretrained(str(folder), use_safetensors=True, local_files_only=True)


def check_occupied_weight(occupied_weight: float, name: str = "training.occupied_weight") -> None:
    """An occupied weight counts occupied pixels more, never less: >= 1 (1 = the plain mean)."""
    if occupied_weight < 1.0:
        raise ConfigError(f"{name} must be >= 1 (1 = the plain mean), got {occupied_weight}")


def weighted_l1(out: torch.Tensor, target: torch.Tensor, occupied_weight: float = 1.0,
                occupied_level: float = 0.05) -> torch.Tensor:
    """Mean |out - target| with the target's occupied pixels (> ``occupied_level``) weighted
    ``occupied_weight`` times. Why: the teacher's BEV is near zero almost everywhere, and plain L1
    pulls a student whose head starts random to the median, an empty BEV (the ``shuffle4`` run
    collapsed that way); weighting the few occupied pixels keeps them in the objective."""
    check_occupied_weight(occupied_weight)
    diff = (out - target).abs()
    if occupied_weight == 1.0:
        return diff.mean()
    weight = 1.0 + (occupied_weight - 1.0) * (target > occupied_level).to(diff.dtype)
    return (weight * diff).sum() / weight.sum()


def latent_crop(gen: torch.Generator, hw: tuple[int, int], crop: list[int] | None) -> tuple[slice, slice]:
    """A random ``crop`` window ``[h, w]`` of a latent of size ``hw`` (None: the whole latent)."""
    if not crop:
        return slice(None), slice(None)
    h, w = min(int(crop[0]), hw[0]), min(int(crop[1]), hw[1])
    top = int(torch.randint(0, hw[0] - h + 1, (1,), generator=gen))
    left = int(torch.randint(0, hw[1] - w + 1, (1,), generator=gen))
    return slice(top, top + h), slice(left, left + w)


class DecoderTrainer(ComponentDistiller):
    """A :class:`PixelShuffleDecoder` distilled from a pipeline's frozen decoder."""

    defaults = DECODER_DEFAULTS
    component = "decoder"
    progress_label = "decoder"
    progress_fields = ("loss", "l1_lidar", "l1_pred")

    def __init__(self, config_path: str | Path, resume: bool = False, progress: bool = True,
                 overrides: dict[str, Any] | None = None, build_cache_only: bool = False):
        super().__init__(config_path, resume, progress, overrides)
        check_occupied_weight(float(self.settings["occupied_weight"]))  # at start, not after the latents are built
        self.build_cache_only = build_cache_only
        self.val_gts = None

    # -- data ----------------------------------------------------------------------------------
    def _latents(self, source: PairSource) -> DecoderLatents:
        cfg = self.config["decoder_latents"]
        root = Path(cfg["dir"]) if cfg["dir"] else self.run_dir / "decoder_latents"
        return build_decoder_latents(self.teacher, self.teacher_dir, source, root, self.config["data"]["lidar_target"],
                                     int(cfg["batch_size"]), progress=self.show_progress,
                                     should_stop=lambda: self.stop.requested is not None)

    def prepare(self) -> bool:
        self.train_latents = self._latents(self.train_pairs)
        self.val_latents = self._latents(self.val_pairs)
        self.val_gts = [self.val_pairs.load(i)[1] for i in range(len(self.val_pairs))]
        self.score_teacher_once()
        if self.build_cache_only:
            self.summary.update(train_latents=str(self.train_latents["dir"]), val_latents=str(self.val_latents["dir"]),
                                teacher_val=self.teacher_val)
            return False
        return True

    def build_dataset(self) -> Dataset:
        return DistillationLatents(self.train_latents, self.train_pairs, self.config["data"]["lidar_target"],
                                   float(self.settings["lidar_target_weight"]) > 0)

    # -- model ---------------------------------------------------------------------------------
    def build_model(self) -> tuple[dict[str, nn.Module], nn.Module]:
        mcfg = self.config["model"]
        if mcfg["preset"] not in DECODER_PRESETS:
            raise ConfigError(f"model.preset: expected one of {sorted(DECODER_PRESETS)}, got {mcfg['preset']!r}")
        kwargs = dict(DECODER_PRESETS[mcfg["preset"]], **mcfg["overrides"])
        if mcfg["init"] == "fold":
            student = PixelShuffleDecoder.from_tiny_decoder(self.teacher.vae, **kwargs)
        elif mcfg["init"] == "levels":
            student = PixelShuffleDecoder.from_tiny_levels(self.teacher.vae, **kwargs)
        elif mcfg["init"] == "pretrained":
            student = load_pretrained_student(mcfg.get("pretrained_path"), _load_decoder, kwargs, "decoder")
        elif mcfg["init"] == "random":
            student = build_decoder(mcfg["preset"], **mcfg["overrides"])
        else:
            raise ConfigError(
                f"model.init: expected 'fold', 'levels', 'pretrained' or 'random', got {mcfg['init']!r}")
        check_decoder_fits(student, self.teacher.vae)
        student.to(self.device, memory_format=self.memory_format).train()
        return {"decoder": student}, student

    # -- objective -----------------------------------------------------------------------------
    def training_loss(self, batch: dict[str, torch.Tensor], generator: torch.Generator):
        s = self.settings
        rows, cols = latent_crop(generator, tuple(batch["pred_z"].shape[-2:]), s["latent_crop"])
        terms: dict[str, float] = {}
        loss = torch.zeros((), device=self.device)
        student: dict[str, torch.Tensor] = {}
        for kind, weight_key, name in (("lidar_z", "lidar_latent_weight", "l1_lidar"),
                                       ("pred_z", "predicted_latent_weight", "l1_pred")):
            weight = float(s[weight_key])
            if weight <= 0:
                continue
            z = batch[kind][:, :, rows, cols].to(self.device).contiguous(memory_format=self.memory_format)
            student[kind] = decode_latent(self.teacher.vae, z, self.model)
            with torch.no_grad():
                target = decode_latent(self.teacher.vae, z)  # the teacher's own decoder, on the same crop
            l1 = weighted_l1(student[kind], target, float(s["occupied_weight"]), float(s["occupied_level"]))
            loss = loss + weight * l1
            terms[name] = float(l1.detach())
        if float(s["lidar_target_weight"]) > 0:
            if "lidar_z" not in student:
                raise ConfigError("training.lidar_target_weight needs lidar_latent_weight > 0")
            target_l1 = (student["lidar_z"] - self._lidar_crop(batch, rows, cols)).abs().mean()
            loss = loss + float(s["lidar_target_weight"]) * target_l1
            terms["l1_target"] = float(target_l1.detach())
        # log.csv has one fixed header: its ``l1`` column holds the mean distillation L1 (both terms on the bar)
        distil = [terms[k] for k in ("l1_lidar", "l1_pred") if k in terms]
        return loss, dict(terms, loss=float(loss.detach()), l1=sum(distil) / max(1, len(distil)))

    def _lidar_crop(self, batch: dict[str, torch.Tensor], rows: slice, cols: slice) -> torch.Tensor:
        """The lidar target's pixels under the latent window ``rows`` x ``cols``."""
        f = self.model.upscale

        def scaled(i: int | None) -> int | None:
            return None if i is None else i * f
        return batch["lidar"][..., scaled(rows.start):scaled(rows.stop), scaled(cols.start):scaled(cols.stop)].to(self.device)

    # -- validation ----------------------------------------------------------------------------
    @torch.no_grad()
    def score(self, student: nn.Module | None) -> ValResult:
        """Decode the validation frames' single-step latents with ``student`` (``None``: the teacher's
        decoder) and score them; the latents are the teacher's, so only the decoder differs."""
        decoder = self.teacher.decoder if student is None else student
        pred = self.val_latents["pred_z"]
        batch = int(self.config["validation"]["batch_size"])
        bevs = []
        for s in range(0, len(pred), batch):
            z = torch.from_numpy(np.asarray(pred[s:s + batch], dtype=np.float32)).to(self.device)
            z = z.contiguous(memory_format=self.memory_format)
            bevs.extend(decode_latent(self.teacher.vae, z, decoder).float().clamp(0, 1)[:, 0].cpu().numpy())
        result = score_thresholds(bevs, self.val_gts, self.config["validation"]["thresholds"],
                                  self.config["validation"]["criterion"])
        result["n_frames"] = len(bevs)
        return result


def train_decoder(config_path: str | Path, resume: bool = False, progress: bool = True,
                  overrides: dict[str, Any] | None = None, build_cache_only: bool = False) -> dict[str, Any]:
    """Run (or resume) decoder distillation; returns a summary dict (best validation scores, paths)."""
    return DecoderTrainer(config_path, resume, progress, overrides, build_cache_only).run()


def assemble_from_run(config_path: str | Path, out_dir: str | Path, threshold: float | None = None,
                      overrides: dict[str, Any] | None = None, export: bool = True,
                      parts_from: str | Path | None = None) -> Path:
    """:func:`assemble_model_dir` of a config's teacher and ``RUN_DIR/best`` (its validation threshold by default)."""
    return assemble_run(config_path, DECODER_DEFAULTS, "decoder", PixelShuffleDecoder, "train-decoder", out_dir,
                        threshold, overrides, export, parts_from=parts_from)


def assemble_model_dir(teacher_dir: str | Path, decoder_dir: str | Path, out_dir: str | Path,
                       point_threshold: float | None = None, info: dict[str, Any] | None = None,
                       export: bool = True) -> Path:
    """``out_dir`` = the teacher's components (vae, unet, scheduler, pipeline_config) + ``decoder/``.

    ``point_threshold`` replaces the teacher's (calibrate it with the new decoder on validation);
    ``info`` is merged into ``pipeline_config.json``'s provenance under ``decoder``. With ``export``
    the ONNX graphs are written (and self-tested) by :func:`export_graphs`. The teacher directory is
    only read.
    """
    decoder = PixelShuffleDecoder.from_pretrained(str(decoder_dir), use_safetensors=True, local_files_only=True)
    return assemble_with_component(teacher_dir, "decoder", decoder, Path(decoder_dir), out_dir, point_threshold,
                                   info, export)
