"""The main job on one machine, no robot and no dataset download: ``radarsfd demo --out DIR``.

Part 1, real radar (what the product is worth). Every frame of the RadarHD sample shipped with the
package (:mod:`.real_sample`: 100 consecutive real frames, 20 of them with RadarHD's published
prediction) goes through :meth:`FrameProcessor.densify_bev`, the node's heatmap-input path, and is
scored with the RadarHD protocol (:mod:`.metrics`) next to RadarHD's 41-frame predictions, the
radar input itself as points and CA-CFAR on the radar image (:func:`radar.cfar.cfar_from_bev`).
Two tables: the frames RadarHD has a prediction for (all four methods on the same frames), and all
sample frames (the three single-frame methods).

Part 2, simulated plumbing (that the pipes connect, not how well the model does). A short
simulated scene as a ROS 2 bag of raw ADC frames goes through :meth:`FrameProcessor.process_adc`,
the node's raw-ADC path (:func:`.replay.replay_bag`), into a bag of the node's output topics. The
model never saw simulated frames, so its scores there say nothing about the product: they stay in
that run's ``metrics.json`` for debugging and are not reported.

Latency is the median over the sample's frames after :data:`WARMUP_FRAMES` untimed frames, with
the backend and precision the processor runs.

Outputs::

    DIR/real_sample/metrics.json  per_frame.csv  cdf.png   frames with a RadarHD prediction, 4 methods
    DIR/real_sample/all_frames/   metrics.json  per_frame.csv  cdf.png   every sample frame, 3 methods
    DIR/real_sample/frames.png    picture grid: radar input, CFAR, RadarHD, RadarSFD, lidar
    DIR/simulated/input_bag/      simulated raw ADC + lidar (rosbag2, mcap)
    DIR/simulated/output_bag/     /radarsfd/points, /radarsfd/occupancy, /radarsfd/scan, /radarsfd/bev
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Callable, Mapping, NamedTuple

import numpy as np
from tqdm import tqdm

from radarsfd_core.errors import DatasetError
from radarsfd_core.eval.evaluate import EvaluationResult, FrameId, write_evaluation_outputs
from radarsfd_core.eval.metrics import FrameScore, score_polar_pair, summarize
from radarsfd_core.eval.real_sample import SAMPLE_RULE, sample_pairs, shipped_sample_root
from radarsfd_core.eval.plots import plot_frame_grid
from radarsfd_core.eval.replay import latency_summary, replay_bag
from radarsfd_core.frame_processing import FrameProcessor
from radarsfd_core.io.bag_writer import NODE_OUTPUT_TOPICS
from radarsfd_core.io.datasets.radarhd import load_png, radarhd_prediction_path
from radarsfd_core.radar.cfar import cfar_from_bev
from radarsfd_core.radar.geometry import LIDAR_AZ_BINS, N_RANGE, RADAR_AZ_BINS
from radarsfd_core.run_conditions import run_conditions

__all__ = [
    "DemoResult",
    "METHOD_LABELS",
    "RealSampleResult",
    "RealSampleScores",
    "SimulatedRunResult",
    "WARMUP_FRAMES",
    "format_demo_report",
    "run_demo",
    "run_real_sample",
    "run_simulated_plumbing",
    "score_real_sample",
]

#: untimed frames before the latency is measured (first calls pay for allocation and kernel selection)
WARMUP_FRAMES = 2
#: frames of the picture grid, spread evenly over the frames RadarHD has a prediction for
GRID_FRAMES = 4
#: method -> how it is named in the tables (with what it sees)
METHOD_LABELS = {
    "radarsfd": "RadarSFD (ours), 1 frame",
    "radarhd": "RadarHD, 41 frames",
    "radar_input": "radar input, 1 frame",
    "cfar": "CA-CFAR, 1 frame",
}
_GRID_COLUMNS = ("radar_input", "cfar", "radarhd", "radarsfd", "lidar")


class RealSampleScores(NamedTuple):
    """The real sample scored frame by frame (no files written)."""

    radarhd_frames: EvaluationResult  # frames with a RadarHD prediction: radarsfd, radarhd, radar_input, cfar
    all_frames: EvaluationResult  # every sample frame: radarsfd, radar_input, cfar
    timings: list[dict[str, float]]  # FrameTimings of each timed frame (after the warm-up)
    grid_images: list[tuple[str, dict[str, np.ndarray]]]  # picture-grid panels, frames with a RadarHD prediction


class RealSampleResult(NamedTuple):
    """Part 1 of the demo: scores, latency and the files written."""

    scores: RealSampleScores
    latency_ms: dict[str, dict[str, float]]  # stage -> mean, median, p95, max (after the warm-up)
    metrics_path: Path
    all_frames_metrics_path: Path
    frames_path: Path


class SimulatedRunResult(NamedTuple):
    """Part 2 of the demo: what went through the raw-ADC path (scores deliberately left out)."""

    frames: int
    simulate_seconds: float
    input_bag: Path
    output_bag: Path
    messages: dict[str, int]  # output topic -> messages read back from the output bag
    latency_ms: dict[str, dict[str, float]]


class DemoResult(NamedTuple):
    """Everything :func:`format_demo_report` prints."""

    model: str
    steps: int
    samples: int
    backend: str
    precision: str
    threads: int
    real: RealSampleResult
    simulated: SimulatedRunResult | None


def _backend_and_precision(processor: FrameProcessor) -> tuple[str, str]:
    """What the processor runs on: its ``backend`` / ``precision`` attributes where it has them."""
    backend = getattr(processor, "backend", None)
    precision = getattr(processor, "precision", None)
    if precision is None:
        autocast = getattr(processor.pipeline, "autocast_dtype", None)
        precision = "float32" if autocast is None else str(autocast).replace("torch.", "")
    return str(getattr(backend, "name", backend) or "torch"), str(precision)


def _summaries(frames: list[FrameId], scores: dict[str, list[FrameScore]]) -> EvaluationResult:
    return EvaluationResult(frames, scores, {name: summarize(s) for name, s in scores.items()})


def score_real_sample(
    processor: FrameProcessor,
    sample_root: str | Path | None = None,
    every: int = 1,
    warmup: int = WARMUP_FRAMES,
    progress: bool = False,
) -> RealSampleScores:
    """Score the sample in ``sample_root`` (default: the shipped one) frame by frame (module docstring).

    ``every`` keeps frame indices divisible by it, as ``radarsfd evaluate --every`` does (5: exactly
    the frames RadarHD has a prediction for).
    """
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise DatasetError(f"every: expected an integer >= 1, got {every!r}")
    root = shipped_sample_root() if sample_root is None else Path(sample_root)
    pairs = [p for p in sample_pairs(root) if p.index % every == 0]
    if not pairs:
        raise DatasetError(f"every: no sample frame index is divisible by {every}")
    first_radar = load_png(pairs[0].radar_path, (N_RANGE, RADAR_AZ_BINS))
    for _ in range(warmup):
        processor.densify_bev(first_radar)
    all_ids: list[FrameId] = []
    all_scores: dict[str, list[FrameScore]] = {"radarsfd": [], "radar_input": [], "cfar": []}
    hd_ids: list[FrameId] = []
    hd_scores: dict[str, list[FrameScore]] = {"radarsfd": [], "radarhd": [], "radar_input": [], "cfar": []}
    timings: list[dict[str, float]] = []
    grid: list[tuple[str, dict[str, np.ndarray]]] = []
    for pair in tqdm(pairs, desc="real sample", unit="frame", disable=not progress):
        radar = load_png(pair.radar_path, (N_RANGE, RADAR_AZ_BINS))
        lidar = load_png(pair.lidar_path, (N_RANGE, LIDAR_AZ_BINS))
        result = processor.densify_bev(radar)
        timings.append(result.timings._asdict())
        images = {"radarsfd": result.polar_uint8, "radar_input": radar, "cfar": cfar_from_bev(radar)}
        frame_scores = {name: score_polar_pair(img, lidar) for name, img in images.items()}
        all_ids.append(FrameId(pair.traj, pair.index))
        for name, s in frame_scores.items():
            all_scores[name].append(s)
        prediction = radarhd_prediction_path(root, pair.traj, pair.index)
        if prediction.is_file():
            images["radarhd"] = load_png(prediction, (N_RANGE, LIDAR_AZ_BINS))
            frame_scores["radarhd"] = score_polar_pair(images["radarhd"], lidar)
            hd_ids.append(FrameId(pair.traj, pair.index))
            for name in hd_scores:
                hd_scores[name].append(frame_scores[name])
            grid.append((f"{pair.traj}_{pair.index}", dict(images, lidar=lidar)))
    if not hd_ids:
        raise DatasetError(f"{root}: no RadarHD prediction for any sample frame")
    picks = np.unique(np.linspace(0, len(grid) - 1, min(GRID_FRAMES, len(grid))).round().astype(int))
    return RealSampleScores(_summaries(hd_ids, hd_scores), _summaries(all_ids, all_scores), timings,
                            [grid[i] for i in picks])


def run_real_sample(
    processor: FrameProcessor,
    out_dir: str | Path,
    sample_root: str | Path | None = None,
    every: int = 1,
    progress: bool = True,
) -> RealSampleResult:
    """Part 1: score the sample and write its metrics, per-frame CSVs, CDFs and picture grid to ``out_dir``."""
    out = Path(out_dir)
    scores = score_real_sample(processor, sample_root, every=every, progress=progress)
    latency = latency_summary(scores.timings)
    backend, precision = _backend_and_precision(processor)
    conditions = run_conditions(processor)
    all_frames_path = write_evaluation_outputs(
        out / "all_frames", scores.all_frames, extra={"sample": SAMPLE_RULE},
        title=f"RadarHD sample, all {len(scores.all_frames.frames)} frames", conditions=conditions)
    extra: dict[str, Any] = {
        "sample": SAMPLE_RULE,
        "frames_note": "the sample frames with a RadarHD prediction; every method on the same frames",
        "all_frames": {"frames": len(scores.all_frames.frames), "methods": scores.all_frames.summary},
        "model": processor.model_name,
        "settings": dict(processor.settings._asdict(), backend=backend, precision=precision),
        "every": every,
        "latency_ms": latency,
        "warmup_frames": WARMUP_FRAMES,
    }
    metrics_path = write_evaluation_outputs(
        out, scores.radarhd_frames, extra=extra,
        title=f"RadarHD sample, {len(scores.radarhd_frames.frames)} frames with a RadarHD prediction",
        conditions=conditions)
    frames_path = plot_frame_grid(scores.grid_images, out / "frames.png", columns=_GRID_COLUMNS)
    return RealSampleResult(scores, latency, metrics_path, all_frames_path, frames_path)


def _count_messages(bag: Path) -> dict[str, int]:
    """Messages per topic in a written bag, read back from its index."""
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


def run_simulated_plumbing(
    processor: FrameProcessor,
    out_dir: str | Path,
    frames: int,
    seed: int = 0,
    scene: str = "corridor",
    progress: bool = True,
) -> SimulatedRunResult:
    """Part 2: simulate ``frames`` raw ADC frames to a bag, replay them through the node's code to an output bag."""
    from radarsfd_core.sim.recording import write_simulated_bag

    out = Path(out_dir)
    input_bag, output_bag = out / "input_bag", out / "output_bag"
    summary = write_simulated_bag(input_bag, frames, seed, scene)
    replay = replay_bag(input_bag, out, processor, write_bag=output_bag, grid_frames=0, progress=progress)
    return SimulatedRunResult(len(replay.evaluation.frames), summary.seconds, input_bag, output_bag,
                              _count_messages(output_bag), replay.latency_ms)


