"""``densify_node``: single-frame radar densification as a ROS 2 node, for one radar or several.

Topics of a node with one radar (relative names, so ``--ros-args -r radar/adc:=/my_radar/adc`` remaps them):

=====================  ================================  ===========================================
``radar/adc``   (in)   sensor_msgs/Image 16SC2           one ADC frame, the carrier of
                                                         :mod:`radarsfd_core.radar.adc`; QoS matched
                                                         to the publishers (``input_reliability``)
``radar/heatmap`` (in) sensor_msgs/Image mono8 / 32FC1   a 256 x 64 polar radar BEV (RadarHD R_*.png)
``radarsfd/points``    sensor_msgs/PointCloud2           x y z intensity float32, intensity = ensemble
                                                         confidence; reliable, keep last 5
``radarsfd/scan``      sensor_msgs/LaserScan             nearest return per bearing (2-D SLAM);
                                                         ``publish_scan``; reliable, keep last 5
``radarsfd/occupancy`` nav_msgs/OccupancyGrid            cartesian grid, -1 outside field of view and
                                                         range; reliable, transient local, depth 1
``radarsfd/bev``       sensor_msgs/Image 32FC1           the densified polar BEV 256 x 512 (only with
                                                         ``publish_bev``); reliable, keep last 2
``/diagnostics``       diagnostic_msgs/DiagnosticArray   level, frame counts, input rate, frame loss,
                                                         latency percentiles (:mod:`.frame_health`)
=====================  ================================  ===========================================

Several radars (``radars: [front, left]`` and a parameter section per radar, docs/ros.md "Several
radars"): each radar's topics lie under its namespace (``front/radar/adc`` -> ``front/radarsfd/points``
...), each has its own /diagnostics status, and ``radarsfd/fused_occupancy`` (:mod:`.fused_grid`)
combines their grids in ``fused_frame``. The model is loaded once; frames of several radars that
arrive within ``batch_window_s`` go through it in one batched call.

Outputs carry the input's ``header.stamp`` and ``frame_id`` (the ``frame_id`` parameter, or the
radar's ``frame_id``, when set, replaces the frame; an input without a frame gets ``radar``).

Threading: subscription callbacks only decode and validate and leave the frame in its radar's
single slot (:mod:`.radar_channel`: latest frame wins per radar). One worker thread takes the
waiting frames, densifies them together and publishes. The model is loaded once, before the node
subscribes; a missing or corrupt model ends the process at start-up with exit status 1 and a
message saying what is wrong. A radar whose own settings are wrong (a config that does not load,
a topic another radar uses) is left out with an error in the log and in its /diagnostics status;
the others run.

:class:`Densifier` holds all of that and is shared by this plain node and the managed one
(:mod:`radarsfd_ros.densify_lifecycle_node`), which call its steps at different times.
"""

from __future__ import annotations

import gc
import sys
import threading
import time
import warnings
from typing import Any, Callable, NamedTuple

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterValueException, ParameterException, ParameterUninitializedException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from diagnostic_msgs.msg import DiagnosticArray

from radarsfd_core.errors import ConfigError, RadarSFDError
from radarsfd_core.frame_processing import MAX_SAMPLES, MAX_STEPS, MAX_TORCH_THREADS, BatchFrame, FrameProcessor
from radarsfd_core.model.backends import BackendFallbackWarning
from radarsfd_core.radar.geometry import AZIMUTH_LIMIT_DEG, RANGE_MAX_M
from radarsfd_core.radar.config import RadarConfig, default_radar_config, load_radar_config
from radarsfd_ros.conversions import diagnostic_array
from radarsfd_ros.fused_grid import FusedGrid
from radarsfd_ros.input_qos import INPUT_RELIABILITY, check_input_reliability
from radarsfd_ros.radar_channel import (
    BEV_QOS,
    FALLBACK_FRAME_ID,
    OCCUPANCY_QOS,
    POINTS_QOS,
    PendingFrame,
    PublisherFactory,
    RadarChannel,
)
from radarsfd_ros.radar_list import Radar, RadarListError, parse_radar

__all__ = ["BEV_QOS", "FALLBACK_FRAME_ID", "NODE_NAME", "OCCUPANCY_QOS", "PARAMETERS", "POINTS_QOS",
           "RADAR_PARAMETERS", "Densifier", "DensifyNode", "main"]

