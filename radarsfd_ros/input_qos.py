"""Input subscriptions whose reliability matches the radar driver's (``input_reliability``).

A best-effort subscription matches every publisher but turns a reliable publisher's link into a
best-effort one: a reliable driver sending 1.5 MB raw frames without the large-frame Fast DDS
profile then loses nearly all of them, silently. A reliable subscription keeps such a link
lossless, but does not match a best-effort publisher at all. Neither fixed choice suits every
driver, so ``input_reliability`` (default ``auto``) follows the publishers:

``auto``
    Subscribe with the reliability the discovered publishers offer, the rule rosbag2 applies when
    it records (``Rosbag2QoS::adapt_request_to_offers``): reliable when *every* publisher offers
    reliable, else best effort, which is the one choice that matches them all. The publishers
    are looked up again as soon as one matches or leaves (the subscription's matched event) and
    every ``recheck_period_s`` (steady clock, one graph query, no DDS traffic; this also sees a
    publisher that appears without matching); when the choice changes, the subscription is made
    again with the same callback and one info line says what changed and why. Before any
    publisher is discovered it subscribes best effort: that matches whatever driver comes first,
    and the look its match triggers makes a reliable driver's link reliable within milliseconds,
    before its first frames. With no publisher left it keeps what it has.
``reliable`` / ``best_effort``
    Fixed (a reliable input does not match a best-effort driver).

rclpy's QoS override parameters keep working and win:
``qos_overrides.<topic>.subscription.reliability`` (and ``.history``, ``.depth``), as
``QoSOverridingOptions.with_default_policies()`` names them, with ``<topic>`` resolved (remapped).
``history`` and ``depth`` are always declared, read-only, as rclpy does. ``reliability`` is declared
only when it is given (on the command line, in a params file or as a constructor override): a
declared read-only parameter could not follow what ``auto`` picks, so it would show a value no
longer in use. Given, it fixes the reliability whatever ``input_reliability`` says. The parameters
are declared once per node and topic (rclpy raises ParameterAlreadyDeclaredException on a second
declaration): a subscription made again, or a second :class:`InputSubscription` on the same topic
(a lifecycle node activated again), reads the declared values.

Other policies are SensorDataQoS's: keep last ``depth`` (5), volatile.
"""

from __future__ import annotations

import copy
import threading
from typing import Any, Callable

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from radarsfd_core.errors import ConfigError

__all__ = ["DEFAULT_DEPTH", "INPUT_RELIABILITY", "InputSubscription", "adapt_to_offers", "check_input_reliability"]

INPUT_RELIABILITY: tuple[str, ...] = ("auto", "reliable", "best_effort")
#: SensorDataQoS's depth
DEFAULT_DEPTH = 5
#: what ``auto`` subscribes with before any publisher is discovered (matches every publisher)
BEFORE_DISCOVERY = "best_effort"

_POLICY = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT}


def check_input_reliability(value: str) -> str:
    """``value`` when it is one of :data:`INPUT_RELIABILITY`, else ConfigError naming it."""
    if not isinstance(value, str) or value not in INPUT_RELIABILITY:
        raise ConfigError(f"input_reliability: expected one of {', '.join(INPUT_RELIABILITY)}, got {value!r}")
    return value


def adapt_to_offers(reliable: int, total: int) -> str | None:
    """rosbag2's rule: ``reliable`` when all ``total`` publishers offer it, else ``best_effort``; None without any."""
    if total <= 0:
        return None
    return "reliable" if reliable == total else "best_effort"


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _census_text(reliable: int, total: int) -> str:
    """'1 reliable publisher', '2 reliable and 1 best-effort publishers', 'no publisher yet'."""
    if total == 0:
        return "no publisher discovered"
    other = total - reliable
    if reliable and other:
        return f"{reliable} reliable and {_plural(other, 'best-effort publisher')}"
    return _plural(total, "reliable publisher" if reliable else "best-effort publisher")


