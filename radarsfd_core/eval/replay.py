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

Lidar ground truth (RadarHD's ``L_*.png`` recipe): points of the paired scan with x > 0,
``|z| <= 0.3`` m and planar range ``<= 10.8`` m, in the lidar frame, rasterised onto the 256 x 512
polar grid. Like RadarHD this assumes radar and lidar share x, y and yaw (the simulator's
default mounts do; the 10 cm height offset does not enter a BEV).

Outputs in ``out_dir`` (the ``radarsfd evaluate`` schema, :func:`evaluate.write_evaluation_outputs`)::

    metrics.json    frames, methods{radarsfd,cfar,radar_input}{cd_*, mhd_*}, latency_ms{stage}{...},
                    settings, bag, model, frames_skipped
    per_frame.csv   traj (= bag name), index (= paired-frame index), method, cd, mhd, n_pred, n_gt
    cdf.png         per-frame CD / MHD distributions
    frames.png      a grid of sample frames: radar input, CFAR, RadarSFD, lidar truth (metres)

and with ``write_bag`` a ROS 2 bag of the node's output topics, stamped with the input stamps:
``/radarsfd/points`` (PointCloud2), ``/radarsfd/occupancy`` (OccupancyGrid, transient local),
``/radarsfd/bev`` (Image 32FC1).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal, NamedTuple, Sequence

import numpy as np

from radarsfd_core.io.bags import bag_typestore, iter_radar_lidar_pairs
from radarsfd_core.radar.cfar import cfar_bev
from radarsfd_core.errors import BagError
from radarsfd_core.eval.evaluate import EvaluationResult, FrameId, write_evaluation_outputs
from radarsfd_core.frame_processing import FrameProcessor, FrameResult
from radarsfd_core.radar.geometry import LIDAR_AZ_BINS, N_RANGE, RANGE_MAX_M, OccupancyGridArray, points_to_polar_image
from radarsfd_core.eval.metrics import FrameScore, polar_to_eval_points, score_polar_pair, summarize

__all__ = [
    "LIDAR_Z_LIMIT_M",
    "METHODS",
    "OUTPUT_TOPICS",
    "ReplayResult",
    "crop_lidar_radarhd",
    "latency_summary",
    "lidar_polar_image",
    "plot_frame_grid",
    "replay_bag",
]

#: RadarHD keeps lidar points within this height of the lidar, metres
LIDAR_Z_LIMIT_M = 0.3
METHODS = ("radarsfd", "cfar", "radar_input")
#: output bag topics (the node's, absolute)
OUTPUT_TOPICS = {"points": "/radarsfd/points", "occupancy": "/radarsfd/occupancy", "bev": "/radarsfd/bev"}
_STAGES = ("preprocess_ms", "inference_ms", "postprocess_ms", "total_ms")


class ReplayResult(NamedTuple):
    """What a replay measured and wrote."""

    evaluation: EvaluationResult
    latency_ms: dict[str, dict[str, float]]  # stage -> mean, median, p95, max
    metrics_path: Path
    frames_path: Path | None  # the picture grid
    bag_path: Path | None  # the output bag, when written
    frames_skipped: int  # paired frames outside the requested range


def crop_lidar_radarhd(points_xyz: np.ndarray) -> np.ndarray:
    """``(N, 3)`` lidar points -> the ``(M, 2)`` xy RadarHD keeps: x > 0, |z| <= 0.3 m, range <= 10.8 m."""
    pts = np.asarray(points_xyz, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise BagError(f"lidar points: expected an (N, 3) array, got shape {pts.shape}")
    keep = (pts[:, 0] > 0) & (np.abs(pts[:, 2]) <= LIDAR_Z_LIMIT_M) & (np.hypot(pts[:, 0], pts[:, 1]) <= RANGE_MAX_M)
    return pts[keep, :2]


def lidar_polar_image(points_xyz: np.ndarray) -> np.ndarray:
    """The lidar ground-truth polar image (uint8 256 x 512, 255 at returns) of one scan."""
    return points_to_polar_image(crop_lidar_radarhd(points_xyz), N_RANGE, LIDAR_AZ_BINS)


def latency_summary(timings: list[dict[str, float]]) -> dict[str, dict[str, float]]:
    """Per stage: mean, median, 95th percentile and max, milliseconds."""
    out: dict[str, dict[str, float]] = {}
    for stage in _STAGES:
        values = np.array([t[stage] for t in timings], dtype=np.float64)
        if values.size == 0:
            continue
        out[stage] = {"mean": float(values.mean()), "median": float(np.median(values)),
                      "p95": float(np.percentile(values, 95)), "max": float(values.max())}
    return out


# -- output bag -------------------------------------------------------------------------------
class _OutputBag:
    """A rosbags ROS 2 writer of the node's output topics (context manager, refuses an existing path)."""

    def __init__(self, path: Path, storage: Literal["mcap", "sqlite3"] = "mcap"):
        from rosbags.rosbag2 import StoragePlugin, Writer

        if path.exists():
            raise BagError(f"write_bag: {path} exists already; refusing to overwrite")
        plugins = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
        if storage not in plugins:
            raise BagError(f"storage: expected 'mcap' or 'sqlite3', got {storage!r}")
        self.path = path
        self.store = bag_typestore()
        self._writer = Writer(path, version=Writer.VERSION_LATEST, storage_plugin=plugins[storage])
        self._conn: dict[str, Any] = {}

    def __enter__(self) -> "_OutputBag":
        from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

        self._writer.open()
        zero = QosTime(sec=0, nsec=0)
        latched = [Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, zero, zero,
                       QosLiveliness.AUTOMATIC, zero, False)]
        w, st = self._writer, self.store
        self._conn = {
            "points": w.add_connection(OUTPUT_TOPICS["points"], "sensor_msgs/msg/PointCloud2", typestore=st),
            "occupancy": w.add_connection(OUTPUT_TOPICS["occupancy"], "nav_msgs/msg/OccupancyGrid", typestore=st,
                                          offered_qos_profiles=latched),
            "bev": w.add_connection(OUTPUT_TOPICS["bev"], "sensor_msgs/msg/Image", typestore=st),
        }
        return self

    def __exit__(self, *exc: object) -> None:
        self._writer.close()

    def _header(self, stamp_ns: int, frame_id: str):
        t = self.store.types
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame_id)

    def write(self, result: FrameResult, stamp_ns: int, frame_id: str) -> None:
        t = self.store.types
        header = self._header(stamp_ns, frame_id)
        n = len(result.points)
        rec = np.empty((n, 4), dtype="<f4")
        rec[:, :3], rec[:, 3] = result.points, result.intensity
        fields = [t["sensor_msgs/msg/PointField"](name=name, offset=4 * i, datatype=7, count=1)
                  for i, name in enumerate(("x", "y", "z", "intensity"))]
        cloud = t["sensor_msgs/msg/PointCloud2"](
            header=header, height=1, width=n, fields=fields, is_bigendian=False, point_step=16, row_step=16 * n,
            data=rec.reshape(-1).view(np.uint8), is_dense=True)
        grid = self._grid(result.occupancy, header)
        bev = np.ascontiguousarray(result.bev, dtype="<f4")
        image = t["sensor_msgs/msg/Image"](header=header, height=bev.shape[0], width=bev.shape[1], encoding="32FC1",
                                           is_bigendian=0, step=4 * bev.shape[1], data=bev.reshape(-1).view(np.uint8))
        for key, msg, msgtype in (("points", cloud, "sensor_msgs/msg/PointCloud2"),
                                  ("occupancy", grid, "nav_msgs/msg/OccupancyGrid"),
                                  ("bev", image, "sensor_msgs/msg/Image")):
            self._writer.write(self._conn[key], int(stamp_ns), self.store.serialize_cdr(msg, msgtype))

    def _grid(self, grid: OccupancyGridArray, header):
        t = self.store.types
        pose = t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=float(grid.origin_xy[0]), y=float(grid.origin_xy[1]), z=0.0),
            orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
        info = t["nav_msgs/msg/MapMetaData"](map_load_time=header.stamp, resolution=float(grid.resolution_m),
                                             width=int(grid.data.shape[1]), height=int(grid.data.shape[0]), origin=pose)
        return t["nav_msgs/msg/OccupancyGrid"](header=header, info=info, data=np.ascontiguousarray(grid.data).reshape(-1))


