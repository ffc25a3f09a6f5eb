"""``python -m radarsfd_ros.demo --out DIR``: the main job end to end on this machine, no robot needed.

1. simulate a short indoor scene as a ROS 2 bag (radar ADC frames + lidar truth), as
   ``radarsfd simulate`` does;
2. replay it through densify_node's per-frame code with the shipped model
   (:func:`radarsfd_core.eval.replay.replay_bag`, the same as ``bag_replay``);
3. print the metrics table (RadarSFD vs CFAR vs the radar input) and the latency, and leave
   the pictures, the metrics and a bag of the node's output topics in ``DIR``::

    DIR/sim_bag/        the simulated input bag (rosbag2, mcap)
    DIR/metrics.json    per_frame.csv  cdf.png  frames.png
    DIR/output_bag/     /radarsfd/points, /radarsfd/occupancy, /radarsfd/bev

A few minutes on a 2-core CPU with the default 20 frames.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from radarsfd_core.defaults import DEFAULT_MODEL_NAME, default_model_dir, package_share_candidates
from radarsfd_core.errors import RadarSFDError

__all__ = ["build_parser", "main", "run_demo"]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m radarsfd_ros.demo", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--out", type=Path, required=True, help="output directory (must not hold a previous demo)")
    p.add_argument("--frames", type=int, default=20, help="simulated 20 Hz frames")
    p.add_argument("--seed", type=int, default=0, help="seed of the scene, trajectory and noise")
    p.add_argument("--scene", default="corridor", help="simulator scene family")
    p.add_argument("--model", type=Path, default=None, help=f"model directory (default: the shipped {DEFAULT_MODEL_NAME})")
    p.add_argument("--steps", type=int, default=None, help="DDIM steps (default: the model's)")
    p.add_argument("--samples", type=int, default=None, help="ensemble size (default: the model's)")
    p.add_argument("--no-progress", action="store_true")
    return p


def _model_dir(model: Path | None) -> Path:
    if model is not None:
        return model
    found = default_model_dir()
    if found is None:
        looked = ", ".join(str(p / "models" / DEFAULT_MODEL_NAME) for p in package_share_candidates())
        raise RadarSFDError(
            f"no shipped model: {DEFAULT_MODEL_NAME} was not found (looked in $RADARSFD_MODEL_DIR, {looked}). "
            "It ships with the package once trained; until then pass --model DIR (a RadarSFDPipeline directory)"
        )
    return found


def run_demo(args: argparse.Namespace) -> int:
    """The demo (module docstring); returns the exit status."""
    from radarsfd_core.eval.evaluate import format_table
    from radarsfd_core.frame_processing import FrameProcessor
    from radarsfd_core.eval.replay import replay_bag
    from radarsfd_core.sim.recording import write_simulated_bag

    model_dir = _model_dir(args.model)  # before minutes of simulation
    out: Path = args.out
    bag, out_bag = out / "sim_bag", out / "output_bag"
    for path in (bag, out_bag):
        if path.exists():
            raise RadarSFDError(f"--out: {path} exists from an earlier run; remove it or choose another --out")
    out.mkdir(parents=True, exist_ok=True)

    print(f"[1/3] simulating {args.frames} frames of a {args.scene!r} scene (seed {args.seed}) ...", flush=True)
    summary = write_simulated_bag(bag, args.frames, args.seed, args.scene)
    print(f"      wrote {summary.path} ({summary.bag_bytes / 1e6:.1f} MB) in {summary.seconds:.0f} s", flush=True)

    print(f"[2/3] loading {model_dir} and replaying the bag through the node's processing ...", flush=True)
    t0 = time.perf_counter()
    processor = FrameProcessor(model_dir, steps=args.steps, samples=args.samples)
    result = replay_bag(bag, out, processor, write_bag=out_bag, progress=not args.no_progress)

    print(f"[3/3] results ({time.perf_counter() - t0:.0f} s):\n")
    print(format_table(result.evaluation.summary, len(result.evaluation.frames)))
    total, inference = result.latency_ms["total_ms"], result.latency_ms["inference_ms"]
    s = processor.settings
    print(f"\nlatency per frame ({s.steps} steps x {s.samples} samples, {processor.model_name}): "
          f"total mean {total['mean']:.0f} ms (p95 {total['p95']:.0f}), inference mean {inference['mean']:.0f} ms")
    print(f"\nmetrics   {result.metrics_path}\npictures  {out / 'frames.png'}, {out / 'cdf.png'}\n"
          f"input bag {bag}\noutputs   {out_bag} (/radarsfd/points, /radarsfd/occupancy, /radarsfd/bev)")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return run_demo(args)
    except RadarSFDError as exc:
        print(f"demo: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
