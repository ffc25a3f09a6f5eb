"""The frozen autoencoder's encoder on ONNX Runtime, for building latent caches on a CPU.

Why: a cache build spends its time encoding the 256 x 512 lidar BEVs. On a 2-core CPU, ONNX
Runtime runs the same encoder graph several times faster than torch eager
(``benchmarks/bench_cache_encoder.py`` measures it), and the latents agree to about 1e-5, well
inside the float16 they are stored in. :class:`OnnxRuntimeEncoder` keeps ``AutoencoderTiny.encode``'s
contract (``config``, ``encode(x).latents``), so it goes wherever the conditioning helpers take an
``encoder`` (:func:`~radarsfd_core.model.models.conditioning.encode_latent`,
:func:`~radarsfd_core.model.models.conditioning.radar_latent`).
"""

from __future__ import annotations

import tempfile
import warnings
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import torch
from torch import nn

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.backends.graphs import OPSET, onnx_gap_to_torch
from radarsfd_core.model.backends.onnxruntime_backend import session_options
from radarsfd_core.model.models.autoencoder import ae_in_channels

__all__ = ["CACHE_ENCODERS", "OnnxRuntimeEncoder", "check_cache_encoder"]

#: the values of ``latent_cache.encoder``: who runs the frozen encoder while a cache is built
CACHE_ENCODERS = ("torch", "onnxruntime")
#: the largest |ONNX Runtime - torch| accepted on the export check (float16 storage rounds at ~1e-3)
TOLERANCE = 1e-4


def check_cache_encoder(name: str) -> str:
    """``name`` when it is one of :data:`CACHE_ENCODERS`, else a ConfigError naming the setting."""
    if name not in CACHE_ENCODERS:
        raise ConfigError(f"latent_cache.encoder: expected one of {CACHE_ENCODERS}, got {name!r}")
    return name


class _Encode(nn.Module):
    """``vae.encode(x).latents`` as a module to export."""

    def __init__(self, vae: nn.Module):
        super().__init__()
        self.vae = vae

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.vae.encode(x).latents


class OnnxRuntimeEncoder:
    """``vae``'s encoder exported once to ONNX and run by ONNX Runtime on the CPU.

    The export is checked against torch on a random input before use (CheckpointError past
    :data:`TOLERANCE`); batch, height and width are dynamic, so radar and lidar BEVs share it.
    """

    def __init__(self, vae: nn.Module, threads: int | None = None):
        import onnxruntime as ort

        self.config = vae.config
        module = _Encode(vae).eval()
        example = torch.rand(2, ae_in_channels(vae), 64, 128) * 2.0 - 1.0
        with tempfile.TemporaryDirectory() as folder, torch.no_grad():
            path = Path(folder) / "encoder.onnx"
            with warnings.catch_warnings():  # the TorchScript exporter, as export_graphs uses it
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                warnings.simplefilter("ignore", DeprecationWarning)
                torch.onnx.export(module, (example,), str(path), input_names=["x"], output_names=["latents"],
                                  dynamic_axes={"x": {0: "batch", 2: "height", 3: "width"},
                                                "latents": {0: "batch", 2: "latent_height", 3: "latent_width"}},
                                  opset_version=OPSET, dynamo=False)
            gap = onnx_gap_to_torch(path, module, (example,), ["x"])
            self.session = ort.InferenceSession(str(path), session_options(threads), providers=["CPUExecutionProvider"])
        if not gap <= TOLERANCE:
            raise CheckpointError(f"latent cache encoder: the ONNX export differs from torch by {gap:.2e} "
                                  f"(> {TOLERANCE:.0e}); build the cache with latent_cache.encoder: torch")

    def _run(self, x: torch.Tensor) -> np.ndarray:
        x = x.detach().float().contiguous().cpu().numpy()
        return self.session.run(None, {"x": x})[0]

    def encode(self, x: torch.Tensor) -> Any:
        """``AutoencoderTiny.encode``'s result for ``x`` ``[B,C,H,W]`` in [-1, 1]: ``.latents``."""
        return SimpleNamespace(latents=torch.from_numpy(self._run(x)))
