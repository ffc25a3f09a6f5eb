"""Training pairs from a user's own recording: radar + lidar ROS bags -> pair files, split by time.

Why: fine-tuning the model to one room and one radar needs that radar's BEV next to a lidar label
made exactly as RadarHD made its ``L_*.png`` (:mod:`radarsfd_core.io.datasets.lidar_labels`), and a
held-out part that is not a near copy of the training part. :func:`pairs_from_bags` (``radarsfd
pairs-from-bag``) reads each bag with the machinery of :mod:`radarsfd_core.io.bags`:

- radar: every raw-ADC type of :data:`radarsfd_core.io.bags.RADAR_ADC_TYPES` through
  :func:`~radarsfd_core.radar.preprocess.radar_bev` (the node's own preprocessing), or a radar
  heatmap ``sensor_msgs/msg/Image`` (``mono8`` / ``32FC1`` 256 x 64, the node's ``radar/heatmap``
  input; a float heatmap is stored as ``round(255 x value)``); config: the argument, else the bag's,
  else the default (:func:`~radarsfd_core.io.bags.resolve_radar_config`);
- lidar: ``sensor_msgs/msg/PointCloud2`` or ``sensor_msgs/msg/LaserScan`` (finite ranges within
  ``[range_min, range_max]`` at ``angle_min + i * angle_increment``, z = 0);
- topics: the given ones, else the one topic of a supported type (a camera ``Image`` is told from a
  radar one by its first message's encoding and size; the node's own ``radarsfd/points`` is never
  taken for the lidar);
- pairing: each radar frame with the lidar scan nearest in stamp within ``tolerance_s``; stamps by
  the policy of :mod:`radarsfd_core.io.stamps`;
- lidar -> radar frame (:mod:`radarsfd_core.io.transforms`): ``lidar_xyz`` / ``lidar_rpy`` when given
  (the lidar's pose in the radar frame; they override the bag), else the bag's ``/tf_static`` when it
  joins the two frames, else identity when both messages name the same frame; a lidar more than
  3 m from the radar is refused as a units or frame mistake;
- split by time, per bag: the paired timeline is cut into blocks of ``stretch_s``; blocks 2,
  2 + p, 2 + 2p, ... are held out, p = round(1 / heldout_fraction) (a bag with fewer than p blocks
  holds out its last one); training frames within ``gap_s`` of a held-out frame are dropped, so no
  training frame is a near copy of a held-out one. Each contiguous run of one part is one file.

Output directory (written into a temporary sibling and renamed at the end, so a directory with
this layout is always complete; an existing one is refused)::

    DIR/train/<bag>_sNN.npz      pair files (:mod:`~radarsfd_core.io.datasets.pair_files`): radar uint8
    DIR/heldout/<bag>_sNN.npz    (N, 256, 64), lidar uint8 (N, 256, 512), stamps_ns int64 (N,);
                                 NN numbers the bag's stretches in time order, both parts together
    DIR/pairs.json               the manifest:

    version            1
    bags               [{path, name, duration_s, radar_frames, paired, radar_config_source, transform}]
    radar              {topic, type, input: "adc" | "heatmap"}
    lidar              {topic, type}
    radar_config       {name, yaml} (radar_config_to_yaml), null for heatmap input
    transform          {source: tf_static | arguments | identity, xyz [m], rpy [rad], frames {radar, lidar},
                        matrix (4 x 4 T_radar_lidar)}; null when the bags' transforms differ (see bags[i])
    stamp_source       auto | header | receive
    tolerance_s        pairing tolerance
    split              {heldout_fraction, block_period, stretch_s, gap_s}
    counts             {radar_frames, paired, train, heldout, dropped {no_lidar_within_tolerance,
                        lidar_empty, guard_gap}}  (paired = train + heldout + lidar_empty + guard_gap)
    duration_s         the recording: sum over bags of first to last radar stamp
    train_s, heldout_s sum over the part's files of first to last stamp
    files              [{file (relative to DIR), part: train | heldout, bag, start_ns, end_ns, pairs}]

Every problem with a bag is one :class:`~radarsfd_core.errors.BagError` naming the bag.
"""

from __future__ import annotations

import json
import logging
import os
import re
import secrets
import shutil
from pathlib import Path
from typing import Any, Iterable, NamedTuple, Sequence

import numpy as np

