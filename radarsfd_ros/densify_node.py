"""``densify_node``: single-frame radar densification as a ROS 2 node.

Topics (relative names, so ``--ros-args -r radar/adc:=/my_radar/adc`` remaps them):

=====================  ================================  ===========================================
``radar/adc``   (in)   sensor_msgs/Image 16SC2           one ADC frame, the carrier of
                                                         :mod:`radarsfd_core.radar.adc`; SensorDataQoS
``radar/heatmap`` (in) sensor_msgs/Image mono8 / 32FC1   a 256 x 64 polar radar BEV (RadarHD R_*.png);
                                                         SensorDataQoS
``radarsfd/points``    sensor_msgs/PointCloud2           x y z intensity float32, intensity = ensemble
                                                         confidence; reliable, keep last 5
``radarsfd/occupancy`` nav_msgs/OccupancyGrid            cartesian grid, -1 outside field of view and
                                                         range; reliable, transient local, depth 1
``radarsfd/bev``       sensor_msgs/Image 32FC1           the densified polar BEV 256 x 512 (only with
                                                         ``publish_bev``); reliable, keep last 2
``/diagnostics``       diagnostic_msgs/DiagnosticArray   rates, latency, dropped / rejected frames
=====================  ================================  ===========================================

Outputs carry the input's ``header.stamp`` and ``frame_id`` (the ``frame_id`` parameter, when set,
replaces the frame; an input without a frame gets ``radar``).

Threading: subscription callbacks only decode and validate (a bad frame is rejected there and
never displaces a good one) and hand the frame to one worker thread through a single slot. A
frame arriving while the slot is full replaces the waiting frame, which counts as dropped
(latest frame wins), so latency stays one inference long and memory stays flat whatever the
input rate. The model is loaded once, before the node subscribes; a missing or corrupt model
ends the process at start-up with exit status 1 and a message saying what is wrong.
"""

from __future__ import annotations

import re
import sys
import threading
import time
from collections import deque
from typing import Any, NamedTuple

import numpy as np
import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.qos_overriding_options import QoSOverridingOptions

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import OccupancyGrid
from sensor_msgs.msg import Image, PointCloud2
from std_msgs.msg import Header

from radarsfd_core.errors import RadarSFDError
from radarsfd_core.frame_processing import MAX_SAMPLES, MAX_STEPS, MAX_TORCH_THREADS, FrameProcessor, FrameResult
from radarsfd_core.radar.geometry import RANGE_MAX_M
from radarsfd_core.radar.config import default_radar_config, load_radar_config
from radarsfd_ros.conversions import (
    bev_from_image,
    cube_from_image,
    diagnostic_array,
    image_from_bev,
    occupancy_grid_from_array,
    pointcloud2_from_points,
)

__all__ = ["NODE_NAME", "DensifyNode", "main"]

NODE_NAME = "densify_node"
#: frame used when neither the input nor the ``frame_id`` parameter names one
FALLBACK_FRAME_ID = "radar"
#: seconds between two error logs of the same rejection kind
ERROR_THROTTLE_S = 2.0
#: latencies kept for the diagnostics statistics
_LATENCY_WINDOW = 100
#: distinct throttled error kinds remembered
_MAX_THROTTLE_KEYS = 256
#: seconds of arrivals used for the input rate
_RATE_WINDOW_S = 5.0

POINTS_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
BEV_QOS = QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
OCCUPANCY_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


class _Param(NamedTuple):
    """One declared parameter: default, description, range, and where a runtime change goes."""

    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    read_only: bool = False
    setting: str | None = None  # FrameProcessor setting it maps to (None: node-level or read-only)
    constraints: str = ""


