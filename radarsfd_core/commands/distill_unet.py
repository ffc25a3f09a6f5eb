"""``radarsfd distill-unet``: distil a smaller denoiser U-Net against a model's frozen U-Net.

    radarsfd distill-unet --config recipes/default/05_unet_lite.yaml [--resume]   # -> RUN_DIR/best
    radarsfd distill-unet --config recipes/default/05_unet_lite.yaml --assemble models/NEW [--threshold T]

The teacher (``teacher.path``) stays frozen: its U-Net's x0 prediction on the sampler's inputs is
the target. ``--assemble DIR`` writes a model directory from the teacher and ``RUN_DIR/best`` (the
new ``unet/``, the best validation threshold unless ``--threshold`` is given) and exports its ONNX
graphs.
"""

from __future__ import annotations

import argparse

from radarsfd_core.commands.train import add_assemble_arguments, add_training_arguments, run_distillation


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_training_arguments(parser, "U-Net distillation")
    add_assemble_arguments(parser, "U-Net")


def run(args: argparse.Namespace) -> int:
    from radarsfd_core.training.distill_unet import assemble_from_run, distill_unet

    return run_distillation(args, distill_unet, assemble_from_run)
