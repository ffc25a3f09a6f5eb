"""Time the post-processing of one densified BEV: threshold -> polar uint8, points, confidence, occupancy.

Usage: python benchmarks/bench_postprocess.py OUT.json [--frames 300] [--radarhd ROOT] [--before DIR]
       python benchmarks/bench_postprocess.py OUT.json --threshold 0.02 --threshold-far 0.7 \
           --confidence-model models/radarsfd-cpu-fast-every-d2x4

Input BEVs are RadarHD validation lidar frames (trajectories 119 / 133) blurred to a continuum of
values when ``--radarhd`` (or ``../shared/radarhd``) is there, else seeded random blobs; the cost
hardly depends on the content (the occupancy tables have a fixed size). The occupancy grid is
FrameProcessor's default (0.05 m, 10.8 m, the radar's 140 deg field of view) plus the full
180 deg one. Prints median / p95 wall milliseconds and the median CPU time of the thread (which
time spent waiting for a core on a shared machine does not inflate) and writes them, with the
machine and its load, as JSON.
The first frame of a geometry builds its lookup tables; it is timed separately (``first_ms``).

``--threshold-far FAR`` times the threshold ramp from ``--threshold`` at 0 m to FAR at 10.8 m, and
beside it, frame by frame alternating, the constant ``--threshold`` (``constant`` figures);
``--confidence-model DIR`` applies that model's 1-step confidence map to both (its range bands with
the ramp, its value map alone with the constant), as the default model's node does.

``--before DIR`` (e.g. ``git archive <commit> radarsfd_core | tar -x -C DIR``) also times that
checkout's ``postprocess`` in the same process, frame by frame alternating with this one (which
goes first alternates too), so both see the same machine load; its outputs are checked equal to
this code's on every frame and the JSON gets ``before`` figures and the speed-up.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import sys
import time
from pathlib import Path
from types import ModuleType

import numpy as np

from radarsfd_core.postprocess import postprocess
from radarsfd_core.radar.geometry import AZIMUTH_LIMIT_DEG, RANGE_MAX_M, _occupancy_lookup, polar_points_table

_THRESHOLD = 0.3


def _bevs(radarhd: Path | None, n: int) -> tuple[list[np.ndarray], str]:
    rng = np.random.default_rng(0)
    if radarhd is not None and (radarhd / "dataset_5").is_dir():
        from scipy.ndimage import gaussian_filter

        from radarsfd_core.io.datasets.radarhd import list_pairs, load_png

        pairs = list_pairs(radarhd, "train", trajs=[119, 133], every=100)[:n]
        bevs = [np.clip(gaussian_filter(load_png(p.lidar_path, (256, 512)) / 255.0, 1.0) * 4.0, 0, 1).astype(np.float32)
                for p in pairs]
        return bevs, f"RadarHD validation lidar frames ({len(bevs)}), blurred"
    from scipy.ndimage import gaussian_filter

    bevs = [np.clip(gaussian_filter((rng.random((256, 512)) > 0.995).astype(np.float32), 1.0) * 4.0, 0, 1)
            for _ in range(n)]
    return bevs, f"seeded random blobs ({n})"


def _load_before(root: Path) -> tuple[ModuleType, ModuleType]:
    """``radarsfd_core.postprocess`` and ``radarsfd_core.radar.geometry`` of the checkout in ``root``,
    imported beside this code's (its modules keep their own globals once loaded)."""
    def ours() -> dict[str, ModuleType]:
        return {k: m for k, m in sys.modules.items() if k == "radarsfd_core" or k.startswith("radarsfd_core.")}

    saved = ours()
    for name in saved:
        del sys.modules[name]
    sys.path.insert(0, str(root))
    try:
        post = importlib.import_module("radarsfd_core.postprocess")
        geometry = importlib.import_module("radarsfd_core.radar.geometry")
        if not str(Path(post.__file__).resolve()).startswith(str(root)):
            raise SystemExit(f"--before {root}: imported {post.__file__} instead")
    finally:
        sys.path.remove(str(root))
        for name in ours():
            del sys.modules[name]
        sys.modules.update(saved)
    return post, geometry


