"""Score model directories on a training config's validation frames, as the trainer's validation does.

    python benchmarks/validate_checkpoint.py --config recipes/default/10_distill_2x4.yaml \\
        models/radarsfd-cpu-fast-every-d2x4 runs/lite_distill_C_2x4/best

Uses the config's ``data`` section (validation trajectories, ``val_every``, ``max_val_frames``) and
:func:`radarsfd_core.training.validation.validate` (1 step, K = 1, float32), so a shipped model and a
run's checkpoints are compared on exactly the frames the run validates on. Validation split only.
``--out FILE`` writes the scores as JSON (``methods``: model directory name, ``-`` as ``_`` -> its figures at its
sweep's threshold; ``per_threshold`` for each), the form the model cards cite.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np
import torch

from radarsfd_core.model.pipelines.radarsfd_pipeline import RadarSFDPipeline
from radarsfd_core.training.config import DENOISER_DEFAULTS, load_config
from radarsfd_core.training.data import make_sources
from radarsfd_core.training.validation import validate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="+", help="pipeline directories")
    parser.add_argument("--config", default="recipes/default/02_denoiser.yaml",
                        help="training config whose validation frames to use (every stage after the autoencoder validates on the same 200)")
    parser.add_argument("--thresholds", default="0.002,0.005,0.01,0.05")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", default=None, help="JSON file for the scores")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    _, val = make_sources(load_config(args.config, DENOISER_DEFAULTS)["data"])
    thresholds = [float(t) for t in args.thresholds.split(",")]
    report = {"config": args.config, "split": "train (validation trajectories)", "n_frames": len(val), "steps": 1,
              "samples": 1, "seed": 0, "precision": "float32", "backend": "torch", "thresholds": thresholds,
              "load_average_before": os.getloadavg(), "methods": {}, "per_threshold": {}}
    for model_dir in args.models:
        pipe = RadarSFDPipeline.from_pretrained(model_dir, dtype="float32")
        res = validate(lambda r: np.atleast_3d(pipe(r, steps=1, samples=1, seed=0).bev).reshape(-1, 256, 512),
                       val, thresholds, 8)
        print(model_dir, json.dumps({k: v for k, v in res.items() if k != "per_threshold"}))
        name = Path(model_dir).name.replace("-", "_")  # a method key as the model cards cite it (`radarsfd_cpu_s`)
        name = name if name not in report["methods"] else str(model_dir)
        report["methods"][name] = dict({k: v for k, v in res.items() if k != "per_threshold"}, model_dir=str(model_dir))
        report["per_threshold"][name] = {str(t): v for t, v in res["per_threshold"].items()}
    if args.out:
        Path(args.out).write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
