"""``radarsfd evaluate``: score radar input, CFAR, RadarHD and our model on RadarHD data, or on a
folder of pair files (``--pairs``: simulated scenes from ``radarsfd sim-pairs``, bag-derived pairs)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from radarsfd_core.io.datasets.radarhd import default_radarhd_root
from radarsfd_core.defaults import default_model_dir, resolve_model_dir
from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.backends import add_backend_arguments
from radarsfd_core.run_conditions import run_conditions
from radarsfd_core.eval.evaluate import (
    Method,
    baseline_methods,
    evaluate_pair_files,
    evaluate_radarhd,
    format_table,
    model_method,
    parse_trajs,
    write_evaluation_outputs,
)

METHODS = ("radar_input", "cfar", "radarsfd")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the evaluate options."""
    parser.add_argument("--radarhd", type=Path, default=None, help="RadarHD clone root (default: $RADARSFD_RADARHD or ../shared/radarhd)")
    parser.add_argument("--pairs", type=Path, default=None,
                        help="score the pair files (*.npz) of this folder instead of RadarHD (e.g. radarsfd sim-pairs output)")
    parser.add_argument("--split", choices=("train", "test"), default="test")
    parser.add_argument("--trajs", default=None, help="comma-separated trajectory ids, e.g. 117,132")
    parser.add_argument("--every", type=int, default=1, help="keep frame indices divisible by N")
    parser.add_argument("--out", type=Path, required=True, help="output directory (metrics.json, per_frame.csv, cdf.png)")
    parser.add_argument("--save-predictions", type=Path, default=None, help="write each method's scored polar image here")
    parser.add_argument("--methods", default=None, help=f"comma-separated subset of {','.join(METHODS)} (default: all; radarsfd only when a model is found)")
    parser.add_argument("--model", type=Path, default=None, help="model directory (default: the shipped model)")
    parser.add_argument("--steps", type=int, default=None, help="sampling steps (default: the model's)")
    parser.add_argument("--samples", type=int, default=None, help="ensemble size K (default: the model's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N")
    add_backend_arguments(parser)
    parser.add_argument("--threads", type=int, default=0, help="model intra-op threads (default 0: the engine's)")
    parser.add_argument("--batch-size", type=int, default=8, help="frames per model call (default 8)")
    parser.add_argument("--workers", type=int, default=None,
                        help="scoring threads (default: one per CPU; 0: score in the main thread)")
    parser.add_argument("--no-progress", action="store_true")


def build_methods(args: argparse.Namespace) -> dict[str, Method]:
    """Predictors for the requested methods; the model loads once, here."""
    explicit = args.methods is not None
    names = [m.strip() for m in (args.methods or ",".join(METHODS)).split(",") if m.strip()]
    unknown = sorted(set(names) - set(METHODS))
    if unknown:
        raise ConfigError(f"--methods: unknown {unknown}, choose from {list(METHODS)}")
    methods: dict[str, Method] = {k: v for k, v in baseline_methods().items() if k in names}
    if "radarsfd" in names:
        try:
            model_dir = resolve_model_dir(args.model)
        except CheckpointError:
            if args.model is None and not explicit:
                print("note: no shipped model found and no --model given; skipping method radarsfd", file=sys.stderr)
                return methods
            raise
        from radarsfd_core.frame_processing import FrameProcessor

        processor = FrameProcessor(model_dir, steps=args.steps, samples=args.samples, seed=args.seed,
                                   backend=args.backend, device=args.device, dtype=args.dtype,
                                   torch_threads=args.threads or None)
        methods["radarsfd"] = model_method(processor)
    return methods


def run(args: argparse.Namespace) -> int:
    """Evaluate, write the outputs, print the table."""
    if args.pairs is not None and (args.radarhd is not None or args.trajs is not None):
        raise ConfigError("--pairs: scores a folder of pair files; --radarhd and --trajs select RadarHD frames, not both")
    methods = build_methods(args)
    common = dict(save_predictions=args.save_predictions, progress=not args.no_progress,
                  batch_size=args.batch_size, workers=args.workers)
    model = str(args.model or default_model_dir())
    if args.pairs is not None:
        result = evaluate_pair_files(args.pairs, methods, every=args.every, **common)
        settings = {"pairs": str(args.pairs), "every": args.every, "model": model}
        title = f"pairs {args.pairs.name}"
    else:
        root = args.radarhd or default_radarhd_root()
        result = evaluate_radarhd(root, methods, split=args.split, trajs=parse_trajs(args.trajs), every=args.every,
                                  **common)
        settings = {"split": args.split, "trajs": args.trajs, "every": args.every, "model": model}
        title = f"RadarHD {args.split}"
    for key in ("steps", "samples"):
        if getattr(args, key) is not None:
            settings[key] = getattr(args, key)
    conditions = run_conditions(getattr(methods.get("radarsfd"), "processor", None))
    write_evaluation_outputs(args.out, result, extra={"settings": settings}, title=title, conditions=conditions)
    print(format_table(result.summary, len(result.frames)))
    print(f"wrote {args.out / 'metrics.json'}")
    return 0
