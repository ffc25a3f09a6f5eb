"""``radarsfd pairs-from-bag BAG [BAG ...] --out DIR``: a radar + lidar recording -> training pairs, split by time.

Argparse over :func:`radarsfd_core.io.datasets.bag_pairs.pairs_from_bags` (output layout and
manifest described there)::

    radarsfd pairs-from-bag my_room.bag --out cache/my_room_pairs
    radarsfd pairs-from-bag rosbag2_a rosbag2_b --out pairs --radar-topic /radar/adc --lidar-topic /scan \\
        --lidar-xyz=-0.05,0,0.12 --lidar-rpy 0,0,3.1416

Negative values need the ``=`` form (``--lidar-xyz=-0.05,0,0.12``), else argparse reads them as an option.
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_arguments", "run"]


def _triple(text: str) -> tuple[float, float, float]:
    """'X,Y,Z' -> three floats."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, e.g. 0.1,0,-0.2; got {text!r}")
    return values  # type: ignore[return-value]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the pairs-from-bag options."""
    p = parser
    p.add_argument("bags", nargs="+", type=Path, metavar="BAG", help="rosbag2 directories or ROS 1 .bag files")
    p.add_argument("--out", type=Path, required=True,
                   help="output directory to create (train/, heldout/, pairs.json); must not exist")
    p.add_argument("--radar-topic", default=None,
                   help="radar topic: raw ADC (16SC2 Image, xwr_raw_ros RadarFrameFull, ColoRadar RadarCubeMsg, "
                        "xwr_msgs/IQ) or a mono8 / 32FC1 radar heatmap Image (default: the one such topic)")
    p.add_argument("--lidar-topic", default=None, help="lidar PointCloud2 or LaserScan topic (default: the one such topic)")
    p.add_argument("--radar-config", type=Path, default=None,
                   help="radar config file (default: the one in the bag, else the RadarHD AWR1843BOOST config)")
    p.add_argument("--lidar-xyz", type=_triple, default=None, metavar="X,Y,Z",
                   help="the lidar's position in the radar frame, metres (overrides the bag's /tf_static)")
    p.add_argument("--lidar-rpy", type=_triple, default=None, metavar="R,P,Y",
                   help="the lidar's roll, pitch, yaw in the radar frame, radians (with --lidar-xyz; default 0,0,0)")
    p.add_argument("--tolerance-s", type=float, default=0.05, help="max |radar - lidar| stamp difference, s (default 0.05)")
    p.add_argument("--heldout-fraction", type=float, default=0.2,
                   help="about this share is held out, as whole stretches (0 .. 0.5; default 0.2: every 5th)")
    p.add_argument("--stretch-s", type=float, default=10.0, help="length of the time blocks the split cuts, s (default 10)")
    p.add_argument("--gap-s", type=float, default=1.0,
                   help="training frames this close to a held-out frame are dropped, s (default 1)")
    p.add_argument("--stamp-source", choices=("auto", "header", "receive"), default="auto",
                   help="frame stamps: header stamp, else the bag's log time (auto); header only; log time only")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """Make the pairs and print the report."""
    from radarsfd_core.io.datasets.bag_pairs import format_bag_pairs_report, pairs_from_bags

    summary = pairs_from_bags(
        args.bags, args.out, radar_topic=args.radar_topic, lidar_topic=args.lidar_topic, config=args.radar_config,
        lidar_xyz=args.lidar_xyz, lidar_rpy=args.lidar_rpy, tolerance_s=args.tolerance_s,
        heldout_fraction=args.heldout_fraction, stretch_s=args.stretch_s, gap_s=args.gap_s,
        stamp_source=args.stamp_source, progress=not args.no_progress)
    print(format_bag_pairs_report(summary))
    return 0
