"""Static rigid transforms between sensor frames: a small tf tree, pure numpy, no ROS imports.

Why here and not tf2: bags are read offline without a ROS installation, and only the sensors'
fixed mounts matter (``/tf_static``), so a tree of 4 x 4 matrices is enough. The bag pair maker
uses it to put the lidar into the radar frame; fusing several radars can reuse it.

Conventions are tf2's: an edge ``parent -> child`` is the child's pose in the parent frame, i.e.
the matrix ``T_parent_child`` with ``p_parent = T_parent_child @ p_child``;
:meth:`StaticTransformTree.lookup` ``(target, source)`` returns ``T_target_source``, which takes
points given in ``source`` into ``target``. Rotations are unit quaternions ``(x, y, z, w)`` or
roll / pitch / yaw (fixed axes x, y, z: ``R = Rz(yaw) Ry(pitch) Rx(roll)``, as tf2's
``Quaternion.setRPY``). Frame ids are compared without a leading ``/`` (ROS 1 bags often carry one).
"""

from __future__ import annotations

from collections import deque
from typing import Iterable, Sequence

import numpy as np

from radarsfd_core.errors import RadarSFDError

__all__ = [
    "TF_MSG_TYPE",
    "StaticTransformTree",
    "TransformLookupError",
    "matrix_from_quaternion",
    "matrix_from_rpy",
    "read_static_transforms",
    "rpy_from_matrix",
    "transform_from_quaternion",
    "transform_from_xyz_rpy",
    "transform_points",
]

TF_MSG_TYPE = "tf2_msgs/msg/TFMessage"


class TransformLookupError(RadarSFDError, LookupError):
    """Two frames are not connected by the tree (or a frame is unknown)."""


def _frame(frame_id: str) -> str:
    return str(frame_id).lstrip("/")


def matrix_from_quaternion(x: float, y: float, z: float, w: float) -> np.ndarray:
    """3 x 3 rotation of a quaternion ``(x, y, z, w)``; normalised first (recorded ones drift from unit)."""
    q = np.array([x, y, z, w], dtype=np.float64)
    n = float(np.linalg.norm(q))
    if not np.isfinite(n) or n < 1e-9:
        raise ValueError(f"quaternion: expected a non-zero finite (x, y, z, w), got {tuple(q)}")
    x, y, z, w = q / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """3 x 3 rotation ``Rz(yaw) Ry(pitch) Rx(roll)`` (radians, tf2's ``setRPY``)."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def rpy_from_matrix(matrix: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw (radians) of a rotation (or of a 4 x 4 transform's rotation); inverse of :func:`matrix_from_rpy`."""
    r = np.asarray(matrix, dtype=np.float64)[:3, :3]
    pitch = float(np.arcsin(np.clip(-r[2, 0], -1.0, 1.0)))
    if abs(r[2, 0]) < 1 - 1e-9:
        return float(np.arctan2(r[2, 1], r[2, 2])), pitch, float(np.arctan2(r[1, 0], r[0, 0]))
    return 0.0, pitch, float(np.arctan2(-r[0, 1], r[1, 1]))  # gimbal lock: roll folded into yaw


