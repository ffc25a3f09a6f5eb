"""End-to-end latency on this CPU: raw ADC -> BEV -> model -> points + occupancy, torch vs the compiled backend.

    .venv/bin/python benchmarks/bench_end_to_end.py --out docs/results/bench_end_to_end.json [--model DIR]
        [--frames 60] [--threads 2] [--radarhd-frames 10]

One run reports:

- the machine: CPU model, the flags that decide precision (``avx512f``, ``avx512_bf16``,
  ``amx_bf16``...), thread count, load average before and after (other jobs share the cores);
- torch eager float32 (``FrameProcessor(backend="torch", dtype="float32")``) and the default
  ``FrameProcessor()`` (``backend auto``, ``dtype auto``: the compiled ONNX Runtime graph at the
  auto precision), over the same simulated raw frames (corridor scene, RadarHD AWR1843 config),
  frame by frame interleaved so both see the same contention; median / p95 per stage
  (preprocess / model / post-processing / total) after warm-up frames;
- where ``auto`` resolves to bfloat16 (native bf16 CPUs), torch eager at that precision as well;
- the compiled default with K = 4, with 4 DDIM steps, and with 2 steps x K = 4 (the accuracy setting);
- the ONNX Runtime graph per stage: radar encode, U-Net, decode (the multi-step graphs, one call each);
- RadarHD's 17.5 M-parameter network (rebuilt, random weights, ``benchmarks/radarhd_net.py``) in
  float32 on one 41-frame stack, alternating with frames of the compiled default (the ratio is
  taken within that loop);
- the issue's bars: compiled >= 3x faster than torch eager fp32, >= 25x faster than RadarHD's
  network, <= 50 ms median end to end.

``--compare-model DIR`` adds a second model's compiled default to the interleaved main loop (and its
ONNX Runtime stages), so two model directories (e.g. one with a cheaper ``decoder/``) are compared
under the same contention; ``--compiled-only`` skips torch eager, K = 4, 4 steps and RadarHD's network.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from radarhd_net import HISTORY_FRAMES, RadarHDNet  # noqa: E402

from radarsfd_core.frame_processing import FrameProcessor, FrameTimings  # noqa: E402
from radarsfd_core.model.precision import NATIVE_BF16_FLAGS, auto_precision, cpu_flags, cpu_model_name  # noqa: E402
from radarsfd_core.radar.config import default_radar_config  # noqa: E402
from radarsfd_core.sim.recording import simulate_frames  # noqa: E402
from radarsfd_core.sim.scenes import generate_scene  # noqa: E402
from radarsfd_core.sim.trajectory import make_trajectory  # noqa: E402

WARMUP = 3
#: flags worth printing: vector width and the native-bf16 ones that decide ``auto`` precision
REPORTED_FLAGS = ("avx2", "fma", "avx512f", "avx512_vnni", *sorted(NATIVE_BF16_FLAGS), "amx_tile", "amx_int8")
STAGES = ("preprocess", "inference", "postprocess", "total")
#: the compiled default's other sampling settings, report key -> (steps, K); 2 x 4 is the accuracy
#: setting (docs/training.md section 17)
OTHER_SETTINGS = {"compiled_1step_k4": (1, 4), "compiled_4step_k1": (4, 1), "compiled_2step_k4": (2, 4)}


def _stats(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {"median_ms": float(np.median(a)), "p95_ms": float(np.percentile(a, 95)), "mean_ms": float(a.mean()),
            "n": int(a.size)}


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _record(times: dict[str, list[float]], t: FrameTimings) -> None:
    """Append one frame's stage timings to ``times``, keyed by :data:`STAGES`."""
    for stage, value in zip(STAGES, (t.preprocess_ms, t.inference_ms, t.postprocess_ms, t.total_ms)):
        times[stage].append(value)