# -- pictures ---------------------------------------------------------------------------------
def plot_frame_grid(samples: list[tuple[str, dict[str, np.ndarray]]], path: str | Path,
                    columns: Sequence[str] = ("radar_input", "cfar", "radarsfd", "lidar")) -> Path:
    """Rows = frames, columns = methods; each panel the scored points in metres (x forward = up, left = left)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(samples), len(columns), figsize=(3.0 * len(columns), 2.0 * len(samples) + 0.6),
                             squeeze=False, constrained_layout=True)
    for row, (label, images) in enumerate(samples):
        for col, name in enumerate(columns):
            ax = axes[row, col]
            pts = polar_to_eval_points(images[name])
            ax.scatter(pts[:, 1], pts[:, 0], s=0.3, c="k" if name == "lidar" else "tab:blue", linewidths=0)
            ax.set_xlim(RANGE_MAX_M, -RANGE_MAX_M)  # +y (left) drawn on the left
            ax.set_ylim(0, RANGE_MAX_M)
            ax.set_aspect("equal")
            ax.tick_params(labelsize=6)
            if row == 0:
                ax.set_title(name, fontsize=9)
            if col == 0:
                ax.set_ylabel(f"{label}\nx (m)", fontsize=7)
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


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
    start: int = 0,
    stop: int | None = None,
    every: int = 1,
    write_bag: str | Path | None = None,
    storage: Literal["mcap", "sqlite3"] = "mcap",
    grid_frames: int = 4,
    progress: bool = True,
) -> ReplayResult:
    """Replay paired frames ``start, start + every, ... < stop`` of ``bag`` (module docstring).

    ``radar_config`` overrides the config recorded in the bag; the processor's own radar config
    is not used for decoding (the bag says what the radar was), but frames must fit the model's
    BEV, which every config does. Raises BagError for bag problems and when no frame was scored.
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
    writer = _OutputBag(Path(write_bag), storage) if write_bag is not None else None
    total = _count_radar_messages(bag, radar_topic) if progress else None
    pairs = iter_radar_lidar_pairs(bag, radar_topic, lidar_topic, tolerance_s, config=radar_config)
    bar = tqdm(pairs, total=total, desc=f"replay {bag.name}", unit="frame", disable=not progress)
    try:
        if writer is not None:
            writer.__enter__()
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
            if writer is not None:
                writer.write(result, pair.stamp_ns, pair.radar_frame_id or "radar")
            bar.set_postfix(cd=f"{scores['radarsfd'][-1].cd:.2f}", ms=f"{result.timings.total_ms:.0f}")
    finally:
        bar.close()
        if writer is not None:
            writer.__exit__(None, None, None)
    if not frames:
        raise BagError(f"bag {bag}: no radar frame paired with a lidar scan within {tolerance_s} s in the requested range")

    evaluation = EvaluationResult(frames, scores, {name: summarize(s) for name, s in scores.items()})
    latency = latency_summary(timings)
    s = processor.settings
    extra = {
        "bag": str(bag),
        "model": processor.model_name,
        "model_dir": str(processor.model_dir) if processor.model_dir else None,
        "settings": dict(s._asdict(), radar_topic=radar_topic, lidar_topic=lidar_topic, tolerance_s=tolerance_s,
                         start=start, stop=stop, every=every),
        "latency_ms": latency,
        "frames_skipped": skipped,
    }
    metrics_path = write_evaluation_outputs(out, evaluation, extra=extra, title=f"replay {bag.name}")
    picks = np.unique(np.linspace(0, len(kept_images) - 1, min(grid_frames, len(kept_images))).round().astype(int))
    frames_path = plot_frame_grid([(f"frame {kept_images[i][0]}", kept_images[i][1]) for i in picks], out / "frames.png") \
        if grid_frames > 0 else None
    return ReplayResult(evaluation, latency, metrics_path, frames_path, Path(write_bag) if write_bag else None, skipped)