def _same_outputs(a, b) -> bool:
    return (all(np.array_equal(x, y) and x.dtype == y.dtype for x, y in zip(a[:3], b[:3]))
            and np.array_equal(a.occupancy.data, b.occupancy.data) and a.occupancy.origin_xy == b.occupancy.origin_xy)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="JSON file to write")
    parser.add_argument("--frames", type=int, default=300, help="timed frames per grid (default 300)")
    default_root = Path(__file__).resolve().parents[2] / "shared" / "radarhd"
    parser.add_argument("--radarhd", type=Path, default=default_root, help="RadarHD root for real frames")
    parser.add_argument("--before", type=Path, default=None, help="checkout whose postprocess to time alongside")
    parser.add_argument("--threshold", type=float, default=_THRESHOLD, help="point threshold (at 0 m with a ramp)")
    parser.add_argument("--threshold-far", type=float, default=None,
                        help="time the ramp up to this threshold at 10.8 m, beside the constant --threshold")
    parser.add_argument("--confidence-model", type=Path, default=None,
                        help="apply this model's 1-step confidence map (with --threshold-far: its range bands)")
    args = parser.parse_args()
    if args.before is not None and (args.threshold_far is not None or args.confidence_model is not None):
        parser.error("--before times the old signature: not with --threshold-far / --confidence-model")
    before = _load_before(args.before.resolve()) if args.before is not None else None
    threshold = args.threshold
    banded = value_map = None
    if args.confidence_model is not None:
        from radarsfd_core.model.pipelines.pipeline_config import load_pipeline_config
        from radarsfd_core.postprocess import ConfidenceMap

        banded = load_pipeline_config(args.confidence_model).confidence_map_for(1, 1)
        value_map = None if banded is None else ConfidenceMap(banded.x, banded.y)

    def this(bev, spread, thr, *grid):
        return postprocess(bev, spread, thr, *grid, confidence_map=banded if args.threshold_far is not None else value_map,
                           threshold_far=args.threshold_far)

    def constant(bev, spread, thr, *grid):
        return postprocess(bev, spread, thr, *grid, confidence_map=value_map)

    bevs, source = _bevs(args.radarhd, 8)
    rng = np.random.default_rng(1)
    spreads = [(rng.random(b.shape) * 0.3).astype(np.float32) for b in bevs]
    grids = {"radar_fov_140": (0.05, RANGE_MAX_M, 2 * AZIMUTH_LIMIT_DEG), "full_180": (0.05, RANGE_MAX_M, 180.0)}
    results: dict[str, object] = {}
    for name, grid in grids.items():
        variants = {"this": this}
        if args.threshold_far is not None:
            variants["constant"] = constant
        _occupancy_lookup.cache_clear()
        polar_points_table.cache_clear()
        start = time.perf_counter()
        this(bevs[0], spreads[0], threshold, *grid)
        first = {"this": (time.perf_counter() - start) * 1e3}
        if "constant" in variants:  # its first call, on tables the ramp's first call built
            start = time.perf_counter()
            constant(bevs[0], spreads[0], threshold, *grid)
            first["constant"] = (time.perf_counter() - start) * 1e3
        if before is not None:
            variants["before"] = before[0].postprocess
            before[1]._occupancy_lookup.cache_clear()
            before[1].polar_points_table.cache_clear()
            start = time.perf_counter()
            before[0].postprocess(bevs[0], spreads[0], threshold, *grid)
            first["before"] = (time.perf_counter() - start) * 1e3
        wall = {v: np.empty(args.frames) for v in variants}
        cpu = {v: np.empty(args.frames) for v in variants}
        points, identical = {v: [] for v in variants}, True
        for i in range(args.frames):
            b, s = bevs[i % len(bevs)], spreads[i % len(bevs)]
            outs = {}
            for v in (list(variants) if i % 2 == 0 else list(variants)[::-1]):
                start, start_cpu = time.perf_counter(), time.thread_time()
                outs[v] = variants[v](b, s, threshold, *grid)
                wall[v][i], cpu[v][i] = time.perf_counter() - start, time.thread_time() - start_cpu
            for v in variants:
                points[v].append(len(outs[v].points))
            if before is not None:
                identical = identical and _same_outputs(outs["this"], outs["before"])
        results[name] = {}
        for v in variants:
            ms, cpu_ms = wall[v] * 1e3, cpu[v] * 1e3
            entry = {"median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)),
                     "cpu_median_ms": float(np.median(cpu_ms)), "first_ms": first[v], "frames": args.frames,
                     "median_points": float(np.median(points[v])),
                     "grid": {"resolution_m": grid[0], "extent_m": grid[1], "field_of_view_deg": grid[2]}}
            if v == "this":
                results[name].update(entry)
            else:
                results[name][v] = entry
            print(f"{name:<14} {v:<6} median {np.median(ms):6.3f} ms  p95 {np.percentile(ms, 95):6.3f} ms  "
                  f"CPU median {np.median(cpu_ms):6.3f} ms  first frame {first[v]:7.1f} ms  ({int(np.median(points[v]))} points)")
        if before is not None:
            ratio = results[name]["before"]["cpu_median_ms"] / results[name]["cpu_median_ms"]
            results[name]["cpu_speedup_over_before"] = ratio
            results[name]["outputs_identical_to_before"] = identical
            print(f"{name:<14} CPU speed-up over before {ratio:.2f}x, outputs identical: {identical}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    results["machine"] = {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                          "load_average_1min": load, "python": platform.python_version(), "numpy": np.__version__,
                          "input": source, "threads": os.environ.get("OMP_NUM_THREADS", "unset"),
                          "before": str(args.before) if args.before is not None else None,
                          "threshold": threshold, "threshold_far": args.threshold_far,
                          "confidence_model": str(args.confidence_model) if args.confidence_model else None}
    print(f"input: {source}; load average {load:.1f} on {os.cpu_count()} cores (a shared machine inflates p95)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