def bench_interleaved(procs: dict[str, FrameProcessor], cubes: list[np.ndarray]) -> dict[str, dict]:
    """process_adc of every processor on each cube in turn (same contention for all), per stage."""
    times = {name: {s: [] for s in STAGES} for name in procs}
    for i, cube in enumerate(cubes):
        for name, proc in procs.items():
            t = proc.process_adc(cube).timings
            if i >= WARMUP:
                _record(times[name], t)
    return {name: {s: _stats(v) for s, v in stages.items()} for name, stages in times.items()}


def bench_paced(proc: FrameProcessor, cubes: list[np.ndarray], rate_hz: float) -> dict[str, dict]:
    """process_adc with the frames spaced at ``rate_hz``, as a driver delivers them (the back-to-back loop
    keeps the cores and ONNX Runtime's threads awake; a frame after an idle gap pays their wake-up)."""
    times: dict[str, list[float]] = {s: [] for s in STAGES}
    next_slot = time.monotonic()
    for i, cube in enumerate(cubes):
        time.sleep(max(0.0, next_slot - time.monotonic()))
        next_slot = time.monotonic() + 1.0 / rate_hz
        t = proc.process_adc(cube).timings
        if i >= WARMUP:
            _record(times, t)
    return {stage: _stats(v) for stage, v in times.items()}


def _stage_calls(proc: FrameProcessor, cube: np.ndarray) -> dict:
    backend = proc.backend
    radar = (proc.process_adc(cube).radar_bev.astype(np.float32) / 255.0)[None, None]  # [1,1,256,64]
    (radar_z,) = backend.session("encode").run(None, {"radar": radar})
    x = np.zeros((1, 4, 32, 64), np.float32)
    return {
        "encode": lambda: backend.session("encode").run(None, {"radar": radar}),
        "unet": lambda: backend.session("unet_step").run(None, {"radar_z": radar_z, "sample": x,
                                                                 "timestep": np.array([999], np.int64)}),
        "decode": lambda: backend.session("decode").run(None, {"latent": x}),
        "single_step_graph": lambda: backend.session("single_step").run(None, {"radar": radar, "noise": x[:, None]}),
    }


def bench_ort_stages(proc: FrameProcessor, cubes: list[np.ndarray], repeats: int) -> dict[str, dict]:
    """The compiled path split into its graphs: encode, one U-Net step, decode (K = 1)."""
    return bench_ort_stages_interleaved({"one": proc}, cubes, repeats)["one"]


def bench_ort_stages_interleaved(procs: dict[str, FrameProcessor], cubes: list[np.ndarray],
                                 repeats: int) -> dict[str, dict[str, dict]]:
    """:func:`bench_ort_stages` of several processors, each stage's calls alternating between them."""
    calls = {name: _stage_calls(proc, cubes[0]) for name, proc in procs.items()}
    out: dict[str, dict[str, dict]] = {name: {} for name in procs}
    for stage in next(iter(calls.values())):
        ts: dict[str, list[float]] = {name: [] for name in procs}
        for i in range(WARMUP + repeats):
            for name in procs:
                t0 = time.perf_counter()
                calls[name][stage]()
                if i >= WARMUP:
                    ts[name].append((time.perf_counter() - t0) * 1e3)
        for name in procs:
            out[name][stage] = _stats(ts[name])
    return out


def bench_radarhd(frames: int, compiled: FrameProcessor, cubes: list[np.ndarray]) -> dict[str, object]:
    """RadarHD's network in float32 on one 41-frame stack, alternating with the compiled default's
    end-to-end frames, so the ratio of the two is taken under the same contention."""
    net = RadarHDNet().eval().to(memory_format=torch.channels_last)
    x = torch.rand(1, HISTORY_FRAMES, 256, 64).contiguous(memory_format=torch.channels_last)
    times, ours = [], []
    with torch.no_grad():
        for i in range(WARMUP + frames):
            t0 = time.perf_counter()
            net(x)
            t_net = (time.perf_counter() - t0) * 1e3
            t_ours = compiled.process_adc(cubes[i % len(cubes)]).timings.total_ms
            if i >= WARMUP:
                times.append(t_net)
                ours.append(t_ours)
    return _stats(times) | {"parameters_M": sum(p.numel() for p in net.parameters()) / 1e6,
                            "compiled_default_same_loop": _stats(ours)}