def run_demo(
    out_dir: str | Path,
    processor_options: Mapping[str, Any] | None = None,
    *,
    sample_root: str | Path | None = None,
    every: int = 1,
    sim_frames: int = 4,
    seed: int = 0,
    scene: str = "corridor",
    progress: bool = True,
    log: Callable[[str], None] = lambda line: None,
) -> DemoResult:
    """Both parts (module docstring) with one :class:`FrameProcessor` built from ``processor_options``.

    ``sim_frames`` 0 leaves part 2 out. Refuses an ``out_dir`` that holds an earlier run
    (DatasetError); the model loads before anything is written, so a missing one fails first.
    """
    out = Path(out_dir)
    if sim_frames < 0:
        raise DatasetError(f"sim_frames: expected >= 0, got {sim_frames}")
    if isinstance(every, bool) or not isinstance(every, int) or not 1 <= every <= 100:
        raise DatasetError(f"every: expected an integer in [1, 100], got {every!r}")
    for part in ("real_sample", "simulated"):
        if (out / part).exists():
            raise DatasetError(f"--out: {out / part} exists from an earlier run; remove it or choose another --out")
    processor = FrameProcessor(**dict(processor_options or {}))
    backend, precision = _backend_and_precision(processor)
    threads = processor.settings.torch_threads
    if not threads and backend == "torch":
        import torch  # only the torch backend: the ONNX Runtime one runs without torch installed

        threads = torch.get_num_threads()
    elif not threads:
        threads = os.cpu_count() or 1  # ONNX Runtime's default: one intra-op thread per core
    s = processor.settings
    log(f"model {processor.model_name} ({s.steps} step(s) x {s.samples} sample(s)), backend {backend}, "
        f"precision {precision}, {threads} intra-op thread(s)")
    log("[1/2] real radar: the shipped RadarHD sample through FrameProcessor.densify_bev (the node's heatmap path)")
    t0 = time.perf_counter()
    real = run_real_sample(processor, out / "real_sample", sample_root, every=every, progress=progress)
    log(f"      {len(real.scores.all_frames.frames)} frames in {time.perf_counter() - t0:.0f} s")
    simulated = None
    if sim_frames:
        log(f"[2/2] SIMULATED plumbing: {sim_frames} simulated raw ADC frames -> FrameProcessor.process_adc -> output bag")
        simulated = run_simulated_plumbing(processor, out / "simulated", sim_frames, seed, scene, progress=progress)
    return DemoResult(processor.model_name, s.steps, s.samples, backend, precision, threads, real, simulated)


