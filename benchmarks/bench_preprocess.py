"""Time the per-frame signal path: DCA1000 bytes -> cube -> radar BEV, and the CFAR baseline.

Usage: python benchmarks/bench_preprocess.py OUT.json [--frames 200] [--config FILE]

Frames are synthetic (a few point targets plus noise, seeded) encoded as DCA1000 bytes, so the
decode runs on real-sized input. Prints median / p95 milliseconds per stage and writes them as JSON.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path
from typing import Callable

import numpy as np

from radarsfd_core.radar.adc import cube_from_dca1000, cube_to_dca1000
from radarsfd_core.radar.cfar import DEFAULT_LOOPS, cfar_bev
from radarsfd_core.radar.preprocess import polar_binning, radar_bev
from radarsfd_core.radar.config import default_radar_config, load_radar_config
from radarsfd_core.sim.point_targets import point_target_cube

_DISTINCT_FRAMES = 8


def _time(fn: Callable[[int], object], n: int) -> dict[str, float]:
    """Median and p95 wall time of ``fn(i)`` over ``n`` calls, milliseconds."""
    fn(0)  # warm caches (binning table, FFT plans)
    samples = np.empty(n)
    for i in range(n):
        start = time.perf_counter()
        fn(i)
        samples[i] = time.perf_counter() - start
    ms = samples * 1e3
    return {"median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)), "frames": n}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="JSON file to write")
    parser.add_argument("--frames", type=int, default=200, help="frames per stage (default 200)")
    parser.add_argument("--config", type=Path, default=None, help="radar config file (default: RadarHD AWR1843)")
    args = parser.parse_args()

    config = load_radar_config(args.config) if args.config else default_radar_config()
    rng = np.random.default_rng(0)
    frames = []
    for _ in range(_DISTINCT_FRAMES):
        targets = [(rng.uniform(1, 10), rng.uniform(-1.1, 1.1), rng.uniform(200, 3000)) for _ in range(5)]
        frames.append(cube_to_dca1000(point_target_cube(config, targets, noise_std=20.0, seed=rng), config.iq_swap))
    cubes = [cube_from_dca1000(f, config) for f in frames]
    polar_binning(config)

    results = {
        "decode": _time(lambda i: cube_from_dca1000(frames[i % _DISTINCT_FRAMES], config), args.frames),
        "cube_to_bev": _time(lambda i: radar_bev(cubes[i % _DISTINCT_FRAMES], config), args.frames),
        "adc_to_bev": _time(
            lambda i: radar_bev(cube_from_dca1000(frames[i % _DISTINCT_FRAMES], config), config), args.frames
        ),
        f"cfar_bev_loops{DEFAULT_LOOPS}": _time(lambda i: cfar_bev(cubes[i % _DISTINCT_FRAMES], config), args.frames),
        "cfar_bev_loops1": _time(lambda i: cfar_bev(cubes[i % _DISTINCT_FRAMES], config, loops=1), args.frames),
    }
    report = {
        "config": config.name,
        "cube_shape": [config.num_chirps, config.num_rx, config.samples_per_chirp],
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
        "stages": results,
    }
    for name, r in results.items():
        print(f"{name:>20}: median {r['median_ms']:7.3f} ms   p95 {r['p95_ms']:7.3f} ms   ({r['frames']} frames)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
