"""Inference without torch, in a REAL venv that has no torch: the node on the ONNX graphs publishes
densified clouds for a real RadarHD frame over real DDS, and `radarsfd evaluate` / `bag_replay` run.

The venv is built cheaply: ``python -m venv --without-pip``, then every site-packages entry of this
interpreter's venv symlinked in except torch and what only torch needs (torch*, functorch,
torchgen, diffusers*, nvidia*, triton*); the editable install's .pth / finder come along, so
radarsfd_core resolves to this checkout. ``import torch`` must fail there (asserted first).

Also here, with torch present: the numpy replicas the ONNX Runtime backend samples with
(:mod:`radarsfd_core.model.backends.numpy_sampling`) against torch's randn and diffusers' DDIM.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
#: site-packages entries left out of the torch-free venv (torch and what only torch or diffusers need)
EXCLUDED = ("torch", "functorch", "torchgen", "diffusers", "nvidia", "triton")
NODE_TIMEOUT_S = 120.0

os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def _site_packages(python: str | Path) -> Path:
    out = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                         check=True, capture_output=True, text=True)
    return Path(out.stdout.strip())


def build_torchless_venv(dest: Path) -> Path:
    """A venv holding this venv's packages minus torch & co. (symlinks); returns its python."""
    base = getattr(sys, "_base_executable", sys.executable)
    subprocess.run([base, "-m", "venv", "--without-pip", str(dest)], check=True)
    python = dest / "bin" / "python"
    src, dst = _site_packages(sys.executable), _site_packages(python)
    for entry in src.iterdir():
        if entry.name.lower().startswith(EXCLUDED) or entry.name == "__pycache__":
            continue
        (dst / entry.name).symlink_to(entry)
    return python


@pytest.fixture(scope="module")
def slim_python(tmp_path_factory) -> Path:
    from radarsfd_core.defaults import default_model_dir

    if default_model_dir() is None or not (default_model_dir() / "onnx_manifest.json").is_file():
        pytest.skip("no shipped model with exported ONNX graphs")
    python = build_torchless_venv(tmp_path_factory.mktemp("venv") / "slim")
    for module in ("torch", "diffusers"):
        r = subprocess.run([str(python), "-c", f"import {module}"], capture_output=True, text=True)
        assert r.returncode != 0 and "No module named" in r.stderr, f"{module} importable in the torch-free venv"
    r = subprocess.run([str(python), "-c", "import radarsfd_core, onnxruntime, rclpy; print(radarsfd_core.__file__)"],
                       capture_output=True, text=True, cwd="/")
    assert r.returncode == 0, r.stderr
    assert Path(r.stdout.strip()).resolve().is_relative_to(REPO), r.stdout
    return python


