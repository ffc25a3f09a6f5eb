"""Time the post-processing of one densified BEV: threshold -> polar uint8, points, confidence, occupancy.

Usage: python benchmarks/bench_postprocess.py OUT.json [--frames 300] [--radarhd ROOT]

Input BEVs are RadarHD validation lidar frames (trajectories 119 / 133) blurred to a continuum of
values when ``--radarhd`` (or ``../shared/radarhd``) is there, else seeded random blobs; the cost
hardly depends on the content (the occupancy tables have a fixed size). The occupancy grid is
FrameProcessor's default (0.05 m, 10.8 m, the radar's 140 deg field of view) plus the full
180 deg one. Prints median / p95 wall milliseconds and the median CPU time of the thread (which
time spent waiting for a core on a shared machine does not inflate) and writes them, with the
machine and its load, as JSON.
The first frame of a geometry builds its lookup tables; it is timed separately (``first_ms``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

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


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="JSON file to write")
    parser.add_argument("--frames", type=int, default=300, help="timed frames per grid (default 300)")
    default_root = Path(__file__).resolve().parents[2] / "shared" / "radarhd"
    parser.add_argument("--radarhd", type=Path, default=default_root, help="RadarHD root for real frames")
    args = parser.parse_args()

    bevs, source = _bevs(args.radarhd, 8)
    rng = np.random.default_rng(1)
    spreads = [(rng.random(b.shape) * 0.3).astype(np.float32) for b in bevs]
    grids = {"radar_fov_140": (0.05, RANGE_MAX_M, 2 * AZIMUTH_LIMIT_DEG), "full_180": (0.05, RANGE_MAX_M, 180.0)}
    results: dict[str, object] = {}
    for name, grid in grids.items():
        _occupancy_lookup.cache_clear()
        polar_points_table.cache_clear()
        start = time.perf_counter()
        postprocess(bevs[0], spreads[0], _THRESHOLD, *grid)
        first_ms = (time.perf_counter() - start) * 1e3
        samples = np.empty(args.frames)
        cpu = np.empty(args.frames)
        points = []
        for i in range(args.frames):
            b, s = bevs[i % len(bevs)], spreads[i % len(bevs)]
            start, start_cpu = time.perf_counter(), time.thread_time()
            out = postprocess(b, s, _THRESHOLD, *grid)
            samples[i], cpu[i] = time.perf_counter() - start, time.thread_time() - start_cpu
            points.append(len(out.points))
        ms, cpu_ms = samples * 1e3, cpu * 1e3
        results[name] = {"median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)),
                         "cpu_median_ms": float(np.median(cpu_ms)),
                         "first_ms": first_ms, "frames": args.frames, "median_points": float(np.median(points)),
                         "grid": {"resolution_m": grid[0], "extent_m": grid[1], "field_of_view_deg": grid[2]}}
        print(f"{name:<14} median {np.median(ms):6.3f} ms  p95 {np.percentile(ms, 95):6.3f} ms  "
              f"CPU median {np.median(cpu_ms):6.3f} ms  "
              f"first frame {first_ms:7.1f} ms  ({int(np.median(points))} points)")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    results["machine"] = {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                          "load_average_1min": load, "python": platform.python_version(), "numpy": np.__version__,
                          "input": source, "threads": os.environ.get("OMP_NUM_THREADS", "unset")}
    print(f"input: {source}; load average {load:.1f} on {os.cpu_count()} cores (a shared machine inflates p95)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
