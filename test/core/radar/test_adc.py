"""DCA1000 stream and ROS carrier <-> cube: real capture, layouts, round trips, malformed input."""

from __future__ import annotations

import array
import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

from radarsfd_core.radar.adc import (
    CarrierFields,
    cube_from_carrier,
    cube_from_dca1000,
    cube_to_carrier,
    cube_to_dca1000,
    expected_frame_bytes,
    validate_cube,
)
from radarsfd_core.errors import AdcFormatError
from radarsfd_core.radar.config import RadarConfig, default_radar_config, radar_config_from_mmwave_json

REAL_ADC = Path(os.environ.get("RADARSFD_REAL_ADC", Path(__file__).resolve().parents[4] / "shared" / "real_adc"))
CAPTURE = REAL_ADC / "iwr6843_dca1000"
needs_real_adc = pytest.mark.skipif(
    not (CAPTURE / "adc_data.bin").is_file(), reason=f"real DCA1000 capture not found at {CAPTURE}"
)


@pytest.fixture(scope="module")
def config() -> RadarConfig:
    return default_radar_config()


@pytest.fixture(scope="module")
def small() -> RadarConfig:
    """2 loops x 3 TX x 4 RX x 8 samples: small enough to write bytes by hand."""
    return dataclasses.replace(default_radar_config(), samples_per_chirp=8, num_loops=2)


@pytest.fixture(scope="module")
def cube(config: RadarConfig) -> np.ndarray:
    rng = np.random.default_rng(0)
    parts = rng.integers(-32768, 32768, size=(2, *(config.num_chirps, config.num_rx, config.samples_per_chirp)))
    return (parts[0] + 1j * parts[1]).astype(np.complex64)


def _range_spectrum(cube: np.ndarray) -> np.ndarray:
    """Power spectrum over fast time, each chirp's mean removed, averaged over chirps and RX."""
    centred = cube.astype(np.complex128) - cube.mean(axis=-1, keepdims=True)
    return (np.abs(np.fft.fft(centred, axis=-1)) ** 2).mean(axis=(0, 1))


@needs_real_adc
def test_real_capture_beat_tone_is_positive_for_iq_swap_0() -> None:
    config = radar_config_from_mmwave_json(CAPTURE / "mmwaveDevice.mmwave.json")
    data = (CAPTURE / "adc_data.bin").read_bytes()
    assert len(data) == expected_frame_bytes(config) == 2_088_960
    cube = cube_from_dca1000(data, config)
    assert cube.shape == (255, 4, 512) and cube.dtype == np.complex64
    spectrum = _range_spectrum(cube)
    peak = int(np.argmax(spectrum))
    assert peak == 39
    assert peak * config.range_resolution_m == pytest.approx(1.53, abs=0.01)
    pos_over_neg_db = 10 * np.log10(spectrum[1:256].sum() / spectrum[257:].sum())
    assert pos_over_neg_db > 5.0  # measured 7.5 dB

    swapped = _range_spectrum(cube_from_dca1000(data, config, iq_swap=1))
    assert int(np.argmax(swapped)) == 512 - 39
    assert 10 * np.log10(swapped[1:256].sum() / swapped[257:].sum()) == pytest.approx(-pos_over_neg_db)


def test_stream_layout_by_hand(small: RadarConfig) -> None:
    n = small.num_chirps * small.num_rx * small.samples_per_chirp
    real = np.arange(n, dtype=np.int16)
    imag = -np.arange(n, dtype=np.int16) - 1
    groups = np.stack([real[0::2], real[1::2], imag[0::2], imag[1::2]], axis=1)  # (I0, I1, Q0, Q1)
    data = groups.astype("<i2").tobytes()
    cube = cube_from_dca1000(data, small)
    # sample index = (chirp * num_rx + rx) * samples + s
    assert cube[0, 0, 0] == 0 - 1j and cube[0, 0, 1] == 1 - 2j
    assert cube[1, 2, 3] == complex((1 * 4 + 2) * 8 + 3, -((1 * 4 + 2) * 8 + 3) - 1)
    swapped = np.stack([imag[0::2], imag[1::2], real[0::2], real[1::2]], axis=1).astype("<i2").tobytes()
    np.testing.assert_array_equal(cube_from_dca1000(swapped, small, iq_swap=1), cube)
    assert cube_to_dca1000(cube) == data and cube_to_dca1000(cube, iq_swap=1) == swapped


def test_config_iq_swap_is_the_default(small: RadarConfig) -> None:
    cube = np.full((small.num_chirps, small.num_rx, small.samples_per_chirp), 3 - 7j, dtype=np.complex64)
    swapped_cfg = dataclasses.replace(small, iq_swap=1)
    np.testing.assert_array_equal(cube_from_dca1000(cube_to_dca1000(cube, iq_swap=1), swapped_cfg), cube)


@pytest.mark.parametrize("iq_swap", [0, 1])
def test_byte_stream_round_trip(config: RadarConfig, cube: np.ndarray, iq_swap: int) -> None:
    data = cube_to_dca1000(cube, iq_swap=iq_swap)
    assert isinstance(data, bytes) and len(data) == expected_frame_bytes(config) == 1_572_864
    np.testing.assert_array_equal(cube_from_dca1000(data, config, iq_swap=iq_swap), cube)
    for variant in (bytearray(data), memoryview(data), np.frombuffer(data, np.uint8), np.frombuffer(data, "<i2")):
        np.testing.assert_array_equal(cube_from_dca1000(variant, config, iq_swap=iq_swap), cube)
    big_endian = np.frombuffer(data, "<i2").astype(">i2")
    np.testing.assert_array_equal(cube_from_dca1000(big_endian, config, iq_swap=iq_swap), cube)