def test_node_publishes_a_densified_real_frame_without_torch(slim_python, tmp_path):
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image, PointCloud2
    from std_msgs.msg import Header

    from radarsfd_core.eval.real_sample import sample_pairs
    from radarsfd_core.io.datasets.radarhd import load_png
    from radarsfd_ros.conversions import image_from_bev
    from radarsfd_ros.densify_node import POINTS_QOS

    radar = load_png(sample_pairs()[0].radar_path)
    ns = f"/torchless_{os.getpid()}"  # a namespace of its own: no other test's node on the domain answers
    context = rclpy.Context()
    rclpy.init(context=context)
    log = open(tmp_path / "node.log", "wb")
    node_proc = subprocess.Popen(
        [str(slim_python), "-m", "radarsfd_ros.densify_node", "--ros-args", "-r", f"__ns:={ns}", "-p", "torch_threads:=1",
         "-p", f"qos_overrides.{ns}/radar/heatmap.subscription.reliability:=reliable"],
        stdout=log, stderr=subprocess.STDOUT, cwd=REPO)
    probe = rclpy.create_node(f"torchless_probe_{os.getpid()}", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    clouds: list = []
    probe.create_subscription(PointCloud2, f"{ns}/radarsfd/points", clouds.append, POINTS_QOS)
    pub = probe.create_publisher(Image, f"{ns}/radar/heatmap", QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
    header = Header(frame_id="radar")
    header.stamp.sec = 4242
    msg = image_from_bev(radar.astype(np.uint8), header)  # mono8, as a driver's heatmap
    try:
        end, next_send = time.monotonic() + NODE_TIMEOUT_S, 0.0
        while not clouds:
            text = (tmp_path / "node.log").read_text(errors="replace")
            assert node_proc.poll() is None, f"node exited with {node_proc.returncode}\n{text[-3000:]}"
            assert time.monotonic() < end, f"no cloud within {NODE_TIMEOUT_S} s\n{text[-3000:]}"
            if time.monotonic() >= next_send and pub.get_subscription_count():
                pub.publish(msg)  # re-sent until answered: a frame during model loading is dropped
                next_send = time.monotonic() + 0.5
            executor.spin_once(timeout_sec=0.05)
        cloud = clouds[0]
        assert (cloud.header.stamp.sec, cloud.header.frame_id) == (4242, "radar")
        assert cloud.width * cloud.height > 100, "a real frame densifies into many points"
        maps = Path(f"/proc/{node_proc.pid}/maps").read_text()
        assert "libtorch" not in maps and "onnxruntime" in maps
    finally:
        node_proc.terminate()
        node_proc.wait(20)
        log.close()
        executor.shutdown()
        probe.destroy_node()
        rclpy.shutdown(context=context)
    text = (tmp_path / "node.log").read_text(errors="replace")
    assert "onnxruntime" in text and "Traceback" not in text, text[-3000:]


def test_evaluate_and_bag_replay_without_torch(slim_python, tmp_path):
    from radarsfd_core.eval.real_sample import shipped_sample_root
    from radarsfd_core.sim.recording import write_simulated_bag

    slim_bin = slim_python.parent
    out = tmp_path / "eval"
    r = subprocess.run([str(slim_bin / "python"), "-m", "radarsfd_core.cli", "evaluate", "--radarhd",
                        str(shipped_sample_root()), "--split", "test", "--every", "20", "--methods", "radarsfd",
                        "--threads", "1", "--out", str(out), "--no-progress"],
                       capture_output=True, text=True, cwd=REPO, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    rec = json.loads((out / "metrics.json").read_text())["run_conditions"]
    assert rec["backend"] == "onnxruntime" and rec["engines"]["torch"] is None
    bag = tmp_path / "bag"
    write_simulated_bag(bag, 2, seed=1, family="corridor")
    r = subprocess.run([str(slim_bin / "python"), "-m", "radarsfd_ros.bag_replay", str(bag), "--out", str(tmp_path / "replay"),
                        "--torch-threads", "1", "--grid-frames", "0", "--no-progress"],
                       capture_output=True, text=True, cwd=REPO, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    assert json.loads((tmp_path / "replay" / "metrics.json").read_text())["run_conditions"]["backend"] == "onnxruntime"


def test_auto_without_torch_and_without_graphs_names_the_fix(slim_python, tmp_path):
    """A model without exported graphs, no torch: one clear error (export on a machine with torch /
    install torch), never an ImportError traceback."""
    import shutil

    from radarsfd_core.defaults import default_model_dir

    model = tmp_path / "model"
    shutil.copytree(default_model_dir(), model, ignore=shutil.ignore_patterns("*.onnx", "onnx_manifest.json"))
    r = subprocess.run([str(slim_python), "-m", "radarsfd_core.cli", "evaluate", "--radarhd", "/nonexistent",
                        "--methods", "radarsfd", "--model", str(model), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, cwd=REPO, timeout=60)
    assert r.returncode != 0
    assert "Traceback" not in r.stderr and "ImportError" not in r.stderr, r.stderr
    assert "radarsfd export" in r.stderr and "install torch" in r.stderr, r.stderr


# -- the numpy replicas, held to torch / diffusers (torch present here) ------------------------
def test_numpy_randn_is_torch_randn():
    torch = pytest.importorskip("torch")
    from radarsfd_core.model.backends.numpy_sampling import torch_randn

    if torch.backends.cpu.get_cpu_capability() not in ("AVX2", "AVX512"):
        pytest.skip("torch's scalar normal kernel (no AVX2) draws another x_T")
    for seed in (0, 1, 12345, 2**33 + 5):
        for shape in ((4, 4, 32, 64), (1, 4, 32, 64), (3, 5, 7)):
            ref = torch.randn(shape, generator=torch.Generator().manual_seed(seed)).numpy()
            assert np.array_equal(torch_randn(shape, seed), ref), (seed, shape)


def test_numpy_ddim_is_diffusers_ddim():
    pytest.importorskip("torch")
    import torch
    from diffusers import DDIMScheduler

    from radarsfd_core.defaults import default_model_dir
    from radarsfd_core.model.backends.numpy_sampling import DDIM, ensemble_mean_std

    cfg = json.loads((default_model_dir() / "scheduler" / "scheduler_config.json").read_text())
    rng = np.random.default_rng(0)
    for c in (cfg, {**cfg, "prediction_type": "v_prediction", "timestep_spacing": "leading", "clip_sample": True,
                    "rescale_betas_zero_snr": False, "set_alpha_to_one": True}):
        ref, ours = DDIMScheduler.from_config(c), DDIM(c)
        # torch's scalar sqrt is not correctly rounded: coefficients agree within a float32 ulp
        np.testing.assert_allclose(ours.alphas_cumprod, ref.alphas_cumprod.numpy(), rtol=1e-6, atol=1e-9)
        for steps in (1, 2, 4):
            ref.set_timesteps(steps)
            ours.set_timesteps(steps)
            assert np.array_equal(ours.timesteps, ref.timesteps.numpy())
            x = rng.standard_normal((2, 4, 32, 64)).astype(np.float32)
            for i, t in enumerate(ours.timesteps):
                out = rng.standard_normal(x.shape).astype(np.float32)
                step = ref.step(torch.from_numpy(out), ref.timesteps[i], torch.from_numpy(x), eta=0.0)
                prev, x0 = ours.step(out, int(t), x)
                np.testing.assert_allclose(prev, step.prev_sample.numpy(), atol=2e-6)
                np.testing.assert_allclose(x0, step.pred_original_sample.numpy(), atol=2e-6)
                x = prev
    bev = rng.random((2, 4, 256, 512), dtype=np.float32)
    mean, std = ensemble_mean_std(bev)
    assert np.array_equal(mean, torch.from_numpy(bev).mean(dim=1).numpy())
    np.testing.assert_allclose(std, torch.from_numpy(bev).std(dim=1, unbiased=False).numpy(), atol=1e-7)
