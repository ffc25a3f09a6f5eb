"""``radarsfd train-decoder``: distil a cheaper decoder against a model's frozen latent.

    radarsfd train-decoder --config config/train_decoder_cpu.yaml [--resume]      # -> RUN_DIR/best
    radarsfd train-decoder --config config/train_decoder_cpu.yaml --build-cache-only
    radarsfd train-decoder --config config/train_decoder_cpu.yaml --assemble models/NEW [--threshold T]

The teacher (``teacher.path``) stays frozen: its encoder and U-Net define the latents, its decoder
is the target. ``--assemble DIR`` writes a model directory from the teacher and ``RUN_DIR/best``
(the new ``decoder/`` component, the best validation threshold unless ``--threshold`` is given) and
exports its ONNX graphs.
"""

from __future__ import annotations

import argparse
import json
import logging

from radarsfd_core.commands.train import overrides_from


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, help="decoder distillation YAML (may inherit a base: file)")
    parser.add_argument("--resume", action="store_true", help="continue from RUN_DIR/checkpoints/latest")
    parser.add_argument("--build-cache-only", action="store_true", help="compute the distillation latents and exit")
    parser.add_argument("--assemble", metavar="DIR", default=None,
                        help="instead of training: write model directory DIR = teacher + RUN_DIR/best decoder, exported")
    parser.add_argument("--threshold", type=float, default=None,
                        help="with --assemble: point threshold (default: RUN_DIR/best's validation threshold)")
    parser.add_argument("--max-steps", type=int, default=None, help="override training.max_steps")
    parser.add_argument("--max-minutes", type=float, default=None, help="override training.max_minutes")
    parser.add_argument("--run-dir", default=None, help="override run_dir")
    parser.add_argument("--no-progress", action="store_true", help="no tqdm bar")


def run(args: argparse.Namespace) -> int:
    from radarsfd_core.training.train_decoder import assemble_from_run, train_decoder

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if args.assemble:
        out = assemble_from_run(args.config, args.assemble, args.threshold, overrides=overrides_from(args))
        print(json.dumps({"model_dir": str(out)}))
        return 0
    summary = train_decoder(args.config, resume=args.resume, progress=not args.no_progress,
                            overrides=overrides_from(args), build_cache_only=args.build_cache_only)
    print(json.dumps(summary, indent=2, default=str))
    return 0
