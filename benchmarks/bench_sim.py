"""Simulator speed: radar + lidar time per frame per scene family, bag write and read throughput.

Usage::

    python benchmarks/bench_sim.py [--frames 20] [--families corridor room office hall]

Single process, numpy on one thread is what the numbers mean (set OMP_NUM_THREADS=1 to match).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from radarsfd_core.io.bag_writer import SimBagWriter
from radarsfd_core.io.bags import iter_radar_lidar_pairs
from radarsfd_core.radar.config import default_radar_config
from radarsfd_core.sim.lidar import simulate_scan
from radarsfd_core.sim.radar import RadarSimulator
from radarsfd_core.sim.recording import simulate_frames
from radarsfd_core.sim.scenes import generate_scene
from radarsfd_core.sim.trajectory import make_trajectory


def bench_family(family: str, n: int, cfg) -> dict:
    scene = generate_scene(family, 0)
    traj = make_trajectory(scene, n, 0)
    t0 = time.perf_counter()
    sim = RadarSimulator(scene, cfg)
    t_setup = time.perf_counter() - t0
    t_radar = t_lidar = 0.0
    n_paths = []
    for k in range(n):
        t0 = time.perf_counter()
        sim.frame(traj.xy[k], traj.yaw[k], k)
        t_radar += time.perf_counter() - t0
        n_paths.append(len(sim._paths(traj.xy[k], traj.yaw[k]).amp))
        t0 = time.perf_counter()
        simulate_scan(scene, traj.xy[k], traj.yaw[k], np.random.default_rng(k))
        t_lidar += time.perf_counter() - t0
    return {"family": family, "scatterers": len(sim.scatterers.xy), "paths_per_frame": int(np.mean(n_paths)),
            "setup_s": t_setup, "radar_ms": 1e3 * t_radar / n, "lidar_ms": 1e3 * t_lidar / n}


def bench_bag(n: int, cfg, storage: str, tmp: Path) -> dict:
    scene = generate_scene("corridor", 0)
    frames = list(simulate_frames(scene, make_trajectory(scene, n, 0), cfg, 0))
    path = tmp / f"bag_{storage}"
    t0 = time.perf_counter()
    with SimBagWriter(path, cfg, storage=storage) as w:
        for f in frames:
            w.write_frame(f.stamp_ns, f.cube, f.lidar_points, f.lidar_intensity, f.base_xy, f.base_yaw, f.velocity_xy, f.yaw_rate)
    t_write = time.perf_counter() - t0
    size = sum(p.stat().st_size for p in path.iterdir())
    t0 = time.perf_counter()
    got = sum(1 for _ in iter_radar_lidar_pairs(path))
    t_read = time.perf_counter() - t0
    assert got == n
    return {"storage": storage, "frames": n, "MB": size / 1e6, "write_MB_s": size / 1e6 / t_write,
            "write_ms_per_frame": 1e3 * t_write / n, "read_ms_per_frame": 1e3 * t_read / n}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--families", nargs="+", default=["corridor", "room", "office", "hall", "outdoor"])
    args = ap.parse_args(argv)
    cfg = default_radar_config()
    print(f"{'family':12s} {'scatterers':>10s} {'paths':>6s} {'setup s':>8s} {'radar ms':>9s} {'lidar ms':>9s}")
    for fam in args.families:
        r = bench_family(fam, args.frames, cfg)
        print(f"{r['family']:12s} {r['scatterers']:10d} {r['paths_per_frame']:6d} {r['setup_s']:8.3f} "
              f"{r['radar_ms']:9.1f} {r['lidar_ms']:9.2f}")
    tmp = Path(tempfile.mkdtemp(prefix="bench_sim_"))
    try:
        for storage in ("mcap", "sqlite3"):
            r = bench_bag(args.frames, cfg, storage, tmp)
            print(f"bag {r['storage']:7s}: {r['frames']} frames, {r['MB']:.1f} MB, write {r['write_MB_s']:.0f} MB/s "
                  f"({r['write_ms_per_frame']:.1f} ms/frame), read+decode+pair {r['read_ms_per_frame']:.1f} ms/frame")
    finally:
        shutil.rmtree(tmp)
    return 0


if __name__ == "__main__":
    sys.exit(main())
