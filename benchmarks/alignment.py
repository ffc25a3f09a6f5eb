"""Measure the two radar-latent alignments: encode cost and how much radar survives the AE.

    python benchmarks/alignment.py --ae runs/ae_cpu/best [--frames 60] [--threads 1]

Uses validation frames only (held-out training trajectories). For ``resize_latent`` the 256x64
radar BEV is encoded and decoded at its own size; for ``resize_bev`` it is resized to 256x512
first. Reported: encode time per frame, and L1 / Chamfer (RadarHD protocol, pixels > 0.1) of the
reconstruction against the (resized) input.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
import torch.nn.functional as F

from radarsfd_core.io.datasets.radarhd import default_radarhd_root, list_pairs, load_png, train_val_trajectories
from radarsfd_core.eval.metrics import score_polar_pair, summarize
from radarsfd_core.model.models.autoencoder import load_autoencoder
from radarsfd_core.model.models.conditioning import ALIGNMENTS, decode_latent, encode_latent, radar_latent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ae", required=True)
    ap.add_argument("--radarhd", default=None)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    root = args.radarhd or default_radarhd_root()
    _, val = train_val_trajectories(root)
    pairs = list_pairs(root, "train", trajs=val, every=50)[: args.frames]
    vae = load_autoencoder(args.ae)
    report = {}
    for align in ALIGNMENTS:
        l1s, scores, elapsed = [], [], 0.0
        for p in pairs:
            radar = torch.from_numpy(load_png(p.radar_path).astype(np.float32) / 255)[None, None]  # [1,1,256,64]
            with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
                t0 = time.perf_counter()
                z = radar_latent(vae, radar, align)  # [1,4,32,64]
                elapsed += time.perf_counter() - t0
                if align == "resize_latent":
                    rec = decode_latent(vae, encode_latent(vae, radar)).float().clamp(0, 1)[0, 0]  # [256,64]
                    ref = radar[0, 0]
                else:
                    rec = decode_latent(vae, z).float().clamp(0, 1)[0, 0]  # [256,512]
                    ref = F.interpolate(radar, size=(256, 512), mode="bilinear", align_corners=True)[0, 0]
            l1s.append(float((rec - ref).abs().mean()))
            as_img = lambda x: np.where(x.numpy() > 0.1, 255, 0).astype(np.uint8)
            scores.append(score_polar_pair(as_img(rec), as_img(ref)))
        report[align] = {"encode_ms": 1e3 * elapsed / len(pairs), "l1": float(np.mean(l1s)), **summarize(scores)}
        print(align, json.dumps(report[align]))


if __name__ == "__main__":
    main()
