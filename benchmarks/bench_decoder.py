"""Decoder cost in ONNX Runtime: the shipped TAESD decoder per stage / per layer, and cheaper candidates.

    .venv/bin/python benchmarks/bench_decoder.py --out docs/results/bench_decoder.json [--vae models/radarsfd-cpu-fast-every-d2x4/vae]
        [--repeats 30] [--threads 1 2] [--candidates shuffle2 shuffle2_lite shuffle4]
        [--model-dirs models/radarsfd-cpu-fast-every-d2x4 OTHER_MODEL]

Each decoder is exported as the ``decode`` graph computes it (latent [1,4,32,64] -> BEV [1,1,256,512]
clamped to [0, 1]; opset 17, the same ORT session options as the backend: no spinning, all graph
optimisations) and timed in ONNX Runtime's CPU provider, the decoders interleaved call by call so
they share the same contention; medians after warm-up. A second, profiled session of each decoder
gives ORT's own per-node times (median over the calls), summed per resolution stage (the node's
output height) and per operator type. Candidates other than the shipped decoder use the shipped
weights where ``PixelShuffleDecoder.from_tiny_decoder`` can fold them, random weights otherwise
(timing only). ``--model-dirs`` adds the exported ``decode.onnx`` of model directories (verified
first), timed in the same interleaved loop: old vs new as the onnxruntime backend runs them.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from radarsfd_core.errors import ConfigError  # noqa: E402
from radarsfd_core.model.backends.graphs import GRAPH_FILES, verify_graphs  # noqa: E402
from radarsfd_core.model.models.autoencoder import decode_bev, load_autoencoder  # noqa: E402
from radarsfd_core.model.models.pixel_shuffle_decoder import (  # noqa: E402
    DECODER_PRESETS, PixelShuffleDecoder, build_decoder,
)
from radarsfd_core.model.precision import cpu_model_name  # noqa: E402

#: timing-only candidates beyond DECODER_PRESETS (none at present)
EXTRA_PRESETS: dict[str, dict] = {}
WARMUP = 5


class _Decode(torch.nn.Module):
    def __init__(self, decoder: torch.nn.Module):
        super().__init__()
        self.decoder = decoder

    def forward(self, latent):
        return decode_bev(self.decoder, latent).clamp(0, 1)


def _export(module: torch.nn.Module, path: Path) -> None:
    import warnings

    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(module.eval(), (torch.randn(1, 4, 32, 64),), str(path), dynamo=False,
                          input_names=["latent"], output_names=["bev"], opset_version=17)


def _session(path: Path, threads: int, profile_prefix: str | None = None) -> ort.InferenceSession:
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    if profile_prefix:
        so.enable_profiling = True
        so.profile_file_prefix = profile_prefix
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


def _candidates(vae, names: list[str]) -> dict[str, torch.nn.Module]:
    out: dict[str, torch.nn.Module] = {"shipped": vae}
    for name in names:
        kwargs = DECODER_PRESETS.get(name) or EXTRA_PRESETS.get(name)
        if kwargs is None:
            raise ConfigError(f"--candidates: unknown {name!r} (known: {sorted(DECODER_PRESETS) + sorted(EXTRA_PRESETS)})")
        try:
            out[name] = PixelShuffleDecoder.from_tiny_decoder(vae, **kwargs)
        except ConfigError:
            out[name] = build_decoder(name) if name in DECODER_PRESETS else PixelShuffleDecoder(**kwargs)
    return out


def _profile(path: Path, threads: int, z: np.ndarray, calls: int, tmp: str, tag: str) -> dict:
    """Per-node median time from ORT's profiler, summed per output resolution and per op type."""
    sess = _session(path, threads, os.path.join(tmp, f"prof_{tag}_{threads}"))
    for _ in range(WARMUP + calls):
        sess.run(None, {"latent": z})
    events = json.loads(Path(sess.end_profiling()).read_text())
    per_node: dict[str, list[float]] = defaultdict(list)
    meta: dict[str, tuple[str, str]] = {}
    for e in events:
        if e.get("cat") != "Node" or not e["name"].endswith("_kernel_time"):
            continue
        name = e["name"][: -len("_kernel_time")]
        per_node[name].append(e["dur"] / 1000.0)
        shape = (e["args"].get("output_type_shape") or [{}])[0]
        dims = next(iter(shape.values()), []) if shape else []
        meta[name] = (e["args"].get("op_name", "?"), f"{dims[2]}x{dims[3]}" if len(dims) == 4 else "?")
    nodes = []
    for name, times in per_node.items():
        t = times[WARMUP:] or times  # drop the warm-up calls
        nodes.append(dict(node=name, op=meta[name][0], out_hw=meta[name][1], median_ms=float(np.median(t))))
    by_stage: dict[str, float] = defaultdict(float)
    by_op: dict[str, float] = defaultdict(float)
    for n in nodes:
        by_stage[n["out_hw"]] += n["median_ms"]
        by_op[n["op"]] += n["median_ms"]
    return dict(nodes_ms_sum=float(sum(n["median_ms"] for n in nodes)), by_output_resolution_ms=dict(by_stage),
                by_op_ms=dict(by_op), nodes=sorted(nodes, key=lambda n: -n["median_ms"]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vae", default="models/radarsfd-cpu-fast-every-d2x4/vae")
    parser.add_argument("--out", default=None, help="JSON file to write")
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--candidates", nargs="*", default=["shuffle2", "shuffle2_lite", "shuffle4"])
    parser.add_argument("--model-dirs", nargs="*", default=[], help="model directories whose decode.onnx to time too")
    args = parser.parse_args()
    torch.set_num_threads(1)
    vae = load_autoencoder(args.vae)
    decoders = _candidates(vae, args.candidates)
    z = np.random.default_rng(0).standard_normal((1, 4, 32, 64)).astype(np.float32)
    load_before = os.getloadavg()
    result: dict = dict(cpu=cpu_model_name(), cores=os.cpu_count(), onnxruntime=ort.__version__,
                        repeats=args.repeats, warmup=WARMUP, load_average_before=load_before, decoders={})
    with tempfile.TemporaryDirectory(prefix="bench-decoder-") as tmp:
        paths = {}
        for name, dec in decoders.items():
            paths[name] = Path(tmp) / f"{name}.onnx"
            _export(_Decode(dec), paths[name])
            result["decoders"][name] = dict(params=int(sum(p.numel() for p in (dec.decoder if name == "shipped" else dec).parameters())),
                                            threads={})
        for model_dir in args.model_dirs:
            verify_graphs(model_dir)
            name = f"{Path(model_dir).name}/decode.onnx"
            paths[name] = Path(model_dir) / GRAPH_FILES["decode"]
            result["decoders"][name] = dict(model_dir=str(model_dir), threads={})
        for threads in args.threads:
            sessions = {name: _session(p, threads) for name, p in paths.items()}
            times: dict[str, list[float]] = {name: [] for name in sessions}
            for i in range(WARMUP + args.repeats):
                for name, sess in sessions.items():
                    t0 = time.perf_counter()
                    sess.run(None, {"latent": z})
                    if i >= WARMUP:
                        times[name].append((time.perf_counter() - t0) * 1000.0)
            for i, name in enumerate(sessions):
                a = np.asarray(times[name])
                prof = _profile(paths[name], threads, z, min(args.repeats, 15), tmp, str(i))
                result["decoders"][name]["threads"][str(threads)] = dict(
                    median_ms=float(np.median(a)), p95_ms=float(np.percentile(a, 95)), n=int(a.size), profile=prof)
                print(f"{name:34s} {threads} thr: {np.median(a):6.2f} ms median  per stage "
                      + ", ".join(f"{k} {v:.2f}" for k, v in prof["by_output_resolution_ms"].items()))
    result["load_average_after"] = os.getloadavg()
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