from radarsfd_core.errors import AdcFormatError, BagError, BevFormatError, ConfigError, DatasetError, MessageFormatError
from radarsfd_core.io.bags import (
    RADAR_ADC_TYPES,
    ResolvedRadarConfig,
    cube_from_radar_message,
    message_stamp_ns,
    open_bag_reader,
    resolve_radar_config,
)
from radarsfd_core.io.datasets.lidar_labels import lidar_image_in_radar_frame
from radarsfd_core.io.datasets.pair_files import LIDAR_SHAPE, write_pair_file
from radarsfd_core.io.messages import BEV_ENCODINGS, bev_from_image_msg, lidar_xyz_from_cloud_msg
from radarsfd_core.io.stamps import check_stamp_policy
from radarsfd_core.io.transforms import (
    StaticTransformTree,
    TransformLookupError,
    read_static_transforms,
    rpy_from_matrix,
    transform_from_xyz_rpy,
    transform_points,
)
from radarsfd_core.radar.bev_input import RADAR_BEV_SHAPE
from radarsfd_core.radar.config import RadarConfig, radar_config_to_yaml

__all__ = [
    "DROP_REASONS",
    "HELDOUT_DIR",
    "LIDAR_MSG_TYPES",
    "MANIFEST",
    "MANIFEST_VERSION",
    "MAX_LIDAR_OFFSET_M",
    "TRAIN_DIR",
    "BagPairsSummary",
    "LidarTransform",
    "format_bag_pairs_report",
    "heldout_blocks",
    "pairs_from_bags",
    "points_from_laser_scan",
    "read_bag_pairs_manifest",
    "split_parts",
]

TRAIN_DIR = "train"
HELDOUT_DIR = "heldout"
MANIFEST = "pairs.json"
MANIFEST_VERSION = 1
#: a lidar farther than this from the radar is a units or frame mistake, not a mount
MAX_LIDAR_OFFSET_M = 3.0
_IMAGE = "sensor_msgs/msg/Image"
_CLOUD = "sensor_msgs/msg/PointCloud2"
_SCAN = "sensor_msgs/msg/LaserScan"
LIDAR_MSG_TYPES = (_CLOUD, _SCAN)
DROP_REASONS = ("no_lidar_within_tolerance", "lidar_empty", "guard_gap")
_TRAIN, _HELDOUT, _GUARD = 0, 1, -1
_PART_DIRS = {_TRAIN: TRAIN_DIR, _HELDOUT: HELDOUT_DIR}
_LIDAR_BITS = LIDAR_SHAPE[0] * LIDAR_SHAPE[1]
_log = logging.getLogger(__name__)


class BagPairsSummary(NamedTuple):
    """What :func:`pairs_from_bags` wrote: counts, drops by reason and durations (seconds)."""

    out: Path
    bags: int
    radar_frames: int
    paired: int
    train: int
    heldout: int
    dropped: dict[str, int]
    duration_s: float  # the recording: first to last radar stamp, summed over bags
    train_s: float
    heldout_s: float
    train_files: int
    heldout_files: int


class LidarTransform(NamedTuple):
    """``T_radar_lidar`` (lidar points -> radar frame) and where it came from."""

    source: str  # tf_static | arguments | identity
    matrix: np.ndarray
    radar_frame: str
    lidar_frame: str

    def as_json(self) -> dict[str, Any]:
        """The manifest's ``transform`` entry."""
        return {"source": self.source, "xyz": [round(float(v), 9) + 0.0 for v in self.matrix[:3, 3]],
                "rpy": [round(float(v), 9) + 0.0 for v in rpy_from_matrix(self.matrix)],
                "frames": {"radar": self.radar_frame, "lidar": self.lidar_frame},
                "matrix": [[float(v) for v in row] for row in self.matrix]}


class _Topic(NamedTuple):
    name: str
    msgtype: str
    connections: list


class _Scans(NamedTuple):
    """A bag's lidar scans, sorted by stamp: images bit-packed (16 kB each, whatever the lidar's size)."""

    stamps: np.ndarray  # int64
    packed: list[np.ndarray]
    nonempty: np.ndarray  # bool
    z_median: float | None  # median height of the points in the radar frame (for the empty-label hint)


class _BagRead(NamedTuple):
    """One bag, read: its paired frames (lidar label not empty) and what was dropped."""

    path: Path
    name: str
    radar: _Topic
    radar_input: str  # adc | heatmap
    lidar: _Topic
    config: ResolvedRadarConfig | None
    transform: LidarTransform
    radar_frames: int
    span_ns: int
    stamps: np.ndarray  # int64, kept pairs in time order
    radar_bevs: list[np.ndarray]
    lidar_packed: list[np.ndarray]
    dropped: dict[str, int]


