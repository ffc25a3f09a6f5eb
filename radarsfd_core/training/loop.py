"""Loop parts the trainer skeleton (:mod:`.trainer`) is made of: device / autocast, DDP ranks, stop
signals, resumable data order, EMA, learning-rate warm-up, CSV log."""

from __future__ import annotations

import csv
import logging
import math
import os
import signal
import time
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import torch
import torch.distributed as dist
from torch.utils.data import DistributedSampler

from radarsfd_core.errors import ConfigError

__all__ = [
    "CsvLog", "Ranks", "Ema", "ResumableSampler", "StopFlag", "autocast_for", "lr_factor", "resolve_device",
    "setup_distributed", "stop_all", "training_batches",
]

log = logging.getLogger("radarsfd.train")


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        if dist.is_available() and dist.is_initialized() and torch.cuda.is_available():
            return torch.device("cuda", int(os.environ.get("LOCAL_RANK", 0)))
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"training.device: {name!r} requested but CUDA is not available")
    return torch.device(name)


def autocast_for(device: torch.device, mode: str):
    """Context manager factory: bf16 autocast for ``auto`` / ``bf16``, nothing for ``none``."""
    if mode not in ("auto", "bf16", "none"):
        raise ConfigError(f"training.autocast: expected auto, bf16 or none, got {mode!r}")
    if mode == "none":
        return nullcontext
    return lambda: torch.autocast(device.type, dtype=torch.bfloat16)


@dataclass
class Ranks:
    """This process's place in a DDP run (rank 0 of 1 without torchrun); rank 0 alone writes files."""

    rank: int = 0
    world_size: int = 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def enabled(self) -> bool:
        return dist.is_available() and dist.is_initialized()


