"""The ONNX Runtime backend: the model's exported graphs (:mod:`.graphs`) on ORT's CPU or CUDA provider.

Why: on a 2-core CPU without native bf16 the single-step graph in ORT is several times faster than
eager torch, and it does not collapse when other processes compete for the cores (docs/inference.md).

One step (the default) is one call of ``single_step.onnx``; more steps run ``encode.onnx`` once,
``unet_step.onnx`` per step with diffusers' DDIM arithmetic in Python in between, and
``decode.onnx`` once. Graphs are float32.

No torch, no diffusers: x_T and the DDIM update are numpy replicas (:mod:`.numpy_sampling`) of
torch's seeded ``randn`` (bit for bit on AVX2 CPUs) and of diffusers' ``DDIMScheduler.step`` (its
coefficients within one float32 ulp: torch's scalar sqrt is not correctly rounded), so both backends
give the same samples for the same seed and a robot computer runs the graphs without installing torch.
A caller's own ``torch.Generator`` (``generator=``) still draws with torch.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.backends import numpy_sampling
from radarsfd_core.model.backends.base import InferenceBackend
from radarsfd_core.model.backends.graphs import verify_graphs
from radarsfd_core.model.pipelines.pipeline_config import (
    LIDAR_SHAPE,
    RadarSFDOutput,
    load_pipeline_config,
    radar_input_array,
    read_scheduler_config,
    resolve_sampling,
    single_step_timestep,
)

if TYPE_CHECKING:
    import torch

__all__ = ["OnnxRuntimeBackend", "ort_providers"]

_LATENT_HW = (LIDAR_SHAPE[0] // 8, LIDAR_SHAPE[1] // 8)


def _import_ort() -> Any:
    try:
        import onnxruntime
    except ImportError:
        raise ConfigError("backend 'onnxruntime': the onnxruntime package is not installed") from None
    return onnxruntime


def session_options(threads: int | None) -> Any:
    """The ORT session options of every graph the product runs: ``threads`` intra-op threads (0 or
    None: ORT's choice), one inter-op thread, all graph optimisations, no busy-waiting."""
    ort = _import_ort()
    so = ort.SessionOptions()
    so.intra_op_num_threads = int(threads or 0)
    so.inter_op_num_threads = 1
    # no busy-waiting between operators: when other processes compete for the cores (the normal
    # state of a robot computer) spinning threads take CPU time from the working one
    # (docs/inference.md, measured 1.5x slower with 2 spinning threads under contention)
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return so


def ort_providers(device: str) -> list[Any]:
    """ORT execution providers for ``device`` (``cpu``, ``cuda``, ``cuda:N``); ConfigError when absent."""
    ort = _import_ort()
    device = str(device)
    if device == "cpu":
        return ["CPUExecutionProvider"]
    if device == "cuda" or device.startswith("cuda:"):
        if "CUDAExecutionProvider" not in ort.get_available_providers():
            raise ConfigError(
                f"device {device!r}: this onnxruntime has no CUDAExecutionProvider "
                f"(available: {ort.get_available_providers()}; install onnxruntime-gpu)"
            )
        index = device.partition(":")[2] or "0"
        if not index.isdigit():
            raise ConfigError(f"device: not a CUDA device: {device!r}")
        return [("CUDAExecutionProvider", {"device_id": int(index)}), "CPUExecutionProvider"]
    raise ConfigError(f"device: expected 'cpu', 'cuda' or 'cuda:N', got {device!r}")


class OnnxRuntimeBackend(InferenceBackend):
    """Runs a model directory's verified ONNX graphs.

    Args:
        model_dir: pipeline directory holding ``onnx_manifest.json`` and the graphs.
        device: ``cpu`` or ``cuda[:N]`` (needs onnxruntime-gpu).
        threads: ORT intra-op threads (None / 0: ORT's default, one per physical core).

    Raises:
        CheckpointError: graphs missing, corrupt, stale, or rejected by ONNX Runtime.
        ConfigError: onnxruntime missing, or the device's provider absent.
    """

    name = "onnxruntime"
    precision = "float32"

    def __init__(self, model_dir: str | Path, device: str = "cpu", threads: int | None = None):
        self._ort = _import_ort()
        self.model_dir = Path(model_dir)
        self.device = str(device)
        self.config = load_pipeline_config(self.model_dir)
        self.manifest = verify_graphs(self.model_dir, self.config)
        self._scheduler_config = read_scheduler_config(self.model_dir, self.config)
        t_single = single_step_timestep(self._scheduler_config)
        if t_single != self.manifest.single_step_timestep:
            raise CheckpointError(
                f"onnx graphs: stale, the single-step graph runs t = {self.manifest.single_step_timestep} but the "
                f"scheduler's one step is t = {t_single}; re-run `radarsfd export {self.model_dir}`"
            )
        self._scheduler: Any = None
        self._providers = ort_providers(self.device)
        self._threads = int(threads or 0)
        self._sessions: dict[str, Any] = {}
        self.session("single_step")  # a graph ORT rejects fails here, at start-up

    def session(self, name: str) -> Any:
        """The ORT session of graph ``name`` (created on first use; the multi-step ones only when needed)."""
        if name not in self._sessions:
            so = session_options(self._threads)
            path = self.manifest.graphs[name]
            try:
                self._sessions[name] = self._ort.InferenceSession(str(path), so, providers=self._providers)
            except Exception as err:  # ORT raises its own exception types for unreadable graphs
                raise CheckpointError(f"onnx graphs: onnxruntime cannot load {path}: {type(err).__name__}: {err}") from None
        return self._sessions[name]

    @property
    def scheduler(self) -> numpy_sampling.DDIM:
        """The model's DDIM schedule in numpy (built on first use: multi-step sampling)."""
        if self._scheduler is None:
            self._scheduler = numpy_sampling.DDIM(self._scheduler_config)
        return self._scheduler

    def _run(self, name: str, **inputs: np.ndarray) -> list[np.ndarray]:
        return self.session(name).run(None, inputs)

    def __call__(self, radar_bev: np.ndarray, steps: int | None = None, samples: int | None = None,
                 seed: int | None = 0, generator: "torch.Generator | None" = None) -> RadarSFDOutput:
        """Same contract as ``RadarSFDPipeline.__call__`` (without explicit ``latents``)."""
        cfg = self.config
        steps, k, _ = resolve_sampling(cfg, steps, samples, None, None)  # seed -> numpy draw below, not a torch generator
        radar, batched = radar_input_array(radar_bev)  # [B,1,256,64] float32
        b = radar.shape[0]
        shape = (b * k, 4, *_LATENT_HW)
        if generator is not None:  # the caller's torch generator: torch draws (the caller has torch)
            from radarsfd_core.model.pipelines.pipeline_config import initial_latents

            x_t = initial_latents(cfg, shape, generator, samples=k).numpy()
        else:
            x_t = numpy_sampling.initial_latents(cfg, shape, seed, samples=k)  # [B*K,4,32,64]
        if steps == 1:
            noise = np.ascontiguousarray(x_t.reshape(b, k, 4, *_LATENT_HW))
            mean, spread = self._run("single_step", radar=radar, noise=noise)
        else:
            mean, spread = self._sample(radar, x_t, steps, b, k)
        mean = np.asarray(mean, dtype=np.float32)
        spread = np.asarray(spread, dtype=np.float32)
        if not batched:
            mean, spread = mean[0], spread[0]
        return RadarSFDOutput(bev=mean, spread=spread)

    def _sample(self, radar: np.ndarray, x: np.ndarray, steps: int, b: int, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Multi-step DDIM: the U-Net step as a graph, the scheduler maths in numpy (as the torch pipeline)."""
        (radar_z,) = self._run("encode", radar=radar)  # [B,4,32,64]
        radar_z = np.repeat(radar_z, k, axis=0)  # [B*K,4,32,64]
        self.scheduler.set_timesteps(steps)
        timesteps = self.scheduler.timesteps
        x = np.asarray(x, dtype=np.float32)
        for i, t in enumerate(timesteps):
            t_in = np.full((b * k,), int(t), dtype=np.int64)
            (out,) = self._run("unet_step", radar_z=radar_z, sample=np.ascontiguousarray(x), timestep=t_in)
            prev, x0 = self.scheduler.step(out, int(t), x)
            x = x0 if i == len(timesteps) - 1 else prev
        (bev,) = self._run("decode", latent=np.ascontiguousarray(x, dtype=np.float32))  # [B*K,1,256,512]
        return numpy_sampling.ensemble_mean_std(np.asarray(bev, dtype=np.float32).reshape(b, k, *LIDAR_SHAPE))
