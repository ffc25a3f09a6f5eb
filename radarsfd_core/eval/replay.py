"""Replay a recorded bag through the node's own per-frame code and score it against the lidar.

:func:`replay_bag` reads radar frames paired with the nearest lidar scan
(:func:`radarsfd_core.io.bags.iter_radar_lidar_pairs`: ROS 1 or ROS 2 bags, the simulator's
``sensor_msgs/Image`` 16SC2 carrier and the other raw-ADC types that module reads), runs each
frame through :class:`~radarsfd_core.frame_processing.FrameProcessor` (exactly what
``densify_node`` runs), and scores three methods with the RadarHD protocol against the lidar
cropped the RadarHD way:

- ``radarsfd``     the densified BEV above the point threshold (``FrameResult.polar_uint8``);
- ``cfar``         2-D CA-CFAR on the same ADC cube (:func:`radarsfd_core.radar.cfar.cfar_bev`);
- ``radar_input``  the radar BEV the model sees (``FrameResult.radar_bev``).

Lidar ground truth (RadarHD's ``L_*.png`` recipe, whose one home is
:mod:`radarsfd_core.io.datasets.lidar_labels`): points of the paired scan with x > 0,
``|z| <= 0.3`` m and planar range ``<= 10.8`` m, in the lidar frame, rasterised onto the 256 x 512
polar grid. Like RadarHD this assumes radar and lidar share x, y and yaw (the simulator's
default mounts do; the 10 cm height offset does not enter a BEV).

Outputs in ``out_dir`` (the ``radarsfd evaluate`` schema, :func:`evaluate.write_evaluation_outputs`)::

    metrics.json    frames, methods{radarsfd,cfar,radar_input}{cd_*, mhd_*}, latency_ms{stage}{...},
                    settings, bag, model, frames_skipped
    per_frame.csv   traj (= bag name), index (= paired-frame index), method, cd, mhd, n_pred, n_gt
    cdf.png         per-frame CD / MHD distributions
    frames.png      a grid of sample frames: radar input, CFAR, RadarSFD, lidar truth (metres)

and with ``write_bag`` a ROS 2 bag of the node's output topics, stamped with the input stamps
(:class:`radarsfd_core.io.bag_writer.NodeOutputBagWriter`): ``/radarsfd/points``,
``/radarsfd/occupancy``, ``/radarsfd/scan`` (the node's LaserScan: the frame's field of view,
``range_min`` the first range the bag's radar config keeps, ``scan_time`` its frame period) and
``/radarsfd/bev``.
"""

from __future__ import annotations

from pathlib import Path
from contextlib import nullcontext
from typing import NamedTuple

import numpy as np

from radarsfd_core.errors import BagError
from radarsfd_core.eval.evaluate import EvaluationResult, FrameId, write_evaluation_outputs
from radarsfd_core.eval.metrics import FrameScore, score_polar_pair, summarize
from radarsfd_core.eval.plots import plot_frame_grid
from radarsfd_core.frame_processing import FrameProcessor
from radarsfd_core.io.bag_writer import NodeOutputBagWriter, Storage
from radarsfd_core.io.bags import bag_typestore, iter_radar_lidar_pairs
from radarsfd_core.io.datasets.lidar_labels import LIDAR_Z_LIMIT_M, crop_lidar_radarhd, lidar_polar_image
from radarsfd_core.radar.cfar import cfar_bev
from radarsfd_core.radar.scan import first_kept_range_m, scan_from_polar
from radarsfd_core.run_conditions import run_conditions

__all__ = [
    "LIDAR_Z_LIMIT_M",
    "METHODS",
    "WARMUP_FRAMES",
    "ReplayResult",
    "crop_lidar_radarhd",
    "format_replay_report",
    "latency_summary",
    "lidar_polar_image",
    "replay_bag",
]

METHODS = ("radarsfd", "cfar", "radar_input")
#: frames left out of the latency figures (lazy initialisation of the first call)
WARMUP_FRAMES = 1
_STAGES = ("preprocess_ms", "inference_ms", "postprocess_ms", "total_ms")


class ReplayResult(NamedTuple):
    """What a replay measured and wrote."""

    evaluation: EvaluationResult
    latency_ms: dict[str, dict[str, float]]  # stage -> mean, median, p95, max
    metrics_path: Path
    frames_path: Path | None  # the picture grid
    bag_path: Path | None  # the output bag, when written
    frames_skipped: int  # paired frames outside the requested range


def latency_summary(timings: list[dict[str, float]], warmup: int = 0) -> dict[str, dict[str, float]]:
    """Per stage: mean, median, 95th percentile and max, milliseconds, after the first ``warmup`` frames
    (kept when nothing else is left): the first frames pay for lazy initialisation, not per-frame work."""
    if len(timings) > warmup:
        timings = timings[warmup:]
    out: dict[str, dict[str, float]] = {}
    for stage in _STAGES:
        values = np.array([t[stage] for t in timings], dtype=np.float64)
        if values.size == 0:
            continue
        out[stage] = {"mean": float(values.mean()), "median": float(np.median(values)),
                      "p95": float(np.percentile(values, 95)), "max": float(values.max())}
    return out


# -- the replay -------------------------------------------------------------------------------
def _count_radar_messages(bag: Path, radar_topic: str) -> int | None:
    """Radar message count from the bag's index, for the progress bar (None when unknown)."""
    try:
        from rosbags.highlevel import AnyReader

        with AnyReader([bag], default_typestore=bag_typestore()) as reader:
            return sum(c.msgcount for c in reader.connections if c.topic == radar_topic) or None
    except Exception:  # only cosmetic; the real read reports problems as BagError
        return None


