"""``radarsfd train``: train the latent diffusion denoiser from a YAML config.

    radarsfd train --config recipes/default/02_denoiser.yaml            # builds the latent cache first
    radarsfd train --config recipes/default/02_denoiser.yaml --resume   # continue from the last checkpoint
    radarsfd train --config recipes/default/02_denoiser.yaml --build-cache-only
    radarsfd train --config recipes/default/10_distill_2x4.yaml --assemble models/NEW --parts-from runs/cand20_C_s20000
    torchrun --nproc_per_node 4 -m radarsfd_core.cli train --config recipes/paper/paper.yaml

SIGTERM / SIGINT (Ctrl-C) write a checkpoint and exit 0; ``training.max_minutes`` stops on a
wall-time budget. ``--build-cache-only`` runs to the end of the build unless ``--max-minutes`` is
given: the config's budget is the training's, not the cache's. The best pipeline by validation CD
is ``RUN_DIR/best/``. ``--assemble DIR --parts-from MODEL`` writes model directory DIR = MODEL's parts (its cheaper decoder and radar
encoder) with ``RUN_DIR/best``'s U-Net, exported; MODEL must share the run's frozen autoencoder.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import Any, Callable


def add_training_arguments(parser: argparse.ArgumentParser, what: str) -> None:
    """The flags every training command takes (``what`` names its YAML); :func:`overrides_from` reads them."""
    parser.add_argument("--config", required=True, help=f"{what} YAML (may inherit a base: file)")
    parser.add_argument("--resume", action="store_true", help="continue from RUN_DIR/checkpoints/latest")
    parser.add_argument("--max-steps", type=int, default=None, help="override training.max_steps")
    parser.add_argument("--max-minutes", type=float, default=None, help="override training.max_minutes")
    parser.add_argument("--run-dir", default=None, help="override run_dir")
    parser.add_argument("--no-progress", action="store_true", help="no tqdm bar")


def add_assemble_arguments(parser: argparse.ArgumentParser, part: str, parts_help: str | None = None) -> None:
    """``--assemble DIR`` / ``--threshold`` / ``--parts-from MODEL`` of the training commands (``part``:
    the trained component)."""
    parser.add_argument("--assemble", metavar="DIR", default=None,
                        help=f"instead of training: write model directory DIR with RUN_DIR/best's {part}, exported")
    parser.add_argument("--threshold", type=float, default=None,
                        help="with --assemble: point threshold (default: RUN_DIR/best's validation threshold)")
    parser.add_argument("--parts-from", metavar="MODEL", default=None,
                        help=parts_help or f"with --assemble: put the {part} into MODEL's other parts instead of the "
                        "teacher's (MODEL must have the teacher's vae; calibrate the result)")


def run_distillation(args: argparse.Namespace, train: Callable[..., dict], assemble: Callable[..., Path],
                     **train_kwargs: Any) -> int:
    """The body of the distillation commands: ``--assemble DIR`` writes the model directory with
    ``assemble``, else ``train`` runs (or resumes) the config; either prints its result as JSON."""
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if args.parts_from and not args.assemble:
        raise SystemExit("--parts-from MODEL needs --assemble DIR")
    if args.assemble:
        out = assemble(args.config, args.assemble, args.threshold, overrides=overrides_from(args),
                       parts_from=args.parts_from)
        print(json.dumps({"model_dir": str(out)}))
        return 0
    summary = train(args.config, resume=args.resume, progress=not args.no_progress, overrides=overrides_from(args),
                    **train_kwargs)
    print(json.dumps(summary, indent=2, default=str))
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_training_arguments(parser, "training")
    parser.add_argument("--build-cache-only", action="store_true", help="encode the latent cache and exit")
    add_assemble_arguments(parser, "U-Net", parts_help="with --assemble: the model directory whose other parts "
                           "(decoder, radar encoder) go with it")


def overrides_from(args: argparse.Namespace) -> dict:
    over: dict = {}
    if args.max_steps is not None:
        over.setdefault("training", {})["max_steps"] = args.max_steps
    if args.max_minutes is not None:
        over.setdefault("training", {})["max_minutes"] = args.max_minutes
    elif getattr(args, "build_cache_only", False):
        # building the cache is not training: the config's training budget does not cut it short
        # (an explicit --max-minutes still does; SIGTERM stops it either way, and a rerun resumes)
        over.setdefault("training", {})["max_minutes"] = None
    if args.run_dir is not None:
        over["run_dir"] = args.run_dir
    return over


def run(args: argparse.Namespace) -> int:
    from radarsfd_core.training.train_denoiser import train_denoiser

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if args.assemble or args.parts_from:
        if not (args.assemble and args.parts_from):
            raise SystemExit("radarsfd train: --assemble DIR and --parts-from MODEL go together")
        from radarsfd_core.training.assemble import assemble_denoiser_run
        from radarsfd_core.training.config import DENOISER_DEFAULTS

        out = assemble_denoiser_run(args.config, DENOISER_DEFAULTS, args.parts_from, args.assemble, args.threshold,
                                    overrides=overrides_from(args))
        print(json.dumps({"model_dir": str(out)}))
        return 0
    summary = train_denoiser(args.config, resume=args.resume, progress=not args.no_progress,
                             overrides=overrides_from(args), build_cache_only=args.build_cache_only)
    print(json.dumps(summary, indent=2, default=str))
    return 0
