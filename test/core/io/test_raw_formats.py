"""xwr_ros ``xwr_msgs/IQ`` bags read back to the right complex cube; stamp policy of the bag reader.

The bags are written with rosbags from the ``.msg`` files of ``../shared/ros2/src/xwr_msgs`` (the
driver's own definitions) when present, and the expected cube is built here sample by sample from
the IIQQ rule (Q0, Q1, I0, I1), independently of the library's vectorised decoder.
"""

from __future__ import annotations

import dataclasses
import struct
from pathlib import Path

import numpy as np
import pytest

from radarsfd_core.errors import AdcFormatError, BagError, ConfigError
from radarsfd_core.io.bags import iter_radar_lidar_pairs
from radarsfd_core.io.raw_formats import (
    XWR_CHIRP_INFO_MSG,
    XWR_IQ_MSG,
    cube_from_xwr_iq,
    radar_config_from_chirp_info,
    xwr_iq_layout,
)
from radarsfd_core.io.stamps import StampError, choose_stamp_ns
from radarsfd_core.radar.config import default_radar_config

XWR_MSGS = Path(__file__).resolve().parents[4] / "shared" / "ros2" / "src" / "xwr_msgs" / "msg"
#: a small AWR1843 frame: 3 TX x 2 loops x 4 RX x 16 samples
CFG = dataclasses.replace(default_radar_config(), num_loops=2, samples_per_chirp=16, name="small")
STAMP0 = 1_700_000_000_000_000_000


def _definitions() -> tuple[str, str]:
    if XWR_MSGS.is_dir():
        return (XWR_MSGS / "IQ.msg").read_text(), (XWR_MSGS / "ChirpInfo.msg").read_text()
    return XWR_IQ_MSG, XWR_CHIRP_INFO_MSG


