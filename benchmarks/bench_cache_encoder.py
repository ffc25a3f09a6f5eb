"""How fast does a latent cache build, with the frozen encoder in torch or in ONNX Runtime?

    .venv/bin/python benchmarks/bench_cache_encoder.py --out docs/results/bench_cache_encoder.json \
        [--config recipes/default/09_unet_every.yaml] [--autoencoder DIR] [--pairs 256] [--threads 2]

The config's training pairs (its autoencoder, alignment and lidar target), the first ``--pairs`` of
them, are encoded into fresh caches in a temporary folder, twice with ``latent_cache.encoder:
torch`` and twice with ``onnxruntime`` (in the order torch, onnxruntime, onnxruntime, torch).
Written: each build's seconds, pairs a second from each encoder's mean (the ONNX export and its
check included), the speed-up, and the largest gap between the two encoders' float16 latents.
No cache outside the temporary folder is read or written. ``--autoencoder DIR`` replaces the
config's ``autoencoder.path`` (stage 1's run, ``runs/ae_cpu/best``): the shipped model's ``vae/`` is
the same autoencoder, so ``--autoencoder models/radarsfd-cpu-fast-every-d2x4/vae`` needs no training run.
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from radarsfd_core.training.config import DENOISER_DEFAULTS, load_config
from radarsfd_core.training.data import make_sources
from radarsfd_core.training.latent_cache import build_latent_cache
from radarsfd_core.training.train_denoiser import build_components


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", type=Path, default=Path("recipes/default/09_unet_every.yaml"))
    ap.add_argument("--autoencoder", default=None, help="autoencoder directory instead of the config's autoencoder.path")
    ap.add_argument("--pairs", type=int, default=256, help="training pairs to encode with each encoder")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cfg = load_config(args.config, DENOISER_DEFAULTS)
    if args.autoencoder:
        cfg["autoencoder"]["path"] = args.autoencoder
    train, _ = make_sources(cfg["data"])
    pairs = train.subset(list(range(min(args.pairs, len(train)))))
    vae = build_components(cfg)["vae"].eval()
    seconds: dict[str, list[float]] = {"torch": [], "onnxruntime": []}
    caches = {}
    with tempfile.TemporaryDirectory() as folder:
        # each encoder twice, in the order A B B A, so neither gains from the other's warm file cache
        for run, encoder in enumerate(("torch", "onnxruntime", "onnxruntime", "torch")):
            start = time.perf_counter()
            cache = build_latent_cache(vae, pairs, Path(folder) / f"{run}-{encoder}", cfg["model"]["alignment"],
                                       cfg["data"]["lidar_target"], cfg["latent_cache"]["batch_size"],
                                       autocast_dtype=None, encoder=encoder, threads=args.threads)
            seconds[encoder].append(time.perf_counter() - start)
            caches[encoder] = {k: np.asarray(cache[k], np.float32) for k in ("radar_z", "lidar_z")}
    results = {e: {"seconds": s, "pairs_per_s": len(pairs) / float(np.mean(s))} for e, s in seconds.items()}
    gap = max(float(np.abs(caches["torch"][k] - caches["onnxruntime"][k]).max()) for k in ("radar_z", "lidar_z"))
    report = {"config": str(args.config), "pairs": len(pairs), "threads": args.threads,
              "cpu": platform.processor() or platform.machine(), "torch": torch.__version__, **results,
              "speedup": results["onnxruntime"]["pairs_per_s"] / results["torch"]["pairs_per_s"],
              "max_abs_latent_gap": gap}
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"{len(pairs)} pairs: torch {results['torch']['pairs_per_s']:.2f} pairs/s, onnxruntime "
          f"{results['onnxruntime']['pairs_per_s']:.2f} pairs/s ({report['speedup']:.2f}x); "
          f"largest latent gap {gap:.2e}")


if __name__ == "__main__":
    main()
