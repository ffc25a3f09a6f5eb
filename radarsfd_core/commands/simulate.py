"""``radarsfd simulate``: write a simulated radar ADC + lidar ROS 2 bag.

Example::

    radarsfd simulate --out /tmp/corridor_bag --frames 40 --seed 0 --scene corridor --storage mcap
"""

from __future__ import annotations

import argparse

from radarsfd_core.errors import SimulationError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from radarsfd_core.sim.scenes import FAMILY_SPLITS, SCENE_FAMILIES

    splits = "; ".join(f"{k}: {', '.join(v)}" for k, v in FAMILY_SPLITS.items())
    parser.add_argument("--out", required=True, help="bag directory to create (must not exist)")
    parser.add_argument("--frames", type=int, default=40, help="number of 20 Hz frames (default 40)")
    parser.add_argument("--seed", type=int, default=0, help="seed of scene, trajectory and noise (default 0)")
    parser.add_argument("--scene", default="corridor", choices=sorted(SCENE_FAMILIES),
                        help=f"scene family (default corridor). Splits: {splits}")
    parser.add_argument("--storage", default="mcap", choices=("mcap", "sqlite3"), help="rosbag2 storage (default mcap)")
    parser.add_argument("--config", default=None, help="radar config file (.yaml/.cfg/.json); default: RadarHD AWR1843")


def run(args: argparse.Namespace) -> int:
    from radarsfd_core.radar.config import load_radar_config
    from radarsfd_core.sim.recording import write_simulated_bag

    if args.frames < 1:
        raise SimulationError(f"--frames: expected a positive integer, got {args.frames}")
    if args.seed < 0:
        raise SimulationError(f"--seed: expected a non-negative integer, got {args.seed}")
    config = load_radar_config(args.config) if args.config else None
    summary = write_simulated_bag(args.out, args.frames, args.seed, args.scene, args.storage, config)
    print(
        f"wrote {summary.frames} frames of scene {summary.family!r} (seed {summary.seed}) to {summary.path} "
        f"({summary.bag_bytes / 1e6:.1f} MB, {summary.seconds:.1f} s)"
    )
    return 0