def _transform(xyz: Sequence[float], rotation: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rotation
    t[:3, 3] = np.asarray(xyz, dtype=np.float64).reshape(3)
    return t


def transform_from_xyz_rpy(xyz: Sequence[float] = (0.0, 0.0, 0.0), rpy: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """4 x 4 ``T_parent_child`` of a child at ``xyz`` (metres) rotated by ``rpy`` (radians) in the parent."""
    return _transform(xyz, matrix_from_rpy(*(float(a) for a in rpy)))


def transform_from_quaternion(xyz: Sequence[float], quaternion_xyzw: Sequence[float]) -> np.ndarray:
    """4 x 4 transform of a translation and a quaternion ``(x, y, z, w)`` (a ``geometry_msgs/Transform``)."""
    return _transform(xyz, matrix_from_quaternion(*(float(q) for q in quaternion_xyzw)))


def transform_points(transform: np.ndarray, points_xyz: np.ndarray) -> np.ndarray:
    """``(N, 3)`` points mapped by a 4 x 4 transform (float64)."""
    pts = np.asarray(points_xyz, dtype=np.float64).reshape(-1, 3)
    t = np.asarray(transform, dtype=np.float64)
    return pts @ t[:3, :3].T + t[:3, 3]


def _inverse(transform: np.ndarray) -> np.ndarray:
    inv = np.eye(4)
    inv[:3, :3] = transform[:3, :3].T
    inv[:3, 3] = -transform[:3, :3].T @ transform[:3, 3]
    return inv


class StaticTransformTree:
    """Fixed frames joined by ``parent -> child`` edges; a child has one parent (a later edge replaces it, as in tf2)."""

    def __init__(self) -> None:
        self._parent: dict[str, tuple[str, np.ndarray]] = {}

    def add(self, parent: str, child: str, transform: np.ndarray) -> None:
        """Add the edge ``parent -> child``: ``transform`` is ``T_parent_child`` (the child's pose in the parent)."""
        parent, child = _frame(parent), _frame(child)
        t = np.asarray(transform, dtype=np.float64)
        if t.shape != (4, 4) or not np.all(np.isfinite(t)):
            raise ValueError(f"transform {parent} -> {child}: expected a finite 4 x 4 matrix, got shape {t.shape}")
        if parent == child:
            raise ValueError(f"transform {parent} -> {child}: a frame cannot be its own parent")
        self._parent[child] = (parent, t)

    @property
    def frames(self) -> set[str]:
        """Every frame named by an edge."""
        return set(self._parent) | {p for p, _ in self._parent.values()}

    def edges(self) -> Iterable[tuple[str, str, np.ndarray]]:
        """``(parent, child, T_parent_child)`` of every edge."""
        return ((p, c, t) for c, (p, t) in self._parent.items())

    def _neighbours(self) -> dict[str, list[tuple[str, np.ndarray]]]:
        """frame -> [(neighbour, T_frame_neighbour)], both directions of every edge."""
        out: dict[str, list[tuple[str, np.ndarray]]] = {}
        for child, (parent, t) in self._parent.items():
            out.setdefault(parent, []).append((child, t))
            out.setdefault(child, []).append((parent, _inverse(t)))
        return out

    def can_transform(self, target: str, source: str) -> bool:
        """Whether :meth:`lookup` would find a chain."""
        try:
            self.lookup(target, source)
        except TransformLookupError:
            return False
        return True

    def lookup(self, target: str, source: str) -> np.ndarray:
        """``T_target_source`` (points in ``source`` -> ``target``), composed along the chain; TransformLookupError if none."""
        target, source = _frame(target), _frame(source)
        if target == source:
            return np.eye(4)
        graph = self._neighbours()
        if target not in graph or source not in graph:
            unknown = [f for f in (target, source) if f not in graph]
            raise TransformLookupError(f"frames {unknown} are not in the transform tree (frames: {sorted(graph)})")
        # breadth-first from the target; reached[f] = T_target_f
        reached = {target: np.eye(4)}
        queue = deque([target])
        while queue:
            frame = queue.popleft()
            for nxt, t in graph[frame]:
                if nxt not in reached:
                    reached[nxt] = reached[frame] @ t
                    if nxt == source:
                        return reached[nxt]
                    queue.append(nxt)
        raise TransformLookupError(f"no chain of transforms joins {target!r} and {source!r} (frames: {sorted(graph)})")


def _is_static_topic(topic: str) -> bool:
    return topic == "/tf_static" or topic.endswith("/tf_static") or topic == "tf_static"


def read_static_transforms(reader, topics: Sequence[str] | None = None) -> StaticTransformTree:
    """Every ``tf2_msgs/msg/TFMessage`` transform on the static topics of an open rosbags reader, as a tree.

    ``topics`` default: ``/tf_static`` and namespaced ``.../tf_static`` topics. ``reader`` is any
    object with rosbags ``AnyReader``'s ``connections``, ``messages(connections=...)`` and
    ``deserialize(raw, msgtype)``; an empty tree when the bag has no static transforms.
    """
    conns = [c for c in reader.connections if c.msgtype == TF_MSG_TYPE
             and (c.topic in topics if topics is not None else _is_static_topic(c.topic))]
    tree = StaticTransformTree()
    if not conns:
        return tree
    for conn, _, raw in reader.messages(connections=conns):
        for ts in reader.deserialize(raw, conn.msgtype).transforms:
            tr, rot = ts.transform.translation, ts.transform.rotation
            tree.add(ts.header.frame_id, ts.child_frame_id,
                     transform_from_quaternion((tr.x, tr.y, tr.z), (rot.x, rot.y, rot.z, rot.w)))
    return tree
