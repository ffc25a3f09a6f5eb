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
``/diagnostics``       diagnostic_msgs/DiagnosticArray   level, frame counts, input rate, frame loss,
                                                         latency percentiles (:mod:`.frame_health`)
=====================  ================================  ===========================================

Outputs carry the input's ``header.stamp`` and ``frame_id`` (the ``frame_id`` parameter, when set,
replaces the frame; an input without a frame gets ``radar``).

Threading: subscription callbacks only decode and validate (a bad frame is rejected there and
never displaces a good one) and hand the frame to one worker thread through a single slot. A
frame arriving while the slot is full replaces the waiting frame, which counts as dropped
(latest frame wins), so latency stays one inference long and memory stays flat whatever the
input rate. The model is loaded once, before the node subscribes; a missing or corrupt model
ends the process at start-up with exit status 1 and a message saying what is wrong.

:class:`Densifier` holds all of that and is shared by this plain node and the managed one
(:mod:`radarsfd_ros.densify_lifecycle_node`), which call its steps at different times.
"""

from __future__ import annotations

import gc
import re
import sys
import threading
import time
import warnings
from typing import Any, Callable, NamedTuple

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

from radarsfd_core.errors import ConfigError, RadarSFDError
from radarsfd_core.frame_processing import MAX_SAMPLES, MAX_STEPS, MAX_TORCH_THREADS, FrameProcessor, FrameResult
from radarsfd_core.model.backends import BackendFallbackWarning
from radarsfd_core.radar.geometry import AZIMUTH_LIMIT_DEG, RANGE_MAX_M
from radarsfd_core.radar.config import default_radar_config, load_radar_config
from radarsfd_ros.conversions import (
    bev_from_image,
    cube_from_image,
    diagnostic_array,
    image_from_bev,
    occupancy_grid_from_array,
    pointcloud2_from_points,
)
from radarsfd_ros.driver_inputs import open_driver_inputs, stamped_header
from radarsfd_ros.frame_health import FrameHealth

__all__ = ["NODE_NAME", "PARAMETERS", "Densifier", "DensifyNode", "main"]

NODE_NAME = "densify_node"
#: frame used when neither the input nor the ``frame_id`` parameter names one
FALLBACK_FRAME_ID = "radar"
#: seconds between two error logs of the same rejection kind
ERROR_THROTTLE_S = 2.0
#: distinct throttled error kinds remembered
_MAX_THROTTLE_KEYS = 256
#: seconds of arrivals used for the input rate and the frame-loss fraction
RATE_WINDOW_S = 5.0
INPUT_TOPICS = ("radar/adc", "radar/heatmap")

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
    "backend": _Param("auto", "inference engine; auto = the model's ONNX Runtime graphs when valid, else torch (one warning)",
                      read_only=True, constraints="auto, torch or onnxruntime"),
    "device": _Param("cpu", "device of the model", read_only=True, constraints="cpu, cuda or cuda:N"),
    "dtype": _Param("auto", "inference precision; auto = bfloat16 only on hardware with native bf16 (AMX, AVX512_BF16, "
                    "CUDA), else float32", read_only=True, constraints="auto, float32 or bfloat16"),
    "steps": _Param(0, "DDIM sampling steps; 0 = the model's recommendation", 0, MAX_STEPS, setting="steps"),
    "samples": _Param(0, "ensemble size K (confidence from the spread); 0 = the model's", 0, MAX_SAMPLES,
                      setting="samples"),
    "seed": _Param(0, "seed of every frame's sampling (same frame, same seed, same output)", 0, 2**31 - 1,
                   setting="seed"),
    "torch_threads": _Param(0, "intra-op threads of the inference thread; 0 = torch's default", 0, MAX_TORCH_THREADS,
                            setting="torch_threads"),
    "point_threshold": _Param(-1.0, "BEV value (0..1) a pixel must exceed to become a point; < 0 = the model's "
                              "for the steps x samples in use",
                              -1.0, 1.0, setting="point_threshold", constraints="< 1"),
    "point_threshold_far": _Param(-1.0, "the threshold at 10.8 m of a ramp from point_threshold at 0 m (linear in "
                                  "range); < 0 = the model's ramp while point_threshold is the model's, else constant",
                                  -1.0, 1.0, setting="point_threshold_far", constraints="< 1"),
    "light_threshold": _Param(0.05, "preprocessing: keep radar cells >= this fraction of the frame maximum (RadarHD 0.05)",
                              0.0, 1.0, setting="light_threshold"),
    "occupancy_resolution_m": _Param(0.05, "occupancy cell size, metres", 0.01, 1.0, setting="occupancy_resolution_m"),
    "occupancy_extent_m": _Param(RANGE_MAX_M, "occupancy grid reach: x in [0, e], y in [-e, e], metres", 0.5,
                                 RANGE_MAX_M, setting="occupancy_extent_m"),
    "field_of_view_deg": _Param(2 * AZIMUTH_LIMIT_DEG, "occupancy: cells outside +-fov/2 azimuth are unknown (-1); default: what the radar sees", 1.0, 180.0,
                                setting="field_of_view_deg"),
    "publish_bev": _Param(False, "also publish the densified polar BEV on radarsfd/bev"),
    "frame_id": _Param("", "frame of the outputs; empty = the input's header.frame_id"),
    "diagnostics_period_s": _Param(1.0, "seconds between /diagnostics messages", 0.1, 60.0, read_only=True),
    "input_type": _Param("auto", "raw input types: auto (16SC2 radar/adc plus every importable driver type, "
                         "e.g. xwr_msgs/IQ on radar/iq), image, xwr_iq", read_only=True,
                         constraints="auto, image or xwr_iq (radarsfd_ros.driver_inputs)"),
    "stamp_source": _Param("auto", "output stamp: auto = header stamp, else arrival time; header; receive",
                           read_only=True, constraints="auto, header or receive"),
    "input_timeout_s": _Param(2.0, "/diagnostics reports STALE after this many seconds without an input frame",
                              0.1, 3600.0, read_only=True),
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


#: ``create_publisher``-like callable: the plain node's, or the lifecycle node's lifecycle publishers
PublisherFactory = Callable[..., Any]


class Densifier:
    """The frame path of a densify node, in steps a plain or a managed node calls.

    ``load`` (model, radar config, worker thread) -> ``open_outputs`` -> ``open_inputs`` ->
    ``start_diagnostics``; and back: ``stop_diagnostics`` / ``close_inputs`` (no more frames, model
    kept) -> ``close_outputs`` -> ``unload`` (model freed). Parameters are declared at construction.
    """

    def __init__(self, node: Node):
        self.node = node
        for name, spec in PARAMETERS.items():
            node.declare_parameter(name, spec.default, _descriptor(name, spec))
        node.add_on_set_parameters_callback(self._on_set_parameters)
        self.processor: FrameProcessor | None = None
        self.health: FrameHealth | None = None
        self.inputs: list[Any] = []  # subscriptions, made in open_inputs
        self.points_pub = self.occupancy_pub = self.bev_pub = self.diagnostics_pub = None
        self.diagnostics_timer = None
        self._publish_bev = bool(node.get_parameter("publish_bev").value)
        self._frame_id = str(node.get_parameter("frame_id").value)
        self._model_label = ""
        self._lock = threading.Lock()
        self._cv = threading.Condition(self._lock)
        self._pending: _Frame | None = None
        self._stop = False
        self._worker: threading.Thread | None = None
        self._last_timings: dict[str, float] = {}
        self._last_logged: dict[str, float] = {}

    def _param(self, name: str) -> Any:
        return self.node.get_parameter(name).value

    # ------------------------------------------------------------------ model
    def load(self) -> None:
        """Load the radar config and the model and start the worker; raises RadarSFDError naming the problem."""
        p = {name: self._param(name) for name in PARAMETERS}
        config = load_radar_config(p["radar_config"]) if p["radar_config"] else default_radar_config()
        t0 = time.perf_counter()
        with warnings.catch_warnings():  # the fallback is reported once, through the node's logger
            warnings.simplefilter("ignore", BackendFallbackWarning)
            self.processor = FrameProcessor(
                p["model_dir"] or None, config, backend=p["backend"], device=p["device"], dtype=p["dtype"],
                **self._settings_from(p, defaults=True),
            )
        if self.processor.backend.fallback_reason:
            self.node.get_logger().warning(f"backend auto: using torch, not onnxruntime: {self.processor.backend.fallback_reason}")
        self._model_label = str(self.processor.model_dir or self.processor.model_name)
        self.node.get_logger().info(
            f"loaded model {self.processor.model_name} ({self._model_label}) in {time.perf_counter() - t0:.1f} s; "
            f"radar {config.name}; backend {self.processor.backend.name} on {self.processor.backend.device}, "
            f"{self.processor.precision}; settings {self.processor.settings._asdict()}"
        )
        self.health = FrameHealth(config.frame_period_s, time.monotonic(), rate_window_s=RATE_WINDOW_S,
                                  input_timeout_s=float(p["input_timeout_s"]))
        self._stop = False
        self._worker = threading.Thread(target=self._work, name="densify_worker", daemon=True)
        self._worker.start()

    def unload(self) -> None:
        """Stop the worker (it finishes the frame in hand, at most one inference) and free the model."""
        with self._cv:
            self._stop = True
            self._pending = None
            self._cv.notify_all()
        if self._worker is not None and self._worker.is_alive() and self._worker is not threading.current_thread():
            self._worker.join(timeout=30.0)
        self._worker = None
        if self.processor is not None:
            self.processor = None
            gc.collect()
            self.node.get_logger().info("model unloaded")

    @property
    def loaded(self) -> bool:
        return self.processor is not None

    # ------------------------------------------------------------------ topics
    def open_outputs(self, create_publisher: PublisherFactory) -> None:
        """Create the output publishers with ``create_publisher`` (plain or lifecycle)."""
        self.points_pub = create_publisher(PointCloud2, "radarsfd/points", POINTS_QOS)
        self.occupancy_pub = create_publisher(OccupancyGrid, "radarsfd/occupancy", OCCUPANCY_QOS)
        self.bev_pub = create_publisher(Image, "radarsfd/bev", BEV_QOS)
        self.diagnostics_pub = create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)

    def close_outputs(self, destroy_publisher: Callable[[Any], Any]) -> None:
        for pub in (self.points_pub, self.occupancy_pub, self.bev_pub, self.diagnostics_pub):
            if pub is not None:
                destroy_publisher(pub)
        self.points_pub = self.occupancy_pub = self.bev_pub = self.diagnostics_pub = None

    def open_inputs(self) -> None:
        """Create every input subscription (the one place inputs are made); SensorDataQoS, overridable."""
        overrides = QoSOverridingOptions.with_default_policies()
        self.inputs = [
            self.node.create_subscription(Image, "radar/adc", self._on_adc, qos_profile_sensor_data,
                                          qos_overriding_options=overrides),
            self.node.create_subscription(Image, "radar/heatmap", self._on_heatmap, qos_profile_sensor_data,
                                          qos_overriding_options=overrides),
            *open_driver_inputs(self),  # a driver's own message types (radarsfd_ros.driver_inputs)
        ]

    def close_inputs(self) -> None:
        """Destroy the subscriptions and forget a waiting frame: nothing more is published."""
        for sub in self.inputs:
            self.node.destroy_subscription(sub)
        self.inputs = []
        with self._cv:
            self._pending = None
        if self.health is not None:
            self.health.reset_stream()

    def start_diagnostics(self) -> None:
        # steady clock: diagnostics keep coming while a simulated /clock is paused or absent
        self.diagnostics_timer = self.node.create_timer(float(self._param("diagnostics_period_s")),
                                                        self.publish_diagnostics,
                                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def stop_diagnostics(self) -> None:
        if self.diagnostics_timer is not None:
            self.node.destroy_timer(self.diagnostics_timer)
            self.diagnostics_timer = None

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
                value = None  # the model's threshold for the steps / samples in use
            elif name == "point_threshold_far" and value < 0:
                value = None  # the model's ramp (or constant where point_threshold is given)
            elif name == "torch_threads" and defaults and value == 0:
                value = None
            out[spec.setting] = value
        return out

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate every change first, then apply all of them (or none); without a model, load() reads them."""
        values = {p.name: p.value for p in params}
        if self.processor is not None:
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
        if ours and self.processor is not None:
            self.node.get_logger().info(f"parameters changed: {ours}")
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ input
    def _reject(self, topic: str, exc: Exception) -> None:
        text = f"{topic}: frame rejected: {exc}"
        self.health.rejected_frame(topic, text)
        # throttled per topic and problem (the message without its numbers), so each kind shows up
        self._log_throttled(f"{topic}/{re.sub(r'[-+.0-9e]+', '#', str(exc))[:80]}", text)

    def _log_throttled(self, key: str, text: str) -> None:
        now = time.monotonic()
        if len(self._last_logged) > _MAX_THROTTLE_KEYS:  # keys hold sender-chosen text: keep the dict bounded
            self._last_logged.clear()
        if now - self._last_logged.get(key, -np.inf) >= ERROR_THROTTLE_S:
            self._last_logged[key] = now
            self.node.get_logger().error(text)

    def submit(self, kind: str, data: np.ndarray, header: Header, received: float) -> None:
        """Hand a validated frame to the worker (latest frame wins: a waiting one counts as dropped)."""
        try:  # the stamp policy: an output is never stamped 0
            header = stamped_header(self.node, header, str(self._param("stamp_source")))
        except ConfigError as exc:
            self._reject(INPUT_TOPICS[0] if kind == "adc" else INPUT_TOPICS[1], exc)
            return
        with self._cv:
            if self._pending is not None:
                self.health.dropped_frame()
            self._pending = _Frame(kind, data, header, received)
            self._cv.notify()

    def _on_adc(self, msg: Image) -> None:
        received = time.monotonic()
        self.health.arrived(received, msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        try:
            cube = cube_from_image(msg, self.processor.radar_config)
        except ValueError as exc:
            self._reject("radar/adc", exc)
            return
        self.submit("adc", cube, msg.header, received)

    def _on_heatmap(self, msg: Image) -> None:
        received = time.monotonic()
        self.health.arrived(received)
        try:
            bev = bev_from_image(msg)
        except ValueError as exc:
            self._reject("radar/heatmap", exc)
            return
        self.submit("heatmap", bev, msg.header, received)

    # ------------------------------------------------------------------ worker
    def _work(self) -> None:
        processor = self.processor
        while True:
            with self._cv:
                while self._pending is None and not self._stop:
                    self._cv.wait()
                if self._stop:
                    return
                frame, self._pending = self._pending, None
            topic = "radar/adc" if frame.kind == "adc" else "radar/heatmap"
            try:
                result = (processor.process_adc(frame.data) if frame.kind == "adc"
                          else processor.densify_bev(frame.data))
                self._publish(result, frame)
            except ValueError as exc:  # a frame the core refuses (RadarSFDError derive from it)
                self._reject(topic, exc)
            except Exception as exc:  # never let one frame end the worker; /diagnostics says ERROR
                text = f"{topic}: processing failed: {type(exc).__name__}: {exc}"
                self.health.failed_frame(text)
                self._log_throttled(f"worker/{type(exc).__name__}", text)

    def _publish(self, result: FrameResult, frame: _Frame) -> None:
        frame_id = self._frame_id or frame.header.frame_id or FALLBACK_FRAME_ID
        header = Header(stamp=frame.header.stamp, frame_id=frame_id)
        if self.points_pub is None:  # outputs closed while the frame was in hand
            return
        self.points_pub.publish(pointcloud2_from_points(result.points, result.intensity, header))
        self.occupancy_pub.publish(occupancy_grid_from_array(result.occupancy, header))
        if self._publish_bev:
            self.bev_pub.publish(image_from_bev(result.bev, header))
        self.health.processed_frame((time.monotonic() - frame.received) * 1e3)
        with self._lock:
            self._last_timings = dict(result.timings._asdict(), points=len(result.points))

    # ------------------------------------------------------------------ diagnostics
    def diagnostics_status(self) -> tuple[str, str, dict[str, Any]]:
        """(level, message, values) of /diagnostics now: :class:`FrameHealth` plus model and settings."""
        status = self.health.status(time.monotonic(), inputs=" or ".join(INPUT_TOPICS))
        values = dict(status.values)
        with self._lock:
            values.update({f"last_{key}": value for key, value in self._last_timings.items()})
        s = self.processor.settings
        values.update(model=self.processor.model_name, model_dir=self._model_label, steps=s.steps,
                      samples=s.samples, point_threshold=s.point_threshold,
                      point_threshold_far="constant" if s.point_threshold_far is None else s.point_threshold_far,
                      seed=s.seed)
        return status.level, status.message, values

    def publish_diagnostics(self) -> None:
        if self.processor is None or self.diagnostics_pub is None:
            return
        level, message, values = self.diagnostics_status()
        name = f"{self.node.get_name()}: densification"
        status = (level, name, self.processor.radar_config.name, message, values)
        self.diagnostics_pub.publish(diagnostic_array(self.node.get_clock().now().to_msg(), [status]))


class DensifyNode(Node):
    """The densify node (module docstring); raises RadarSFDError when the model or config cannot load."""

    def __init__(self, **kwargs: Any):
        super().__init__(NODE_NAME, **kwargs)
        self.densifier = Densifier(self)
        self.densifier.load()
        self.densifier.open_outputs(self.create_publisher)
        self.densifier.open_inputs()
        self.densifier.start_diagnostics()

    def destroy_node(self) -> None:
        """Stop the worker (it finishes the frame in hand, at most one inference) and destroy the node."""
        self.densifier.unload()
        super().destroy_node()


def fail(node_name: str, text: str) -> int:
    """Log and print a fatal start-up problem; returns exit status 1."""
    rclpy.logging.get_logger(node_name).fatal(text)
    print(f"{node_name}: {text}", file=sys.stderr)
    return 1


def spin_node(make_node: Callable[[], Node], args: list[str] | None = None) -> int:
    """rclpy init -> build the node -> spin -> clean shutdown, shared by the plain and the managed node.

    A start-up problem (bad parameter, missing model) is exit status 1 with the reason, never a traceback.
    """
    rclpy.init(args=args)
    node = None
    status = 0
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (RadarSFDError, InvalidParameterValueException, ParameterException) as exc:
        status = fail(NODE_NAME, f"cannot start: {exc}")
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


def main(args: list[str] | None = None) -> int:
    """Entry point (``ros2 run radarsfd_ros densify_node``); returns the exit status."""
    return spin_node(DensifyNode, args)

if __name__ == "__main__":
    sys.exit(main())