class InputSubscription:
    """One input subscription whose reliability follows ``reliability`` (module docstring).

    ``node.create_subscription`` with ``msg_type``, ``topic`` (relative names are remapped as
    usual) and ``callback``; the callback stays the same across re-subscriptions. ``destroy()``
    takes down the subscription and its re-check timer.
    """

    def __init__(self, node: Any, msg_type: type, topic: str, callback: Callable[[Any], None],
                 reliability: str = "auto", *, depth: int = DEFAULT_DEPTH, recheck_period_s: float = 1.0,
                 qos_overriding: bool = True, callback_group: Any = None):
        self.mode = check_input_reliability(reliability)
        if not recheck_period_s > 0:
            raise ConfigError(f"recheck_period_s: expected > 0, got {recheck_period_s!r}")
        self.node = node
        self._msg_type = msg_type
        self._topic = topic  # as given: create_subscription resolves and remaps it
        self._resolved = node.resolve_topic_name(topic)
        self._callback = callback
        self._callback_group = callback_group
        self._lock = threading.RLock()
        qos = copy.copy(qos_profile_sensor_data)
        qos.history, qos.depth = HistoryPolicy.KEEP_LAST, int(depth)
        #: the qos_overrides parameter that fixes the reliability ("" when none does)
        self.pinned_by = ""
        if qos_overriding:
            qos = self._apply_overrides(qos)
        self._qos = qos
        self._census = (0, 0)  # (reliable publishers, publishers) at the last look
        self._soon = None  # the one-shot re-check timer a match event starts
        if self.pinned_by:
            first = qos.reliability
        elif self.mode == "auto":
            self._census = self._look()
            first = _POLICY[adapt_to_offers(*self._census) or BEFORE_DISCOVERY]
        else:
            first = _POLICY[self.mode]
        self._subscription = self._subscribe(first)
        self._timer = None
        if self.mode == "auto" and not self.pinned_by:
            self._timer = node.create_timer(float(recheck_period_s), self.recheck, callback_group=callback_group,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))

    # ------------------------------------------------------------------ QoS parameters
    def _declared(self, name: str, default: Any, policy: str) -> Any:
        """The value of parameter ``name``: declared now (read-only, like rclpy's), or as declared before."""
        if self.node.has_parameter(name):
            return self.node.get_parameter(name).value
        descriptor = ParameterDescriptor(description=f"{policy} for subscription `{self._resolved}` with id `None`",
                                         read_only=True)
        return self.node.declare_parameter(name, default, descriptor).value

    def _apply_overrides(self, qos: QoSProfile) -> QoSProfile:
        prefix = f"qos_overrides.{self._resolved}.subscription."
        history = str(self._declared(prefix + "history", qos.history.name.lower(), "history"))
        depth = self._declared(prefix + "depth", int(qos.depth), "depth")
        try:
            qos.history = HistoryPolicy[history.upper()]
        except KeyError:
            raise ConfigError(f"{prefix}history: expected keep_last, keep_all or system_default, got {history!r}") from None
        if not isinstance(depth, int) or isinstance(depth, bool) or depth < 0:
            raise ConfigError(f"{prefix}depth: expected an integer >= 0, got {depth!r}")
        qos.depth = depth
        name = prefix + "reliability"
        # given on the command line / in a params file / as a constructor override (rclpy's declare_parameter
        # consults the same table; rclpy offers no public accessor), or declared by an earlier subscription
        given = name in getattr(self.node, "_parameter_overrides", {})
        if given or self.node.has_parameter(name):
            value = str(self._declared(name, "best_effort", "reliability"))
            try:
                qos.reliability = ReliabilityPolicy[value.upper()]
            except KeyError:
                raise ConfigError(f"{name}: expected reliable, best_effort, system_default or best_available, "
                                  f"got {value!r}") from None
            self.pinned_by = name
        return qos

    # ------------------------------------------------------------------ subscription
    def _subscribe(self, reliability: ReliabilityPolicy) -> Any:
        qos = copy.copy(self._qos)
        qos.reliability = reliability
        events = SubscriptionEventCallbacks(matched=self._on_matched) if self.mode == "auto" and not self.pinned_by \
            else None
        return self.node.create_subscription(self._msg_type, self._topic, self._callback, qos,
                                             callback_group=self._callback_group, event_callbacks=events)

    def _on_matched(self, _status: Any) -> None:
        """A publisher matched or left: look again now, not at the next period, so a reliable driver's
        first frames already travel reliable. The re-check runs from a one-shot timer, outside the
        event callback of the subscription it may replace."""
        with self._lock:
            if self._subscription is None or self._soon is not None:
                return
            self._soon = self.node.create_timer(0.0, self._recheck_soon, callback_group=self._callback_group,
                                                clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _recheck_soon(self) -> None:
        with self._lock:
            if self._soon is not None:
                self.node.destroy_timer(self._soon)
                self._soon = None
        self.recheck()

    def _look(self) -> tuple[int, int]:
        """(publishers offering reliable, publishers) on the topic, from the node's graph cache."""
        infos = self.node.get_publishers_info_by_topic(self._resolved)
        reliable = sum(1 for info in infos if info.qos_profile.reliability == ReliabilityPolicy.RELIABLE)
        return reliable, len(infos)

    def recheck(self) -> bool:
        """Look at the publishers again (the timer does, every ``recheck_period_s``); True when it re-subscribed."""
        with self._lock:
            if self._subscription is None or self.mode != "auto" or self.pinned_by:
                return False
            self._census = census = self._look()
            wanted = adapt_to_offers(*census)
            current = self.reliability
            if wanted is None or wanted == current:
                return False
            reliable, total = census
            if wanted == "reliable":
                why = f"every publisher offers reliable ({_census_text(reliable, total)})"
            elif reliable:
                other = total - reliable
                why = (f"{other} of {total} publishers offer{'s' if other == 1 else ''} best effort only, "
                       f"which a reliable subscription would not match")
            else:
                why = _census_text(reliable, total)
            self.node.destroy_subscription(self._subscription)
            self._subscription = self._subscribe(_POLICY[wanted])
        self.node.get_logger().info(f"{self._resolved}: input reliability {current} -> {wanted} "
                                    f"(input_reliability auto): {why}; subscribed again")
        return True

    # ------------------------------------------------------------------ state
    @property
    def subscription(self) -> Any:
        """The rclpy Subscription in use now (replaced when ``auto`` re-subscribes); None after destroy()."""
        return self._subscription

    @property
    def reliability(self) -> str:
        """``reliable`` or ``best_effort``: the subscription's reliability now (another rclpy name when an
        override asks for ``system_default`` / ``best_available``)."""
        with self._lock:
            sub = self._subscription
            policy = sub.qos_profile.reliability if sub is not None else self._qos.reliability
        return policy.name.lower()

    @property
    def publisher_count(self) -> int:
        """Publishers matched with the subscription now (0 after destroy())."""
        with self._lock:
            return self._subscription.get_publisher_count() if self._subscription is not None else 0

    @property
    def topic_name(self) -> str:
        """The resolved (remapped, fully qualified) topic."""
        return self._resolved

    def describe(self) -> str:
        """E.g. ``/radar/adc: reliable (auto, 1 reliable publisher)``; fixed modes say how many publishers match."""
        with self._lock:
            if self._subscription is None:
                return f"{self._resolved}: closed"
            reliability = self.reliability
            reliable, total = self._census = self._look()
            if self.mode == "auto" and not self.pinned_by:
                return f"{self._resolved}: {reliability} (auto, {_census_text(reliable, total)})"
            why = self.pinned_by or f"input_reliability {self.mode}"
            return (f"{self._resolved}: {reliability} ({why}, {self.publisher_count} of "
                    f"{_plural(total, 'publisher')} matched)")

    def destroy(self) -> None:
        """Destroy the subscription and the re-check timer (idempotent)."""
        with self._lock:
            for timer in (self._timer, self._soon):
                if timer is not None:
                    self.node.destroy_timer(timer)
            self._timer = self._soon = None
            if self._subscription is not None:
                self.node.destroy_subscription(self._subscription)
                self._subscription = None
