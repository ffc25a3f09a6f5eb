"""``radarsfd calibrate-threshold --model DIR [--write]``: the point threshold, chosen on validation.

    radarsfd calibrate-threshold --model models/NEW --every 10 --write
    radarsfd calibrate-threshold --model models/NEW --samples 4 --write   # K = 4's own threshold
    radarsfd calibrate-threshold --model M --criterion cd+mhd --far-thresholds 0.5,0.7,0.9 --write  # + ramps

Argparse over :func:`radarsfd_core.eval.threshold_calibration.calibrate_point_threshold`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from radarsfd_core.errors import ConfigError
from radarsfd_core.eval.threshold_calibration import CRITERIA, DEFAULT_THRESHOLDS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the calibrate-threshold options."""
    parser.add_argument("--model", type=Path, required=True, help="model directory (pipeline_config.json is updated with --write)")
    parser.add_argument("--radarhd", type=Path, default=None, help="RadarHD clone root (default: $RADARSFD_RADARHD or ../shared/radarhd)")
    parser.add_argument("--thresholds", default=",".join(map(str, DEFAULT_THRESHOLDS)), help="comma-separated candidates in [0, 1)")
    parser.add_argument("--far-thresholds", default=None,
                        help="comma-separated thresholds at 10.8 m: also try each ramp from a --thresholds value at "
                             "0 m up to one of these (for the setting calibrated)")
    parser.add_argument("--pairs", type=Path, default=None,
                        help="calibrate on this folder of pair files (a recording's held-out part, radarsfd pairs-from-bag) "
                             "instead of RadarHD's validation trajectories")
    parser.add_argument("--every", type=int, default=10, help="every N-th validation frame")
    parser.add_argument("--steps", type=int, default=None, help="sampling steps to calibrate (default: the model's)")
    parser.add_argument("--samples", type=int, default=None, help="ensemble size K to calibrate (default: the model's)")
    parser.add_argument("--seed", type=int, default=0, help="ensemble seed")
    parser.add_argument("--criterion", choices=sorted(CRITERIA), default="cd",
                        help="what the chosen threshold minimises: the CD mean, or the sum of the CD and MHD means")
    parser.add_argument("--write", action="store_true", help="store the best threshold in the model's pipeline_config.json")
    parser.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    """Sweep, print the table, optionally write."""
    from radarsfd_core.eval.threshold_calibration import calibrate_point_threshold, format_calibration

    thresholds = _numbers("--thresholds", args.thresholds)
    far_thresholds = None if args.far_thresholds is None else _numbers("--far-thresholds", args.far_thresholds)
    result = calibrate_point_threshold(args.model, args.radarhd, thresholds, every=args.every, write=args.write,
                                       progress=not args.no_progress, steps=args.steps, samples=args.samples,
                                       seed=args.seed, criterion=args.criterion, far_thresholds=far_thresholds,
                                       pairs=args.pairs)
    print(format_calibration(result))
    return 0


def _numbers(option: str, text: str) -> list[float]:
    """A comma-separated option value as numbers (ConfigError naming the option otherwise)."""
    try:
        return [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise ConfigError(f"{option}: expected comma-separated numbers, got {text!r}") from None
