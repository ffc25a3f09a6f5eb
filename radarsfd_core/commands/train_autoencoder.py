"""``radarsfd train-autoencoder``: train the BEV autoencoder (TAESD family) from a YAML config.

    radarsfd train-autoencoder --config recipes/default/01_autoencoder.yaml [--resume]

The best autoencoder by validation lidar-reconstruction CD is ``RUN_DIR/best/`` (diffusers dir);
it is frozen afterwards and named by the denoiser config's ``autoencoder.path``.
"""

from __future__ import annotations

import argparse
import json
import logging

from radarsfd_core.commands.train import add_training_arguments, overrides_from


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_training_arguments(parser, "autoencoder training")


def run(args: argparse.Namespace) -> int:
    from radarsfd_core.training.train_autoencoder import train_autoencoder

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    summary = train_autoencoder(args.config, resume=args.resume, progress=not args.no_progress,
                                overrides=overrides_from(args))
    print(json.dumps(summary, indent=2, default=str))
    return 0
