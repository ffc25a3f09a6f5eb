"""FrameHealth's rules on their own (no DDS): levels, frame loss from stamp gaps, the rate window, percentiles.

The same rules are checked on the real runtime in test_diagnostics.py; here each is pinned with
exact times, so a regression names the rule it breaks.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from radarsfd_ros.frame_health import FRAME_LOSS_FIX, FrameHealth

PERIOD = 0.05  # 20 Hz radar
NS = 1_000_000_000


def feed(h: FrameHealth, t0: float, n: int, stamp0_ns: int, every: int = 1, dt: float = PERIOD) -> float:
    """n frames arriving dt apart whose stamps advance ``every`` radar periods; returns the last time."""
    t = t0
    for i in range(n):
        t = t0 + i * dt
        h.arrived(t, stamp0_ns + int(i * every * PERIOD * NS))
        h.processed_frame(10.0 + i)
    return t


def test_waiting_then_stale_without_frames():
    h = FrameHealth(PERIOD, now=100.0, input_timeout_s=2.0)
    assert h.status(101.0).level == "ok" and "waiting" in h.status(101.0).message
    s = h.status(102.5)
    assert s.level == "stale" and "no frame" in s.message and "input_timeout_s 2" in s.message


def test_stale_after_input_stops_and_the_rate_falls():
    h = FrameHealth(PERIOD, now=0.0, input_timeout_s=1.0, rate_window_s=5.0)
    last = feed(h, 0.0, 100, 5 * NS)  # 20 Hz for 5 s
    ok = h.status(last + 0.01)
    assert ok.level == "ok" and ok.message == "densifying"
    assert ok.values["input_rate_hz"] == pytest.approx(20.0, rel=0.03)
    later = h.status(last + 3.0)
    assert later.level == "stale" and "no new frame" in later.message
    assert later.values["input_rate_hz"] < 12.0  # the window slides on without arrivals
    assert h.status(last + 6.0).values["input_rate_hz"] == 0.0


def test_stamp_gaps_are_frame_loss_with_the_fix_in_the_message():
    h = FrameHealth(PERIOD, now=0.0)
    last = feed(h, 0.0, 40, 5 * NS, every=2, dt=0.1)  # every other frame missing on the way
    s = h.status(last + 0.01)
    assert s.level == "warn" and "frame loss" in s.message and FRAME_LOSS_FIX in s.message
    assert "fastdds_large_frames.xml" in s.message
    assert s.values["frames_lost"] == 39
    assert s.values["frame_loss_fraction"] == pytest.approx(0.5, abs=0.02)


def test_slow_replay_restart_and_zero_stamps_are_not_loss():
    h = FrameHealth(PERIOD, now=0.0)
    last = feed(h, 0.0, 20, 5 * NS, every=1, dt=0.25)  # a bag played at --rate 0.2: stamps contiguous
    feed(h, last + 0.25, 10, 2 * NS)  # loop: stamps start over
    feed(h, last + 3.0, 10, 500 * NS)  # a driver restart far later in stamp time
    for i in range(5):
        h.arrived(last + 5.0 + i * 0.05, 0)  # unstamped driver
    s = h.status(last + 5.3)
    assert s.values["frames_lost"] == 0 and s.level == "ok", s


def test_error_while_the_last_frame_failed_then_ok_again():
    h = FrameHealth(PERIOD, now=0.0)
    h.arrived(0.1, 5 * NS)
    h.failed_frame("radar/adc: processing failed: RuntimeError: out of memory")
    s = h.status(0.2)
    assert s.level == "error" and "inference failed" in s.message and "out of memory" in s.message
    assert s.values["frames_failed"] == 1
    h.arrived(0.15, 5 * NS + int(PERIOD * NS))
    h.processed_frame(12.0)
    assert h.status(0.3).level == "ok"


def test_drops_and_rejections_warn_for_one_period():
    h = FrameHealth(PERIOD, now=0.0)
    h.arrived(0.1)
    h.dropped_frame()
    h.arrived(0.12)
    h.rejected_frame("radar/heatmap", "radar/heatmap: frame rejected: encoding: expected mono8")
    s = h.status(0.2)
    assert s.level == "warn" and "dropped 1 of 2" in s.message and "rejected 1" in s.message
    assert s.values["frames_rejected.radar/heatmap"] == 1
    assert s.values["frames_rejected.radar/adc"] == 0  # every input reported, also before its first rejection
    assert h.status(0.3).level == "ok"  # nothing new in this period


def test_latency_percentiles():
    h = FrameHealth(PERIOD, now=0.0)
    for i, ms in enumerate(range(1, 101)):
        h.arrived(0.01 * i)
        h.processed_frame(float(ms))
    v = h.values(1.0)
    assert v["latency_ms_p50"] == pytest.approx(50.5) and v["latency_ms_p95"] == pytest.approx(95.05)
    assert v["latency_ms_max"] == 100.0 and v["frames_processed"] == 100


def test_bad_frame_period_is_refused():
    with pytest.raises(ValueError, match="frame_period_s"):
        FrameHealth(0.0, now=0.0)


def test_matched_publisher_without_frames_is_an_error_naming_the_profile_export():
    qos = "/radar/adc: reliable (auto, 1 reliable publisher)"
    h = FrameHealth(PERIOD, now=0.0, input_timeout_s=1.0)
    early = h.status(0.5, matched_publishers=1, input_qos=qos)
    assert early.level == "ok" and "waiting" in early.message  # within the timeout: not yet a problem
    s = h.status(1.5, matched_publishers=1, input_qos=qos)
    assert s.level == "error", s
    assert "no frame" in s.message and "1 publisher is matched" in s.message
    assert "export FASTRTPS_DEFAULT_PROFILES_FILE=" in s.message and "fastdds_large_frames.xml" in s.message
    assert "PUBLISHER" in s.message and "stalled" in s.message and FRAME_LOSS_FIX in s.message
    assert qos in s.message
    assert s.values["matched_publishers"] == 1 and s.values["input_qos"] == qos
    # no publisher matched: nothing to fix on the way, the input is just absent
    gone = h.status(1.6, matched_publishers=0)
    assert gone.level == "stale" and "publisher" not in gone.message
    assert gone.values["matched_publishers"] == 0 and gone.values["input_qos"] == "none"
    assert h.status(1.7).level == "stale"  # callers that pass no publisher count keep the old rule


def test_matched_publisher_that_stops_sending_is_an_error_then_ok_when_frames_come():
    h = FrameHealth(PERIOD, now=0.0, input_timeout_s=1.0)
    last = feed(h, 0.0, 20, 5 * NS)
    assert h.status(last + 0.1, matched_publishers=2).level == "ok"
    s = h.status(last + 1.5, matched_publishers=2)
    assert s.level == "error" and "no new frame" in s.message and "2 publishers are matched" in s.message, s
    feed(h, last + 1.6, 3, 5 * NS + 20 * int(PERIOD * NS))
    back = h.status(last + 1.8, matched_publishers=2)
    assert back.level == "ok" and back.message == "densifying", back


def test_the_fix_is_one_shell_line_for_the_publisher():
    line = next(part for part in FRAME_LOSS_FIX.split("`") if part.startswith("export "))
    assert line == ("export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix radarsfd_ros)"
                    "/share/radarsfd_ros/config/fastdds_large_frames.xml")
    assert (Path(__file__).resolve().parents[2] / "config" / "fastdds_large_frames.xml").is_file()  # installed there