def _line(name: str, s: dict) -> str:
    return (f"{name:34s} total median {s['total']['median_ms']:7.1f} ms  p95 {s['total']['p95_ms']:7.1f} ms  "
            f"(pre {s['preprocess']['median_ms']:.1f} / model {s['inference']['median_ms']:.1f} / "
            f"post {s['postprocess']['median_ms']:.1f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=None, help="pipeline dir (default: the shipped model)")
    ap.add_argument("--frames", type=int, default=60, help="timed frames per configuration (after warm-up)")
    ap.add_argument("--threads", type=int, default=2, help="torch and ONNX Runtime intra-op threads")
    ap.add_argument("--radarhd-frames", type=int, default=10)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--compare-model", default=None, help="a second pipeline dir, its compiled default interleaved")
    ap.add_argument("--compiled-only", action="store_true",
                    help="only the compiled default(s): no torch eager, K = 4, 4 steps or RadarHD network")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    flags = cpu_flags()
    report: dict[str, object] = {
        "cpu": cpu_model_name(),
        "flags": {f: f in flags for f in REPORTED_FLAGS},
        "auto_precision": auto_precision("cpu"),
        "threads": args.threads,
        "cores_visible": os.cpu_count(),
        "load_average_before": os.getloadavg(),
        "torch": torch.__version__,
        "note": "machine shared with other jobs while measuring; medians, interleaved frames",
    }
    config = default_radar_config()
    scene = generate_scene("corridor", 0)
    frames = list(simulate_frames(scene, make_trajectory(scene, 40, seed=0), config, seed=0))
    cubes = [frames[i % len(frames)].cube for i in range(args.frames + WARMUP)]

    compiled = FrameProcessor(args.model, config, torch_threads=args.threads)  # the defaults: backend auto, dtype auto
    procs = {} if args.compiled_only else {
        "torch_eager_fp32": FrameProcessor(args.model, config, backend="torch", dtype="float32",
                                           torch_threads=args.threads)}
    procs["compiled_default"] = compiled
    if args.compare_model:
        procs["compiled_compare"] = FrameProcessor(args.compare_model, config, torch_threads=args.threads)
        report["compare_model"] = str(procs["compiled_compare"].model_dir)
    if not args.compiled_only and (compiled.precision == "bfloat16" or report["auto_precision"] == "bfloat16"):
        procs["torch_eager_auto_precision"] = FrameProcessor(args.model, config, backend="torch", dtype="auto",
                                                             torch_threads=args.threads)
    report["model"] = str(compiled.model_dir)
    report["backends"] = {name: {"backend": p.backend.name, "precision": p.precision, "device": p.backend.device,
                                 "fallback_reason": p.backend.fallback_reason} for name, p in procs.items()}
    report["default_1step_k1"] = bench_interleaved(procs, cubes)
    report["peak_rss_mb_after_default"] = _peak_rss_mb()
    if args.compare_model and compiled.backend.name == procs["compiled_compare"].backend.name == "onnxruntime":
        # both models' graphs stage by stage, calls alternating (same contention)
        both = bench_ort_stages_interleaved({"default": compiled, "compare": procs["compiled_compare"]}, cubes,
                                            max(10, args.frames // 2))
        report["onnxruntime_stages_compare"] = both["compare"]
        report["onnxruntime_stages_default_same_loop"] = both["default"]
    if args.compiled_only:
        if compiled.backend.name == "onnxruntime":
            report["onnxruntime_stages"] = report.get("onnxruntime_stages_default_same_loop") or \
                bench_ort_stages(compiled, cubes, max(10, args.frames // 2))
        report["load_average_after"] = os.getloadavg()
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=2) + "\n")
        for name, s in report["default_1step_k1"].items():
            print(_line(name + " (1 step, K=1)", s))
        for key in ("onnxruntime_stages", "onnxruntime_stages_compare"):
            for name, s in report.get(key, {}).items():
                print(f"{key:28s} {name:16s} median {s['median_ms']:7.1f} ms  p95 {s['p95_ms']:7.1f} ms")
        print(f"load average before {report['load_average_before']} after {report['load_average_after']} -> {args.out}")
        return
    few = cubes[: WARMUP + max(10, args.frames // 4)]
    for key, (steps, k) in OTHER_SETTINGS.items():
        compiled.update(steps=steps, samples=k)
        report[key] = bench_interleaved({"compiled": compiled}, few)["compiled"]
    compiled.update(steps=1, samples=1)
    radar_rate_hz = 1.0 / config.frame_period_s
    report["compiled_default_paced"] = {f"{rate:g} Hz": bench_paced(compiled, few, rate)
                                        for rate in (radar_rate_hz, 4.0)}
    if compiled.backend.name == "onnxruntime":
        report["onnxruntime_stages"] = bench_ort_stages(compiled, cubes, max(10, args.frames // 2))
    report["radarhd_net_fp32"] = bench_radarhd(args.radarhd_frames, compiled, cubes)
    report["load_average_after"] = os.getloadavg()
    report["peak_rss_mb"] = _peak_rss_mb()

    main_runs = report["default_1step_k1"]
    comp = main_runs["compiled_default"]["total"]["median_ms"]
    eager = main_runs["torch_eager_fp32"]["total"]["median_ms"]
    comp_model = main_runs["compiled_default"]["inference"]["median_ms"]
    radarhd = report["radarhd_net_fp32"]["median_ms"]
    report["bars"] = {
        "speedup_vs_torch_eager_fp32_end_to_end": eager / comp,
        "speedup_vs_torch_eager_fp32_model": main_runs["torch_eager_fp32"]["inference"]["median_ms"] / comp_model,
        "speedup_vs_radarhd_net_fp32_end_to_end": radarhd / report["radarhd_net_fp32"]["compiled_default_same_loop"]["median_ms"],
        "end_to_end_median_ms": comp,
        "pass_3x": eager / comp >= 3.0,
        "pass_25x_radarhd": radarhd / report["radarhd_net_fp32"]["compiled_default_same_loop"]["median_ms"] >= 25.0,
        "pass_50ms": comp <= 50.0,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")

    print(f"cpu {report['cpu']}; flags " + " ".join(f"{f}={'yes' if v else 'no'}" for f, v in report["flags"].items()))
    print(f"threads {args.threads} of {os.cpu_count()} visible; load average before {report['load_average_before']} "
          f"after {report['load_average_after']} (shared machine)")
    for name, p in report["backends"].items():
        print(f"{name:34s} backend {p['backend']}, precision {p['precision']}, device {p['device']}")
    for name, s in main_runs.items():
        print(_line(name + " (1 step, K=1)", s))
    for key, (steps, k) in OTHER_SETTINGS.items():
        print(_line(f"compiled_default ({steps} step{'s' if steps > 1 else ''}, K={k})", report[key]))
    for rate, stats in report["compiled_default_paced"].items():
        print(_line(f"compiled_default paced at {rate}", stats))
    for name, s in report.get("onnxruntime_stages", {}).items():
        print(f"onnxruntime graph {name:16s} median {s['median_ms']:7.1f} ms  p95 {s['p95_ms']:7.1f} ms")
    print(f"{'radarhd_net_fp32':34s} median {radarhd:7.1f} ms  p95 {report['radarhd_net_fp32']['p95_ms']:7.1f} ms")
    b = report["bars"]
    print(f"bars: {b['speedup_vs_torch_eager_fp32_end_to_end']:.2f}x vs torch eager fp32 (>= 3: {b['pass_3x']}), "
          f"{b['speedup_vs_radarhd_net_fp32_end_to_end']:.1f}x vs RadarHD (>= 25: {b['pass_25x_radarhd']}), "
          f"{comp:.1f} ms end to end (<= 50: {b['pass_50ms']})")
    print(f"peak RSS {report['peak_rss_mb']:.0f} MB -> {args.out}")


if __name__ == "__main__":
    main()
