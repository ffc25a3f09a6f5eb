"""``radarsfd train-radar-encoder``: distil a cheaper radar encoder against a model's frozen vae encoder.

    radarsfd train-radar-encoder --config recipes/default/04_radar_encoder.yaml [--resume]   # -> RUN_DIR/best
    radarsfd train-radar-encoder --config recipes/default/04_radar_encoder.yaml --assemble models/NEW [--threshold T]

The teacher (``teacher.path``) stays frozen: its vae encoder's radar latent and its U-Net's
single-step output on it are the targets. ``--assemble DIR`` writes a model directory from the
teacher and ``RUN_DIR/best`` (the new ``radar_encoder/`` component, the best validation threshold
unless ``--threshold`` is given) and exports its ONNX graphs.
"""

from __future__ import annotations

import argparse

from radarsfd_core.commands.train import add_assemble_arguments, add_training_arguments, run_distillation


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_training_arguments(parser, "radar-encoder distillation")
    add_assemble_arguments(parser, "encoder")


def run(args: argparse.Namespace) -> int:
    from radarsfd_core.training.train_radar_encoder import assemble_from_run, train_radar_encoder

    return run_distillation(args, train_radar_encoder, assemble_from_run)
