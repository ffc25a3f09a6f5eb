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

from radarsfd_core.commands.train import add_assemble_arguments, add_training_arguments, overrides_from


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_training_arguments(parser, "decoder distillation")
    parser.add_argument("--build-cache-only", action="store_true", help="compute the distillation latents and exit")
    add_assemble_arguments(parser, "decoder")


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
