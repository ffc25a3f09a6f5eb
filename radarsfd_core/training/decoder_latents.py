"""The latents a decoder is distilled on, computed once with the frozen teacher pipeline.

For each pair of a source, two latents ``[4,32,64]`` (scaled, as the pipeline decodes them):

- ``lidar_z``: the frozen encoder of the lidar training target (what the autoencoder was trained on);
- ``pred_z``: the x0 the teacher U-Net predicts from the radar BEV, 1 step, K = 1, seed 0
  (:meth:`RadarSFDPipeline.predict_latents`: exactly the latent single-step inference decodes).

Layout (float16 ``.npy``; resumable like the denoiser's latent cache)::

    CACHE_DIR/<teacher fingerprint>-<lidar_target>-<pairs key>/
        lidar_z.npy  pred_z.npy  [N,4,32,64] float16
        meta.json    {n, n_done, names, teacher, ...}; ``n_done == n`` marks a complete cache

The teacher fingerprint hashes the vae, U-Net and scheduler files of the teacher directory and the
pipeline fields that shape the predicted latent (not its thresholds or provenance), so a retrained
teacher or another pair list never reads a stale cache.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from tqdm import tqdm

from radarsfd_core.errors import DatasetError
from radarsfd_core.model.models.conditioning import encode_latent
from radarsfd_core.training.data import PairSource, lidar_to_target
from radarsfd_core.training.latent_cache import open_latent_array

__all__ = ["DecoderLatents", "build_decoder_latents", "teacher_fingerprint"]

_TEACHER_FILES = ("vae/config.json", "vae/diffusion_pytorch_model.safetensors", "unet/config.json",
                  "unet/diffusion_pytorch_model.safetensors", "scheduler/scheduler_config.json")
#: pipeline_config.json fields that change the predicted latent
_LATENT_FIELDS = ("alignment", "conditioning", "init_noise", "mode", "prediction_type")
_KINDS = ("lidar_z", "pred_z")


class DecoderLatents(dict):
    """``{"lidar_z": array [N,4,32,64] float16, "pred_z": idem, "dir": Path}``."""


def teacher_fingerprint(teacher_dir: str | Path) -> str:
    """sha256 (first 16 hex) of the teacher's vae, U-Net and scheduler files and latent-shaping pipeline fields."""
    from radarsfd_core.model.pipelines.pipeline_config import load_pipeline_config

    h = hashlib.sha256()
    for rel in _TEACHER_FILES:
        path = Path(teacher_dir) / rel
        if not path.is_file():
            raise DatasetError(f"decoder latents: teacher {teacher_dir} has no {rel}")
        h.update(rel.encode() + b"\0" + path.read_bytes())
    config = load_pipeline_config(teacher_dir)
    h.update(json.dumps({k: getattr(config, k) for k in _LATENT_FIELDS}, sort_keys=True).encode())
    return h.hexdigest()[:16]


def _open(path: Path, n: int, mode: str) -> np.ndarray:
    return open_latent_array(path, n, mode, "decoder latents")


@torch.no_grad()
def build_decoder_latents(teacher: Any, teacher_dir: str | Path, source: PairSource, root: str | Path,
                          lidar_target: str = "binary", batch_size: int = 8, progress: bool = True,
                          should_stop: Callable[[], bool] | None = None) -> DecoderLatents:
    """Compute (or finish) the latents of every pair of ``source`` with ``teacher`` (a float32
    :class:`RadarSFDPipeline` loaded from ``teacher_dir``) and return them (read-only memmaps).

    ``should_stop`` is polled between batches; the build then saves its progress and raises
    :class:`DatasetError` saying to rerun.
    """
    out = Path(root) / f"{teacher_fingerprint(teacher_dir)}-{lidar_target}-{source.key}"
    out.mkdir(parents=True, exist_ok=True)
    with open(out / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # a second run on the same cache waits for the first build
        meta_path = out / "meta.json"
        n = len(source)
        meta: dict[str, Any] = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
        if meta.get("n") != n or meta.get("names") != source.names():
            meta = {}
        mode = "r+" if meta else "w+"
        arrays = {kind: _open(out / f"{kind}.npy", n, mode) for kind in _KINDS}
        if not meta:
            meta = dict(n=n, n_done=0, lidar_target=lidar_target, pairs_key=source.key, names=source.names(),
                        teacher=str(teacher_dir), created=time.strftime("%Y-%m-%dT%H:%M:%S"))
            meta_path.write_text(json.dumps(meta))
        start = int(meta["n_done"])
        bar = tqdm(total=n, initial=start, desc="decoder latents", unit="pair", disable=not progress or start >= n,
                   dynamic_ncols=True)
        fmt = torch.channels_last if teacher.channels_last else torch.contiguous_format
        for s in range(start, n, batch_size):
            idx = range(s, min(n, s + batch_size))
            pairs = [source.load(i) for i in idx]
            lidar = torch.from_numpy(np.stack([lidar_to_target(p[1], lidar_target) for p in pairs]))[:, None]
            pred, _, _, _ = teacher.predict_latents(np.stack([p[0] for p in pairs]), steps=1, samples=1, seed=0)
            lidar_z = encode_latent(teacher.vae, lidar.to(teacher.device).contiguous(memory_format=fmt)).float()
            arrays["pred_z"][idx.start:idx.stop] = pred.cpu().numpy().astype(np.float16)
            arrays["lidar_z"][idx.start:idx.stop] = lidar_z.cpu().numpy().astype(np.float16)
            bar.update(len(idx))
            stop = should_stop is not None and should_stop() and idx.stop < n
            if (s // batch_size) % 10 == 0 or idx.stop == n or stop:
                for arr in arrays.values():
                    arr.flush()
                meta["n_done"] = idx.stop
                meta_path.write_text(json.dumps(meta))
            if stop:
                bar.close()
                raise DatasetError(f"decoder latents: stopped at {idx.stop}/{n} pairs; rerun to resume ({out})")
        bar.close()
        del arrays
        return DecoderLatents({kind: _open(out / f"{kind}.npy", n, "r") for kind in _KINDS}, dir=out)
