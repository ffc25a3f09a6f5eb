"""End-to-end latency of the shipped model on this CPU: raw ADC -> BEV -> model -> points + occupancy.

    python benchmarks/bench_end_to_end.py --out docs/bench_end_to_end.json [--model DIR] [--frames 120]
        [--threads 2] [--dtype bfloat16]

Simulated raw frames (corridor scene, RadarHD AWR1843 config) go through ``FrameProcessor.process_adc``
— the node's own per-frame code — with the model's default settings (1 step, K = 1), then with
K = 4 and with 4 DDIM steps. Reports median / p95 per stage over ``--frames`` frames (after 5
warm-up frames) and peak resident memory. In the same run, RadarHD's 17.5 M-parameter network
(rebuilt, random weights, ``benchmarks/radarhd_net.py``) is timed on 41 stacked BEVs, bf16 and fp32.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from radarhd_net import HISTORY_FRAMES, RadarHDNet  # noqa: E402

from radarsfd_core.frame_processing import FrameProcessor  # noqa: E402
from radarsfd_core.radar.config import default_radar_config  # noqa: E402
from radarsfd_core.sim.recording import simulate_frames  # noqa: E402
from radarsfd_core.sim.scenes import generate_scene  # noqa: E402
from radarsfd_core.sim.trajectory import make_trajectory  # noqa: E402

WARMUP = 5


def _stats(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {"median_ms": float(np.median(a)), "p95_ms": float(np.percentile(a, 95)), "mean_ms": float(a.mean())}


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def bench_processor(proc: FrameProcessor, cubes: list[np.ndarray]) -> dict[str, object]:
    """Time process_adc over the cubes (cycled), stage by stage."""
    for cube in cubes[:WARMUP]:
        proc.process_adc(cube)
    stages: dict[str, list[float]] = {"preprocess": [], "inference": [], "postprocess": [], "total": []}
    for cube in cubes[WARMUP:]:
        t = proc.process_adc(cube).timings
        stages["preprocess"].append(t.preprocess_ms)
        stages["inference"].append(t.inference_ms)
        stages["postprocess"].append(t.postprocess_ms)
        stages["total"].append(t.total_ms)
    return {name: _stats(v) for name, v in stages.items()} | {"frames": len(cubes) - WARMUP}


def bench_radarhd(frames: int, dtype: str) -> dict[str, float]:
    """RadarHD's network on one 41-frame stack, like our model on one frame."""
    net = RadarHDNet().eval().to(memory_format=torch.channels_last)
    x = torch.rand(1, HISTORY_FRAMES, 256, 64).contiguous(memory_format=torch.channels_last)
    ctx = torch.autocast("cpu", dtype=torch.bfloat16) if dtype == "bfloat16" else torch.autocast("cpu", enabled=False)
    times = []
    with torch.no_grad(), ctx:
        for i in range(WARMUP + frames):
            t0 = time.perf_counter()
            net(x)
            if i >= WARMUP:
                times.append((time.perf_counter() - t0) * 1e3)
    return _stats(times) | {"parameters_M": sum(p.numel() for p in net.parameters()) / 1e6}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=None, help="pipeline dir (default: the shipped model)")
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--dtype", default="bfloat16", choices=("float32", "bfloat16"))
    ap.add_argument("--radarhd-frames", type=int, default=30)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    config = default_radar_config()
    scene = generate_scene("corridor", 0)
    n = min(args.frames + WARMUP, 40)  # simulate 40 distinct frames, cycle them
    frames = list(simulate_frames(scene, make_trajectory(scene, n, seed=0), config, seed=0))
    cubes = [frames[i % len(frames)].cube for i in range(args.frames + WARMUP)]

    report: dict[str, object] = {"threads": args.threads, "dtype": args.dtype, "torch": torch.__version__}
    proc = FrameProcessor(args.model, config, dtype=args.dtype, torch_threads=args.threads)
    report["model"] = str(proc.model_dir)
    report["default_1step_k1"] = bench_processor(proc, cubes)
    report["peak_rss_mb_after_default"] = _peak_rss_mb()
    proc.update(samples=4)
    report["1step_k4"] = bench_processor(proc, cubes[: WARMUP + max(20, args.frames // 4)])
    proc.update(samples=1, steps=4)
    report["4step_k1"] = bench_processor(proc, cubes[: WARMUP + max(20, args.frames // 4)])
    report["peak_rss_mb"] = _peak_rss_mb()
    report["radarhd_net_bf16"] = bench_radarhd(args.radarhd_frames, "bfloat16")
    report["radarhd_net_fp32"] = bench_radarhd(max(10, args.radarhd_frames // 3), "float32")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    for key in ("default_1step_k1", "1step_k4", "4step_k1"):
        s = report[key]
        print(f"{key:18s} total median {s['total']['median_ms']:7.1f} ms  p95 {s['total']['p95_ms']:7.1f} ms  "
              f"(pre {s['preprocess']['median_ms']:.1f} / model {s['inference']['median_ms']:.1f} / post {s['postprocess']['median_ms']:.1f})")
    for key in ("radarhd_net_bf16", "radarhd_net_fp32"):
        print(f"{key:18s} median {report[key]['median_ms']:7.1f} ms  p95 {report[key]['p95_ms']:7.1f} ms")
    print(f"peak RSS {report['peak_rss_mb']:.0f} MB -> {args.out}")


if __name__ == "__main__":
    main()