#: All parameters, declared together (name -> spec). Runtime changes of read-only ones are refused
#: by rclpy with "parameter is read-only"; the others are validated, then applied to the next frame.
PARAMETERS: dict[str, _Param] = {
    "radar_config": _Param("", "radar config file (.yaml, TI .cfg, mmWave Studio .json); empty = RadarHD AWR1843BOOST",
                           read_only=True),
    "model_dir": _Param("", "RadarSFD pipeline directory; empty = the shipped model", read_only=True),
    "device": _Param("cpu", "torch device of the model", read_only=True, constraints="cpu, cuda or cuda:N"),
    "dtype": _Param("float32", "inference precision (bfloat16: bf16 autocast, fp32 weights)", read_only=True,
                    constraints="float32 or bfloat16"),
    "steps": _Param(0, "DDIM sampling steps; 0 = the model's recommendation", 0, MAX_STEPS, setting="steps"),
    "samples": _Param(0, "ensemble size K (confidence from the spread); 0 = the model's", 0, MAX_SAMPLES,
                      setting="samples"),
    "seed": _Param(0, "seed of every frame's sampling (same frame, same seed, same output)", 0, 2**31 - 1,
                   setting="seed"),
    "torch_threads": _Param(0, "intra-op threads of the inference thread; 0 = torch's default", 0, MAX_TORCH_THREADS,
                            setting="torch_threads"),
    "point_threshold": _Param(-1.0, "BEV value (0..1) a pixel must exceed to become a point; < 0 = the model's",
                              -1.0, 1.0, setting="point_threshold", constraints="< 1"),
    "light_threshold": _Param(0.05, "preprocessing: keep radar cells >= this fraction of the frame maximum (RadarHD 0.05)",
                              0.0, 1.0, setting="light_threshold"),
    "occupancy_resolution_m": _Param(0.05, "occupancy cell size, metres", 0.01, 1.0, setting="occupancy_resolution_m"),
    "occupancy_extent_m": _Param(RANGE_MAX_M, "occupancy grid reach: x in [0, e], y in [-e, e], metres", 0.5,
                                 RANGE_MAX_M, setting="occupancy_extent_m"),
    "field_of_view_deg": _Param(180.0, "occupancy: cells outside +-fov/2 azimuth are unknown (-1)", 1.0, 180.0,
                                setting="field_of_view_deg"),
    "publish_bev": _Param(False, "also publish the densified polar BEV on radarsfd/bev"),
    "frame_id": _Param("", "frame of the outputs; empty = the input's header.frame_id"),
    "diagnostics_period_s": _Param(1.0, "seconds between /diagnostics messages", 0.1, 60.0, read_only=True),
}


def _descriptor(name: str, spec: _Param) -> ParameterDescriptor:
    d = ParameterDescriptor(name=name, description=spec.description, read_only=spec.read_only,
                            additional_constraints=spec.constraints)
    if spec.lo is not None:
        if isinstance(spec.default, int) and not isinstance(spec.default, bool):
            d.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(spec.lo), to_value=float(spec.hi), step=0.0)]
    return d


class _Frame(NamedTuple):
    """A validated frame waiting for the worker."""

    kind: str  # "adc" or "heatmap"
    data: np.ndarray  # cube (chirp, rx, sample) or BEV (256, 64)
    header: Header
    received: float  # time.monotonic() at arrival


