"""The densify node's health: frame counts, input rate, frame loss, latency, and the status they give.

Kept free of rclpy so the rules can be read (and tested) on their own; the node feeds it events
with ``time.monotonic()`` times and publishes :meth:`FrameHealth.status` in diagnostic_updater's
shape (level, message, key/values).

Levels, most severe first:

* ``error``: a publisher is matched on an input, yet no frame arrived for ``input_timeout_s``
  (since the last frame, or since start-up): its frames are lost on the way (large frames
  without the shipped Fast DDS profile on the publisher) or the driver is stalled; the message
  names the fix (:data:`FRAME_LOSS_FIX`).
* ``stale``: no input frame for ``input_timeout_s`` and no publisher matched.
* ``error``: the most recent frame failed in processing (inference raised); cleared by the next
  frame that comes out.
* ``warn``: frames went missing on the way (frame loss, from header-stamp gaps against the radar
  config's frame period), frames were dropped because inference is slower than the input, or
  frames were rejected as malformed, during the last status period.
* ``ok``: densifying, or waiting for the first frame within the timeout.

Frame loss is counted from the ``radar/adc`` header stamps: consecutive stamps ``k`` frame
periods apart mean ``k - 1`` frames never arrived. Stamps are what the driver (or the bag)
recorded, so a bag replayed at ``--rate 0.2`` shows no loss while the arrival rate is a fifth
of the radar's. A stamp that goes back, repeats, or jumps by more than :data:`RESTART_GAP_S`
starts a new stream instead (bag loop, driver restart), and zero stamps are ignored.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from typing import Any, NamedTuple

import numpy as np

__all__ = ["FRAME_LOSS_FIX", "PROFILE_EXPORT", "RESTART_GAP_S", "FrameHealth", "HealthStatus"]

#: the shell line that gives a process the shipped large-frame Fast DDS profile
PROFILE_EXPORT = ("export FASTRTPS_DEFAULT_PROFILES_FILE="
                  "$(ros2 pkg prefix radarsfd_ros)/share/radarsfd_ros/config/fastdds_large_frames.xml")
#: how a user fixes transport loss of large frames (frame-loss warning, matched-but-silent error)
FRAME_LOSS_FIX = (
    f"in the radar driver's (the PUBLISHER's) shell, `{PROFILE_EXPORT}` and restart the driver "
    "(bringup.launch.py and bag_player set it), or publish reliable; see docs/ros.md 'Frame delivery'"
)
#: a stamp gap longer than this (seconds) is a new stream, not lost frames
RESTART_GAP_S = 5.0
#: latencies kept for the percentiles
LATENCY_WINDOW = 200


class HealthStatus(NamedTuple):
    """One status in diagnostic_updater's terms."""

    level: str  # "ok", "warn", "error" or "stale"
    message: str
    values: dict[str, Any]


