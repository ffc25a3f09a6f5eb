"""``radarsfd finetune --pairs DIR --out MODEL_DIR``: adapt the shipped model to your own recording, on a CPU.

    radarsfd pairs-from-bag my_room.bag --out cache/my_room            # the pairs, split by time
    radarsfd finetune --pairs cache/my_room --out models/my_room        # 20 minutes, then calibrated and exported
    radarsfd finetune --pairs cache/my_room --out models/my_room --radarhd   # also keep RadarHD's building in

Ctrl-C / SIGTERM checkpoint and exit; the same command resumes. Argparse over
:func:`radarsfd_core.training.finetune.finetune` (docs/adapt.md).
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from radarsfd_core.training.finetune import DEFAULT_MINUTES, DEFAULT_RADARHD_SHARE


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--pairs", type=Path, required=True, help="folder from radarsfd pairs-from-bag (train/, heldout/, pairs.json)")
    parser.add_argument("--out", type=Path, required=True, help="model directory to write (must not exist)")
    parser.add_argument("--from", dest="base", type=Path, default=None, help="model to start from (default: the shipped model)")
    parser.add_argument("--minutes", type=float, default=DEFAULT_MINUTES,
                        help=f"wall-time budget of the training, latent cache included (default {DEFAULT_MINUTES:g}); "
                             "calibration and export add about a minute")
    parser.add_argument("--radarhd", nargs="?", const=True, default=None, metavar="ROOT",
                        help="also train on RadarHD training pairs so the model does not forget RadarHD's building "
                             "(ROOT: the RadarHD clone; default $RADARSFD_RADARHD or ../shared/radarhd)")
    parser.add_argument("--radarhd-share", type=float, default=DEFAULT_RADARHD_SHARE,
                        help=f"share of the training pairs that are RadarHD's with --radarhd (default {DEFAULT_RADARHD_SHARE})")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--work-dir", type=Path, default=None, help="latent cache and checkpoints (default: OUT.work)")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    parser.add_argument("--device", default="auto", help="auto (a CUDA GPU when there is one), cpu, cuda or cuda:N")
    parser.add_argument("--max-steps", type=int, default=None, help="also stop after this many steps (reproducible runs)")
    parser.add_argument("--recipe", type=Path, default=None,
                        help="training recipe YAML (default: the shipped radarsfd_core/data/finetune.yaml; yours may take it as base:)")
    parser.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from radarsfd_core.training.finetune import finetune

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    result = finetune(args.pairs, args.out, args.base, minutes=args.minutes, seed=args.seed, radarhd=args.radarhd,
                      radarhd_share=args.radarhd_share, work_dir=args.work_dir, threads=args.threads,
                      device=args.device, progress=not args.no_progress, max_steps=args.max_steps,
                      **({} if args.recipe is None else {"recipe": args.recipe}))
    if result.model_dir is None:
        print(f"stopped by {result.stopped_by} at step {result.report.get('step')}; the checkpoint is in "
              f"{result.report['work_dir']}: run the same command again to resume")
        return 0
    held = result.report["heldout"]["methods"]
    print(json.dumps({"model_dir": str(result.model_dir), "heldout": held}, indent=2))
    print(f"wrote {result.model_dir} (model card: {result.model_dir / 'README.md'})")
    return 0
