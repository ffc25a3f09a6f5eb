"""Whole simulated recordings: scene + trajectory -> per-frame radar cube and lidar scan -> bag.

Sits on top of :mod:`.scenes`, :mod:`.trajectory`, :mod:`.radar`, :mod:`.lidar` and
:mod:`radarsfd_core.io.bag_writer`. One ``seed`` drives everything (scene layout, trajectory,
speckle, noise, lidar errors), so the same arguments always give the same frames.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Iterator, NamedTuple

import numpy as np

from radarsfd_core.io.bag_writer import Mount, SimBagWriter, Storage, default_mounts
from radarsfd_core.radar.config import RadarConfig, default_radar_config
from radarsfd_core.sim.lidar import LidarParams, simulate_scan
from radarsfd_core.sim.radar import RadarSimParams, RadarSimulator
from radarsfd_core.sim.scenes import Scene, generate_scene
from radarsfd_core.sim.trajectory import Trajectory, make_trajectory

__all__ = ["RecordingSummary", "SimFrame", "mount_pose", "simulate_frames", "write_simulated_bag"]


class SimFrame(NamedTuple):
    """One simulated capture."""

    index: int
    stamp_ns: int
    cube: np.ndarray  # complex64 (chirp, rx, sample), exact int16 components
    lidar_points: np.ndarray  # float32 [point, xyz], lidar frame
    lidar_intensity: np.ndarray  # float32 [point]
    base_xy: np.ndarray  # world, m
    base_yaw: float
    velocity_xy: np.ndarray  # world, m/s
    yaw_rate: float


class RecordingSummary(NamedTuple):
    path: Path
    family: str
    seed: int
    frames: int
    bag_bytes: int
    seconds: float


def mount_pose(base_xy, base_yaw: float, mount: Mount) -> tuple[np.ndarray, float]:
    """World (xy, yaw) of a sensor mounted on the platform."""
    c, s = np.cos(base_yaw), np.sin(base_yaw)
    mx, my = mount.xyz[0], mount.xyz[1]
    xy = np.asarray(base_xy, float) + np.array([c * mx - s * my, s * mx + c * my])
    return xy, float(base_yaw + mount.yaw)


def simulate_frames(
    scene: Scene,
    trajectory: Trajectory,
    config: RadarConfig,
    seed: int,
    radar_params: RadarSimParams = RadarSimParams(),
    lidar_params: LidarParams = LidarParams(),
    mounts: tuple[Mount, Mount] | None = None,
) -> Iterator[SimFrame]:
    """Radar and lidar data along ``trajectory``; frame k depends only on (scene, pose k, seed, k)."""
    radar_mount, lidar_mount = default_mounts() if mounts is None else mounts
    sim = RadarSimulator(scene, config, radar_params, seed)
    for k in range(len(trajectory.stamps_ns)):
        base_xy, base_yaw = trajectory.xy[k], float(trajectory.yaw[k])
        r_xy, r_yaw = mount_pose(base_xy, base_yaw, radar_mount)
        l_xy, l_yaw = mount_pose(base_xy, base_yaw, lidar_mount)
        cube = sim.frame(r_xy, r_yaw, k)
        scan = simulate_scan(scene, l_xy, l_yaw, np.random.default_rng([int(seed), 23, k]), lidar_params)
        yield SimFrame(k, int(trajectory.stamps_ns[k]), cube, scan.points, scan.intensity, base_xy, base_yaw,
                       trajectory.velocity_xy[k], float(trajectory.yaw_rate[k]))


def write_simulated_bag(
    out: str | Path,
    n_frames: int,
    seed: int,
    family: str = "corridor",
    storage: Storage = "mcap",
    config: RadarConfig | None = None,
    radar_params: RadarSimParams = RadarSimParams(),
) -> RecordingSummary:
    """Simulate ``n_frames`` frames in a ``family`` scene drawn with ``seed`` and write them as a bag."""
    t0 = time.perf_counter()
    config = default_radar_config() if config is None else config
    scene = generate_scene(family, seed)
    trajectory = make_trajectory(scene, n_frames, seed, rate_hz=1.0 / config.frame_period_s)
    with SimBagWriter(out, config, storage=storage) as writer:
        for f in simulate_frames(scene, trajectory, config, seed, radar_params):
            writer.write_frame(f.stamp_ns, f.cube, f.lidar_points, f.lidar_intensity, f.base_xy, f.base_yaw,
                               f.velocity_xy, f.yaw_rate)
    size = sum(p.stat().st_size for p in Path(out).rglob("*") if p.is_file())
    return RecordingSummary(Path(out), family, int(seed), writer.frames_written, size, time.perf_counter() - t0)