class FrameHealth:
    """Thread-safe bookkeeping of the node's frames (module docstring); all times are monotonic seconds."""

    def __init__(self, frame_period_s: float, now: float, *, rate_window_s: float = 5.0,
                 input_timeout_s: float = 2.0, loss_warn_fraction: float = 0.02,
                 topics: tuple[str, ...] = ("radar/adc", "radar/heatmap")):
        if not (math.isfinite(frame_period_s) and frame_period_s > 0):
            raise ValueError(f"frame_period_s: expected > 0, got {frame_period_s}")
        self.frame_period_s = float(frame_period_s)
        self.rate_window_s = float(rate_window_s)
        self.input_timeout_s = float(input_timeout_s)
        self.loss_warn_fraction = float(loss_warn_fraction)
        self._lock = threading.Lock()
        self._started = now
        self._arrivals: deque[float] = deque()
        self._losses: deque[tuple[float, int, int]] = deque()  # (time, frames expected, frames lost) per adc frame
        self._latencies: deque[float] = deque(maxlen=LATENCY_WINDOW)
        self._last_stamp_ns: int | None = None
        self.received = self.processed = self.dropped = self.failed = self.lost = 0
        self.rejected: dict[str, int] = dict.fromkeys(topics, 0)  # reported per input, 0 until one is rejected
        self.last_rejection = ""
        self.last_failure = ""
        self._last_failed = False
        self._last_arrival: float | None = None
        self._period_marks = (0, 0, 0)  # dropped, rejected, received at the previous status()

    # ------------------------------------------------------------------ events
    def arrived(self, now: float, stamp_ns: int | None = None) -> None:
        """A frame reached a subscription callback; ``stamp_ns`` (adc frames) feeds the loss count."""
        with self._lock:
            self.received += 1
            self._last_arrival = now
            self._arrivals.append(now)
            self._prune(now)
            if stamp_ns is not None and stamp_ns > 0:
                self._count_gap(now, int(stamp_ns))

    def _count_gap(self, now: float, stamp_ns: int) -> None:
        last, self._last_stamp_ns = self._last_stamp_ns, stamp_ns
        if last is None:
            return
        gap_s = (stamp_ns - last) / 1e9
        if gap_s <= 0 or gap_s > RESTART_GAP_S:
            return  # new stream (loop, restart) or a duplicate
        missing = max(0, round(gap_s / self.frame_period_s) - 1)
        self.lost += missing
        self._losses.append((now, missing + 1, missing))

    def rejected_frame(self, topic: str, text: str) -> None:
        with self._lock:
            self.rejected[topic] = self.rejected.get(topic, 0) + 1
            self.last_rejection = text

    def dropped_frame(self) -> None:
        with self._lock:
            self.dropped += 1

    def processed_frame(self, latency_ms: float) -> None:
        with self._lock:
            self.processed += 1
            self._latencies.append(float(latency_ms))
            self._last_failed = False

    def failed_frame(self, text: str) -> None:
        with self._lock:
            self.failed += 1
            self.last_failure = text
            self._last_failed = True

    def reset_stream(self) -> None:
        """Forget the last stamp (inputs closed and reopened: the gap is not loss)."""
        with self._lock:
            self._last_stamp_ns = None

    # ------------------------------------------------------------------ report
    def _prune(self, now: float) -> None:
        while self._arrivals and now - self._arrivals[0] > self.rate_window_s:
            self._arrivals.popleft()
        while self._losses and now - self._losses[0][0] > self.rate_window_s:
            self._losses.popleft()

    def values(self, now: float) -> dict[str, Any]:
        """The key/values of the status (counts since start-up, rates and loss over the window)."""
        with self._lock:
            self._prune(now)
            observed = min(self.rate_window_s, now - self._started)
            rate = len(self._arrivals) / observed if observed > 0 else 0.0
            expected = sum(e for _, e, _ in self._losses)
            lost_window = sum(m for _, _, m in self._losses)
            lat = np.asarray(self._latencies, dtype=float)
            rejected = sum(self.rejected.values())
            out: dict[str, Any] = {
                "frames_received": self.received,
                "frames_processed": self.processed,
                "frames_dropped": self.dropped,
                "frames_rejected": rejected,
                "frames_lost": self.lost,
                "frames_failed": self.failed,
            }
            for topic, n in sorted(self.rejected.items()):
                out[f"frames_rejected.{topic}"] = n
            out.update({
                "input_rate_hz": rate,
                "input_rate_window_s": self.rate_window_s,
                "radar_frame_rate_hz": 1.0 / self.frame_period_s,
                "frame_loss_fraction": lost_window / expected if expected else 0.0,
                "seconds_since_last_frame": (now - self._last_arrival) if self._last_arrival is not None else -1.0,
                "latency_ms_p50": float(np.percentile(lat, 50)) if lat.size else 0.0,
                "latency_ms_p95": float(np.percentile(lat, 95)) if lat.size else 0.0,
                "latency_ms_max": float(lat.max()) if lat.size else 0.0,
                "latency_ms_last": float(lat[-1]) if lat.size else 0.0,
                "last_rejection": self.last_rejection or "none",
                "last_failure": self.last_failure or "none",
            })
            return out

    def status(self, now: float, inputs: str = "radar/adc or radar/heatmap", *, matched_publishers: int = 0,
               input_qos: str = "") -> HealthStatus:
        """The level and message for now (see the module docstring); advances the per-period counters.

        ``matched_publishers``: publishers matched with the input subscriptions now (rclpy's
        ``get_publisher_count``); ``input_qos``: what they subscribe with (``InputSubscription.describe``).
        """
        values = self.values(now)
        values["matched_publishers"] = int(matched_publishers)
        values["input_qos"] = input_qos or "none"
        with self._lock:
            marks = (self.dropped, sum(self.rejected.values()), self.received)
            dropped, rejected, received = (a - b for a, b in zip(marks, self._period_marks))
            self._period_marks = marks
            last_failed = self._last_failed
            since = now - (self._last_arrival if self._last_arrival is not None else self._started)
        if since > self.input_timeout_s:
            what = "no frame" if values["frames_received"] == 0 else "no new frame"
            if matched_publishers > 0:
                n = int(matched_publishers)
                return HealthStatus(
                    "error", f"{what} on {inputs} for {since:.1f} s (input_timeout_s {self.input_timeout_s:g}) "
                             f"although {n} publisher{'s are' if n != 1 else ' is'} matched: its frames are lost on "
                             f"the way (large frames without the Fast DDS profile on the publisher) or the driver "
                             f"is stalled; fix: {FRAME_LOSS_FIX}" + (f"; input {input_qos}" if input_qos else ""),
                    values)
            return HealthStatus("stale", f"{what} on {inputs} for {since:.1f} s "
                                         f"(input_timeout_s {self.input_timeout_s:g})", values)
        if last_failed:
            return HealthStatus("error", f"inference failed: {values['last_failure']}", values)
        warnings = []
        if values["frame_loss_fraction"] > self.loss_warn_fraction:
            warnings.append(
                f"frame loss: {100 * values['frame_loss_fraction']:.0f} % of radar/adc frames missing in the last "
                f"{self.rate_window_s:g} s (header stamp gaps against the {1e3 * self.frame_period_s:g} ms frame "
                f"period; input {values['input_rate_hz']:.1f} Hz); fix: {FRAME_LOSS_FIX}")
        if dropped:
            warnings.append(f"dropped {dropped} of {received} frames: inference slower than the input")
        if rejected:
            warnings.append(f"rejected {rejected} frames: {values['last_rejection']}")
        if warnings:
            return HealthStatus("warn", "; ".join(warnings), values)
        if values["frames_received"] == 0:
            return HealthStatus("ok", f"waiting for {inputs}", values)
        return HealthStatus("ok", "densifying", values)
