"""Raw frames in a radar driver's own message type, and the stamp every input frame is published with.

**Driver inputs.** When a driver's message package is importable (built in the user's colcon
workspace, or with ``../shared/ros2/build_interfaces.sh VENV WS PKG_DIR``), the densify node
subscribes to it directly, next to the 16SC2 ``radar/adc`` carrier:

=============== ========================= ==============================================================
``radar/iq``    ``xwr_msgs/msg/IQ``        RadarML/xwr_ros raw frames (its ``xwr/iq``), decoded by
                                           :mod:`radarsfd_core.io.raw_formats`; reliability
                                           ``input_reliability`` (:mod:`.input_qos`),
                                           overridable; incomplete frames (``complete`` false) refused
``radar/info``  ``xwr_msgs/msg/ChirpInfo`` the driver's chirp timing (its ``xwr/info``): with no
                                           ``radar_config`` parameter the radar config follows it
=============== ========================= ==============================================================

``input_type``: ``auto`` (default; every driver type that is importable), ``image`` (the 16SC2
carrier only) or ``xwr_iq`` (refuses to start when ``xwr_msgs`` cannot be imported, saying how to
build it). Remap to the driver: ``-r radar/iq:=/xwr/iq -r radar/info:=/xwr/info``.

**Stamps.** ``stamp_source`` (:mod:`radarsfd_core.io.stamps`): ``auto`` keeps the header stamp
and stamps a frame whose header reads 0 with the node clock at arrival (``use_sim_time`` makes that
``/clock``); ``header`` refuses unstamped frames; ``receive`` always uses the arrival time. No
output is ever stamped 0.
"""

from __future__ import annotations

import time
from typing import Any

from builtin_interfaces.msg import Time
from std_msgs.msg import Header

from radarsfd_core.errors import ConfigError
from radarsfd_core.io.raw_formats import cube_from_xwr_iq_msg, radar_config_from_chirp_info
from radarsfd_core.io.stamps import STAMP_POLICIES, check_stamp_policy, choose_stamp_ns
from radarsfd_ros.input_qos import InputSubscription

__all__ = ["INFO_TOPIC", "INPUT_TYPES", "IQ_TOPIC", "STAMP_POLICIES", "XwrIqInput", "open_driver_inputs",
           "stamped_header", "xwr_message_types"]

INPUT_TYPES: tuple[str, ...] = ("auto", "image", "xwr_iq")
IQ_TOPIC = "radar/iq"
INFO_TOPIC = "radar/info"
_BUILD_HINT = ("build RadarML/xwr_ros's xwr_msgs in your workspace (colcon build --packages-select xwr_msgs) "
               "and source its install/setup.bash")


def xwr_message_types() -> tuple[type, type] | None:
    """``(IQ, ChirpInfo)`` of xwr_msgs when that package is importable, else None."""
    try:
        from xwr_msgs.msg import IQ, ChirpInfo
    except ImportError:
        return None
    return IQ, ChirpInfo


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def stamped_header(node: Any, header: Header, policy: str) -> Header:
    """A copy of ``header`` whose stamp follows ``policy`` (node clock at arrival as the fallback).

    Raises StampError (a ConfigError) when the policy leaves no usable stamp.
    """
    stamp = choose_stamp_ns(_stamp_ns(header.stamp), node.get_clock().now().nanoseconds, policy)
    sec, nanosec = divmod(stamp.ns, 1_000_000_000)
    return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=header.frame_id)


class XwrIqInput:
    """``radar/iq`` + ``radar/info`` subscriptions feeding one radar (:class:`~radarsfd_ros.radar_channel.RadarChannel`).

    The topics lie under the radar's namespace (``front/radar/iq`` for radar ``front`` of a list).
    """

    def __init__(self, channel: Any, types: tuple[type, type], config_fixed: bool):
        iq_type, info_type = types
        self.channel = channel
        self.node = channel.node
        self.config_fixed = config_fixed  # radar_config parameter set: frames must match it
        self.base = channel.radar_config
        self.iq_topic, self.info_topic = channel.topic(IQ_TOPIC), channel.topic(INFO_TOPIC)
        self.info: Any = None
        reliability = (str(self.node.get_parameter("input_reliability").value)
                       if self.node.has_parameter("input_reliability") else "auto")
        #: radar/iq follows the driver's reliability (radarsfd_ros.input_qos); destroy() it, not destroy_subscription
        self.iq_input = InputSubscription(self.node, iq_type, self.iq_topic, self._on_iq, reliability)
        self.subscriptions = [
            self.iq_input,
            self.node.create_subscription(info_type, self.info_topic, self._on_info, 10),
        ]

    def _on_info(self, msg: Any) -> None:
        self.info = msg

    def _config_for(self, msg: Any):
        """The radar's config, first replaced by the ChirpInfo-derived one when the driver sent it."""
        channel = self.channel
        if self.config_fixed or self.info is None:
            return channel.radar_config
        dims = msg.iq.layout.dim
        if len(dims) != 4:
            return channel.radar_config  # the decoder names the layout problem
        config = radar_config_from_chirp_info(self.info, int(dims[1].size), int(dims[2].size), self.base)
        if config != channel.radar_config:
            channel.radar_config = config
            self.node.get_logger().info(
                f"radar config from {self.info_topic}: {config.num_tx} tx x {config.num_loops} loops x {config.num_rx} rx x "
                f"{config.samples_per_chirp} samples, slope {config.slope_hz_per_s / 1e12:.3f} MHz/us")
        return config

    def _on_iq(self, msg: Any) -> None:
        d = self.channel
        received = time.monotonic()
        d.health.arrived(received, _stamp_ns(msg.header.stamp))
        try:
            if not msg.complete:
                raise ValueError("IQ.complete is false: the capture card lost packets of this frame")
            cube = cube_from_xwr_iq_msg(msg, self._config_for(msg))
        except ValueError as exc:  # AdcFormatError / ConfigError name the field
            d.reject(self.iq_topic, exc)
            return
        d.submit("adc", cube, msg.header, received)


def open_driver_inputs(channel: Any) -> list[Any]:
    """One radar's driver subscriptions ``input_type`` asks for (empty for ``image``); ConfigError if impossible."""
    node = channel.node
    input_type = str(node.get_parameter("input_type").value)
    if input_type not in INPUT_TYPES:
        raise ConfigError(f"input_type: expected one of {list(INPUT_TYPES)}, got {input_type!r}")
    check_stamp_policy(str(node.get_parameter("stamp_source").value))
    if input_type == "image":
        return []
    types = xwr_message_types()
    if types is None:
        if input_type == "xwr_iq":
            raise ConfigError(f"input_type 'xwr_iq': the xwr_msgs package cannot be imported; {_BUILD_HINT}")
        return []
    fixed = bool(node.get_parameter("radar_config").value) or bool(channel.spec.radar_config)
    iq_input = XwrIqInput(channel, types, fixed)
    node.get_logger().info(f"xwr_msgs found: subscribing to {iq_input.iq_topic} (xwr_msgs/IQ) and "
                           f"{iq_input.info_topic} (ChirpInfo)")
    return iq_input.subscriptions
