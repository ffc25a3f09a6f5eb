"""``radarsfd calibrate-confidence --model DIR [--samples K] [--write]``: point confidence as a probability.

    radarsfd calibrate-confidence --model models/NEW --write
    radarsfd calibrate-confidence --model models/NEW --samples 4 --write
    radarsfd calibrate-confidence --model M --range-bands 10 --write   # one map per 1.08 m range band

Argparse over :func:`radarsfd_core.eval.confidence_calibration.calibrate_confidence` (validation split only).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", type=Path, required=True, help="model directory (pipeline_config.json is updated with --write)")
    parser.add_argument("--radarhd", type=Path, default=None, help="RadarHD clone root (default: $RADARSFD_RADARHD or ../shared/radarhd)")
    parser.add_argument("--pairs", type=Path, default=None,
                        help="calibrate on this folder of pair files (a recording's held-out part, radarsfd pairs-from-bag) "
                             "instead of RadarHD's validation trajectories")
    parser.add_argument("--every", type=int, default=10, help="every N-th validation frame")
    parser.add_argument("--steps", type=int, default=None, help="sampling steps (default: the model's)")
    parser.add_argument("--samples", type=int, default=None, help="ensemble size K (default: the model's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--radius", type=float, default=0.1, help="a point is right when lidar lies within this many metres")
    parser.add_argument("--range-bands", type=int, default=0,
                        help="also fit one map per band of this many equal range bands (0-10.8 m): a point's range "
                             "says as much about its correctness as its value; 0 = the value map alone")
    parser.add_argument("--write", action="store_true", help="store the map in the model's pipeline_config.json")
    parser.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from radarsfd_core.eval.confidence_calibration import calibrate_confidence, format_confidence_calibration

    result = calibrate_confidence(args.model, args.radarhd, args.every, args.steps, args.samples, args.seed,
                                  radius_m=args.radius, write=args.write, progress=not args.no_progress,
                                  range_bands=args.range_bands, pairs=args.pairs)
    print(format_confidence_calibration(result))
    return 0
