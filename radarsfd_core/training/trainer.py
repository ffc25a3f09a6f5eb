"""The training skeleton both trainers share: one home for resume, data order, the step loop,
checkpoints, validate-and-keep-best and the final save.

A trainer subclasses :class:`Trainer` and supplies only what differs between the autoencoder and
the denoiser: the modules it trains (:meth:`Trainer.build_model`), its dataset, the loss of one batch,
its validation, and how the best / final artefacts are saved. Everything else happens here, in the
same order for both:

    config -> DDP ranks, device, seed, run dir -> prepare (e.g. latent cache) -> model, AdamW, EMA
    -> resume from RUN_DIR/checkpoints/latest -> loop: warm-up lr, loss, step, EMA, log,
       validate every ``val_every_steps`` (rank 0), checkpoint every ``checkpoint_every_steps`` (rank 0)
    -> on the last step, SIGTERM / SIGINT or ``max_minutes``: validate, checkpoint, final save.

Randomness is a function of the step: the data order comes from :class:`ResumableSampler` and each
step's noise / crops from a generator seeded by (seed, rank, step), so 2 steps + resume + 2 steps
equals 4 steps straight.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset
from tqdm import tqdm

from radarsfd_core.errors import ConfigError
from radarsfd_core.eval.threshold_calibration import CRITERIA, check_criterion
from radarsfd_core.training.checkpoint import (
    latest_checkpoint, load_checkpoint, module_tensors, save_checkpoint, tensors_sha256,
)
from radarsfd_core.training.config import deep_merge, load_config
from radarsfd_core.training.loop import (
    CsvLog, Ema, ResumableSampler, StopFlag, autocast_for, lr_factor, resolve_device, setup_distributed,
    training_batches,
)
from radarsfd_core.training.validation import ValResult

__all__ = ["Trainer"]

log = logging.getLogger("radarsfd.train")


class Trainer:
    """One training run of a YAML config; :meth:`run` trains and returns a summary dict.

    Subclasses set :attr:`defaults` and implement :meth:`build_model`, :meth:`build_dataset`,
    :meth:`training_loss`, :meth:`run_validation`, :meth:`save_best` and :meth:`save_final`;
    :meth:`prepare` is optional.
    """

    #: the config defaults the YAML is merged over (unknown keys are errors)
    defaults: dict[str, Any] = {}
    #: tqdm label and the loss terms shown on the bar
    progress_label = "training"
    progress_fields: tuple[str, ...] = ("loss",)

    def __init__(self, config_path: str | Path, resume: bool = False, progress: bool = True,
                 overrides: dict[str, Any] | None = None):
        config = load_config(config_path, self.defaults)
        self.config = deep_merge(config, overrides) if overrides else config
        self.settings: dict[str, Any] = self.config["training"]
        check_criterion(self.config["validation"]["criterion"], "validation.criterion")  # before any data is read
        self.ranks = setup_distributed()
        self.device = resolve_device(self.settings["device"])
        if self.settings["threads"] and self.device.type == "cpu":
            torch.set_num_threads(int(self.settings["threads"]))
        torch.manual_seed(self.config["seed"] + self.ranks.rank)
        self.run_dir = Path(self.config["run_dir"])
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if self.ranks.is_main:
            (self.run_dir / "config.json").write_text(json.dumps(self.config, indent=2, default=str))
        self.resume = resume
        self.show_progress = progress
        self.memory_format = torch.channels_last if self.settings["channels_last"] else torch.contiguous_format
        self.autocast = autocast_for(self.device, self.settings["autocast"])
        self.stop = StopFlag(self.settings["max_minutes"])
        self.step = 0
        self.best_score = math.inf
        self.elapsed_before_s = 0.0  # training time of the runs this one resumes
        self.summary: dict[str, Any] = {"run_dir": str(self.run_dir)}

    # -- what a trainer supplies ---------------------------------------------------------------

    def prepare(self) -> bool:
        """Work before the model is built (signals are already caught); False ends the run here."""
        return True

    def build_model(self) -> tuple[dict[str, nn.Module], nn.Module]:
        """(trainable modules by checkpoint name, on the device in train mode; the module whose forward
        :meth:`training_loss` calls, which DDP wraps)."""
        raise NotImplementedError

    def build_dataset(self) -> Dataset:
        raise NotImplementedError

    def training_loss(self, batch: dict[str, torch.Tensor], generator: torch.Generator) -> tuple[torch.Tensor, dict[str, float]]:
        """Loss of one batch through :attr:`model` and its logged terms (``loss`` among them); draw all
        randomness from ``generator``."""
        raise NotImplementedError

    def run_validation(self) -> tuple[ValResult, Any]:
        """(scores from :func:`radarsfd_core.training.validation.validate`, the artefact :meth:`save_best` saves)."""
        raise NotImplementedError

    def save_best(self, artefact: Any, result: ValResult) -> None:
        raise NotImplementedError

    def save_final(self) -> None:
        """Save the end-of-run artefact (EMA weights) and add its paths to :attr:`summary`."""
        raise NotImplementedError

    # -- the skeleton --------------------------------------------------------------------------

    @property
    def elapsed_s(self) -> float:
        return self.elapsed_before_s + self.stop.elapsed_s

    def run(self) -> dict[str, Any]:
        with self.stop:
            if not self.prepare():
                return self.summary
            self.trainable, forward_module = self.build_model()
            self.model = self._wrap_for_ddp(forward_module)
            self.params = [p for module in self.trainable.values() for p in module.parameters()]
            self.optimizer = torch.optim.AdamW(self.params, lr=self.settings["lr"], betas=tuple(self.settings["betas"]),
                                               weight_decay=self.settings["weight_decay"])
            self.ema = Ema(self.trainable, self.settings["ema_decay"]) if self.settings["ema_decay"] > 0 else None
            self._resume_from_latest()
            self.csv_log = CsvLog(self.run_dir / "log.csv", self.ranks.is_main)
            loader, sampler = self._loader(self.build_dataset())
            self._train(loader, sampler)
            self.summary.update(rank=self.ranks.rank, step=self.step, stopped_by=self.stop.requested,
                                weights_sha256=tensors_sha256(module_tensors(self.trainable)))
            if self.ranks.is_main:
                self._finish()
        return self.summary

    def _wrap_for_ddp(self, module: nn.Module) -> nn.Module:
        if not self.ranks.enabled:
            return module
        return nn.parallel.DistributedDataParallel(
            module, device_ids=[self.device.index] if self.device.type == "cuda" else None)

    def _resume_from_latest(self) -> None:
        if not self.resume:
            return
        path = latest_checkpoint(self.run_dir)
        if path is None:
            log.warning("--resume: no checkpoint in %s, starting fresh", self.run_dir)
            return
        state, ema_tensors = load_checkpoint(path, self.trainable, self.optimizer)
        kept_by = state.get("config", {}).get("validation", {}).get("criterion", "cd")
        wanted = self.config["validation"]["criterion"]
        if kept_by != wanted:  # the kept best score is in the old criterion's units
            raise ConfigError(f"validation.criterion: {wanted!r}, but {self.run_dir}'s best was kept by {kept_by!r}; "
                              "a new criterion needs a new run (run_dir, and model init pretrained from this run's best)")
        self.step = int(state["step"])
        self.best_score = float(state.get("best_cd", math.inf))
        self.elapsed_before_s = float(state.get("elapsed_s", 0.0))
        if self.ema is not None and ema_tensors is not None:
            self.ema.load(ema_tensors, int(state.get("ema_updates", self.step)))
        self.summary["resumed_from"] = str(path)
        log.info("resumed from %s at step %d", path, self.step)

    def _loader(self, dataset: Dataset) -> tuple[DataLoader, ResumableSampler]:
        batch_size = int(self.settings["batch_size"])
        sampler = ResumableSampler(dataset, batch_size, self.config["seed"], self.ranks)
        if sampler.batches_per_epoch == 0:
            raise ConfigError(f"training.batch_size: {batch_size} exceeds the {sampler.num_samples} training pairs "
                              f"(per process); lower it or use more data (data.every, data.max_train_pairs)")
        # a private generator: creating a loader iterator must not draw from the global RNG
        loader = DataLoader(dataset, batch_size=batch_size, sampler=sampler, num_workers=self.settings["num_workers"],
                            drop_last=True, generator=torch.Generator().manual_seed(self.config["seed"]))
        return loader, sampler

    def step_generator(self) -> torch.Generator:
        """The generator of this step's noise and crops, seeded by (seed, rank, step)."""
        seed = np.random.SeedSequence([int(self.config["seed"]), self.ranks.rank, self.step]).generate_state(1)[0]
        return torch.Generator().manual_seed(int(seed))

    def _train(self, loader: DataLoader, sampler: ResumableSampler) -> None:
        settings = self.settings
        bar = tqdm(total=settings["max_steps"], initial=self.step, desc=self.progress_label, dynamic_ncols=True,
                   disable=not (self.show_progress and self.ranks.is_main))
        for batch in training_batches(loader, sampler, self.step, settings["max_steps"], self.stop, self.ranks,
                                      self.device):
            for group in self.optimizer.param_groups:
                group["lr"] = settings["lr"] * lr_factor(self.step, settings["warmup_steps"])
            loss, logs = self.training_loss(batch, self.step_generator())
            self._optimizer_step(loss)
            self.step += 1
            bar.update(1)
            if self.step % settings["log_every"] == 0 or self.step == 1:
                self._log_train(bar, logs)
            if self.ranks.is_main and self.step % settings["val_every_steps"] == 0:
                self.validate_and_keep_best(bar)
            if self.ranks.is_main and self.step % settings["checkpoint_every_steps"] == 0:
                self.save_checkpoint()
        bar.close()

    def _optimizer_step(self, loss: torch.Tensor) -> None:
        """zero_grad -> backward -> optional grad-norm clip -> AdamW step -> EMA update."""
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.settings["grad_clip"]:
            torch.nn.utils.clip_grad_norm_(self.params, self.settings["grad_clip"])
        self.optimizer.step()
        if self.ema is not None:
            self.ema.update()

    def _log_train(self, bar: tqdm, logs: dict[str, float]) -> None:
        shown = {name: f"{logs[name]:.4f}" for name in self.progress_fields if name in logs}
        if self.stop.max_s:
            shown["left"] = f"{(self.stop.max_s - self.stop.elapsed_s) / 60:.0f}min"
        bar.set_postfix(**shown)
        self.csv_log.write(step=self.step, elapsed_s=self.elapsed_s, kind="train",
                           lr=self.optimizer.param_groups[0]["lr"], **logs)

    def validate_and_keep_best(self, bar: tqdm | None) -> ValResult:
        """Validate, log the scores, and save the artefact when it beats the best so far (rank 0 only)."""
        result, artefact = self.run_validation()
        for module in self.trainable.values():
            module.train()
        self.csv_log.write(step=self.step, elapsed_s=self.elapsed_s, kind="val", cd_mean=result["cd_mean"],
                           cd_median=result["cd_median"], mhd_mean=result["mhd_mean"],
                           mhd_median=result["mhd_median"], threshold=result["threshold"])
        message = (f"val step {self.step}: CD {result['cd_mean']:.4f} MHD {result['mhd_mean']:.4f} "
                   f"(median {result['cd_median']:.4f}/{result['mhd_median']:.4f}, thr {result['threshold']}, "
                   f"{result['n_frames']} frames)")
        (bar.write if bar is not None else log.info)(message)
        score = float(CRITERIA[self.config["validation"]["criterion"]](result))
        if score < self.best_score:
            self.best_score = score
            self.save_best(artefact, result)
        return result

    def save_checkpoint(self) -> Path:
        state = dict(best_cd=self.best_score, ema_updates=self.ema.num_updates if self.ema else 0,
                     config=self.config, elapsed_s=self.elapsed_s)
        return save_checkpoint(self.run_dir, self.step, self.trainable, self.ema.shadow if self.ema else None,
                               self.optimizer, state, self.settings["keep_checkpoints"])

    def ema_copies(self) -> dict[str, nn.Module]:
        """Deep copies of the trainable modules holding the EMA weights (the raw weights without EMA), eval mode."""
        import copy

        copies = {name: copy.deepcopy(module).eval() for name, module in self.trainable.items()}
        if self.ema is not None:
            self.ema.copy_to(copies)
        return copies

    def _finish(self) -> None:
        """Rank 0 after the loop: validate unless this step just was, checkpoint, final save."""
        if self.step % self.settings["val_every_steps"] != 0 or not (self.run_dir / "best").is_dir():
            self.validate_and_keep_best(None)
        checkpoint = self.save_checkpoint()
        self.summary.update(best_cd=self.best_score, checkpoint=str(checkpoint), best=str(self.run_dir / "best"))
        self.save_final()
