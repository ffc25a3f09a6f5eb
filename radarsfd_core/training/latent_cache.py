"""Encode every training pair once with the frozen autoencoder.

Layout (float16 ``.npy`` memmaps, so the denoiser loop does no encoding)::

    CACHE_DIR/<ae fingerprint>-<alignment>-<lidar_target>-<pairs key>/
        radar_z.npy   [N,4,32,64] float16   radar latent in the chosen alignment (scaled)
        lidar_z.npy   [N,4,32,64] float16   lidar latent (scaled)
        meta.json     {n, n_done, names, ...}; ``n_done == n`` marks a complete cache

Building resumes from ``n_done`` after an interruption. A different autoencoder, alignment, target
or pair list gives a different directory, so a stale cache is never read. Pairs that a complete
sibling cache (same autoencoder, alignment and target, another pair list: every 4th frame against
every frame, say) already holds under the same name are copied from it rather than encoded again.
"""

from __future__ import annotations

import fcntl
import json
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from radarsfd_core.errors import ConfigError, DatasetError
from radarsfd_core.model.models.autoencoder import autoencoder_fingerprint
from radarsfd_core.model.models.conditioning import encode_latent, radar_latent
from radarsfd_core.training.cache_encoder import OnnxRuntimeEncoder, check_cache_encoder
from radarsfd_core.training.data import PairSource, lidar_to_target

log = logging.getLogger(__name__)

__all__ = ["CacheInterrupted", "LatentCache", "SiblingLatents", "build_latent_cache", "cache_dir_for", "open_latent_array"]

LATENT_SHAPE = (4, 32, 64)


class CacheInterrupted(DatasetError):
    """The build stopped on request (signal / time budget) with its progress saved."""


class LatentCache(dict):
    """``{"radar_z": memmap, "lidar_z": memmap, "dir": Path}``."""


def cache_dir_for(root: str | Path, vae: torch.nn.Module, source: PairSource, alignment: str, lidar_target: str) -> Path:
    return Path(root) / f"{autoencoder_fingerprint(vae)}-{alignment}-{lidar_target}-{source.key}"


class SiblingLatents:
    """The latents that complete sibling caches of ``out`` hold, by pair name.

    A sibling has the same autoencoder, alignment and target (the directory name up to the pairs key)
    and, where its meta records them, the same source kind, autocast and encoder (torch where it
    records none), so a copied row is the row this build would have encoded.
    """

    def __init__(self, out: Path, kind: str, autocast: str, encoder: str = "torch"):
        self.rows: dict[str, tuple[int, int]] = {}  # pair name -> (sibling number, row)
        self.arrays: list[tuple[np.ndarray, np.ndarray]] = []
        self.names: list[str] = []
        prefix = out.name.rsplit("-", 1)[0] + "-"
        for sibling in sorted(out.parent.glob(prefix + "*")):
            meta = _read_meta(sibling / "meta.json")
            if sibling == out or "names" not in meta or meta.get("n_done") != meta.get("n"):
                continue
            if meta.get("kind", kind) != kind or meta.get("autocast", autocast) != autocast:
                continue
            if meta.get("encoder", "torch") != encoder:
                continue
            try:
                radar_z, lidar_z = (open_latent_array(sibling / f, meta["n"], "r") for f in ("radar_z.npy", "lidar_z.npy"))
            except (OSError, ValueError, DatasetError) as err:
                log.warning("latent cache: not reusing %s (%s)", sibling, err)
                continue
            for row, name in enumerate(meta["names"]):
                self.rows.setdefault(name, (len(self.arrays), row))
            self.arrays.append((radar_z, lidar_z))
            self.names.append(sibling.name)

    def copy(self, name: str, radar_z: np.ndarray, lidar_z: np.ndarray, i: int) -> str | None:
        """Copy pair ``name``'s latents into row ``i`` when a sibling holds them; the sibling's name, or None."""
        hit = self.rows.get(name)
        if hit is None:
            return None
        radar_src, lidar_src = self.arrays[hit[0]]
        radar_z[i], lidar_z[i] = radar_src[hit[1]], lidar_src[hit[1]]
        return self.names[hit[0]]