def test_encoding_rounds_fractional_values(config: RadarConfig, cube: np.ndarray) -> None:
    jitter = (cube.astype(np.complex128) + (0.3 - 0.4j)).astype(np.complex128)
    np.testing.assert_array_equal(cube_from_dca1000(cube_to_dca1000(jitter), config), cube)


def test_carrier_round_trip_and_layout(config: RadarConfig, cube: np.ndarray) -> None:
    fields = cube_to_carrier(cube)
    assert isinstance(fields, CarrierFields)
    header = (fields.height, fields.width, fields.encoding, fields.step, fields.is_bigendian)
    assert header == (768, 512, "16SC2", 2048, 0)
    assert len(fields.data) == fields.height * fields.step
    pixels = np.frombuffer(fields.data, "<i2").reshape(fields.height, fields.width, 2)
    chirp, rx, sample = 37, 3, 101
    assert pixels[chirp * config.num_rx + rx, sample, 0] == cube[chirp, rx, sample].real
    assert pixels[chirp * config.num_rx + rx, sample, 1] == cube[chirp, rx, sample].imag
    for data in (fields.data, np.frombuffer(fields.data, np.uint8), array.array("B", fields.data)):
        back = cube_from_carrier(data, fields.height, fields.width, fields.encoding, fields.step, False, config)
        np.testing.assert_array_equal(back, cube)


@pytest.mark.parametrize(
    ("data", "match"),
    [
        (b"\x00" * 1_572_860, r"expected 1572864 bytes for 192 chirps x 4 rx x 512 samples, got 1572860"),
        (b"\x00" * 1_572_863, "odd byte count 1572863"),
        (np.zeros(786_432, np.float32), "expected bytes, a uint8 or an int16 array, got dtype float32"),
        (np.zeros(10, np.int16), r"expected 786432 int16 values for 192 chirps x 4 rx x 512 samples, got 10"),
        ("not bytes", "expected bytes or a uint8 array, got str"),
    ],
)
def test_malformed_streams(config: RadarConfig, data, match: str) -> None:
    with pytest.raises(AdcFormatError, match=match):
        cube_from_dca1000(data, config)


def test_bad_iq_swap(config: RadarConfig, cube: np.ndarray) -> None:
    with pytest.raises(AdcFormatError, match="iq_swap: expected 0 or 1, got 2"):
        cube_from_dca1000(b"", config, iq_swap=2)
    with pytest.raises(AdcFormatError, match="iq_swap: expected 0 or 1, got True"):
        cube_to_dca1000(cube, iq_swap=True)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda c: c.real.copy(), "expected a complex64 cube, got float32"),
        (lambda c: c[0], r"expected axes \(chirp, rx, sample\), got shape \(4, 512\)"),
        (lambda c: np.where(np.arange(512) == 5, np.nan, c).astype(np.complex64), "contains NaN or infinite values"),
        (lambda c: c * np.complex64(2), r"values -65536..65534 do not fit int16"),
        (lambda c: c[:, :, :1][:1, :1], "needs an even count"),
    ],
)
def test_malformed_cubes_to_stream(cube: np.ndarray, edit, match: str) -> None:
    with pytest.raises(AdcFormatError, match=match):
        cube_to_dca1000(edit(cube))


def test_malformed_cubes_to_carrier(cube: np.ndarray) -> None:
    with pytest.raises(AdcFormatError, match="contains NaN or infinite values"):
        cube_to_carrier(np.full((2, 4, 8), np.inf, dtype=np.complex64))
    with pytest.raises(AdcFormatError, match="expected a complex64 cube, got list"):
        cube_to_carrier([1, 2])  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"encoding": "mono16"}, "encoding: expected '16SC2', got 'mono16'"),
        ({"is_bigendian": 1}, r"is_bigendian: expected 0 \(little-endian int16\), got 1"),
        ({"height": 767}, r"height x width: expected 768 x 512 \(192 chirps x 4 rx x 512 samples\), got 767 x 512"),
        ({"width": 256}, "got 768 x 256"),
        ({"step": 2050}, r"step: expected 2048 bytes per row \(width x 4\), got 2050"),
        ({"data": b"\x00" * 1001}, "odd byte count 1001"),
        ({"data": b"\x00" * 1000}, "expected 1572864 bytes for 192 chirps x 4 rx x 512 samples, got 1000"),
        ({"data": np.zeros(10, np.int32)}, "expected a uint8 byte array, got dtype int32"),
    ],
)
def test_malformed_carriers(config: RadarConfig, cube: np.ndarray, changes: dict, match: str) -> None:
    fields = cube_to_carrier(cube)._replace(**changes)
    with pytest.raises(AdcFormatError, match=match):
        cube_from_carrier(*fields, config=config)


def test_validate_cube(config: RadarConfig, cube: np.ndarray) -> None:
    assert validate_cube(cube, config) is cube
    assert validate_cube(cube.astype(np.complex128), config).dtype == np.complex64
    shape_msg = r"expected shape \(192, 4, 512\) \(192 chirps x 4 rx x 512 samples\), got \(191, 4, 512\)"
    with pytest.raises(AdcFormatError, match=shape_msg):
        validate_cube(cube[1:], config)
    with pytest.raises(AdcFormatError, match="expected a complex64 array, got dtype int16"):
        validate_cube(cube.real.astype(np.int16), config)
    with pytest.raises(AdcFormatError, match="expected a numpy array, got list"):
        validate_cube([], config)
    bad = cube.copy()
    bad[100, 2, 7] = np.nan
    with pytest.raises(AdcFormatError, match="contains NaN or infinite values"):
        validate_cube(bad, config)
    assert validate_cube(bad, config, check_finite=False) is bad
