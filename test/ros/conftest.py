"""ROS test set-up: a private DDS domain on loopback, rclpy once per run, node processes, probes.

Real rclpy and Fast DDS, no mocks: the node under test runs in its own process and this test
process talks to it over DDS. ``ROS_DOMAIN_ID`` is derived from the pid, so parallel test
sessions on one machine do not hear each other; discovery is limited to localhost.
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 100)  # before rclpy.init, inherited by node processes
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)  # deprecated on Jazzy; the range above replaces it

import pytest


@pytest.fixture(scope="session")
def rclpy_context():
    """rclpy initialised once for the whole run (default context)."""
    import rclpy

    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture(scope="session")
def tiny_model_dir(tmp_path_factory) -> Path:
    """The model helper's seeded tiny random pipeline, saved like a shipped model."""
    from radarsfd_core.model.pipelines.testing import make_tiny_pipeline

    path = tmp_path_factory.mktemp("models") / "tiny-seed0"
    make_tiny_pipeline(0).save_pretrained(path)
    return path


@pytest.fixture(scope="session")
def sim_bag(tmp_path_factory) -> Path:
    """A short simulated ROS 2 bag (the simulator's writer), 4 frames."""
    from radarsfd_core.sim.recording import write_simulated_bag

    path = tmp_path_factory.mktemp("bags") / "corridor"
    write_simulated_bag(path, 4, seed=1, family="corridor")
    return path


@pytest.fixture(scope="session")
def sim_frames(sim_bag):
    """The simulated bag's frames as (cube, lidar truth) pairs, read back once."""
    from radarsfd_core.io.bags import iter_radar_lidar_pairs

    return list(iter_radar_lidar_pairs(sim_bag))
