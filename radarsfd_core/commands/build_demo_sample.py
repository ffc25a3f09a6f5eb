"""``radarsfd build-demo-sample --radarhd ROOT --out DIR``: rebuild the shipped real sample from a RadarHD clone.

The rule and layout: :mod:`radarsfd_core.eval.real_sample`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from radarsfd_core.eval.real_sample import SAMPLE_RULE, build_sample
from radarsfd_core.io.datasets.radarhd import default_radarhd_root


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options."""
    parser.add_argument("--radarhd", type=Path, default=None, help="RadarHD clone root (default: $RADARSFD_RADARHD or ../shared/radarhd)")
    parser.add_argument("--out", type=Path, required=True, help="new directory for the sample (radarsfd_core/data/radarhd_sample ships it)")


def run(args: argparse.Namespace) -> int:
    """Copy the sample's files, print what was written."""
    summary = build_sample(args.radarhd or default_radarhd_root(), args.out)
    print(f"{SAMPLE_RULE}\nwrote {summary.frames} frames, {summary.predictions} RadarHD predictions, "
          f"{summary.bytes / 1e6:.2f} MB to {summary.root}")
    return 0
