"""Inference backends: torch vs ONNX Runtime parity on real RadarHD frames, export, the auto fallback,
missing / corrupt / stale graphs, precision auto-selection, and the CUDA path where a GPU exists.

Parity runs on the shipped default model's own graphs (``models/<DEFAULT_MODEL_NAME>/*.onnx`` and its
``onnx_manifest.json``) against its torch pipeline: those are the graphs the node runs by default. A
regressor (no shipped one) is covered by a tiny seeded regressor exported here."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from radarsfd_core.defaults import DEFAULT_MODEL_NAME
from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.frame_processing import FrameProcessor
from radarsfd_core.io.datasets.radarhd import list_pairs, load_png
from radarsfd_core.model.backends import BackendFallbackWarning, load_backend
from radarsfd_core.model.backends.graphs import GRAPH_FILES, MANIFEST_NAME, export_graphs, verify_graphs
from radarsfd_core.model.backends.onnxruntime_backend import OnnxRuntimeBackend
from radarsfd_core.model.backends.torch_backend import TorchBackend
from radarsfd_core.model.pipelines.testing import make_tiny_pipeline
from radarsfd_core.model.precision import auto_precision, cpu_flags, has_native_bf16, resolve_precision

REPO = Path(__file__).resolve().parents[3]
#: the one shipped model (the default): its committed graphs, not a fresh export, are what parity checks
SHIPPED = REPO / "models" / DEFAULT_MODEL_NAME
#: validation trajectory of the training split (never the test split)
VAL_TRAJ = 119
#: share of BEV pixels on which both backends must agree about "point or not"
MIN_AGREEMENT = 0.999
needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")


def _agreement(a: np.ndarray, b: np.ndarray, threshold: float) -> np.ndarray:
    """Per frame, the fraction of pixels both BEVs put on the same side of the point threshold."""
    return ((a > threshold) == (b > threshold)).reshape(a.shape[0], -1).mean(axis=1)


@pytest.fixture(scope="module")
def real_frames(radarhd_root) -> np.ndarray:
    """Six real RadarHD radar BEVs (uint8, 256 x 64) spread over one validation trajectory."""
    pairs = list_pairs(radarhd_root, "train", trajs=[VAL_TRAJ])
    picks = [pairs[i] for i in np.linspace(0, len(pairs) - 1, 6).astype(int)]
    return np.stack([load_png(p.radar_path, (256, 64)) for p in picks])


@pytest.fixture(scope="module")
def shipped_backends() -> tuple[TorchBackend, OnnxRuntimeBackend]:
    """The default model as torch (float32, the graphs' precision) and as its shipped ONNX graphs."""
    ort_b = load_backend(SHIPPED, "onnxruntime")
    assert ort_b.model_dir.resolve() == SHIPPED.resolve()  # the committed graphs, not a re-export
    return (load_backend(SHIPPED, "torch", precision="float32"), ort_b)


@pytest.fixture(scope="module")
def tiny_regressor_dir(tmp_path_factory) -> Path:
    """A tiny seeded regressor (one step from x_T = 0), saved and exported: no regressor ships any more."""
    pipe = make_tiny_pipeline(seed=5, mode="regressor", prediction_type="sample", init_noise="zero")
    with torch.no_grad():
        pipe.vae.decoder.layers[-1].bias.fill_(0.5)  # mid-range BEV, not clamped to 0
    path = pipe.save_pretrained(tmp_path_factory.mktemp("regressor") / "m")
    export_graphs(path)
    return path


@pytest.fixture(scope="module")
def tiny_dir(tmp_path_factory) -> Path:
    """A tiny random pipeline (v-prediction, gaussian x_T) saved and exported once per module.

    Its decoder's output bias is set to 0.5 so the BEV sits mid-range instead of clamped to 0:
    otherwise every backend, right or wrong, would give the same all-zero image."""
    pipe = make_tiny_pipeline(seed=3)
    with torch.no_grad():
        pipe.vae.decoder.layers[-1].bias.fill_(0.5)
    path = pipe.save_pretrained(tmp_path_factory.mktemp("tiny") / "m")
    export_graphs(path)
    return path


@pytest.fixture
def shipped_copy(tmp_path) -> Path:
    """A scratch copy of the shipped model directory, graphs included."""
    return Path(shutil.copytree(SHIPPED, tmp_path / SHIPPED.name))


# ---------------------------------------------------------------------------------------- parity
@pytest.mark.parametrize("samples, frames", [(1, 6), (4, 2)])
def test_shipped_model_parity_on_real_frames(shipped_backends, real_frames, samples, frames):
    torch_b, ort_b = shipped_backends
    radar = real_frames[:frames]
    ref = torch_b(radar, samples=samples, seed=11)
    got = ort_b(radar, samples=samples, seed=11)
    thr = torch_b.config.point_threshold
    agree = _agreement(ref.bev, got.bev, thr)
    assert agree.min() >= MIN_AGREEMENT, f"per-frame agreement {agree}"
    assert (ref.bev > thr).sum() > 100  # real frames give real point sets, not an empty comparison
    assert np.abs(ref.spread - got.spread).max() < 1e-3
    if samples > 1:
        assert got.spread.max() > 0  # the seeded ensemble members differ, identically in both engines


def test_shipped_model_multistep_parity(shipped_backends, real_frames):
    torch_b, ort_b = shipped_backends
    ref = torch_b(real_frames[:1], steps=2, samples=2, seed=5)
    got = ort_b(real_frames[:1], steps=2, samples=2, seed=5)
    assert _agreement(ref.bev, got.bev, torch_b.config.point_threshold).min() >= MIN_AGREEMENT


def test_shipped_graphs_are_the_manifests_and_run_the_shipped_weights():
    """The parity above is about the committed graphs: the manifest's sha256 of each graph and of
    each weight file is what lies in the model directory (else the ONNX side would be a stand-in)."""
    import hashlib

    manifest = json.loads((SHIPPED / MANIFEST_NAME).read_text())
    for name, graph in manifest["graphs"].items():
        assert (SHIPPED / graph["file"]).is_file(), name
        assert hashlib.sha256((SHIPPED / graph["file"]).read_bytes()).hexdigest() == graph["sha256"], name
    for rel, digest in manifest["sources"].items():
        assert hashlib.sha256((SHIPPED / rel).read_bytes()).hexdigest() == digest, rel
    assert manifest["decoder"] == "decoder" and manifest["radar_encoder"] == "radar_encoder"


def test_regressor_parity_on_real_frames(tiny_regressor_dir, real_frames):
    torch_b = load_backend(tiny_regressor_dir, "torch", precision="float32")
    assert torch_b.config.mode == "regressor"
    ref = torch_b(real_frames[:3])
    got = load_backend(tiny_regressor_dir, "onnxruntime")(real_frames[:3])
    assert ref.bev.std() > 1e-3  # not a clamped constant
    assert np.abs(ref.bev - got.bev).max() < 1e-4


def test_exported_tiny_pipeline_matches_torch(tiny_dir):
    """A fresh export (v-prediction, ensembles, several steps) gives torch's BEVs for the same seed."""
    rng = np.random.default_rng(0)
    radar = rng.integers(0, 256, (2, 256, 64), dtype=np.uint8)
    torch_b = load_backend(tiny_dir, "torch", precision="float32")
    ort_b = load_backend(tiny_dir, "onnxruntime")
    for steps, samples in ((1, 1), (1, 3), (3, 2)):
        ref = torch_b(radar, steps=steps, samples=samples, seed=7)
        got = ort_b(radar, steps=steps, samples=samples, seed=7)
        assert ref.bev.std() > 1e-3 and 0 < ref.bev.min() and ref.bev.max() < 1  # not a clamped constant
        assert np.abs(ref.bev - got.bev).max() < 1e-4, (steps, samples)
        assert np.abs(ref.spread - got.spread).max() < 1e-4, (steps, samples)
    single = ort_b(radar[0], seed=7)
    assert single.bev.shape == (256, 512) and single.spread.shape == (256, 512)


def test_the_graphs_ensemble_mean_and_spread_are_numpys_for_any_k(tmp_path):
    """The single-step graph's mean / std over the samples (two MatMuls, not ReduceMean), traced at K = 2
    and run in ONNX Runtime at K = 1 and 3, against numpy's."""
    import onnxruntime as ort

    from radarsfd_core.model.backends.graphs import ensemble_mean_std

    class Reduce(torch.nn.Module):
        def forward(self, bev):
            return ensemble_mean_std(bev)

    path = tmp_path / "mean_std.onnx"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(Reduce(), (torch.rand(1, 2, 8, 16),), str(path), input_names=["bev"],
                          output_names=["mean", "std"], dynamic_axes={"bev": {0: "b", 1: "k"}}, dynamo=False)
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(0)
    for b, k in ((1, 1), (2, 3)):
        bev = rng.random((b, k, 8, 16), dtype=np.float32)
        mean, std = session.run(None, {"bev": bev})
        np.testing.assert_allclose(mean, bev.mean(axis=1), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(std, bev.std(axis=1), rtol=1e-4, atol=1e-6)


def test_manifest_records_weights_and_graphs(tiny_dir):
    manifest = json.loads((tiny_dir / MANIFEST_NAME).read_text())
    assert set(manifest["graphs"]) == set(GRAPH_FILES)
    assert len(manifest["sources"]["unet/diffusion_pytorch_model.safetensors"]) == 64
    # the graphs point into the safetensors instead of copying the weights
    assert all((tiny_dir / f).stat().st_size < 300_000 for f in GRAPH_FILES.values())


def test_shipped_graphs_fit_the_size_budget():
    verify_graphs(SHIPPED)
    total = sum(p.stat().st_size for p in SHIPPED.rglob("*") if p.is_file())
    assert total <= 30e6, f"{SHIPPED.name}: {total / 1e6:.1f} MB"


# ---------------------------------------------------------------------------------------- fallback
def _load_auto(model_dir: Path) -> tuple[object, list[warnings.WarningMessage]]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        backend = load_backend(model_dir, "auto")
    return backend, [w for w in caught if issubclass(w.category, BackendFallbackWarning)]


def test_auto_uses_onnxruntime_when_graphs_are_valid():
    backend, fallbacks = _load_auto(SHIPPED)
    assert backend.name == "onnxruntime" and backend.precision == "float32" and not fallbacks


@pytest.mark.parametrize("damage, message", [
    ("no_manifest", "no onnx_manifest.json"),
    ("no_graph", "missing"),
    ("corrupt_graph", "corrupt \\(sha256 differs"),
    ("garbage_manifest", "not valid JSON"),
])
def test_missing_or_corrupt_graph(shipped_copy, damage, message):
    if damage == "no_manifest":
        (shipped_copy / MANIFEST_NAME).unlink()
    elif damage == "no_graph":
        (shipped_copy / GRAPH_FILES["single_step"]).unlink()
    elif damage == "corrupt_graph":
        graph = shipped_copy / GRAPH_FILES["single_step"]
        data = bytearray(graph.read_bytes())
        data[len(data) // 2] ^= 0xFF
        graph.write_bytes(bytes(data))
    else:
        (shipped_copy / MANIFEST_NAME).write_text("{not json")
    with pytest.raises(CheckpointError, match=message):
        load_backend(shipped_copy, "onnxruntime")
    backend, fallbacks = _load_auto(shipped_copy)
    assert backend.name == "torch" and len(fallbacks) == 1
    assert re.search(message, str(fallbacks[0].message)) and re.search(message, backend.fallback_reason)


def test_stale_graph_after_a_weight_byte_changes(shipped_copy):
    weights = shipped_copy / "unet" / "diffusion_pytorch_model.safetensors"
    data = bytearray(weights.read_bytes())
    data[-3] ^= 0x01  # one bit of the last tensor: still loadable, different weights
    weights.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="stale.*unet/diffusion_pytorch_model.safetensors"):
        load_backend(shipped_copy, "onnxruntime")
    backend, fallbacks = _load_auto(shipped_copy)
    assert backend.name == "torch" and len(fallbacks) == 1 and "stale" in str(fallbacks[0].message)


def test_stale_graph_after_alignment_changes(shipped_copy):
    cfg_file = shipped_copy / "pipeline_config.json"
    cfg = json.loads(cfg_file.read_text())
    cfg["alignment"] = "resize_bev"
    cfg_file.write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match="stale.*alignment"):
        load_backend(shipped_copy, "onnxruntime")


@pytest.mark.parametrize("spacing, offset", [("trailing", 0), ("leading", 0), ("leading", 1), ("linspace", 0)])
def test_single_step_timestep_from_the_config_is_diffusers(spacing, offset):
    from diffusers import DDIMScheduler

    from radarsfd_core.model.pipelines.pipeline_config import single_step_timestep

    cfg = dict(json.loads((SHIPPED / "scheduler" / "scheduler_config.json").read_text()),
               timestep_spacing=spacing, steps_offset=offset)
    scheduler = DDIMScheduler.from_config({k: v for k, v in cfg.items() if not k.startswith("_")})
    scheduler.set_timesteps(1)
    assert single_step_timestep(cfg) == int(scheduler.timesteps[0])


@pytest.mark.parametrize("change", [{"timestep_spacing": "leading"}, {"prediction_type": "epsilon"}])
def test_scheduler_config_changed_after_export(shipped_copy, change):
    cfg_file = shipped_copy / "scheduler" / "scheduler_config.json"
    cfg_file.write_text(json.dumps(dict(json.loads(cfg_file.read_text()), **change)))
    with pytest.raises(CheckpointError, match="stale, scheduler/scheduler_config.json changed"):
        load_backend(shipped_copy, "onnxruntime")


def test_single_step_graph_for_another_timestep_is_stale(shipped_copy):
    manifest_file = shipped_copy / MANIFEST_NAME
    manifest_file.write_text(json.dumps(dict(json.loads(manifest_file.read_text()), single_step_timestep=998)))
    with pytest.raises(CheckpointError, match="stale, the single-step graph runs t = 998 but the scheduler's one step is t = 999"):
        load_backend(shipped_copy, "onnxruntime")


def test_onnxruntime_backend_starts_without_diffusers():
    """The onnxruntime backend never imports diffusers (about 5 CPU s at every start), at one step or at
    several: its multi-step DDIM schedule is numpy (``numpy_sampling``)."""
    code = (
        "import sys, numpy as np\n"
        "from radarsfd_core.frame_processing import FrameProcessor\n"
        "fp = FrameProcessor()\n"
        "assert fp.backend.name == 'onnxruntime', fp.backend.name\n"
        "fp.densify_bev(np.zeros((256, 64), np.uint8))\n"
        "print('one step', 'diffusers' in sys.modules)\n"
        "fp.backend(np.zeros((256, 64), np.uint8), steps=2)\n"
        "print('two steps', 'diffusers' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[:2] == ["one step False", "two steps False"]  # multi-step DDIM is numpy now (numpy_sampling)


def test_frame_processor_backend_argument(real_frames):
    auto = FrameProcessor(SHIPPED)
    assert auto.backend.name == "onnxruntime" and auto.precision == "float32"
    eager = FrameProcessor(SHIPPED, backend="torch", dtype="float32")
    assert eager.backend.name == "torch"
    a, b = auto.densify_bev(real_frames[0]), eager.densify_bev(real_frames[0])
    assert ((a.polar_uint8 > 0) == (b.polar_uint8 > 0)).mean() >= MIN_AGREEMENT
    with pytest.raises(ConfigError, match="backend"):
        FrameProcessor(SHIPPED, backend="tensorrt")
    with pytest.raises(ConfigError, match="float32 graphs"):
        FrameProcessor(SHIPPED, backend="onnxruntime", dtype="bfloat16")


def test_explicit_bf16_under_auto_runs_torch():
    backend = load_backend(SHIPPED, "auto", precision="bfloat16")
    assert backend.name == "torch" and backend.precision == "bfloat16"


# ---------------------------------------------------------------------------------------- precision
@pytest.mark.parametrize("flags, expected", [
    ({"avx2", "avx512f", "avx512bw"}, "float32"),  # AVX-512 without bf16: emulated, slower
    ({"avx512f", "avx512_bf16"}, "bfloat16"),  # Cooper Lake / Zen 4
    ({"avx512f", "amx_bf16", "amx_tile"}, "bfloat16"),  # Sapphire Rapids
    (set(), "float32"),  # unknown CPU
])
def test_precision_auto_from_cpu_flags(flags, expected):
    assert auto_precision("cpu", flags) == expected
    assert resolve_precision("auto", "cpu", flags) == expected
    assert has_native_bf16(flags) == (expected == "bfloat16")


def test_explicit_precision_wins_and_bad_one_is_refused():
    assert resolve_precision("bfloat16", "cpu", set()) == "bfloat16"
    assert resolve_precision("float32", "cpu", {"amx_bf16"}) == "float32"
    with pytest.raises(ConfigError, match="dtype"):
        resolve_precision("float16")


def test_cpu_flags_read_from_cpuinfo(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nmodel name\t: Test CPU\nflags\t\t: fpu sse avx512f amx_bf16\n\n"
                    "processor\t: 1\nflags\t\t: fpu\n")
    assert cpu_flags(info) == {"fpu", "sse", "avx512f", "amx_bf16"}
    assert cpu_flags(tmp_path / "absent") == frozenset()


# ---------------------------------------------------------------------------------------- GPU
def test_cuda_request_without_cuda_is_a_clear_error():
    if torch.cuda.is_available():
        pytest.skip("a CUDA device exists")
    with pytest.raises(ConfigError, match="CUDA"):
        load_backend(SHIPPED, "torch", device="cuda")
    with pytest.raises(ConfigError, match="CUDAExecutionProvider"):
        load_backend(SHIPPED, "onnxruntime", device="cuda")


@needs_cuda
def test_cuda_backends_match_cpu(real_frames):
    import onnxruntime

    ref = load_backend(SHIPPED, "onnxruntime")(real_frames[:2])
    backends = ["torch"]
    if "CUDAExecutionProvider" in onnxruntime.get_available_providers():
        backends.append("onnxruntime")  # onnxruntime-gpu installed
    for backend in backends:
        got = load_backend(SHIPPED, backend, device="cuda", precision="float32")(real_frames[:2])
        assert _agreement(ref.bev, got.bev, 0.002).min() >= MIN_AGREEMENT, backend


# ---------------------------------------------------------------------------------------- CLI
@pytest.mark.parametrize("argv", [
    ["evaluate", "--out", "o"],
    ["bag-replay", "bag", "--out", "o"],
    ["demo", "--out", "o"],
])
def test_model_commands_share_backend_and_precision_flags(argv):
    from radarsfd_core.cli import build_parser

    parser, _ = build_parser(argv)
    defaults = parser.parse_args(argv)
    assert (defaults.backend, defaults.dtype) == ("auto", "auto")
    chosen = parser.parse_args([*argv, "--backend", "onnxruntime", "--dtype", "float32"])
    assert (chosen.backend, chosen.dtype) == ("onnxruntime", "float32")
    with pytest.raises(SystemExit):
        parser.parse_args([*argv, "--backend", "tensorrt"])


def test_export_command_refuses_a_missing_dir(tmp_path, capsys):
    from radarsfd_core.cli import main

    assert main(["export", str(tmp_path / "absent")]) == 2
    assert "does not exist" in capsys.readouterr().err
