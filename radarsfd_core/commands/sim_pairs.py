"""``radarsfd sim-pairs``: simulated radar BEV / lidar label pairs as pair files, for training and scoring.

Examples::

    # training mix: the train families, seeds 0-39, 8 pairs each (one every 0.5 s)
    radarsfd sim-pairs --out cache/sim_train --families corridor,l_junction,room --seeds 0:40 --pairs 8
    # unseen families on held-out seeds, scored with radarsfd evaluate --pairs
    radarsfd sim-pairs --out cache/sim_unseen --split unseen --seeds 0:8 --held-out
"""

from __future__ import annotations

import argparse

from radarsfd_core.errors import SimulationError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the sim-pairs options."""
    from radarsfd_core.sim.scenes import FAMILY_SPLITS

    splits = "; ".join(f"{k}: {', '.join(v)}" for k, v in FAMILY_SPLITS.items())
    parser.add_argument("--out", required=True, help="folder of pair files (FAMILY_SEED.npz) to create or add to")
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--families", help="comma-separated scene families")
    group.add_argument("--split", choices=sorted(FAMILY_SPLITS), help=f"every family of a split ({splits})")
    parser.add_argument("--seeds", default="0:8", help="seed range START:STOP (default 0:8)")
    parser.add_argument("--held-out", action="store_true",
                        help="shift the seeds into the held-out trajectory range (evaluation of seen families)")
    parser.add_argument("--pairs", type=int, default=8, help="pairs per recording (default 8)")
    parser.add_argument("--stride", type=int, default=10, help="20 Hz frames between pairs (default 10: 0.5 s)")
    parser.add_argument("--no-randomize", action="store_true",
                        help="the calibrated device and conditions for every recording (no domain randomisation)")
    parser.add_argument("--no-progress", action="store_true")


def parse_seed_range(text: str) -> range:
    """'0:40' -> range(0, 40); SimulationError naming the option otherwise."""
    try:
        start, stop = (int(t) for t in text.split(":"))
    except ValueError:
        raise SimulationError(f"--seeds: expected START:STOP, e.g. 0:40, got {text!r}") from None
    if start < 0 or stop <= start:
        raise SimulationError(f"--seeds: expected 0 <= START < STOP, got {text!r}")
    return range(start, stop)


def run(args: argparse.Namespace) -> int:
    from radarsfd_core.sim.pairs import write_sim_pairs
    from radarsfd_core.sim.scenes import FAMILY_SPLITS, HELD_OUT_TRAJECTORY_SEED_OFFSET

    families = list(FAMILY_SPLITS[args.split]) if args.split else [f.strip() for f in args.families.split(",") if f.strip()]
    seeds = parse_seed_range(args.seeds)
    if args.held_out:
        seeds = range(seeds.start + HELD_OUT_TRAJECTORY_SEED_OFFSET, seeds.stop + HELD_OUT_TRAJECTORY_SEED_OFFSET)
    summary = write_sim_pairs(args.out, families, seeds, args.pairs, args.stride,
                              randomize=not args.no_randomize, progress=not args.no_progress)
    print(f"wrote {summary.pairs} pairs in {summary.files} pair files to {summary.folder}")
    return 0