# -- the library call -------------------------------------------------------------------------
def pairs_from_bags(
    bags: Sequence[str | Path],
    out: str | Path,
    *,
    radar_topic: str | None = None,
    lidar_topic: str | None = None,
    config: RadarConfig | str | Path | None = None,
    lidar_xyz: Sequence[float] | None = None,
    lidar_rpy: Sequence[float] | None = None,
    tolerance_s: float = 0.05,
    heldout_fraction: float = 0.2,
    stretch_s: float = 10.0,
    gap_s: float = 1.0,
    stamp_source: str = "auto",
    progress: bool = True,
) -> BagPairsSummary:
    """Turn ROS 1 / ROS 2 bags of radar + lidar into train / held-out pair files under ``out`` (module docstring).

    ``lidar_xyz`` (metres) / ``lidar_rpy`` (radians): the lidar's pose in the radar frame, when the bag's
    ``/tf_static`` does not say it. Raises BagError for every problem with a bag or with ``out``.
    """
    out = Path(out)
    paths = [Path(b) for b in ([bags] if isinstance(bags, (str, Path)) else bags)]
    _check_arguments(paths, out, tolerance_s, heldout_fraction, stretch_s, gap_s, stamp_source)
    manual = _transform_from_arguments(lidar_xyz, lidar_rpy)
    reads = [_read_bag(path, name, radar_topic, lidar_topic, config, manual, tolerance_s, stamp_source, progress)
             for path, name in zip(paths, _bag_names(paths))]
    _check_bags_agree(reads)
    period = _block_period(heldout_fraction)
    files, dropped_guard = [], 0
    for read in reads:
        parts = split_parts(read.stamps, stretch_s, period, gap_s)
        dropped_guard += int((parts == _GUARD).sum())
        files += _stretches(read, parts)
    dropped = {reason: sum(r.dropped.get(reason, 0) for r in reads) for reason in DROP_REASONS}
    dropped["guard_gap"] = dropped_guard
    summary = _summary(out, reads, files, dropped)
    manifest = _manifest(reads, files, summary, tolerance_s, stamp_source, heldout_fraction, period, stretch_s, gap_s)
    _write_output(out, files, manifest)
    return summary


def read_bag_pairs_manifest(directory: str | Path) -> dict[str, Any]:
    """The ``pairs.json`` of a pairs directory (DatasetError when missing, not JSON, or of another version)."""
    path = Path(directory) / MANIFEST
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DatasetError(f"{directory}: no {MANIFEST} (not a radarsfd pairs-from-bag directory)") from None
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{path}: cannot read: {exc}") from None
    if not isinstance(manifest, dict) or manifest.get("version") != MANIFEST_VERSION:
        got = manifest.get("version") if isinstance(manifest, dict) else type(manifest).__name__
        raise DatasetError(f"{path}: expected manifest version {MANIFEST_VERSION}, got {got!r}")
    return manifest


def format_bag_pairs_report(summary: BagPairsSummary) -> str:
    """The short table the command prints: frames read, paired, train / held-out, dropped by reason."""
    dropped = sum(summary.dropped.values())
    reasons = ", ".join(f"{k} {v}" for k, v in summary.dropped.items() if v) or "none"
    rows = [
        ("radar frames read", summary.radar_frames, f"{summary.duration_s:.1f} s of recording in {summary.bags} bag(s)"),
        ("paired", summary.paired, "a lidar scan within the tolerance"),
        ("train", summary.train, f"{summary.train_s:.1f} s in {summary.train_files} file(s)"),
        ("held out", summary.heldout, f"{summary.heldout_s:.1f} s in {summary.heldout_files} file(s)"),
        ("dropped", dropped, reasons),
    ]
    lines = [f"{label:<18}{count:>8}   {note}" for label, count, note in rows]
    if not summary.train:
        lines.append("note: no training pairs; the recording is short for --stretch-s and --gap-s "
                     "(record longer, or lower --stretch-s)")
    return "\n".join(lines + [f"wrote {summary.out} ({MANIFEST}, {TRAIN_DIR}/, {HELDOUT_DIR}/)"])


# -- arguments --------------------------------------------------------------------------------
def _check_arguments(paths: list[Path], out: Path, tolerance_s: float, heldout_fraction: float, stretch_s: float,
                     gap_s: float, stamp_source: str) -> None:
    if not paths:
        raise BagError("bags: expected at least one bag")
    if out.exists():
        raise BagError(f"output {out}: exists already; refusing to overwrite (choose a new --out)")
    checks = ((tolerance_s >= 0, f"tolerance_s: expected >= 0, got {tolerance_s!r}"),
              (0 <= heldout_fraction <= 0.5, f"heldout_fraction: expected 0 .. 0.5, got {heldout_fraction!r}"),
              (stretch_s > 0, f"stretch_s: expected > 0, got {stretch_s!r}"),
              (gap_s >= 0, f"gap_s: expected >= 0, got {gap_s!r}"))
    for ok, message in checks:
        if not ok:  # also False for NaN
            raise BagError(message)
    try:
        check_stamp_policy(stamp_source)
    except ConfigError as exc:
        raise BagError(str(exc)) from None