NODE_NAME = "densify_node"
INPUT_TOPICS = ("radar/adc", "radar/heatmap")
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
    "field_of_view_deg": _Param(2 * AZIMUTH_LIMIT_DEG, "occupancy and scan: bearings outside +-fov/2 are unknown; "
                                "default: what the radar sees", 1.0, 180.0, setting="field_of_view_deg"),
    "publish_bev": _Param(False, "also publish the densified polar BEV on radarsfd/bev"),
    "publish_scan": _Param(True, "publish radarsfd/scan (sensor_msgs/LaserScan: the nearest return per bearing)"),
    "frame_id": _Param("", "frame of the outputs; empty = the input's header.frame_id (one radar; with a radars "
                       "list each radar's <name>.frame_id)"),
    "diagnostics_period_s": _Param(1.0, "seconds between /diagnostics messages", 0.1, 60.0, read_only=True),
    "input_type": _Param("auto", "raw input types: auto (16SC2 radar/adc plus every importable driver type, "
                         "e.g. xwr_msgs/IQ on radar/iq), image, xwr_iq", read_only=True,
                         constraints="auto, image or xwr_iq (radarsfd_ros.driver_inputs)"),
    "input_reliability": _Param("auto", "QoS reliability of the frame inputs: auto = what the discovered publishers "
                                "offer (re-checked as they come and go), reliable, best_effort", read_only=True,
                                constraints=", ".join(INPUT_RELIABILITY)),
    "stamp_source": _Param("auto", "output stamp: auto = header stamp, else arrival time; header; receive",
                           read_only=True, constraints="auto, header or receive"),
    "input_timeout_s": _Param(2.0, "/diagnostics reports STALE after this many seconds without an input frame",
                              0.1, 3600.0, read_only=True),
    # several radars (a radars list); ignored without one
    "batch_window_s": _Param(0.01, "several radars: the worker waits up to this long after a radar's frame for the "
                             "other radars' frames, to densify them in one batched model call", 0.0, 0.2,
                             read_only=True),
    "publish_fused": _Param(True, "several radars: publish radarsfd/fused_occupancy in fused_frame", read_only=True),
    "fused_frame": _Param("base_link", "several radars: frame of the fused occupancy grid", read_only=True),
    "fused_resolution_m": _Param(0.05, "several radars: fused grid cell size, metres", 0.01, 1.0, read_only=True),
    "fused_size_m": _Param(20.0, "several radars: side of the square fused grid centred on fused_frame, metres",
                           1.0, 200.0, read_only=True),
    "fused_rate_hz": _Param(0.0, "several radars: fused grid rate; 0 = the slowest radar's frame rate", 0.0, 100.0,
                            read_only=True),
}

#: The section of one radar in a ``radars`` list (``<name>.<key>``); all read at start-up.
RADAR_PARAMETERS: dict[str, _Param] = {
    "namespace": _Param("", "namespace of this radar's topics; empty = the radar's name", read_only=True),
    "adc_topic": _Param("", "16SC2 raw frame input; empty = <namespace>/radar/adc", read_only=True),
    "heatmap_topic": _Param("", "polar heatmap input; empty = <namespace>/radar/heatmap", read_only=True),
    "radar_config": _Param("", "this radar's config file; empty = the node's radar_config", read_only=True),
    "frame_id": _Param("", "frame of this radar's outputs; empty = the input's header.frame_id", read_only=True),
}
#: ``<name>.pose``: x y z (m) roll pitch yaw (rad) of the radar in fused_frame; absent = from /tf_static
POSE_DESCRIPTION = ("x y z (m) roll pitch yaw (rad, fixed axes) of this radar in fused_frame; unset = from "
                    "/tf_static")


def _descriptor(name: str, spec: _Param) -> ParameterDescriptor:
    d = ParameterDescriptor(name=name, description=spec.description, read_only=spec.read_only,
                            additional_constraints=spec.constraints)
    if spec.lo is not None:
        if isinstance(spec.default, int) and not isinstance(spec.default, bool):
            d.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(spec.lo), to_value=float(spec.hi), step=0.0)]
    return d


def _declare_array(node: Node, name: str, kind: Parameter.Type, description: str) -> list[Any]:
    """Declare a read-only array parameter that may stay unset; its value, or [] when unset."""
    node.declare_parameter(name, kind, ParameterDescriptor(name=name, description=description, read_only=True))
    try:
        return list(node.get_parameter(name).value)
    except ParameterUninitializedException:
        return []