def setup_distributed() -> Ranks:
    """Join the torchrun process group when ``WORLD_SIZE`` > 1 (nccl on CUDA, gloo on CPU)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and dist.is_available() and not dist.is_initialized():
        backend = "nccl" if torch.cuda.is_available() else "gloo"
        if torch.cuda.is_available():
            torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", 0)))
        dist.init_process_group(backend)
    if dist.is_available() and dist.is_initialized():
        return Ranks(dist.get_rank(), dist.get_world_size())
    return Ranks()


class StopFlag:
    """Turns SIGTERM / SIGINT into a flag the loop polls (then checkpoints and exits cleanly).

    A second signal while stopping restores the default handler behaviour (hard stop).
    """

    def __init__(self, max_minutes: float | None = None):
        self.requested: str | None = None
        self.t0 = time.monotonic()
        self.max_s = None if max_minutes is None else float(max_minutes) * 60.0
        self._old: dict[int, Any] = {}

    def __enter__(self) -> "StopFlag":
        for sig in (signal.SIGTERM, signal.SIGINT):
            try:
                self._old[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not the main thread
                pass
        return self

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)

    def _handle(self, signum, frame) -> None:
        if self.requested:
            signal.signal(signum, self._old.get(signum, signal.SIG_DFL))
            raise KeyboardInterrupt
        self.requested = signal.Signals(signum).name
        log.warning("%s received: finishing the step, writing a checkpoint, exiting", self.requested)

    @property
    def elapsed_s(self) -> float:
        return time.monotonic() - self.t0

    def __call__(self) -> bool:
        if self.requested:
            return True
        if self.max_s is not None and self.elapsed_s >= self.max_s:
            self.requested = "max_minutes"
            return True
        return False


def stop_all(stop: "StopFlag", ranks: Ranks, device: torch.device) -> bool:
    """``stop()``, agreed across DDP ranks (any rank stopping stops all, so no rank waits in all-reduce)."""
    flag = stop()
    if ranks.enabled:
        votes = torch.tensor([1.0 if flag else 0.0], device=device)
        dist.all_reduce(votes, op=dist.ReduceOp.MAX)
        if votes.item() > 0 and not stop.requested:
            stop.requested = "peer"
        flag = bool(votes.item() > 0)
    return flag


class ResumableSampler(DistributedSampler):
    """This rank's share of a per-epoch shuffle seeded by (seed, epoch), able to start mid-epoch.

    Which pairs step ``n`` trains on is a function of ``n`` alone, so a resumed run sees exactly the
    batches the uninterrupted run would have (the skipped ones are never loaded). One process is
    the ``world_size = 1`` case.
    """

    def __init__(self, dataset, batch_size: int, seed: int, ranks: Ranks):
        super().__init__(dataset, num_replicas=ranks.world_size, rank=ranks.rank, shuffle=True, seed=seed)
        self.batch_size = int(batch_size)
        self.skip = 0

    @property
    def batches_per_epoch(self) -> int:
        return self.num_samples // self.batch_size

    def start_at(self, step: int) -> None:
        """Position at the epoch and batch of optimiser step ``step``."""
        epoch, batches_done = divmod(step, max(1, self.batches_per_epoch))
        self.set_epoch(epoch)
        self.skip = batches_done * self.batch_size

    def __iter__(self):
        return iter(list(super().__iter__())[self.skip:])

    def __len__(self) -> int:
        return self.num_samples - self.skip


def training_batches(loader, sampler: ResumableSampler, start_step: int, max_steps: int, stop: "StopFlag",
                     ranks: Ranks, device: torch.device):
    """Batches for steps ``start_step .. max_steps - 1``, epoch after epoch, until a rank-agreed stop.

    One yielded batch is one optimiser step (the loader drops incomplete batches).
    """
    step = start_step
    while step < max_steps and stop.requested is None:
        sampler.start_at(step)
        for batch in loader:
            if step >= max_steps or stop_all(stop, ranks, device):
                return
            yield batch
            step += 1


class Ema:
    """Exponential moving average of parameters, ``decay`` warmed up as min(decay, (1+n)/(10+n))."""

    def __init__(self, modules: dict[str, torch.nn.Module], decay: float):
        self.decay = float(decay)
        self.modules = modules
        self.shadow = {f"{m}.{k}": p.detach().float().clone() for m, mod in modules.items()
                       for k, p in mod.named_parameters()}
        self.num_updates = 0

    def _params(self) -> Iterable[tuple[str, torch.Tensor]]:
        for m, mod in self.modules.items():
            for k, p in mod.named_parameters():
                yield f"{m}.{k}", p

    @torch.no_grad()
    def update(self) -> None:
        self.num_updates += 1
        decay = min(self.decay, (1 + self.num_updates) / (10 + self.num_updates))
        for key, p in self._params():
            self.shadow[key].lerp_(p.detach().float(), 1.0 - decay)

    @torch.no_grad()
    def copy_to(self, modules: dict[str, torch.nn.Module]) -> None:
        """Write the EMA weights into ``modules`` (same structure, e.g. deep copies)."""
        for m, mod in modules.items():
            for k, p in mod.named_parameters():
                p.copy_(self.shadow[f"{m}.{k}"].to(p.dtype))

    def load(self, tensors: dict[str, torch.Tensor], num_updates: int) -> None:
        for key in self.shadow:
            if key in tensors:
                self.shadow[key] = tensors[key].float().to(self.shadow[key].device)
        self.num_updates = num_updates


def lr_factor(step: int, warmup: int) -> float:
    """Linear warm-up to 1 over ``warmup`` steps, then constant."""
    return 1.0 if warmup <= 0 else min(1.0, (step + 1) / warmup)


class CsvLog:
    """Appends rows to ``RUN_DIR/log.csv`` with one fixed header (train and val rows together)."""

    FIELDS = ["step", "elapsed_s", "kind", "loss", "latent_mse", "pixel", "l1", "ssim", "lpips", "bce", "dice",
              "lr", "cd_mean", "cd_median", "mhd_mean", "mhd_median", "threshold"]

    def __init__(self, path: str | Path, enabled: bool = True):
        self.path = Path(path)
        self.enabled = enabled
        if enabled and not self.path.is_file():
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with self.path.open("w", newline="") as f:
                csv.writer(f).writerow(self.FIELDS)

    def write(self, **row: Any) -> None:
        if not self.enabled:
            return
        with self.path.open("a", newline="") as f:
            csv.writer(f).writerow([_fmt(row.get(k, "")) for k in self.FIELDS])


def _fmt(v: Any) -> Any:
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.6g}"
    return v