def _table(result: EvaluationResult) -> list[str]:
    lines = [f"  {'method':<28} {'CD mean':>8} {'CD med':>8} {'MHD mean':>9} {'MHD med':>8}"]
    for name, m in result.summary.items():
        label = METHOD_LABELS.get(name, name)
        lines.append(f"  {label:<28} {m['cd_mean']:>8.3f} {m['cd_median']:>8.3f} {m['mhd_mean']:>9.3f} {m['mhd_median']:>8.3f}")
    return lines


def format_demo_report(result: DemoResult) -> str:
    """The demo's printed report: the real-sample tables and latency, then the labelled simulated run."""
    real = result.real
    hd, scored = real.scores.radarhd_frames, real.scores.all_frames
    total, inference = real.latency_ms["total_ms"], real.latency_ms["inference_ms"]
    lines = [
        "",
        "REAL RADAR: RadarHD sample shipped with the package (real AWR1843 frames, Ouster lidar truth),",
        f"RadarHD protocol, metres; sample: {SAMPLE_RULE}.",
        "",
        f"{len(hd.frames)} frames with a RadarHD prediction (every method on the same frames):",
        *_table(hd),
        "",
        f"all {len(scored.frames)} sample frames scored:",
        *_table(scored),
        "",
        f"latency, radar BEV -> points + occupancy (FrameProcessor.densify_bev), median of {len(real.scores.timings)} "
        f"frames after {WARMUP_FRAMES} warm-up: {total['median']:.0f} ms (p95 {total['p95']:.0f}), model "
        f"{inference['median']:.0f} ms; backend {result.backend}, precision {result.precision}, "
        f"{result.threads} thread(s), {result.steps} step(s) x {result.samples} sample(s), model {result.model}",
        f"wrote {real.metrics_path}, {real.all_frames_metrics_path}, {real.frames_path}",
    ]
    sim = result.simulated
    if sim is not None:
        counts = ", ".join(f"{sim.messages.get(topic, 0)} x {topic}" for topic in NODE_OUTPUT_TOPICS.values())
        sim_total = sim.latency_ms["total_ms"]
        lines += [
            "",
            "SIMULATED PLUMBING (simulated data, not an accuracy result): raw ADC bytes in a ROS 2 bag ->",
            f"FrameProcessor.process_adc (the node's raw-ADC path) -> output bag: {sim.frames} frames, {counts}.",
            f"raw ADC -> points + occupancy median {sim_total['median']:.0f} ms. No scores shown: the model never saw "
            "simulated frames (out of distribution), so they say nothing about the product.",
            f"input bag {sim.input_bag}, output bag {sim.output_bag}",
        ]
    return "\n".join(lines)