def writer_store():
    """A Jazzy typestore with the driver's definitions registered from the .msg text."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    iq, info = _definitions()
    types = dict(get_types_from_msg(iq, "xwr_msgs/msg/IQ"))
    types.update(get_types_from_msg(info, "xwr_msgs/msg/ChirpInfo"))
    store.register(types)
    return store


def iiqq_by_hand(cube4: np.ndarray) -> np.ndarray:
    """(loop, tx, rx, sample) complex with integer parts -> IIQQ int16, one group of four at a time."""
    loops, n_tx, n_rx, n_s = cube4.shape
    out = []
    for lp in range(loops):
        for t in range(n_tx):
            for r in range(n_rx):
                for s in range(0, n_s, 2):
                    a, b = cube4[lp, t, r, s], cube4[lp, t, r, s + 1]
                    out += [int(a.imag), int(b.imag), int(a.real), int(b.real)]
    return np.array(out, dtype=np.int16)


def random_frame(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    shape = (CFG.num_loops, CFG.num_tx, CFG.num_rx, CFG.samples_per_chirp)
    return (rng.integers(-2000, 2000, shape) + 1j * rng.integers(-2000, 2000, shape)).astype(np.complex64)


def iq_message(store, frame4: np.ndarray, stamp_ns: int):
    t = store.types
    dims = [t["std_msgs/msg/MultiArrayDimension"](label=label, size=size, stride=stride)
            for label, size, stride in xwr_iq_layout(*frame4.shape)]
    sec, nsec = divmod(stamp_ns, 10**9)
    return t["xwr_msgs/msg/IQ"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id="xwr"),
        iq=t["std_msgs/msg/Int16MultiArray"](layout=t["std_msgs/msg/MultiArrayLayout"](dim=dims, data_offset=0),
                                            data=iiqq_by_hand(frame4)),
        complete=True)


def cloud_message(store, stamp_ns: int):
    t = store.types
    data = b"".join(struct.pack("<fff", x, 0.0, 0.0) for x in (1.0, 2.0))
    sec, nsec = divmod(stamp_ns, 10**9)
    return t["sensor_msgs/msg/PointCloud2"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id="lidar"),
        height=1, width=2, is_bigendian=False, point_step=12, row_step=24, is_dense=True,
        fields=[t["sensor_msgs/msg/PointField"](name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate("xyz")],
        data=np.frombuffer(data, np.uint8))


def write_iq_bag(path: Path, frames: list[np.ndarray], radar_header_stamps: bool = True) -> list[int]:
    """An xwr_ros-style bag: /xwr/iq frames and /lidar/points scans 50 ms apart; returns the log times."""
    from rosbags.rosbag2 import Writer

    store = writer_store()
    logs = [STAMP0 + i * 50_000_000 for i in range(len(frames))]
    with Writer(path, version=Writer.VERSION_LATEST) as w:
        radar = w.add_connection("/xwr/iq", "xwr_msgs/msg/IQ", typestore=store)
        lidar = w.add_connection("/lidar/points", "sensor_msgs/msg/PointCloud2", typestore=store)
        for frame, log in zip(frames, logs):
            w.write(radar, log, store.serialize_cdr(iq_message(store, frame, log if radar_header_stamps else 0), "xwr_msgs/msg/IQ"))
            w.write(lidar, log + 1_000_000, store.serialize_cdr(cloud_message(store, log + 1_000_000), "sensor_msgs/msg/PointCloud2"))
    return logs


@pytest.mark.skipif(not XWR_MSGS.is_dir(), reason="../shared/ros2/src/xwr_msgs (the driver's .msg files) is absent")
def test_embedded_definitions_are_the_drivers():
    assert XWR_IQ_MSG == (XWR_MSGS / "IQ.msg").read_text()
    assert XWR_CHIRP_INFO_MSG == (XWR_MSGS / "ChirpInfo.msg").read_text()


def test_iq_bag_reads_back_the_cube(tmp_path):
    frames = [random_frame(0), random_frame(1)]
    logs = write_iq_bag(tmp_path / "bag", frames)
    pairs = list(iter_radar_lidar_pairs(tmp_path / "bag", radar_topic="/xwr/iq", config=CFG))
    assert [p.stamp_ns for p in pairs] == logs
    for pair, frame in zip(pairs, frames):
        assert pair.cube.shape == (CFG.num_chirps, CFG.num_rx, CFG.samples_per_chirp)
        for lp in range(CFG.num_loops):
            for t in range(CFG.num_tx):  # chirp index of TX t in loop lp: loop-major TDM order
                np.testing.assert_array_equal(pair.cube[CFG.chirp_index(CFG.tx_order[t], lp)], frame[lp, t])
        assert pair.radar_frame_id == "xwr"


def test_iq_layout_errors_name_the_problem():
    frame = random_frame(2)
    data = iiqq_by_hand(frame)
    dims = [(label, size) for label, size, _ in xwr_iq_layout(*frame.shape)]
    with pytest.raises(AdcFormatError, match="needs"):
        cube_from_xwr_iq(data[:-4], dims, 0, CFG)
    with pytest.raises(AdcFormatError, match="labels"):
        cube_from_xwr_iq(data, [("rx", s) if i == 0 else d for i, (d, s) in enumerate(zip(dims, [2]))] + dims[1:], 0, CFG)
    other = dataclasses.replace(CFG, num_loops=4)
    with pytest.raises(ConfigError, match="does not match"):
        cube_from_xwr_iq(data, dims, 0, other)


def test_chirp_info_gives_the_radar_config():
    class Info:  # the fields of xwr_msgs/ChirpInfo, in its units
        frequency, idle_time, adc_start_time, ramp_end_time, tx_start_time = 77.0, 10.0, 6.0, 63.14, 0.0
        freq_slope, adc_samples, sample_rate, frame_length = 63.343, 512, 9121, 64

    cfg = radar_config_from_chirp_info(Info(), n_tx=3, n_rx=4, base=default_radar_config())
    ref = default_radar_config()
    for name in ("start_freq_hz", "slope_hz_per_s", "sample_rate_hz", "idle_time_s", "adc_start_time_s", "ramp_end_time_s"):
        assert getattr(cfg, name) == pytest.approx(getattr(ref, name), rel=1e-6), name
    assert (cfg.samples_per_chirp, cfg.num_loops, cfg.tx_order, cfg.frame_period_s) == (512, 64, (0, 1, 2), ref.frame_period_s)


def test_unstamped_frames_take_the_log_time_and_header_policy_refuses(tmp_path):
    frames = [random_frame(3), random_frame(4)]
    logs = write_iq_bag(tmp_path / "bag", frames, radar_header_stamps=False)
    pairs = list(iter_radar_lidar_pairs(tmp_path / "bag", radar_topic="/xwr/iq", config=CFG))
    assert [p.stamp_ns for p in pairs] == logs and all(p.stamp_ns > 0 for p in pairs)
    with pytest.raises(BagError, match="header stamp is 0"):
        list(iter_radar_lidar_pairs(tmp_path / "bag", radar_topic="/xwr/iq", config=CFG, stamp_source="header"))
    with pytest.raises(BagError, match="stamp_source"):
        list(iter_radar_lidar_pairs(tmp_path / "bag", radar_topic="/xwr/iq", config=CFG, stamp_source="later"))


def test_stamp_policy():
    assert choose_stamp_ns(5, 9, "auto") == (5, "header")
    assert choose_stamp_ns(0, 9, "auto") == (9, "receive")
    assert choose_stamp_ns(5, 9, "receive") == (9, "receive")
    assert choose_stamp_ns(5, None, "header") == (5, "header")
    with pytest.raises(StampError):
        choose_stamp_ns(0, 9, "header")
    with pytest.raises(StampError):
        choose_stamp_ns(0, 0, "auto")