def replay_bag(
    bag: str | Path,
    out_dir: str | Path,
    processor: FrameProcessor,
    *,
    radar_topic: str = "/radar/adc",
    lidar_topic: str = "/lidar/points",
    tolerance_s: float = 0.05,
    radar_config: str | Path | None = None,
    stamp_source: str = "auto",
    start: int = 0,
    stop: int | None = None,
    every: int = 1,
    write_bag: str | Path | None = None,
    storage: Storage = "mcap",
    grid_frames: int = 4,
    progress: bool = True,
) -> ReplayResult:
    """Replay paired frames ``start, start + every, ... < stop`` of ``bag`` (module docstring).

    ``radar_config`` overrides the config recorded in the bag; the processor's own radar config
    is not used for decoding (the bag says what the radar was), but frames must fit the model's
    BEV, which every config does. ``stamp_source`` (:mod:`radarsfd_core.io.stamps`): header stamp,
    else log time, for pairing and for the outputs. Raises BagError for bag problems and when no frame was scored.
    """
    from tqdm import tqdm

    bag = Path(bag)
    out = Path(out_dir)
    if start < 0 or every < 1 or (stop is not None and stop <= start):
        raise BagError(f"frame range: need start >= 0, every >= 1, stop > start; got {start}, {every}, {stop}")
    frames: list[FrameId] = []
    scores: dict[str, list[FrameScore]] = {m: [] for m in METHODS}
    timings: list[dict[str, float]] = []
    kept_images: list[tuple[int, dict[str, np.ndarray]]] = []
    skipped = 0
    writer = NodeOutputBagWriter(write_bag, storage) if write_bag is not None else None
    total = _count_radar_messages(bag, radar_topic) if progress else None
    pairs = iter_radar_lidar_pairs(bag, radar_topic, lidar_topic, tolerance_s, config=radar_config,
                                   stamp_source=stamp_source)
    bar = tqdm(pairs, total=total, desc=f"replay {bag.name}", unit="frame", disable=not progress)
    with writer if writer is not None else nullcontext(), bar:
        for index, pair in enumerate(bar):
            if index < start or (stop is not None and index >= stop) or (index - start) % every:
                skipped += 1
                continue
            if pair.radar_config != processor.radar_config:
                processor.radar_config = pair.radar_config
            result = processor.process_adc(pair.cube)
            lidar = lidar_polar_image(pair.lidar_points)
            images = {"radarsfd": result.polar_uint8, "cfar": cfar_bev(pair.cube, pair.radar_config),
                      "radar_input": result.radar_bev}
            for name in METHODS:
                scores[name].append(score_polar_pair(images[name], lidar))
            frames.append(FrameId(bag.name, index))
            timings.append(result.timings._asdict())
            kept_images.append((index, dict(images, lidar=lidar)))
            if len(kept_images) > 64:  # keep memory flat: thin the candidates for the picture grid
                kept_images = kept_images[::2]
            if writer is not None:  # the scan as the node's RadarChannel.publish makes it
                scan = scan_from_polar(result.polar_uint8, result.intensity, result.settings.field_of_view_deg,
                                       first_kept_range_m(pair.radar_config))
                writer.write_frame(pair.stamp_ns, pair.radar_frame_id or "radar", result.points, result.intensity,
                                   result.occupancy, result.bev, scan=scan,
                                   scan_time_s=pair.radar_config.frame_period_s)
            bar.set_postfix(cd=f"{scores['radarsfd'][-1].cd:.2f}", ms=f"{result.timings.total_ms:.0f}")
    if not frames:
        raise BagError(f"bag {bag}: no radar frame paired with a lidar scan within {tolerance_s} s in the requested range")

    evaluation = EvaluationResult(frames, scores, {name: summarize(s) for name, s in scores.items()})
    latency = latency_summary(timings, warmup=WARMUP_FRAMES)
    s = processor.settings
    extra = {
        "bag": str(bag),
        "model": processor.model_name,
        "model_dir": str(processor.model_dir) if processor.model_dir else None,
        "settings": dict(s._asdict(), radar_topic=radar_topic, lidar_topic=lidar_topic, tolerance_s=tolerance_s,
                         start=start, stop=stop, every=every),
        "latency_ms": latency,
        "latency_warmup_frames": min(WARMUP_FRAMES, len(timings) - 1),
        "frames_skipped": skipped,
    }
    metrics_path = write_evaluation_outputs(out, evaluation, extra=extra, title=f"replay {bag.name}",
                                            conditions=run_conditions(processor))
    picks = np.unique(np.linspace(0, len(kept_images) - 1, min(grid_frames, len(kept_images))).round().astype(int))
    frames_path = plot_frame_grid([(f"frame {kept_images[i][0]}", kept_images[i][1]) for i in picks], out / "frames.png") \
        if grid_frames > 0 else None
    return ReplayResult(evaluation, latency, metrics_path, frames_path, Path(write_bag) if write_bag else None, skipped)


def format_replay_report(result: ReplayResult, processor: FrameProcessor) -> str:
    """The metrics table, the latency line (median, p95, max) and where the outputs went."""
    from radarsfd_core.eval.evaluate import format_table

    ev = result.evaluation
    total = result.latency_ms["total_ms"]
    s = processor.settings
    lines = [
        format_table(ev.summary, len(ev.frames)),
        f"latency per frame after {WARMUP_FRAMES} warm-up frame (model {processor.model_name}, backend "
        f"{processor.backend.name}, {processor.precision}, {s.steps} steps x {s.samples} samples): "
        f"median {total['median']:.0f} ms, p95 {total['p95']:.0f} ms, max {total['max']:.0f} ms",
        f"wrote {result.metrics_path}" + (f" and bag {result.bag_path}" if result.bag_path else ""),
    ]
    return "\n".join(lines)
