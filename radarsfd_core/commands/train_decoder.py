"""``radarsfd train-decoder``: distil a cheaper decoder against a model's frozen latent.

    radarsfd train-decoder --config recipes/default/03_decoder.yaml [--resume]      # -> RUN_DIR/best
    radarsfd train-decoder --config recipes/default/03_decoder.yaml --build-cache-only
    radarsfd train-decoder --config recipes/default/03_decoder.yaml --assemble models/NEW [--threshold T]
    radarsfd train-decoder --config recipes/default/08_decoder_x4_w2b.yaml --assemble models/NEW --parts-from runs/radarsfd-cpu-lite

The teacher (``teacher.path``) stays frozen: its encoder and U-Net define the latents, its decoder
is the target. ``--assemble DIR`` writes a model directory from the teacher and ``RUN_DIR/best``
(the new ``decoder/`` component, the best validation threshold unless ``--threshold`` is given) and
exports its ONNX graphs. With ``--parts-from MODEL`` the decoder goes into MODEL's parts instead
(MODEL must carry the teacher's vae); calibrate the result, its threshold is the run's.
"""

from __future__ import annotations

import argparse

from radarsfd_core.commands.train import add_assemble_arguments, add_training_arguments, run_distillation


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_training_arguments(parser, "decoder distillation")
    parser.add_argument("--build-cache-only", action="store_true", help="compute the distillation latents and exit")
    add_assemble_arguments(parser, "decoder")


def run(args: argparse.Namespace) -> int:
    from radarsfd_core.training.train_decoder import assemble_from_run, train_decoder

    return run_distillation(args, train_decoder, assemble_from_run, build_cache_only=args.build_cache_only)