def _transform_from_arguments(xyz: Sequence[float] | None, rpy: Sequence[float] | None) -> np.ndarray | None:
    if xyz is None and rpy is None:
        return None
    values = []
    for name, v in (("lidar_xyz", xyz), ("lidar_rpy", rpy)):
        v = (0.0, 0.0, 0.0) if v is None else tuple(v)
        if len(v) != 3 or not all(np.isfinite(float(a)) for a in v):
            raise BagError(f"{name}: expected three finite numbers, got {v!r}")
        values.append([float(a) for a in v])
    return transform_from_xyz_rpy(values[0], values[1])


def _bag_names(paths: list[Path]) -> list[str]:
    """File-safe, unique names: a ROS 2 directory's name, a ROS 1 file's stem; duplicates get _2, _3, ..."""
    names: list[str] = []
    for p in paths:
        base = re.sub(r"[^A-Za-z0-9._-]+", "_", (p.stem if p.is_file() else p.name) or "bag")
        name, k = base, 2
        while name in names:
            name, k = f"{base}_{k}", k + 1
        names.append(name)
    return names


def _block_period(heldout_fraction: float) -> int | None:
    return None if heldout_fraction == 0 else max(1, round(1.0 / heldout_fraction))


# -- topics -----------------------------------------------------------------------------------
def _topics(reader) -> dict[str, _Topic]:
    out: dict[str, _Topic] = {}
    for conn in reader.connections:
        if conn.topic in out:
            out[conn.topic].connections.append(conn)
        else:
            out[conn.topic] = _Topic(conn.topic, conn.msgtype, [conn])
    return out


def _listing(topics: Iterable[_Topic]) -> str:
    return ", ".join(f"{t.name} ({t.msgtype})" for t in sorted(topics, key=lambda t: t.name)) or "none"


def _first_message(reader, topic: _Topic):
    for conn, log_ns, raw in reader.messages(connections=topic.connections):
        return reader.deserialize(raw, conn.msgtype), log_ns
    return None, None


def _is_heatmap(msg) -> bool:
    return msg.encoding in BEV_ENCODINGS and (int(msg.height), int(msg.width)) == RADAR_BEV_SHAPE


def _is_radar_image(reader, topic: _Topic) -> bool:
    """An Image topic carries radar when its first frame is the 16SC2 ADC carrier or a 256 x 64 heatmap (not a camera)."""
    msg, _ = _first_message(reader, topic)
    return msg is not None and (msg.encoding == "16SC2" or _is_heatmap(msg))


def _choose_topic(name: str, topics: dict[str, _Topic], wanted: str | None, what: str, types: Sequence[str],
                  candidates: list[_Topic], option: str) -> _Topic:
    if wanted is not None:
        if wanted not in topics:
            raise BagError(f"bag {name}: no {what} topic {wanted!r}; topics: {_listing(topics.values())}")
        topic = topics[wanted]
        if topic.msgtype not in types:
            raise BagError(f"bag {name}: {what} topic {wanted!r} has type {topic.msgtype!r}; supported: {list(types)}")
        return topic
    if len(candidates) == 1:
        return candidates[0]
    if not candidates:
        raise BagError(f"bag {name}: no {what} topic of a supported type {list(types)}; topics: {_listing(topics.values())}")
    raise BagError(f"bag {name}: several {what} topics: {_listing(candidates)}; choose one with {option}")


def _radar_topic(reader, name: str, topics: dict[str, _Topic], wanted: str | None) -> _Topic:
    candidates = [t for t in topics.values() if t.msgtype in RADAR_ADC_TYPES
                  and (t.msgtype != _IMAGE or _is_radar_image(reader, t))] if wanted is None else []
    return _choose_topic(name, topics, wanted, "radar", RADAR_ADC_TYPES, candidates, "--radar-topic")


def _lidar_topic(name: str, topics: dict[str, _Topic], wanted: str | None, radar: _Topic) -> _Topic:
    candidates = [t for t in topics.values() if t.msgtype in LIDAR_MSG_TYPES and t.name != radar.name
                  and not t.name.endswith("radarsfd/points")]  # the node's own output is no lidar
    return _choose_topic(name, topics, wanted, "lidar", LIDAR_MSG_TYPES, candidates, "--lidar-topic")


# -- transform --------------------------------------------------------------------------------
def _frame(frame_id: str) -> str:
    return str(frame_id).lstrip("/")


