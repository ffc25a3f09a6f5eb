"""Time OccupancyFusion: one fused grid from 1, 2 and 4 radars' occupancy grids.

Usage: python benchmarks/bench_fusion.py [--frames 200] [--json OUT.json]

Each radar's grid is FrameProcessor's default (0.05 m, x in [0, 10.8], y in [-10.8, 10.8]: 432 x 216
cells, unknown outside the 140 deg field of view), made by ``geometry.occupancy_from_polar`` from
seeded random walls and blobs; 8 different grids per radar are cycled so every update brings new
data. The radars sit on a 0.6 m x 0.5 m robot at 0.4 m height, facing front, left, rear and right,
pitched 2 deg down; the fused grid is the default 20 m x 20 m at 0.05 m (400 x 400), robot-centred.

Figures (median / p95 wall ms, and the median CPU time of the thread, which waiting for a core on
a shared machine does not inflate), per source count:
- ``build``: the first fused() after the transforms are set: every source's index tables (once per
  transform and grid geometry), over 5 fresh fusions;
- ``update``: one update() call (validate and copy a grid);
- ``fused_all``: fused() after every source was updated (the node fusing one set of frames);
- ``fused_one``: fused() after one source was updated (the node fusing on each radar's frame);
- ``fused_cached``: fused() with nothing changed (a copy of the last grid).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from radarsfd_core.radar.fusion import FusedGridSpec, OccupancyFusion
from radarsfd_core.radar.geometry import AZIMUTH_LIMIT_DEG, LIDAR_AZ_BINS, N_RANGE, occupancy_from_polar
from radarsfd_core.io.transforms import transform_from_xyz_rpy

_MOUNTS = {  # name: (xyz, yaw deg)
    "radar_front": ((0.30, 0.0, 0.4), 0.0),
    "radar_left": ((0.0, 0.25, 0.4), 90.0),
    "radar_rear": ((-0.30, 0.0, 0.4), 180.0),
    "radar_right": ((0.0, -0.25, 0.4), -90.0),
}
_PITCH_DEG = 2.0


def _grids(rng: np.random.Generator, n: int) -> list:
    """``n`` radar grids from seeded polar probability images: a few range arcs (walls) and blobs."""
    out = []
    for _ in range(n):
        prob = np.zeros((N_RANGE, LIDAR_AZ_BINS), dtype=np.float32)
        for _ in range(4):  # wall-like arcs
            r = rng.integers(20, N_RANGE)
            a0 = rng.integers(0, LIDAR_AZ_BINS - 80)
            prob[r, a0:a0 + rng.integers(20, 80)] = rng.uniform(0.6, 1.0)
        blobs = rng.random(prob.shape) > 0.995
        prob[blobs] = rng.uniform(0.5, 1.0, int(blobs.sum()))
        prob += rng.uniform(0.0, 0.3, prob.shape).astype(np.float32) * (prob == 0)  # free-ish background
        out.append(occupancy_from_polar(np.clip(prob, 0, 1), 0.05, 10.8, 2 * AZIMUTH_LIMIT_DEG))
    return out


def _timed(fn, repeats: int, setup=None) -> dict[str, float]:
    """Median / p95 wall and median thread-CPU ms of ``fn(i)``; ``setup(i)`` runs before each call, untimed."""
    wall, cpu = [], []
    for i in range(repeats):
        if setup is not None:
            setup(i)
        w0, c0 = time.perf_counter(), time.thread_time()
        fn(i)
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - w0)
    return {"median_ms": 1e3 * float(np.median(wall)), "p95_ms": 1e3 * float(np.percentile(wall, 95)),
            "cpu_median_ms": 1e3 * float(np.median(cpu))}


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=200, help="timed calls per figure")
    parser.add_argument("--json", default=None, help="also write the figures here")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    grids = {name: _grids(rng, 8) for name in _MOUNTS}
    transforms = {name: transform_from_xyz_rpy(xyz, (0.0, np.deg2rad(_PITCH_DEG), np.deg2rad(yaw)))
                  for name, (xyz, yaw) in _MOUNTS.items()}
    spec = FusedGridSpec()
    results: dict[str, dict] = {}
    for n_sources in (1, 2, 4):
        names = list(_MOUNTS)[:n_sources]

        def fresh() -> OccupancyFusion:
            fusion = OccupancyFusion(spec)
            for name in names:
                fusion.set_transform(name, transforms[name])
                fusion.update(name, grids[name][0])
            return fusion

        fusions = [fresh() for _ in range(5)]
        build = _timed(lambda i: fusions[i].fused(), 5)
        fusion = fusions[0]

        def update_all(i: int) -> None:
            for name in names:
                fusion.update(name, grids[name][i % 8])

        def update_one(i: int) -> None:
            name = names[i % n_sources]
            fusion.update(name, grids[name][i % 8])

        t_update = _timed(update_one, args.frames)
        t_all = _timed(lambda i: fusion.fused(), args.frames, setup=update_all)
        t_one = _timed(lambda i: fusion.fused(), args.frames, setup=update_one)
        t_cached = _timed(lambda i: fusion.fused(), args.frames)
        results[str(n_sources)] = {"build": build, "update": t_update, "fused_all": t_all,
                                   "fused_one": t_one, "fused_cached": t_cached,
                                   "coverage": fusion.coverage()}
        print(f"{n_sources} source(s): build {build['median_ms']:.1f} ms | update {t_update['median_ms']:.3f} ms | "
              f"fused_all {t_all['median_ms']:.2f} ms (p95 {t_all['p95_ms']:.2f}, cpu {t_all['cpu_median_ms']:.2f}) | "
              f"fused_one {t_one['median_ms']:.2f} ms | fused_cached {t_cached['median_ms']:.3f} ms | "
              f"coverage {results[str(n_sources)]['coverage']}")
    machine = {"cpu": _cpu_model(), "cores": os.cpu_count(), "loadavg": os.getloadavg(),
               "numpy": np.__version__, "python": platform.python_version()}
    print(f"machine: {machine}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": machine, "frames": args.frames, "results": results}, f, indent=1)


if __name__ == "__main__":
    main()
