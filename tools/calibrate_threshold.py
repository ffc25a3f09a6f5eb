"""Choose a model's point threshold on the validation split (never test) and optionally store it.

    python tools/calibrate_threshold.py --model DIR [--thresholds 0.01,0.02,...] [--every 10] [--write]

Runs the pipeline with its default steps / samples on every ``--every``-th frame of the held-out
*training* trajectories (``train_val_trajectories``), scores each threshold with the RadarHD
protocol and prints the table; ``--write`` stores the best (lowest CD mean) as ``point_threshold``
in DIR/pipeline_config.json, with the sweep under ``info.threshold_sweep``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from radarsfd_core.io.datasets.radarhd import default_radarhd_root, list_pairs, load_png, train_val_trajectories
from radarsfd_core.model.pipelines import PIPELINE_CONFIG_NAME, RadarSFDPipeline
from radarsfd_core.training.validation import score_thresholds

DEFAULT_THRESHOLDS = "0.01,0.02,0.03,0.05,0.075,0.1,0.15,0.2,0.3"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, required=True)
    ap.add_argument("--radarhd", type=Path, default=None)
    ap.add_argument("--thresholds", default=DEFAULT_THRESHOLDS)
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--write", action="store_true")
    args = ap.parse_args()
    root = args.radarhd or default_radarhd_root()
    _, val = train_val_trajectories(root)
    pairs = list_pairs(root, "train", trajs=val, every=args.every)
    pipe = RadarSFDPipeline.from_pretrained(args.model, dtype="bfloat16")
    preds, gts = [], []
    for p in tqdm(pairs, desc="validation frames", unit="frame"):
        preds.append(pipe(load_png(p.radar_path)).bev)
        gts.append(load_png(p.lidar_path))
    res = score_thresholds(preds, gts, [float(t) for t in args.thresholds.split(",")])
    print(f"{len(pairs)} validation frames of trajectories {val}")
    for thr, m in res["per_threshold"].items():
        mark = " <- best" if thr == res["threshold"] else ""
        print(f"  threshold {thr:<6} CD {m['cd_mean']:.4f} / {m['cd_median']:.4f}  MHD {m['mhd_mean']:.4f} / {m['mhd_median']:.4f}{mark}")
    if args.write:
        cfg_path = args.model / PIPELINE_CONFIG_NAME
        cfg = json.loads(cfg_path.read_text())
        cfg["point_threshold"] = float(res["threshold"])
        cfg.setdefault("info", {})["threshold_sweep"] = {
            "frames": len(pairs), "val_trajs": val, "every": args.every,
            "per_threshold": {str(k): v for k, v in res["per_threshold"].items()},
        }
        cfg_path.write_text(json.dumps(cfg, indent=2, sort_keys=True) + "\n")
        print(f"wrote point_threshold {res['threshold']} to {cfg_path}")


if __name__ == "__main__":
    main()