def _lidar_transform(name: str, tree: StaticTransformTree, manual: np.ndarray | None, radar_frame: str,
                     lidar_frame: str) -> LidarTransform:
    """Arguments, else /tf_static, else identity for one frame; BagError when none applies or the lidar is far."""
    from_tf = None
    try:
        from_tf = tree.lookup(_frame(radar_frame), _frame(lidar_frame))
    except TransformLookupError:
        pass
    if manual is not None:
        if from_tf is not None and not np.allclose(from_tf, manual, atol=1e-3) and _frame(radar_frame) != _frame(lidar_frame):
            _log.warning("bag %s: --lidar-xyz / --lidar-rpy override the bag's /tf_static %s -> %s", name,
                         radar_frame, lidar_frame)
        transform = LidarTransform("arguments", manual, radar_frame, lidar_frame)
    elif _frame(radar_frame) == _frame(lidar_frame):
        transform = LidarTransform("identity", np.eye(4), radar_frame, lidar_frame)
    elif from_tf is not None:
        transform = LidarTransform("tf_static", from_tf, radar_frame, lidar_frame)
    else:
        raise BagError(
            f"bag {name}: radar frame {radar_frame!r} and lidar frame {lidar_frame!r} differ and the bag's /tf_static "
            f"does not join them; give the lidar's pose in the radar frame with --lidar-xyz X,Y,Z (metres) and "
            f"--lidar-rpy R,P,Y (radians), or record /tf_static with both frames")
    distance = float(np.linalg.norm(transform.matrix[:3, 3]))
    if distance > MAX_LIDAR_OFFSET_M:
        where = "--lidar-xyz (metres)" if transform.source == "arguments" else "--lidar-xyz (metres) or the bag's /tf_static"
        raise BagError(f"bag {name}: the lidar would be {distance:.1f} m from the radar (more than {MAX_LIDAR_OFFSET_M:g} m, "
                       f"transform from {transform.source}); check {where}")
    return transform


# -- lidar ------------------------------------------------------------------------------------
def points_from_laser_scan(msg) -> np.ndarray:
    """``(N, 3)`` float64 points of a ``sensor_msgs/LaserScan``: finite ranges in [range_min, range_max], z = 0."""
    ranges = np.asarray(msg.ranges, dtype=np.float64).reshape(-1)
    angles = float(msg.angle_min) + np.arange(ranges.size) * float(msg.angle_increment)
    with np.errstate(invalid="ignore"):
        keep = np.isfinite(ranges) & (ranges >= float(msg.range_min)) & (ranges <= float(msg.range_max))
    r, a = ranges[keep], angles[keep]
    return np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(r)], axis=1)


def _lidar_points(msg, msgtype: str) -> np.ndarray:
    return points_from_laser_scan(msg) if msgtype == _SCAN else lidar_xyz_from_cloud_msg(msg)


class _StampOrder:
    """Refuses stamps that go back by more than the tolerance: a clock jump would pair the wrong scans."""

    def __init__(self, name: str, what: str, topic: str, tolerance_ns: int):
        self.name, self.what, self.topic, self.tolerance_ns = name, what, topic, tolerance_ns
        self.latest: int | None = None
        self.first: int | None = None
        self.count = 0

    def check(self, stamp: int) -> None:
        if self.latest is not None and stamp < self.latest - self.tolerance_ns:
            raise BagError(
                f"bag {self.name}: {self.what} stamps on {self.topic!r} go back by {(self.latest - stamp) / 1e9:.3f} s "
                f"at message {self.count} ({(stamp - self.first) / 1e9:.2f} s after the first; stamp {stamp} ns after "
                f"{self.latest} ns): the clock jumped (driver restart or time sync); split the bag there or record again")
        self.first = stamp if self.first is None else self.first
        self.latest = stamp if self.latest is None else max(self.latest, stamp)
        self.count += 1


def _read_scans(reader, name: str, topic: _Topic, transform: LidarTransform, tolerance_ns: int,
                stamp_source: str) -> _Scans:
    order = _StampOrder(name, "lidar", topic.name, tolerance_ns)
    stamps, packed, z_median = [], [], None
    for conn, log_ns, raw in reader.messages(connections=topic.connections):
        msg = reader.deserialize(raw, conn.msgtype)
        stamp = message_stamp_ns(msg, log_ns, stamp_source, name, topic.name)
        order.check(stamp)
        if _frame(msg.header.frame_id) != _frame(transform.lidar_frame):
            raise BagError(f"bag {name}: lidar frame changes from {transform.lidar_frame!r} to "
                           f"{msg.header.frame_id!r} at message {order.count - 1} on {topic.name!r}")
        try:
            points = _lidar_points(msg, conn.msgtype)
        except MessageFormatError as exc:
            raise BagError(f"bag {name}: lidar message on {topic.name!r}: {exc}") from None
        if z_median is None and len(points):
            z_median = float(np.median(points[:, 2]))
        stamps.append(stamp)
        packed.append(np.packbits(lidar_image_in_radar_frame(points, transform.matrix).reshape(-1) > 0))
    if not stamps:
        raise BagError(f"bag {name}: lidar topic {topic.name!r} has no messages")
    order_idx = np.argsort(np.asarray(stamps, dtype=np.int64), kind="stable")
    packed = [packed[i] for i in order_idx]
    return _Scans(np.asarray(stamps, dtype=np.int64)[order_idx], packed, np.array([p.any() for p in packed]), z_median)


