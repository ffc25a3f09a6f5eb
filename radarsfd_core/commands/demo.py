"""``radarsfd demo --out DIR``: the shipped model on the shipped real RadarHD sample, then the simulated plumbing run.

What it runs and writes: :mod:`radarsfd_core.eval.demo`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from radarsfd_core.eval.demo import format_demo_report, run_demo
from radarsfd_core.model.backends import add_backend_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the demo options."""
    parser.add_argument("--out", type=Path, required=True, help="output directory (must not hold an earlier demo)")
    parser.add_argument("--model", type=Path, default=None, help="model directory (default: the shipped model)")
    parser.add_argument("--steps", type=int, default=None, help="DDIM steps (default: the model's)")
    parser.add_argument("--samples", type=int, default=None, help="ensemble size K (default: the model's)")
    add_backend_arguments(parser)
    parser.add_argument("--sample", type=Path, default=None,
                        help="RadarHD root holding the sample frames (default: the sample shipped with the package)")
    parser.add_argument("--every", type=int, default=1, help="score sample frames whose index is divisible by N (5: the 20 with a RadarHD prediction)")
    parser.add_argument("--sim-frames", type=int, default=4, help="simulated raw ADC frames of the plumbing run (0: skip it)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the simulated scene, trajectory and noise")
    parser.add_argument("--scene", default="corridor", help="simulator scene family")
    parser.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    """Run both parts, print the report."""
    options = {"model": args.model, "steps": args.steps, "samples": args.samples, "backend": args.backend,
               "dtype": args.dtype}
    result = run_demo(args.out, options, sample_root=args.sample, every=args.every, sim_frames=args.sim_frames, seed=args.seed,
                      scene=args.scene, progress=not args.no_progress, log=lambda line: print(line, flush=True))
    print(format_demo_report(result))
    return 0
