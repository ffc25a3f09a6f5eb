"""``radarsfd bag-replay BAG --out DIR``: a recorded bag through the node's own per-frame code, scored.

Argparse over :func:`radarsfd_core.eval.replay.replay_bag` (outputs described there)::

    radarsfd bag-replay /data/corridor_bag --out /tmp/replay --write-bag /tmp/replay_out
    ros2 run radarsfd_ros bag_replay run.bag --out out/ --lidar-topic /os_cloud_node/points --stop 200

No ROS graph is involved (rosbags reads and writes the bags), so it needs no running nodes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_arguments", "main", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the bag-replay options."""
    from radarsfd_core.model.backends import add_backend_arguments

    p = parser
    p.add_argument("bag", type=Path, help="rosbag2 directory or ROS 1 .bag file")
    p.add_argument("--out", type=Path, required=True, help="output directory (metrics.json, per_frame.csv, cdf.png, frames.png)")
    p.add_argument("--write-bag", type=Path, default=None, help="also write the node's output topics to this new ROS 2 bag")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="storage of --write-bag")
    p.add_argument("--radar-topic", default="/radar/adc", help="raw ADC topic (16SC2 Image, xwr_raw_ros, ColoRadar, xwr_msgs/IQ)")
    p.add_argument("--lidar-topic", default="/lidar/points", help="lidar PointCloud2 topic (ground truth)")
    p.add_argument("--tolerance", type=float, default=0.05, help="max |radar - lidar| stamp difference, s")
    p.add_argument("--stamp-source", choices=("auto", "header", "receive"), default="auto",
                   help="frame stamps: header stamp, else the bag's log time (auto); header only; log time only")
    p.add_argument("--radar-config", type=Path, default=None, help="radar config file (default: the one in the bag, else the RadarHD AWR1843BOOST config, the node's default too)")
    p.add_argument("--model", type=Path, default=None, help="model directory (default: the shipped model)")
    p.add_argument("--steps", type=int, default=None, help="DDIM steps (default: the model's)")
    p.add_argument("--samples", type=int, default=None, help="ensemble size K (default: the model's)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threshold", type=float, default=None, help="point threshold 0..1 (default: the model's)")
    p.add_argument("--threshold-far", type=float, default=None,
                   help="the threshold at 10.8 m of a ramp from --threshold at 0 m (default: the model's ramp "
                        "without --threshold, else constant)")
    p.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N")
    add_backend_arguments(p)
    p.add_argument("--torch-threads", type=int, default=None, help="intra-op threads (default: torch's)")
    p.add_argument("--start", type=int, default=0, help="first paired frame index")
    p.add_argument("--stop", type=int, default=None, help="stop before this paired frame index")
    p.add_argument("--every", type=int, default=1, help="keep every N-th frame")
    p.add_argument("--grid-frames", type=int, default=4, help="frames in frames.png (0: no picture)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """Load the model, replay, print the metrics table and latency."""
    from radarsfd_core.eval.replay import format_replay_report, replay_bag
    from radarsfd_core.frame_processing import FrameProcessor

    processor = FrameProcessor(args.model, steps=args.steps, samples=args.samples, seed=args.seed, device=args.device,
                               backend=args.backend, dtype=args.dtype, torch_threads=args.torch_threads, point_threshold=args.threshold,
                               point_threshold_far=args.threshold_far)
    result = replay_bag(
        args.bag, args.out, processor, radar_topic=args.radar_topic, lidar_topic=args.lidar_topic,
        tolerance_s=args.tolerance, radar_config=args.radar_config, stamp_source=args.stamp_source, start=args.start, stop=args.stop,
        every=args.every, write_bag=args.write_bag, storage=args.storage, grid_frames=args.grid_frames,
        progress=not args.no_progress,
    )
    print(format_replay_report(result, processor))
    return 0


def main(argv: list[str] | None = None) -> int:
    """The ``bag_replay`` executable (``ros2 run radarsfd_ros bag_replay``): ``radarsfd bag-replay``, ROS arguments dropped."""
    from radarsfd_core.cli import main as radarsfd_main

    argv = list(sys.argv[1:] if argv is None else argv)
    if "--ros-args" in argv:
        argv = argv[: argv.index("--ros-args")]
    return radarsfd_main(["bag-replay", *argv])


if __name__ == "__main__":
    sys.exit(main())