def _unpack_lidar(packed: np.ndarray) -> np.ndarray:
    return (np.unpackbits(packed)[:_LIDAR_BITS].reshape(LIDAR_SHAPE) * np.uint8(255)).astype(np.uint8)


# -- radar ------------------------------------------------------------------------------------
def _radar_bev(msg, msgtype: str, config: RadarConfig | None) -> np.ndarray:
    """uint8 (256, 64) radar BEV of one message: a heatmap as recorded, an ADC frame through radar_bev."""
    if msgtype == _IMAGE and msg.encoding in BEV_ENCODINGS:
        bev = bev_from_image_msg(msg)
        return bev if bev.dtype == np.uint8 else np.round(bev * 255.0).astype(np.uint8)
    from radarsfd_core.radar.preprocess import radar_bev

    if config is None:
        raise AdcFormatError(f"encoding: a heatmap topic carries {msg.encoding!r} frames")
    return radar_bev(cube_from_radar_message(msg, msgtype, config), config)


def _nearest(stamps: np.ndarray, stamp: int) -> int:
    i = int(np.searchsorted(stamps, stamp))
    candidates = [j for j in (i - 1, i) if 0 <= j < len(stamps)]
    return min(candidates, key=lambda j: abs(int(stamps[j]) - stamp))


def _no_pairs_error(name: str, tolerance_s: float, offsets: np.ndarray, radar_range: tuple[int, int],
                    scans: _Scans) -> BagError:
    nearest, median = float(offsets.min()) / 1e9, float(np.median(offsets)) / 1e9
    message = (f"bag {name}: no radar frame has a lidar scan within {tolerance_s:g} s; the nearest is {nearest:.3f} s "
               f"away (median {median:.3f} s)")
    if nearest > max(1.0, 10 * tolerance_s):
        message += (f"; radar stamps span {radar_range[0]} .. {radar_range[1]} ns, lidar stamps {int(scans.stamps[0])} .. "
                    f"{int(scans.stamps[-1])} ns: the two clocks likely differ (a driver stamping with its own clock); "
                    f"stamp_source 'receive' (--stamp-source receive) pairs by the bag's log time")
    else:
        message += "; raise the tolerance (--tolerance-s) if the sensors are that far apart in time"
    return BagError(message)


def _read_bag(path: Path, name: str, radar_topic: str | None, lidar_topic: str | None, config,
              manual: np.ndarray | None, tolerance_s: float, stamp_source: str, progress: bool) -> _BagRead:
    """Read one bag: topics, config, transform, lidar scans, then every radar frame paired and decoded."""
    with open_bag_reader([path], str(path)) as reader:
        topics = _topics(reader)
        radar = _radar_topic(reader, str(path), topics, radar_topic)
        lidar = _lidar_topic(str(path), topics, lidar_topic, radar)
        first_radar, _ = _first_message(reader, radar)
        first_lidar, _ = _first_message(reader, lidar)
        if first_radar is None:
            raise BagError(f"bag {path}: radar topic {radar.name!r} has no messages")
        if first_lidar is None:
            raise BagError(f"bag {path}: lidar topic {lidar.name!r} has no messages")
        heatmap = radar.msgtype == _IMAGE and first_radar.encoding in BEV_ENCODINGS
        resolved = None if heatmap else _config(path, reader, config)
        transform = _lidar_transform(str(path), read_static_transforms(reader), manual,
                                     str(first_radar.header.frame_id), str(first_lidar.header.frame_id))
        tol_ns = int(round(tolerance_s * 1e9))
        scans = _read_scans(reader, str(path), lidar, transform, tol_ns, stamp_source)
        return _read_radar(reader, path, name, radar, "heatmap" if heatmap else "adc", lidar, resolved, transform,
                           scans, tolerance_s, stamp_source, progress)


def _config(path: Path, reader, config) -> ResolvedRadarConfig:
    try:
        return resolve_radar_config(path, reader, config)
    except ConfigError as exc:
        raise BagError(f"bag {path}: radar config: {exc}") from None