def _read_meta(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def open_latent_array(path: Path, n: int, mode: str, what: str = "latent cache") -> np.memmap:
    """A float16 ``(n, 4, 32, 64)`` latent array on disk: created (``w+``) or opened and checked
    (DatasetError naming ``what`` and the file when its dtype or shape is wrong)."""
    if mode == "w+":
        return np.lib.format.open_memmap(path, mode="w+", dtype=np.float16, shape=(n, *LATENT_SHAPE))
    arr = np.load(path, mmap_mode=mode)
    if arr.shape != (n, *LATENT_SHAPE) or arr.dtype != np.float16:
        raise DatasetError(f"{what}: {path} has {arr.dtype} {arr.shape}, expected float16 {(n, *LATENT_SHAPE)}")
    return arr


@torch.no_grad()
def build_latent_cache(
    vae: torch.nn.Module,
    source: PairSource,
    root: str | Path,
    alignment: str,
    lidar_target: str = "binary",
    batch_size: int = 16,
    device: torch.device | str = "cpu",
    autocast_dtype: torch.dtype | None = torch.bfloat16,
    progress: bool = True,
    should_stop: Any = None,
    encoder: str = "torch",
    threads: int | None = None,
) -> LatentCache:
    """Encode all pairs of ``source`` (or finish an interrupted build) and return the memmaps.

    ``should_stop`` (a callable) is polled between batches; when it returns True the build stops
    after saving its progress (``meta.json`` ``n_done`` < ``n``) and :class:`CacheInterrupted` is raised.
    ``encoder``: who runs the frozen encoder, ``"torch"`` or ``"onnxruntime"`` (CPU only, float32,
    ``threads`` threads; :mod:`.cache_encoder`). It is recorded in ``meta.json``: a resumed build
    goes on with the encoder it started with, and a sibling built by the other one is not copied.
    """
    device = torch.device(device)
    check_cache_encoder(encoder)
    if encoder == "onnxruntime" and (device.type != "cpu" or autocast_dtype is not None):
        raise ConfigError("latent_cache.encoder: onnxruntime builds on the CPU in float32 "
                          "(training.device cpu, training.autocast none)")
    out = cache_dir_for(root, vae, source, alignment, lidar_target)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # a second trainer on the same cache waits for the first build
        return _build_locked(vae, source, out, alignment, lidar_target, batch_size, device, autocast_dtype,
                             progress, should_stop, encoder, threads)


def _build_locked(vae, source, out, alignment, lidar_target, batch_size, device, autocast_dtype, progress,
                  should_stop, encoder, threads) -> LatentCache:
    meta_path = out / "meta.json"
    n = len(source)
    meta: dict[str, Any] = {}
    if meta_path.is_file():
        meta = json.loads(meta_path.read_text())
        if meta.get("n") != n:
            meta = {}
    mode = "r+" if meta else "w+"
    radar_z = open_latent_array(out / "radar_z.npy", n, mode)
    lidar_z = open_latent_array(out / "lidar_z.npy", n, mode)
    start = int(meta.get("n_done", 0))
    autocast = str(autocast_dtype).removeprefix("torch.") if autocast_dtype else "none"
    if not meta:
        meta = dict(n=n, n_done=0, alignment=alignment, lidar_target=lidar_target, pairs_key=source.key,
                    kind=source.kind, autocast=autocast, encoder=encoder, names=source.names(),
                    created=time.strftime("%Y-%m-%dT%H:%M:%S"))
        meta_path.write_text(json.dumps(meta))
    encoder = meta.get("encoder", "torch")  # a resumed build keeps the encoder it started with
    if start < n:
        vae = vae.to(device, memory_format=torch.channels_last).eval()
        runner = OnnxRuntimeEncoder(vae, threads) if encoder == "onnxruntime" else None
        siblings = SiblingLatents(out, source.kind, autocast, encoder)
        reused: dict[str, int] = meta.setdefault("reused_from", {})
        names = source.names()
        bar = tqdm(total=n, initial=start, desc="latent cache", unit="pair", disable=not progress, dynamic_ncols=True)
        ctx = (lambda: torch.autocast(device.type, dtype=autocast_dtype)) if autocast_dtype else torch.no_grad
        for s in range(start, n, batch_size):
            idx = range(s, min(n, s + batch_size))
            encode = []
            for i in idx:
                sibling = siblings.copy(names[i], radar_z, lidar_z, i)
                if sibling is None:
                    encode.append(i)
                else:
                    reused[sibling] = reused.get(sibling, 0) + 1
            if encode:
                pairs = [source.load(i) for i in encode]
                radar = torch.from_numpy(np.stack([p[0] for p in pairs]).astype(np.float32) / 255.0)[:, None]
                lidar = torch.from_numpy(np.stack([lidar_to_target(p[1], lidar_target) for p in pairs]))[:, None]
                with ctx():
                    rz = radar_latent(vae, radar.to(device).contiguous(memory_format=torch.channels_last), alignment,
                                      encoder=runner)
                    lz = encode_latent(vae, lidar.to(device).contiguous(memory_format=torch.channels_last), runner)
                radar_z[encode] = rz.float().cpu().numpy().astype(np.float16)
                lidar_z[encode] = lz.float().cpu().numpy().astype(np.float16)
            bar.update(len(idx))
            if (s // batch_size) % 20 == 0 or idx.stop == n:
                radar_z.flush(), lidar_z.flush()
                meta["n_done"] = idx.stop
                meta_path.write_text(json.dumps(meta))
            if should_stop is not None and should_stop() and idx.stop < n:
                radar_z.flush(), lidar_z.flush()
                meta["n_done"] = idx.stop
                meta_path.write_text(json.dumps(meta))
                bar.close()
                raise CacheInterrupted(f"latent cache: stopped at {idx.stop}/{n} pairs; rerun to resume ({out})")
        bar.close()
        radar_z.flush(), lidar_z.flush()
        meta["n_done"] = n
        meta_path.write_text(json.dumps(meta))
        radar_z, lidar_z = open_latent_array(out / "radar_z.npy", n, "r"), open_latent_array(out / "lidar_z.npy", n, "r")
    elif mode == "r+":
        radar_z, lidar_z = open_latent_array(out / "radar_z.npy", n, "r"), open_latent_array(out / "lidar_z.npy", n, "r")
    return LatentCache(radar_z=radar_z, lidar_z=lidar_z, dir=out)