class _Unstarted(NamedTuple):
    """A radar of the list that could not start, and why (its /diagnostics status says so)."""

    spec: Radar
    reason: str


class Densifier:
    """The frame path of a densify node, in steps a plain or a managed node calls.

    ``load`` (model, radar configs, worker thread) -> ``open_outputs`` -> ``open_inputs`` ->
    ``start_diagnostics``; and back: ``stop_diagnostics`` / ``close_inputs`` (no more frames, model
    kept) -> ``close_outputs`` -> ``unload`` (model freed). Parameters are declared at construction.
    """

    def __init__(self, node: Node):
        self.node = node
        for name, spec in PARAMETERS.items():
            node.declare_parameter(name, spec.default, _descriptor(name, spec))
        self.specs, self._bad_sections = self._declare_radars()
        node.add_on_set_parameters_callback(self._on_set_parameters)
        self.processor: FrameProcessor | None = None
        self.channels: list[RadarChannel] = []
        self.unstarted: list[_Unstarted] = []
        self.fused: FusedGrid | None = None
        self.diagnostics_pub = None
        self.diagnostics_timer = None
        self._publish_bev = bool(node.get_parameter("publish_bev").value)
        self._publish_scan = bool(node.get_parameter("publish_scan").value)
        self._frame_id = str(node.get_parameter("frame_id").value)
        self._batch_window_s = float(node.get_parameter("batch_window_s").value)
        self._model_label = ""
        self.cv = threading.Condition()
        self._stop = False
        self._worker: threading.Thread | None = None

    def _param(self, name: str) -> Any:
        return self.node.get_parameter(name).value

    @property
    def multi(self) -> bool:
        """Whether the node runs a ``radars`` list (topics under namespaces, a fused grid)."""
        return bool(self._bad_sections) or (bool(self.specs) and bool(self.specs[0].name))

    # ------------------------------------------------------------------ radars
    def _declare_radars(self) -> tuple[list[Radar], list[_Unstarted]]:
        """The radars the parameters name (one unnamed radar on the node's own topics without a ``radars``
        list), and those whose sections are wrong (:func:`radar_list.parse_radar`: the launch's checks)."""
        names = _declare_array(self.node, "radars", Parameter.Type.STRING_ARRAY,
                               "names of the radars this node densifies, each with a parameter section "
                               "<name>.{namespace, adc_topic, heatmap_topic, radar_config, frame_id, pose}; "
                               "empty = one radar on radar/adc")
        if not names:
            return [Radar("", "", INPUT_TOPICS[0], INPUT_TOPICS[1], "", "", None)], []
        if len(set(names)) != len(names):
            raise ConfigError(f"radars: expected distinct names, got {names}")
        specs, bad = [], []
        fused_frame = str(self._param("fused_frame"))
        for name in names:
            section: dict[str, Any] = {}
            for key, spec in RADAR_PARAMETERS.items():
                full = f"{name}.{key}"
                self.node.declare_parameter(full, spec.default, _descriptor(full, spec))
                if value := str(self.node.get_parameter(full).value):
                    section[key] = value
            pose = _declare_array(self.node, f"{name}.pose", Parameter.Type.DOUBLE_ARRAY, POSE_DESCRIPTION)
            if pose:
                section["pose"] = [float(v) for v in pose]
            try:
                specs.append(parse_radar(name, {name: section}, fused_frame, "parameters"))
            except RadarListError as exc:
                bad.append(_Unstarted(Radar(name, name, "", "", "", "", None), str(exc)))
        return specs, bad

    def _check_radar(self, spec: Radar, started: list[RadarChannel], default: RadarConfig) -> RadarConfig:
        """The radar's config, after the checks that would make it clash with the radars already started."""
        mine = {self.node.resolve_topic_name(t): t for t in (spec.adc_topic, spec.heatmap_topic)}
        for other in started:
            for topic in other.input_topics:
                if self.node.resolve_topic_name(topic) in mine:
                    raise ConfigError(f"input topic {self.node.resolve_topic_name(topic)} is also radar "
                                      f"'{other.label}''s: give each radar its own {spec.name}.adc_topic / "
                                      f"heatmap_topic")
            if spec.frame_id and spec.frame_id == other.spec.frame_id:
                raise ConfigError(f"frame_id {spec.frame_id!r} is also radar '{other.label}''s: two radars need "
                                  f"two frames")
        path = spec.radar_config or str(self._param("radar_config"))
        return load_radar_config(path) if path else default

    # ------------------------------------------------------------------ model
    def load(self) -> None:
        """Load the model and every radar and start the worker; raises RadarSFDError naming the problem.

        With a ``radars`` list, a radar that cannot start is left out (logged, and named in its
        /diagnostics status); only when none can start does this raise.
        """
        p = {name: self._param(name) for name in PARAMETERS}
        check_input_reliability(p["input_reliability"])
        default = load_radar_config(p["radar_config"]) if p["radar_config"] else default_radar_config()
        t0 = time.perf_counter()
        with warnings.catch_warnings():  # the fallback is reported once, through the node's logger
            warnings.simplefilter("ignore", BackendFallbackWarning)
            self.processor = FrameProcessor(
                p["model_dir"] or None, default, backend=p["backend"], device=p["device"], dtype=p["dtype"],
                **self._settings_from(p, defaults=True),
            )
        if self.processor.backend.fallback_reason:
            self.node.get_logger().warning(f"backend auto: using torch, not onnxruntime: {self.processor.backend.fallback_reason}")
        self._model_label = str(self.processor.model_dir or self.processor.model_name)
        self.channels, self.unstarted = [], []
        for u in self._bad_sections:
            self.unstarted.append(u)
            self.node.get_logger().error(f"radar '{u.spec.name}' not started: {u.reason}")
        for spec in self.specs:
            try:
                config = self._check_radar(spec, self.channels, default) if self.multi else default
            except (RadarSFDError, ValueError, OSError) as exc:
                self.unstarted.append(_Unstarted(spec, str(exc)))
                self.node.get_logger().error(f"radar '{spec.name}' not started: {exc}")
                continue
            channel = RadarChannel(self, spec, config)
            if not self.multi:
                channel.frame_id = self._frame_id
            self.channels.append(channel)
        if not self.channels:
            raise ConfigError("no radar could start: " + "; ".join(f"{u.spec.name}: {u.reason}" for u in self.unstarted))
        radars = ", ".join(f"{c.label} ({c.radar_config.name})" for c in self.channels) if self.multi \
            else self.channels[0].radar_config.name
        self.node.get_logger().info(
            f"loaded model {self.processor.model_name} ({self._model_label}) in {time.perf_counter() - t0:.1f} s; "
            f"radar {radars}; backend {self.processor.backend.name} on {self.processor.backend.device}, "
            f"{self.processor.precision}; settings {self.processor.settings._asdict()}"
        )
        if self.multi and p["publish_fused"]:
            self.fused = FusedGrid(self)
        self._stop = False
        self._worker = threading.Thread(target=self._work, name="densify_worker", daemon=True)
        self._worker.start()

    def unload(self) -> None:
        """Stop the worker (it finishes the frames in hand, at most one inference) and free the model."""
        with self.cv:
            self._stop = True
            for channel in self.channels:
                channel.pending = None
            self.cv.notify_all()
        if self._worker is not None and self._worker.is_alive() and self._worker is not threading.current_thread():
            self._worker.join(timeout=30.0)
        self._worker = None
        if self.fused is not None:
            self.fused.release()
            self.fused = None
        if self.processor is not None:
            self.processor = None
            self.channels = []
            gc.collect()
            self.node.get_logger().info("model unloaded")

    @property
    def loaded(self) -> bool:
        return self.processor is not None

    # ------------------------------------------------------------------ topics
    def open_outputs(self, create_publisher: PublisherFactory) -> None:
        """Create the output publishers with ``create_publisher`` (plain or lifecycle)."""
        for channel in self.channels:
            channel.open_outputs(create_publisher)
        if self.fused is not None:
            self.fused.open(create_publisher)
        self.diagnostics_pub = create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)

    def close_outputs(self, destroy_publisher: Callable[[Any], Any]) -> None:
        for channel in self.channels:
            channel.close_outputs(destroy_publisher)
        if self.fused is not None:
            self.fused.close(destroy_publisher)
        if self.diagnostics_pub is not None:
            destroy_publisher(self.diagnostics_pub)
        self.diagnostics_pub = None

    def open_inputs(self) -> None:
        """Create every radar's input subscriptions."""
        for channel in self.channels:
            channel.open_inputs(str(self._param("input_reliability")))

    def close_inputs(self) -> None:
        """Destroy the subscriptions and forget waiting frames: nothing more is published."""
        for channel in self.channels:
            channel.close_inputs()
        with self.cv:
            for channel in self.channels:
                channel.pending = None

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
        if "publish_scan" in values:
            self._publish_scan = bool(values["publish_scan"])
        if "frame_id" in values:
            self._frame_id = str(values["frame_id"])
            if not self.multi:
                for channel in self.channels:
                    channel.frame_id = self._frame_id
        ours = {k: v for k, v in values.items() if k in PARAMETERS}
        if ours and self.processor is not None:
            self.node.get_logger().info(f"parameters changed: {ours}")
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ worker
    def offer(self, channel: RadarChannel, frame: PendingFrame) -> None:
        """A radar's validated frame for the worker; it replaces that radar's waiting frame (counted dropped)."""
        with self.cv:
            if channel.pending is not None:
                channel.health.dropped_frame()
            channel.pending = frame
            self.cv.notify()

    def _take_batch(self) -> list[tuple[RadarChannel, PendingFrame]] | None:
        """Wait for a frame, then up to ``batch_window_s`` after it for the other radars'; None when stopping."""
        with self.cv:
            while not self._stop and not any(c.pending for c in self.channels):
                self.cv.wait()
            if not self._stop and len(self.channels) > 1 and self._batch_window_s > 0:
                deadline = min(c.pending.received for c in self.channels if c.pending) + self._batch_window_s
                while not self._stop and not all(c.pending for c in self.channels):
                    left = deadline - time.monotonic()
                    if left <= 0:
                        break
                    self.cv.wait(left)
            if self._stop:
                return None
            batch = [(c, c.pending) for c in self.channels if c.pending is not None]
            for channel, _ in batch:
                channel.pending = None
            return batch

    def _work(self) -> None:
        processor = self.processor
        while (batch := self._take_batch()) is not None:
            frames = [BatchFrame(f.kind, f.data, c.radar_config if f.kind == "adc" else None) for c, f in batch]
            try:
                results = processor.process_batch(frames, return_errors=True)
            except Exception as exc:  # never let a batch end the worker; each radar's /diagnostics says ERROR
                results = [exc] * len(batch)
            for (channel, frame), result in zip(batch, results):
                topic = channel.input_topic(frame.kind)
                if isinstance(result, ValueError):  # a frame the core refuses (RadarSFDError derive from it)
                    channel.reject(topic, result)
                    continue
                if isinstance(result, Exception):
                    channel.failed(topic, result)
                    continue
                try:
                    header = channel.publish(result, frame, self._publish_bev, self._publish_scan)
                except Exception as exc:
                    channel.failed(topic, exc)
                    continue
                channel.batch_sizes.append(len(batch))
                if header is not None and self.fused is not None:
                    self.fused.offer(channel, result.occupancy, header)

    # ------------------------------------------------------------------ diagnostics
    def _radar_status(self, channel: RadarChannel, now: float) -> tuple[str, str, dict[str, Any]]:
        """(level, message, values) of one radar: its :class:`FrameHealth` plus the model and settings."""
        level, message, values = channel.status(now)
        s = self.processor.settings
        values.update(model=self.processor.model_name, model_dir=self._model_label, steps=s.steps,
                      samples=s.samples, point_threshold=s.point_threshold,
                      point_threshold_far="constant" if s.point_threshold_far is None else s.point_threshold_far,
                      seed=s.seed)
        return level, message, values

    def statuses(self) -> list[tuple[str, str, str, str, dict[str, Any]]]:
        """Every /diagnostics status: one per radar (left-out radars ERROR with the reason), the fused grid."""
        now = time.monotonic()
        node = self.node.get_name()
        out = []
        for channel in self.channels:
            level, message, values = self._radar_status(channel, now)
            name = f"{node}: {channel.label} densification" if channel.label else f"{node}: densification"
            out.append((level, name, channel.radar_config.name, message, values))
        for u in self.unstarted:
            out.append(("error", f"{node}: {u.spec.name} densification", u.spec.name,
                        f"not started: {u.reason}", {"radar": u.spec.name}))
        if self.fused is not None:
            out.append(self.fused.status())
        return out

    def publish_diagnostics(self) -> None:
        if self.processor is None or self.diagnostics_pub is None:
            return
        self.diagnostics_pub.publish(diagnostic_array(self.node.get_clock().now().to_msg(), self.statuses()))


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
