"""ROS test set-up: a private DDS domain on loopback, rclpy once per run, node processes, probes.

Real rclpy and Fast DDS, no mocks: the node under test runs in its own process and this test
process talks to it over DDS. ``ROS_DOMAIN_ID`` is derived from the pid, so parallel test
sessions on one machine do not hear each other; discovery is limited to localhost.
"""

from __future__ import annotations

import fcntl
import hashlib
import importlib.util
import os
import subprocess
import sys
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


# -- the real ROS 2 CLI and launch system (../shared/ros2) -------------------------------------
REPO = Path(__file__).resolve().parents[2]
SHARED_ROS2 = REPO.parent / "shared" / "ros2"
#: interface packages built next to composition_interfaces (which launch_ros imports): tf2_msgs for
#: the radar's static transform (tf2 is not on PyPI)
INTERFACE_PACKAGES = [Path(__file__).resolve().parent / "interfaces" / "tf2_msgs"]
INTERFACE_CACHE = REPO / "build" / "ros2_interfaces"


def _tree_digest(paths: list[Path]) -> str:
    h = hashlib.sha256(sys.version.encode())
    for root in paths:
        for f in sorted(p for p in root.rglob("*") if p.is_file()) if root.is_dir() else [root]:
            h.update(str(f.relative_to(root.parent)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def overlay_env(install: Path, env: dict[str, str] | None = None) -> dict[str, str]:
    """What sourcing a colcon (isolated) ``install/setup.sh`` adds: prefix, Python and library paths."""
    env = dict(os.environ if env is None else env)
    for prefix in sorted(p for p in install.iterdir() if p.is_dir()):
        for var, path in (("AMENT_PREFIX_PATH", prefix), ("LD_LIBRARY_PATH", prefix / "lib"),
                          *(("PYTHONPATH", site) for site in (prefix / "lib").glob("python3*/site-packages"))):
            env[var] = os.pathsep.join(x for x in (str(path), env.get(var, "")) if x)
    return env


from ros_testing import ros2_daemon_pids, stop_ros2_daemon  # noqa: E402


def ros2_daemon_running(env: dict[str, str]) -> bool:
    """Whether a ``ros2`` daemon serves ``env``'s ROS_DOMAIN_ID (``ros2 daemon status``)."""
    out = subprocess.run(["ros2", "daemon", "status"], env=env, capture_output=True, text=True, timeout=60)
    return out.returncode == 0 and "is running" in out.stdout


@pytest.fixture(scope="session")
def ros2_env():
    """An environment with the real ``ros2`` CLI / launch and the interfaces they need (built once, cached).

    Installs the wheels of ../shared/ros2 into this venv when they are missing and builds
    composition_interfaces + tf2_msgs with its ``build_interfaces.sh`` into build/ros2_interfaces/
    (keyed by the inputs; a file lock makes parallel sessions wait for one build).

    CLI verbs without ``--no-daemon`` (``ros2 topic echo``) start a daemon for the test domain that
    outlives the run; at teardown ``ros2 daemon stop`` (same environment, so the same domain) ends
    it, unless a daemon already served that domain before the tests (the user's: left running).
    """
    if not (SHARED_ROS2 / "install.sh").is_file():
        pytest.skip(f"{SHARED_ROS2} (the real ROS 2 CLI and launch wheels) is absent")
    venv = Path(sys.prefix)
    if importlib.util.find_spec("ros2cli") is None or not (venv / "bin" / "ros2").exists():
        subprocess.run(["bash", str(SHARED_ROS2 / "install.sh"), str(venv)], check=True, capture_output=True,
                       timeout=600)
    key = _tree_digest([SHARED_ROS2 / "build_interfaces.sh", SHARED_ROS2 / "src" / "composition_interfaces",
                        *INTERFACE_PACKAGES])
    ws = INTERFACE_CACHE / key
    INTERFACE_CACHE.mkdir(parents=True, exist_ok=True)
    with open(INTERFACE_CACHE / "build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (ws / "complete").exists():
            proc = subprocess.run(["bash", str(SHARED_ROS2 / "build_interfaces.sh"), str(venv), str(ws),
                                   *map(str, INTERFACE_PACKAGES)], capture_output=True, text=True, timeout=1200)
            assert proc.returncode == 0, f"build_interfaces.sh failed:\n{proc.stdout[-3000:]}{proc.stderr[-3000:]}"
            (ws / "complete").write_text("ok\n")
    env = overlay_env(ws / "install")
    env["AMENT_PREFIX_PATH"] += os.pathsep + str(venv)  # message packages pip installed into the venv
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    assert env["ROS_DOMAIN_ID"] == os.environ["ROS_DOMAIN_ID"]  # the CLI talks to the tests' domain
    daemon_before = ros2_daemon_running(env) or bool(ros2_daemon_pids(env["ROS_DOMAIN_ID"]))
    yield env
    if not daemon_before:
        left = stop_ros2_daemon(env)
        assert not left, f"ros2 daemon for ROS_DOMAIN_ID {env['ROS_DOMAIN_ID']} still running after `ros2 daemon stop`: pids {left}"


# -- the package built with colcon, once per run (test/packaging's fixture, reused) -----------
from ros_testing import _packaging_module  # noqa: E402

colcon_install = _packaging_module().colcon_install
