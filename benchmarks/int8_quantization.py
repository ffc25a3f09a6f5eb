"""Does ONNX Runtime static int8 quantisation of the single-step graph keep validation accuracy?

    .venv/bin/python benchmarks/int8_quantization.py --out docs/results/int8_quantization.json [--model DIR]
        [--every 20] [--calibration-frames 64] [--threads 2]

The model's ``single_step.onnx`` is quantised with ``onnxruntime.quantization.quantize_static``
(after ORT's ``quant_pre_process``; QDQ format, per-channel int8 weights, uint8 activations,
MinMax calibration) on radar frames of
the *training* trajectories, then both graphs densify the *validation* trajectories of the
training split (``train_val_trajectories``: 119, 126, 128, 133; never the test split) and are
scored with the RadarHD protocol at the model's point threshold. The int8 graph is acceptable
only if its mean Chamfer distance is within +0.005 m of float32's (issue 11). Also times both
graphs (median, same process, interleaved). The quantised graph is written to a temporary
directory; it is not shipped unless it passes.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from radarsfd_core.defaults import default_model_dir
from radarsfd_core.eval.metrics import score_polar_pair, summarize
from radarsfd_core.io.datasets.radarhd import default_radarhd_root, list_pairs, load_png, train_val_trajectories
from radarsfd_core.model.backends.graphs import GRAPH_FILES, verify_graphs
from radarsfd_core.model.pipelines.radarsfd_pipeline import load_pipeline_config
from radarsfd_core.model.precision import cpu_model_name
from radarsfd_core.radar.geometry import polar_uint8

#: the issue's acceptance margin on validation mean CD, metres
CD_MARGIN_M = 0.005


def _radar(path: Path) -> np.ndarray:
    return (load_png(path, (256, 64)).astype(np.float32) / 255.0)[None, None]  # [1,1,256,64]


def _session(path: Path, threads: int):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


def quantize(graph: Path, out: Path, calibration: list[np.ndarray]) -> Path:
    """QDQ static int8 quantisation of ``graph`` calibrated on ``calibration`` radar frames."""
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static

    class Reader(CalibrationDataReader):
        def __init__(self):
            self._it = iter(calibration)

        def get_next(self):
            radar = next(self._it, None)
            return None if radar is None else {"radar": radar, "noise": np.zeros((1, 1, 4, 32, 64), np.float32)}

    from onnxruntime.quantization.shape_inference import quant_pre_process

    # ORT's recommended pre-processing (shape inference + graph optimisation); without it the
    # quantised upsampler convolutions get wrong channel counts
    prepared = out.with_name("prepared.onnx")
    quant_pre_process(str(graph), str(prepared), skip_symbolic_shape=False)
    quantize_static(str(prepared), str(out), Reader(), quant_format=QuantFormat.QDQ, per_channel=True,
                    weight_type=QuantType.QInt8, activation_type=QuantType.QUInt8)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, default=None)
    ap.add_argument("--radarhd", type=Path, default=None)
    ap.add_argument("--every", type=int, default=20, help="validation frames whose index is divisible by N")
    ap.add_argument("--calibration-frames", type=int, default=64)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    model_dir = args.model or default_model_dir()
    root = args.radarhd or default_radarhd_root()
    manifest = verify_graphs(model_dir)
    threshold = load_pipeline_config(model_dir).point_threshold
    train_trajs, val_trajs = train_val_trajectories(root)
    train_pairs = list_pairs(root, "train", trajs=train_trajs)
    calib_idx = np.linspace(0, len(train_pairs) - 1, args.calibration_frames).astype(int)
    calibration = [_radar(train_pairs[i].radar_path) for i in calib_idx]
    val_pairs = list_pairs(root, "train", trajs=val_trajs, every=args.every)

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        int8_path = quantize(manifest.graphs["single_step"], Path(tmp) / "single_step_int8.onnx", calibration)
        quant_s = time.perf_counter() - t0
        int8_bytes = int8_path.stat().st_size
        sessions = {"float32": _session(manifest.graphs["single_step"], args.threads),
                    "int8": _session(int8_path, args.threads)}
        scores: dict[str, list] = {name: [] for name in sessions}
        times: dict[str, list[float]] = {name: [] for name in sessions}
        noise = np.zeros((1, 1, 4, 32, 64), np.float32)
        for pair in val_pairs:
            radar = _radar(pair.radar_path)
            lidar = load_png(pair.lidar_path)
            for name, sess in sessions.items():
                t = time.perf_counter()
                bev = sess.run(None, {"radar": radar, "noise": noise})[0][0]
                times[name].append((time.perf_counter() - t) * 1e3)
                scores[name].append(score_polar_pair(polar_uint8(bev, threshold), lidar))
    summary = {name: summarize(s) for name, s in scores.items()}
    delta = summary["int8"]["cd_mean"] - summary["float32"]["cd_mean"]
    report = {
        "model": str(model_dir),
        "cpu": cpu_model_name(),
        "threads": args.threads,
        "load_average": os.getloadavg(),
        "note": "machine shared with other jobs while measuring; medians",
        "graph": GRAPH_FILES["single_step"],
        "quantisation": "onnxruntime quantize_static, QDQ, per-channel int8 weights, uint8 activations, MinMax",
        "calibration": {"frames": len(calibration), "trajectories": "training (not validation)"},
        "validation": {"trajectories": val_trajs, "every": args.every, "frames": len(val_pairs),
                       "threshold": threshold},
        "summary": summary,
        "cd_mean_delta_m": delta,
        "accepted": bool(delta <= CD_MARGIN_M),
        "median_ms": {name: float(np.median(t)) for name, t in times.items()},
        "int8_graph_bytes": int8_bytes,
        "quantisation_s": quant_s,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    for name in sessions:
        s = summary[name]
        print(f"{name:8s} CD mean {s['cd_mean']:.4f} m  median {s['cd_median']:.4f} m  MHD mean {s['mhd_mean']:.4f} m  "
              f"graph median {report['median_ms'][name]:.1f} ms")
    print(f"int8 - float32 CD mean: {delta:+.4f} m (accepted if <= +{CD_MARGIN_M} m): "
          f"{'accepted' if report['accepted'] else 'rejected'}; {len(val_pairs)} validation frames of {val_trajs} -> {args.out}")


if __name__ == "__main__":
    main()
