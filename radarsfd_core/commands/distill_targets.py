"""``radarsfd distill-targets``: the teacher's masks a distilled single step learns from.

    radarsfd distill-targets --teacher runs/cand20_C_s20000 --steps 2 --samples 4 \\
        --config recipes/default/10_distill_2x4.yaml --out cache/teacher_C_2x4

Writes one mask per training pair of the config (``data`` section, before mirroring and without
``data.teacher_targets``) with the teacher's ``--steps`` x ``--samples`` setting and its validated
threshold for that setting (and its ramp); resumes an interrupted run. Argparse over
:func:`radarsfd_core.training.distill_targets.write_teacher_targets`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--teacher", type=Path, required=True, help="teacher model directory")
    parser.add_argument("--config", required=True, help="the training YAML whose training pairs to label")
    parser.add_argument("--out", type=Path, required=True, help="folder for the masks (the config's data.teacher_targets)")
    parser.add_argument("--steps", type=int, default=1, help="teacher sampling steps")
    parser.add_argument("--samples", type=int, default=4, help="teacher ensemble size K")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=None,
                        help="the teacher's intra-op threads (default: the engine's; 1 beside a training run)")
    parser.add_argument("--backend", default="auto", choices=["auto", "torch", "onnxruntime"])
    parser.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from radarsfd_core.training.config import DENOISER_DEFAULTS, load_config
    from radarsfd_core.training.data import make_sources
    from radarsfd_core.training.distill_targets import write_teacher_targets

    data_cfg = dict(load_config(args.config, DENOISER_DEFAULTS)["data"], mirror=False, teacher_targets=None)
    train, _ = make_sources(data_cfg)
    manifest = write_teacher_targets(args.teacher, train, args.out, steps=args.steps, samples=args.samples,
                                     seed=args.seed, backend=args.backend, progress=not args.no_progress,
                                     threads=args.threads)
    print(json.dumps({k: v for k, v in manifest.items() if k != "teacher_sha256"}, indent=1))
    return 0