class DensifyNode(Node):
    """The densify node (module docstring); raises RadarSFDError when the model or config cannot load."""

    def __init__(self, **kwargs: Any):
        super().__init__(NODE_NAME, **kwargs)
        for name, spec in PARAMETERS.items():
            self.declare_parameter(name, spec.default, _descriptor(name, spec))
        p = {name: self.get_parameter(name).value for name in PARAMETERS}

        config = load_radar_config(p["radar_config"]) if p["radar_config"] else default_radar_config()
        t0 = time.perf_counter()
        self.processor = FrameProcessor(
            p["model_dir"] or None, config, device=p["device"], dtype=p["dtype"],
            **self._settings_from(p, defaults=True),
        )
        self._model_label = str(self.processor.model_dir or self.processor.model_name)
        self.get_logger().info(
            f"loaded model {self.processor.model_name} ({self._model_label}) in {time.perf_counter() - t0:.1f} s; "
            f"radar {config.name}; settings {self.processor.settings._asdict()}"
        )
        self._publish_bev = bool(p["publish_bev"])
        self._frame_id = str(p["frame_id"])

        # bookkeeping (guarded by _lock; the worker and the executor thread both touch it)
        self._lock = threading.Lock()
        self._cv = threading.Condition(self._lock)
        self._pending: _Frame | None = None
        self._stop = False
        self._received = 0
        self._processed = 0
        self._dropped = 0
        self._failed = 0
        self._rejected: dict[str, int] = {}
        self._last_rejection = ""
        self._arrivals: deque[float] = deque()
        self._latencies: deque[float] = deque(maxlen=_LATENCY_WINDOW)
        self._last_timings: dict[str, float] = {}
        self._last_logged: dict[str, float] = {}
        self._period_counts = (0, 0, 0)  # received, dropped, rejected at the last diagnostics message

        self.points_pub = self.create_publisher(PointCloud2, "radarsfd/points", POINTS_QOS)
        self.occupancy_pub = self.create_publisher(OccupancyGrid, "radarsfd/occupancy", OCCUPANCY_QOS)
        self.bev_pub = self.create_publisher(Image, "radarsfd/bev", BEV_QOS)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._worker = threading.Thread(target=self._work, name="densify_worker", daemon=True)
        self._worker.start()
        overrides = QoSOverridingOptions.with_default_policies()
        self.adc_sub = self.create_subscription(Image, "radar/adc", self._on_adc, qos_profile_sensor_data,
                                                qos_overriding_options=overrides)
        self.heatmap_sub = self.create_subscription(Image, "radar/heatmap", self._on_heatmap, qos_profile_sensor_data,
                                                    qos_overriding_options=overrides)
        # steady clock: diagnostics keep coming while a simulated /clock is paused or absent
        self.diagnostics_timer = self.create_timer(float(p["diagnostics_period_s"]), self._publish_diagnostics,
                                                   clock=Clock(clock_type=ClockType.STEADY_TIME))

    # ------------------------------------------------------------------ parameters
    def _settings_from(self, values: dict[str, Any], defaults: bool = False) -> dict[str, Any]:
        """FrameProcessor keyword settings from parameter values (0 / negative mean 'the model's')."""
        out: dict[str, Any] = {}
        model_cfg = None if defaults else self.processor.pipeline.config
        for name, value in values.items():
            spec = PARAMETERS.get(name)
            if spec is None or spec.setting is None:
                continue
            if name == "steps" and value == 0:
                value = None if defaults else model_cfg.num_inference_steps
            elif name == "samples" and value == 0:
                value = None if defaults else model_cfg.ensemble_size
            elif name == "point_threshold" and value < 0:
                value = None if defaults else model_cfg.point_threshold
            elif name == "torch_threads" and defaults and value == 0:
                value = None
            out[spec.setting] = value
        return out

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate every change first, then apply all of them (or none)."""
        values = {p.name: p.value for p in params}
        try:
            changes = self._settings_from(values)
            self.processor.validate(**changes)
        except (RadarSFDError, ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if changes:
            self.processor.update(**changes)
        if "publish_bev" in values:
            self._publish_bev = bool(values["publish_bev"])
        if "frame_id" in values:
            self._frame_id = str(values["frame_id"])
        ours = {k: v for k, v in values.items() if k in PARAMETERS}
        if ours:
            self.get_logger().info(f"parameters changed: {ours}")
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ input
    def _arrived(self) -> float:
        now = time.monotonic()
        with self._lock:
            self._received += 1
            self._arrivals.append(now)
            while self._arrivals and now - self._arrivals[0] > _RATE_WINDOW_S:
                self._arrivals.popleft()
        return now

    def _reject(self, topic: str, exc: Exception) -> None:
        text = f"{topic}: frame rejected: {exc}"
        with self._lock:
            self._rejected[topic] = self._rejected.get(topic, 0) + 1
            self._last_rejection = text
        # throttled per topic and problem (the message without its numbers), so each kind shows up
        self._log_throttled(f"{topic}/{re.sub(r'[-+.0-9e]+', '#', str(exc))[:80]}", text)

    def _log_throttled(self, key: str, text: str) -> None:
        now = time.monotonic()
        if len(self._last_logged) > _MAX_THROTTLE_KEYS:  # keys hold sender-chosen text: keep the dict bounded
            self._last_logged.clear()
        if now - self._last_logged.get(key, -np.inf) >= ERROR_THROTTLE_S:
            self._last_logged[key] = now
            self.get_logger().error(text)

    def _submit(self, frame: _Frame) -> None:
        with self._cv:
            if self._pending is not None:
                self._dropped += 1
            self._pending = frame
            self._cv.notify()

    def _on_adc(self, msg: Image) -> None:
        received = self._arrived()
        try:
            cube = cube_from_image(msg, self.processor.radar_config)
        except ValueError as exc:
            self._reject("radar/adc", exc)
            return
        self._submit(_Frame("adc", cube, msg.header, received))

    def _on_heatmap(self, msg: Image) -> None:
        received = self._arrived()
        try:
            bev = bev_from_image(msg)
        except ValueError as exc:
            self._reject("radar/heatmap", exc)
            return
        self._submit(_Frame("heatmap", bev, msg.header, received))

    # ------------------------------------------------------------------ worker
    def _work(self) -> None:
        while True:
            with self._cv:
                while self._pending is None and not self._stop:
                    self._cv.wait()
                if self._stop:
                    return
                frame, self._pending = self._pending, None
            topic = "radar/adc" if frame.kind == "adc" else "radar/heatmap"
            try:
                result = (self.processor.process_adc(frame.data) if frame.kind == "adc"
                          else self.processor.densify_bev(frame.data))
                self._publish(result, frame)
            except ValueError as exc:  # a frame the core refuses (RadarSFDError derive from it)
                self._reject(topic, exc)
            except Exception as exc:  # never let one frame end the worker
                with self._lock:
                    self._failed += 1
                self._log_throttled(f"worker/{type(exc).__name__}", f"{topic}: processing failed: {type(exc).__name__}: {exc}")

    def _publish(self, result: FrameResult, frame: _Frame) -> None:
        frame_id = self._frame_id or frame.header.frame_id or FALLBACK_FRAME_ID
        header = Header(stamp=frame.header.stamp, frame_id=frame_id)
        self.points_pub.publish(pointcloud2_from_points(result.points, result.intensity, header))
        self.occupancy_pub.publish(occupancy_grid_from_array(result.occupancy, header))
        if self._publish_bev:
            self.bev_pub.publish(image_from_bev(result.bev, header))
        latency_ms = (time.monotonic() - frame.received) * 1e3
        with self._lock:
            self._processed += 1
            self._latencies.append(latency_ms)
            self._last_timings = dict(result.timings._asdict(), points=len(result.points))

    # ------------------------------------------------------------------ diagnostics
    def diagnostics_values(self) -> dict[str, Any]:
        """The numbers /diagnostics reports (also handy in tests)."""
        with self._lock:
            arrivals = list(self._arrivals)
            latencies = np.array(self._latencies) if self._latencies else np.zeros(0)
            rejected = dict(self._rejected)
            values: dict[str, Any] = {
                "frames_received": self._received,
                "frames_processed": self._processed,
                "frames_dropped": self._dropped,
                "frames_rejected": sum(rejected.values()),
                "frames_failed": self._failed,
            }
            for topic in ("radar/adc", "radar/heatmap"):
                values[f"frames_rejected.{topic}"] = rejected.get(topic, 0)
            values["last_rejection"] = self._last_rejection or "none"
            timings = dict(self._last_timings)
        span = arrivals[-1] - arrivals[0] if len(arrivals) > 1 else 0.0
        values["input_rate_hz"] = (len(arrivals) - 1) / span if span > 0 else 0.0
        values["latency_ms_last"] = float(latencies[-1]) if latencies.size else 0.0
        values["latency_ms_mean"] = float(latencies.mean()) if latencies.size else 0.0
        values["latency_ms_max"] = float(latencies.max()) if latencies.size else 0.0
        for key, value in timings.items():
            values[f"last_{key}"] = value
        s = self.processor.settings
        values.update(model=self.processor.model_name, model_dir=self._model_label, steps=s.steps,
                      samples=s.samples, point_threshold=s.point_threshold, seed=s.seed)
        return values

    def _publish_diagnostics(self) -> None:
        values = self.diagnostics_values()
        counts = (values["frames_received"], values["frames_dropped"], values["frames_rejected"])
        received, dropped, rejected = (a - b for a, b in zip(counts, self._period_counts))
        self._period_counts = counts
        level, message = "ok", "densifying"
        if values["frames_received"] == 0:
            message = "waiting for radar/adc or radar/heatmap"
        if dropped:
            level, message = "warn", f"dropped {dropped} of {received} frames: inference slower than the input"
        if rejected:
            level, message = "warn", f"rejected {rejected} frames: {values['last_rejection']}"
        status = (level, f"{self.get_name()}: densification", self.processor.radar_config.name, message, values)
        self.diagnostics_pub.publish(diagnostic_array(self.get_clock().now().to_msg(), [status]))

    # ------------------------------------------------------------------ shutdown
    def destroy_node(self) -> None:
        """Stop the worker (it finishes the frame in hand, at most one inference) and destroy the node."""
        with self._cv:
            self._stop = True
            self._cv.notify_all()
        if self._worker.is_alive() and self._worker is not threading.current_thread():
            self._worker.join(timeout=30.0)
        super().destroy_node()


def _fail(text: str) -> int:
    rclpy.logging.get_logger(NODE_NAME).fatal(text)
    print(f"{NODE_NAME}: {text}", file=sys.stderr)
    return 1


def main(args: list[str] | None = None) -> int:
    """Entry point (``ros2 run radarsfd_ros densify_node``); returns the exit status."""
    rclpy.init(args=args)
    node = None
    status = 0
    try:
        node = DensifyNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (RadarSFDError, InvalidParameterValueException, ParameterException) as exc:
        status = _fail(f"cannot start: {exc}")
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == "__main__":
    sys.exit(main())
