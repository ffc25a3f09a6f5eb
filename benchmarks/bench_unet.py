"""Where a smaller U-Net would save time: candidate denoiser widths, one single-step call each.

Each candidate (``UNET_PRESETS`` entries plus width variants of ``cpu_small``, random weights: time
does not depend on the values) is exported with the single step's timestep fixed (t = 999, as in
``single_step.onnx``) and run in ONNX Runtime with the backend's session options, and in torch
eager, candidates interleaved call by call so they share the machine's load::

    .venv/bin/python benchmarks/bench_unet.py --out docs/results/bench_unet.json --threads 1 2
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch
from diffusers import UNet2DConditionModel

from radarsfd_core.model.models.unet import UNET_PRESETS

#: name -> overrides of the cpu_small preset
CANDIDATES: dict[str, dict] = {
    "cpu_small (shipped)": {},
    "cpu_lite (16, 32, 64, 128)": dict(UNET_PRESETS["cpu_lite"]),
    "(16, 32, 64, 64)": dict(block_out_channels=(16, 32, 64, 64), norm_num_groups=8),
    "(32, 32, 64, 128)": dict(block_out_channels=(32, 32, 64, 128)),
    "(16, 32, 128, 128)": dict(block_out_channels=(16, 32, 128, 128), norm_num_groups=8),
    "3 levels (32, 64, 128)": dict(block_out_channels=(32, 64, 128), down_block_types=("DownBlock2D",) * 3,
                                   up_block_types=("UpBlock2D",) * 3),
}


class _SingleStep(torch.nn.Module):
    """The U-Net at the single step's timestep: [1,8,32,64] -> [1,4,32,64]."""

    def __init__(self, unet: UNet2DConditionModel):
        super().__init__()
        self.unet = unet

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        tokens = x.new_zeros(x.shape[0], 1, self.unet.config.cross_attention_dim)
        return self.unet(x, torch.tensor([999]), encoder_hidden_states=tokens).sample


def _session(path: Path, threads: int) -> ort.InferenceSession:
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")  # as the backend
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=30)
    args = ap.parse_args()
    x = torch.zeros(1, 8, 32, 64)
    models, report = {}, {"load_average_before": os.getloadavg(), "repeats": args.repeats, "candidates": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for name, overrides in CANDIDATES.items():
            kwargs = dict(copy.deepcopy(UNET_PRESETS["cpu_small"]), **overrides, in_channels=8)
            unet = UNet2DConditionModel(**kwargs).eval()
            path = Path(tmp) / f"{len(models)}.onnx"
            with torch.no_grad():
                torch.onnx.export(_SingleStep(unet), (x,), str(path), input_names=["x"], output_names=["y"],
                                  opset_version=17, dynamo=False)
            models[name] = (unet, path)
            report["candidates"][name] = {"parameters_M": sum(p.numel() for p in unet.parameters()) / 1e6,
                                          "block_out_channels": list(unet.config.block_out_channels)}
        for threads in args.threads:
            torch.set_num_threads(threads)
            calls = {}
            for name, (unet, path) in models.items():
                sess = _session(path, threads)
                calls[f"{name}|ort"] = lambda s=sess: s.run(None, {"x": x.numpy()})
                calls[f"{name}|eager"] = lambda u=unet: u(x, 999, encoder_hidden_states=x.new_zeros(1, 1, 128))
            times: dict[str, list[float]] = {k: [] for k in calls}
            with torch.no_grad():
                for i in range(5 + args.repeats):
                    for key, call in calls.items():
                        t0 = time.perf_counter()
                        call()
                        if i >= 5:
                            times[key].append((time.perf_counter() - t0) * 1e3)
            for key, ts in times.items():
                name, engine = key.split("|")
                report["candidates"][name][f"{engine}_{threads}t_median_ms"] = float(np.median(ts))
    report["load_average_after"] = os.getloadavg()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    for name, r in report["candidates"].items():
        cols = "  ".join(f"{k.replace('_median_ms', '')} {v:6.1f} ms" for k, v in r.items() if k.endswith("_ms"))
        print(f"{name:28s} {r['parameters_M']:.2f} M  {cols}")


if __name__ == "__main__":
    main()
