"""Latency of the RadarSFD model for one frame: BEV -> encode -> denoise -> decode -> points.

    .venv/bin/python benchmarks/bench_model.py                          # shipped architecture, random weights
    .venv/bin/python benchmarks/bench_model.py --pipeline runs/cpu_default/best --json out/bench_model.json
    .venv/bin/python benchmarks/bench_model.py --steps 1 4 --samples 1 4 --dtypes float32 bfloat16 --repeats 20
    .venv/bin/python benchmarks/bench_model.py --pipeline models/radarsfd-cpu-fast-every-d2x4 --backends torch onnxruntime

Weights do not change the latency, so without ``--pipeline`` a random pipeline of the shipped
architecture (``bev_cpu`` autoencoder, ``cpu_small`` U-Net, concat, resize_latent) is timed.
Per-stage times call the same functions as ``RadarSFDPipeline.__call__``; "end_to_end" is one
``pipe(radar)`` call plus ``pipe.points``. Peak memory is the process's peak RSS
(``resource.getrusage``) after each configuration, and tracemalloc's peak of Python allocations.
Median over ``--repeats`` runs after ``--warmup`` runs, milliseconds.

``--backends onnxruntime`` (with a ``--pipeline`` holding exported graphs, ``radarsfd export``)
adds rows of the ONNX Runtime backend: its encode / U-Net step / decode graphs one call each, and
"end_to_end" through the backend (the single-step graph for 1 step). dtype reads ``float32``
there: the graphs are float32 whatever ``--dtypes`` says.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import time
import tracemalloc
from pathlib import Path

import numpy as np
import torch


def build_shipped_pipeline(alignment: str = "resize_latent", unet_preset: str = "cpu_small", ae_preset: str = "bev_cpu"):
    from radarsfd_core.model.models import build_autoencoder, build_unet
    from radarsfd_core.model.pipelines import PipelineConfig, RadarSFDPipeline
    from radarsfd_core.model.schedulers import make_ddim

    torch.manual_seed(0)
    vae = build_autoencoder(ae_preset)
    unet = build_unet(unet_preset, "concat")
    cfg = PipelineConfig(alignment=alignment, prediction_type="sample", init_noise="gaussian")
    return RadarSFDPipeline(vae, unet, make_ddim({"prediction_type": "sample"}), cfg)


def _time(fn, warmup: int, repeats: int) -> float:
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1000.0 * statistics.median(ts)


@torch.no_grad()
def bench_config(pipe, radar: np.ndarray, steps: int, k: int, warmup: int, repeats: int) -> dict:
    from radarsfd_core.model.models.conditioning import decode_latent, denoise, radar_latent

    fmt = torch.channels_last if pipe.channels_last else torch.contiguous_format
    cfg = pipe.config
    res: dict[str, float] = {}
    x_in, _ = pipe.check_inputs(radar)
    x_in = x_in.contiguous(memory_format=fmt)
    res["check_inputs"] = _time(lambda: pipe.check_inputs(radar), warmup, repeats)
    with pipe._autocast():
        res["encode_radar"] = _time(lambda: radar_latent(pipe.vae, x_in, cfg.alignment, encoder=pipe.radar_encoder),
                                    warmup, repeats)
        rz = radar_latent(pipe.vae, x_in, cfg.alignment, encoder=pipe.radar_encoder).float().repeat_interleave(k, 0)
        x = torch.randn(k, 4, 32, 64).contiguous(memory_format=fmt)
        t = torch.tensor(999)
        res["unet_step"] = _time(lambda: denoise(pipe.unet, x, t, rz, None), warmup, repeats)
        res["denoise_total"] = res["unet_step"] * steps
        res["decode"] = _time(lambda: decode_latent(pipe.vae, x, pipe.decoder), warmup, repeats)
    bev = pipe(radar, steps=steps, samples=k, seed=0).bev
    res["points"] = _time(lambda: pipe.points(bev), warmup, repeats)

    def e2e():
        out = pipe(radar, steps=steps, samples=k, seed=0)
        pipe.points(out.bev)

    tracemalloc.start()
    res["end_to_end"] = _time(e2e, warmup, repeats)
    res["tracemalloc_peak_mb"] = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    res["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return res


def bench_onnxruntime(pipeline_dir: str, radar: np.ndarray, steps: int, k: int, warmup: int, repeats: int,
                      threads: int) -> dict:
    """The ONNX Runtime backend: per-graph stage times and the backend's end-to-end call."""
    from radarsfd_core.model.backends.onnxruntime_backend import OnnxRuntimeBackend
    from radarsfd_core.radar.geometry import polar_image_to_points, polar_uint8

    backend = OnnxRuntimeBackend(pipeline_dir, threads=threads)
    x_in = (radar.astype(np.float32) / 255.0)[None, None]
    res: dict[str, float] = {"check_inputs": float("nan")}
    enc = backend.session("encode")
    res["encode_radar"] = _time(lambda: enc.run(None, {"radar": x_in}), warmup, repeats)
    rz = np.repeat(enc.run(None, {"radar": x_in})[0], k, axis=0)
    x = np.random.default_rng(0).standard_normal((k, 4, 32, 64)).astype(np.float32)
    t = np.full((k,), 999, np.int64)
    unet = backend.session("unet_step")
    res["unet_step"] = _time(lambda: unet.run(None, {"radar_z": rz, "sample": x, "timestep": t}), warmup, repeats)
    res["denoise_total"] = res["unet_step"] * steps
    dec = backend.session("decode")
    res["decode"] = _time(lambda: dec.run(None, {"latent": x}), warmup, repeats)
    thr = backend.config.point_threshold
    bev = backend(radar, steps=steps, samples=k, seed=0).bev
    res["points"] = _time(lambda: polar_image_to_points(polar_uint8(bev, thr), 127), warmup, repeats)
    res["end_to_end"] = _time(lambda: polar_image_to_points(
        polar_uint8(backend(radar, steps=steps, samples=k, seed=0).bev, thr), 127), warmup, repeats)
    res["tracemalloc_peak_mb"] = float("nan")
    res["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pipeline", default=None, help="RadarSFDPipeline dir (default: random shipped architecture)")
    ap.add_argument("--alignment", default="resize_latent", choices=["resize_latent", "resize_bev"])
    ap.add_argument("--unet-preset", default="cpu_small")
    ap.add_argument("--ae-preset", default="bev_cpu")
    ap.add_argument("--steps", type=int, nargs="+", default=[1, 4])
    ap.add_argument("--samples", type=int, nargs="+", default=[1, 4])
    ap.add_argument("--dtypes", nargs="+", default=["float32", "bfloat16"])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--backends", nargs="+", default=["torch"], choices=["torch", "onnxruntime"],
                    help="onnxruntime needs --pipeline with exported graphs")
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--json", default=None, help="write results here")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from radarsfd_core.model.pipelines import RadarSFDPipeline

    radar = np.random.default_rng(0).integers(0, 256, (256, 64), dtype=np.uint8)
    rows = []
    if "onnxruntime" in args.backends:
        if not args.pipeline:
            ap.error("--backends onnxruntime needs --pipeline DIR with exported graphs (radarsfd export DIR)")
        for steps in args.steps:
            for k in args.samples:
                r = bench_onnxruntime(args.pipeline, radar, steps, k, args.warmup, args.repeats, args.threads)
                rows.append(dict(backend="onnxruntime", dtype="float32", steps=steps, samples=k, **r))
                print(f"onnxruntime float32 steps={steps:<3d} K={k:<2d} " + " ".join(
                    f"{name}={r[name]:.1f}" for name in ("encode_radar", "unet_step", "decode", "points", "end_to_end")),
                    flush=True)
    for dtype in args.dtypes if "torch" in args.backends else []:
        if args.pipeline:
            pipe = RadarSFDPipeline.from_pretrained(args.pipeline, dtype=dtype)
        else:
            pipe = build_shipped_pipeline(args.alignment, args.unet_preset, args.ae_preset).to(dtype=dtype)
        for steps in args.steps:
            for k in args.samples:
                r = bench_config(pipe, radar, steps, k, args.warmup, args.repeats)
                rows.append(dict(backend="torch", dtype=dtype, steps=steps, samples=k, **r))
                print(f"{dtype:9s} steps={steps:<3d} K={k:<2d} " + " ".join(
                    f"{name}={r[name]:.1f}" for name in ("encode_radar", "unet_step", "decode", "points", "end_to_end")),
                    flush=True)
    from radarsfd_core.model.precision import cpu_model_name

    if "torch" not in args.backends:
        pipe = RadarSFDPipeline.from_pretrained(args.pipeline)
    n_params = {name: sum(p.numel() for p in m.parameters()) for name, m in pipe.components.items()}
    meta = dict(pipeline=args.pipeline or f"random {args.ae_preset}+{args.unet_preset}", alignment=pipe.config.alignment,
                threads=args.threads, torch=torch.__version__, cpu=cpu_model_name(),
                params=n_params, repeats=args.repeats, unit="ms")
    header = ["backend", "dtype", "steps", "samples", "check_inputs", "encode_radar", "unet_step", "denoise_total", "decode",
              "points", "end_to_end", "peak_rss_mb"]
    print("\n| " + " | ".join(header) + " |\n|" + "---|" * len(header))
    for r in rows:
        print("| " + " | ".join(f"{r[h]:.1f}" if isinstance(r[h], float) else str(r[h]) for h in header) + " |")
    print(json.dumps(meta))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(dict(meta=meta, results=rows), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