def _read_radar(reader, path: Path, name: str, radar: _Topic, radar_input: str, lidar: _Topic,
                resolved: ResolvedRadarConfig | None, transform: LidarTransform, scans: _Scans, tolerance_s: float,
                stamp_source: str, progress: bool) -> _BagRead:
    from tqdm import tqdm

    tol_ns = int(round(tolerance_s * 1e9))
    order = _StampOrder(str(path), "radar", radar.name, tol_ns)
    cfg = resolved.config if resolved is not None else None
    stamps, bevs, packed, offsets = [], [], [], []
    dropped = {reason: 0 for reason in DROP_REASONS}
    total = sum(int(getattr(c, "msgcount", 0) or 0) for c in radar.connections) or None
    messages = reader.messages(connections=radar.connections)
    for conn, log_ns, raw in tqdm(messages, total=total, desc=f"read {name}", unit="frame", disable=not progress):
        msg = reader.deserialize(raw, conn.msgtype)
        stamp = message_stamp_ns(msg, log_ns, stamp_source, str(path), radar.name)
        order.check(stamp)
        try:
            bev = _radar_bev(msg, conn.msgtype, cfg)
        except (AdcFormatError, BevFormatError, ConfigError) as exc:
            raise BagError(f"bag {path}: radar message at {stamp} ns on {radar.name!r}: {exc}") from None
        j = _nearest(scans.stamps, stamp)
        offsets.append(abs(int(scans.stamps[j]) - stamp))
        if offsets[-1] > tol_ns:
            dropped["no_lidar_within_tolerance"] += 1
        elif not scans.nonempty[j]:
            dropped["lidar_empty"] += 1
        else:
            stamps.append(stamp)
            bevs.append(bev)
            packed.append(scans.packed[j])
    frames = order.count
    paired = frames - dropped["no_lidar_within_tolerance"]
    if paired == 0:
        raise _no_pairs_error(str(path), tolerance_s, np.asarray(offsets), (order.first, order.latest), scans)
    if not stamps:
        z = "no points" if scans.z_median is None else f"median height z = {scans.z_median:.2f} m"
        raise BagError(f"bag {path}: all {paired} paired frames have an empty lidar label after RadarHD's crop (x > 0, "
                       f"|z| <= 0.3 m, range <= 10.8 m in the radar frame; the lidar's points: {z}); check the "
                       f"transform (--lidar-xyz / --lidar-rpy or /tf_static)")
    idx = np.argsort(np.asarray(stamps, dtype=np.int64), kind="stable")
    return _BagRead(path, name, radar, radar_input, lidar, resolved, transform, frames, order.latest - order.first,
                    np.asarray(stamps, dtype=np.int64)[idx], [bevs[i] for i in idx], [packed[i] for i in idx], dropped)


def _check_bags_agree(reads: list[_BagRead]) -> None:
    """One set of pair files is one radar and one lidar: topics, types, input and config must match across bags."""
    first = reads[0]
    for read in reads[1:]:
        for what, a, b in (("radar topic", first.radar[:2], read.radar[:2]), ("lidar topic", first.lidar[:2], read.lidar[:2]),
                           ("radar input", first.radar_input, read.radar_input),
                           ("radar config", first.config and first.config.config, read.config and read.config.config)):
            if a != b:
                show = (lambda v: v.name) if what == "radar config" else repr
                raise BagError(f"bags {first.path} and {read.path}: different {what} ({show(a)} vs {show(b)}); "
                               f"make pairs from them in separate runs")


# -- the split --------------------------------------------------------------------------------
def heldout_blocks(n_blocks: int, period: int | None) -> set[int]:
    """Held-out block indices: 2, 2 + period, ...; the last block when there are fewer than ``period`` blocks."""
    if period is None or n_blocks <= 0:
        return set()
    blocks = set(range(2, n_blocks, period)) if n_blocks >= period else set()
    return blocks or {n_blocks - 1}


def split_parts(stamps_ns: np.ndarray, stretch_s: float, period: int | None, gap_s: float) -> np.ndarray:
    """Per stamp (sorted, int64 ns): 0 train, 1 held out, -1 a training frame within ``gap_s`` of a held-out one."""
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    parts = np.zeros(len(stamps), dtype=np.int8)
    if not len(stamps):
        return parts
    blocks = ((stamps - stamps[0]) // int(round(stretch_s * 1e9))).astype(np.int64)
    held = np.isin(blocks, sorted(heldout_blocks(int(blocks[-1]) + 1, period)))
    parts[held] = _HELDOUT
    held_stamps = stamps[held]
    if len(held_stamps) and gap_s >= 0:
        i = np.searchsorted(held_stamps, stamps)
        before = np.abs(stamps - held_stamps[np.clip(i - 1, 0, len(held_stamps) - 1)])
        after = np.abs(held_stamps[np.clip(i, 0, len(held_stamps) - 1)] - stamps)
        near = np.minimum(before, after) <= int(round(gap_s * 1e9))
        parts[~held & near] = _GUARD
    return parts


class _File(NamedTuple):
    part: int
    bag: str
    index: int  # the stretch's number within its bag
    stamps: np.ndarray
    radar: np.ndarray
    lidar_packed: list[np.ndarray]

    @property
    def relpath(self) -> str:
        return f"{_PART_DIRS[self.part]}/{self.bag}_s{self.index:02d}.npz"


def _stretches(read: _BagRead, parts: np.ndarray) -> list[_File]:
    """Contiguous runs of one part (guard frames dropped), one file each."""
    keep = np.flatnonzero(parts != _GUARD)
    files: list[_File] = []
    start = 0
    for k in range(1, len(keep) + 1):
        if k == len(keep) or parts[keep[k]] != parts[keep[start]]:
            sel = keep[start:k]
            files.append(_File(int(parts[sel[0]]), read.name, len(files), read.stamps[sel],
                               np.stack([read.radar_bevs[i] for i in sel]), [read.lidar_packed[i] for i in sel]))
            start = k
    return files


# -- output -----------------------------------------------------------------------------------
def _seconds(files: list[_File], part: int) -> float:
    return sum(float(f.stamps[-1] - f.stamps[0]) / 1e9 for f in files if f.part == part)


def _summary(out: Path, reads: list[_BagRead], files: list[_File], dropped: dict[str, int]) -> BagPairsSummary:
    count = {p: sum(len(f.stamps) for f in files if f.part == p) for p in (_TRAIN, _HELDOUT)}
    frames = sum(r.radar_frames for r in reads)
    return BagPairsSummary(
        out=out, bags=len(reads), radar_frames=frames, paired=frames - dropped["no_lidar_within_tolerance"],
        train=count[_TRAIN], heldout=count[_HELDOUT], dropped=dropped,
        duration_s=sum(r.span_ns for r in reads) / 1e9, train_s=_seconds(files, _TRAIN), heldout_s=_seconds(files, _HELDOUT),
        train_files=sum(f.part == _TRAIN for f in files), heldout_files=sum(f.part == _HELDOUT for f in files))


def _manifest(reads: list[_BagRead], files: list[_File], summary: BagPairsSummary, tolerance_s: float,
              stamp_source: str, heldout_fraction: float, period: int | None, stretch_s: float,
              gap_s: float) -> dict[str, Any]:
    first = reads[0]
    transforms = [r.transform.as_json() for r in reads]
    common = all(np.allclose(r.transform.matrix, first.transform.matrix) and r.transform.source == first.transform.source
                 for r in reads)
    cfg = first.config.config if first.config else None
    return {
        "version": MANIFEST_VERSION,
        "bags": [{"path": str(r.path), "name": r.name, "duration_s": r.span_ns / 1e9, "radar_frames": r.radar_frames,
                  "paired": r.radar_frames - r.dropped["no_lidar_within_tolerance"],
                  "radar_config_source": r.config.source if r.config else None, "transform": t}
                 for r, t in zip(reads, transforms)],
        "radar": {"topic": first.radar.name, "type": first.radar.msgtype, "input": first.radar_input},
        "lidar": {"topic": first.lidar.name, "type": first.lidar.msgtype},
        "radar_config": {"name": cfg.name, "yaml": radar_config_to_yaml(cfg)} if cfg else None,
        "transform": transforms[0] if common else None,
        "stamp_source": stamp_source,
        "tolerance_s": tolerance_s,
        "split": {"heldout_fraction": heldout_fraction, "block_period": period, "stretch_s": stretch_s, "gap_s": gap_s},
        "counts": {"radar_frames": summary.radar_frames, "paired": summary.paired, "train": summary.train,
                   "heldout": summary.heldout, "dropped": dict(summary.dropped)},
        "duration_s": summary.duration_s,
        "train_s": summary.train_s,
        "heldout_s": summary.heldout_s,
        "files": [{"file": f.relpath, "part": _PART_DIRS[f.part], "bag": f.bag, "start_ns": int(f.stamps[0]),
                   "end_ns": int(f.stamps[-1]), "pairs": len(f.stamps)} for f in files],
    }


def _write_output(out: Path, files: list[_File], manifest: dict[str, Any]) -> None:
    """Everything into a temporary sibling, renamed to ``out`` at the end; removed on any error."""
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}-{secrets.token_hex(4)}"
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp.mkdir()
    except OSError as exc:
        raise BagError(f"output {out}: cannot create: {exc}") from None
    try:
        for sub in _PART_DIRS.values():
            (tmp / sub).mkdir()
        for f in files:
            lidar = np.stack([_unpack_lidar(p) for p in f.lidar_packed])
            write_pair_file(tmp / f.relpath, f.radar, lidar, stamps_ns=f.stamps)
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
        if out.exists():
            raise BagError(f"output {out}: appeared while writing; refusing to overwrite")
        os.rename(tmp, out)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise BagError(f"output {out}: cannot write: {exc}") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
