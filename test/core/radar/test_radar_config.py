"""RadarConfig: derived quantities, validation, YAML / TI .cfg / mmWave Studio JSON readers."""

from __future__ import annotations

import copy
import dataclasses
import json
import os
from importlib import resources
from pathlib import Path

import pytest

from radarsfd_core.errors import ConfigError
from radarsfd_core.radar.config import (
    RadarConfig,
    default_radar_config,
    load_radar_config,
    radar_config_from_dict,
    radar_config_from_mmwave_json,
    radar_config_from_ti_cfg,
    radar_config_from_yaml,
    radar_config_to_dict,
    radar_config_to_yaml,
)

REAL_ADC = Path(os.environ.get("RADARSFD_REAL_ADC", Path(__file__).resolve().parents[4] / "shared" / "real_adc"))
MMWAVE_JSON = REAL_ADC / "iwr6843_dca1000" / "mmwaveDevice.mmwave.json"
needs_real_adc = pytest.mark.skipif(not MMWAVE_JSON.is_file(), reason=f"real ADC capture not found at {REAL_ADC}")

#: the RadarHD AWR1843 chirp written as a TI mmWave SDK 3.x CLI file
RADARHD_CFG = """\
% RadarHD AWR1843BOOST + DCA1000 profile (mmWave SDK 3.x CLI)
sensorStop
flushCfg
dfeDataOutputMode 1
channelCfg 15 7 0
adcCfg 2 1
adcbufCfg -1 0 1 1 1
% id  startGHz idle adcStart rampEnd txPwr txPh slope txStart samples ksps hpf1 hpf2 rxGain
profileCfg 0 77 10 6 63.14 0 0 63.343 1 512 9121 0 0 30
chirpCfg 0 0 0 0 0 0 0 1
chirpCfg 1 1 0 0 0 0 0 2
chirpCfg 2 2 0 0 0 0 0 4
frameCfg 0 2 64 0 50 1 0
lowPower 0 0
guiMonitor -1 1 0 0 0 0 0
lvdsStreamCfg -1 0 1 0
sensorStart
"""


@pytest.fixture(scope="module")
def config() -> RadarConfig:
    return default_radar_config()


def test_default_is_the_radarhd_awr1843(config: RadarConfig) -> None:
    assert config.start_freq_hz == 77e9 and config.slope_hz_per_s == pytest.approx(63.343e12)
    assert config.samples_per_chirp == 512 and config.sample_rate_hz == 9.121e6
    assert config.tx_order == (0, 1, 2) and config.num_loops == 64 and config.num_rx == 4
    assert config.num_tx == 3 and config.num_chirps == 192
    assert config.range_resolution_m == pytest.approx(0.0422, abs=5e-5)
    assert round(config.max_range_m, 1) == 21.6
    assert config.range_resolution_m * config.samples_per_chirp == pytest.approx(config.max_range_m)
    assert config.bandwidth_hz == pytest.approx(63.343e12 * 512 / 9.121e6)
    assert config.chirp_period_s == pytest.approx(73.14e-6)
    assert config.wavelength_m == pytest.approx(299_792_458 / 79.16e9, rel=1e-3)
    assert config.num_virtual_azimuth == 8
    assert config.virtual_azimuth_positions_wl == (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5)
    assert config.tx_positions_wl[1] == (1.0, 0.5)  # the elevated TX
    assert config.range_axis_max_m == 21.59


def test_default_ships_as_package_data() -> None:
    text = resources.files("radarsfd_core").joinpath("data", "awr1843_radarhd.yaml").read_text()
    assert radar_config_from_yaml(text) == default_radar_config()


def test_chirp_index_is_loop_major(config: RadarConfig) -> None:
    assert [config.chirp_index(tx) for tx in (0, 1, 2)] == [0, 1, 2]
    assert config.chirp_index(2, loop=5) == 17
    with pytest.raises(ConfigError, match="loop: expected 0..63, got 64"):
        config.chirp_index(0, loop=64)
    with pytest.raises(ConfigError, match="tx: TX 3"):
        config.chirp_index(3)


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"slope_hz_per_s": 0.0}, r"slope_hz_per_s: expected a positive finite number, got 0\.0"),
        ({"start_freq_hz": float("nan")}, "start_freq_hz: expected a positive"),
        ({"samples_per_chirp": 0}, "samples_per_chirp: expected a positive integer, got 0"),
        ({"num_loops": 2.5}, "num_loops: expected a positive integer, got 2.5"),
        ({"idle_time_s": -1e-6}, "idle_time_s: expected a non-negative"),
        ({"iq_swap": 2}, "iq_swap: expected 0 or 1, got 2"),
        ({"ramp_end_time_s": 50e-6}, r"ramp_end_time_s: ADC window ends at 62\.134 us"),
        ({"tx_order": (0, 3)}, r"tx_order: TX index 3 outside the 3 TX positions"),
        ({"tx_order": (0, 0, 2)}, "tx_order: each TX may fire once per loop"),
        ({"tx_order": ()}, r"tx_order: expected at least one TX"),
        ({"azimuth_tx": (0, 1, 1)}, "azimuth_tx: expected distinct TX indices"),
        ({"tx_order": (0, 1), "azimuth_tx": (0, 2)}, r"azimuth_tx: TX 2 does not fire in tx_order \(0, 1\)"),
        ({"num_rx": 3}, r"rx_positions_wl: expected 3 positions \(num_rx\), got 4"),
        ({"rx_positions_wl": ((0.0,),) * 4}, "rx_positions_wl: expected \\(azimuth, elevation\\) pairs"),
        ({"frame_period_s": 10e-3}, r"frame_period_s: 192 chirps x 73\.14 us = 14\.043 ms do not fit"),
        ({"range_axis_max_m": -1.0}, "range_axis_max_m: expected a positive number or None, got -1.0"),
    ],
)
def test_invalid_fields_are_named(config: RadarConfig, changes: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        dataclasses.replace(config, **changes)


def test_yaml_round_trip(config: RadarConfig) -> None:
    text = radar_config_to_yaml(config)
    assert radar_config_from_yaml(text) == config
    other = dataclasses.replace(config, name="other", iq_swap=1, range_axis_max_m=None, num_loops=3)
    assert radar_config_from_yaml(radar_config_to_yaml(other)) == other


def test_yaml_accepts_exponents_without_sign(config: RadarConfig) -> None:
    text = radar_config_to_yaml(config).replace("start_freq_hz: 77000000000.0", "start_freq_hz: 77e9")
    assert "77e9" in text  # PyYAML reads this as a string; the loader converts it
    assert radar_config_from_yaml(text).start_freq_hz == 77e9


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda d: d.update(bogus=1), r"unknown field\(s\) \['bogus'\]"),
        (lambda d: d.pop("slope_hz_per_s"), r"missing field\(s\) \['slope_hz_per_s'\]"),
        (lambda d: d.update(sample_rate_hz="fast"), "sample_rate_hz: expected a number, got 'fast'"),
        (lambda d: d.update(num_rx=4.5), "num_rx: expected an integer, got 4.5"),
        (lambda d: d.update(tx_order="012"), "tx_order: expected a list of TX indices, got '012'"),
    ],
)
def test_bad_yaml_fields(config: RadarConfig, edit, match: str) -> None:
    data = radar_config_to_dict(config)
    edit(data)
    with pytest.raises(ConfigError, match=match):
        radar_config_from_dict(data)


def test_bad_yaml_documents() -> None:
    with pytest.raises(ConfigError, match="expected a mapping of fields, got list"):
        radar_config_from_yaml("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="cannot parse"):
        radar_config_from_yaml("name: [unclosed\n")


def test_ti_cfg_matches_the_radarhd_config(config: RadarConfig) -> None:
    parsed = radar_config_from_ti_cfg(RADARHD_CFG, name="awr1843_radarhd")
    assert parsed == dataclasses.replace(config, range_axis_max_m=None)


def test_ti_cfg_rx_mask_and_chirp_ranges() -> None:
    text = RADARHD_CFG.replace("channelCfg 15 7 0", "channelCfg 3 5 0")
    text = text.replace("chirpCfg 0 0 0 0 0 0 0 1\nchirpCfg 1 1 0 0 0 0 0 2\nchirpCfg 2 2 0 0 0 0 0 4",
                        "chirpCfg 0 0 0 0 0 0 0 4\nchirpCfg 1 1 0 0 0 0 0 1")
    text = text.replace("frameCfg 0 2 64 0 50 1 0", "frameCfg 0 1 16 0 50 1 0")
    parsed = radar_config_from_ti_cfg(text)
    assert parsed.num_rx == 2 and parsed.rx_positions_wl == ((0.0, 0.0), (0.5, 0.0))
    assert parsed.tx_order == (2, 0) and parsed.azimuth_tx == (0, 2) and parsed.num_chirps == 32


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("adcCfg 2 1", "adcCfg 2 0", r"adcCfg adcOutputFmt 0 is not complex"),
        ("adcCfg 2 1", "adcCfg 1 1", r"adcCfg numADCBits 1; expected 2 \(16-bit\)"),
        ("adcbufCfg -1 0 1 1 1", "adcbufCfg -1 0 1 0 1", "adcbufCfg channel interleave 0"),
        ("frameCfg 0 2 64", "frameCfg 0 3 64", "frame uses chirp 3, which no chirp configuration defines"),
        ("frameCfg 0 2 64", "frameCfg 2 0 64", "frameCfg chirp end 0 before chirp start 2"),
        ("chirpCfg 1 1 0 0 0 0 0 2", "chirpCfg 1 1 0 0 0 0 0 3", "chirp 1 enables TX mask 0x3; TDM needs exactly one"),
        ("channelCfg 15 7 0", "channelCfg 15 5 0", r"chirp 1 uses TX1, not enabled in TX mask 0x5"),
        ("chirpCfg 2 2 0 0 0 0 0 4", "chirpCfg 2 2 1 0 0 0 0 4", r"frame chirps use profile\(s\) \[0, 1\]"),
        ("chirpCfg 2 2 0 0 0 0 0 4", "chirpCfg 2 2 0 0 0 0.5 0 4", "per-chirp variations"),
        ("profileCfg 0 77 10 6 63.14", "profileCfg 0 77 10 6 50", "ramp_end_time_s: ADC window ends"),
        ("profileCfg 0 77 10 6 63.14 0 0 63.343 1 512 9121 0 0 30", "profileCfg 0 77 10 6", "profileCfg expects 14"),
        ("frameCfg 0 2 64 0 50 1 0", "frameCfg 0 2 sixty 0 50 1 0", "frameCfg: expected a number, got 'sixty'"),
        ("dfeDataOutputMode 1", "dfeDataOutputMode 3", r"dfeDataOutputMode 3; only 1 \(frame based\)"),
        ("frameCfg 0 2 64 0 50 1 0\n", "", "TI cfg: missing frameCfg"),
        ("channelCfg 15 7 0", "channelCfg 0 7 0", r"RX mask 0x0 must enable some of RX0..RX3"),
    ],
)
def test_ti_cfg_rejects_inconsistent_files(old: str, new: str, match: str) -> None:
    assert old in RADARHD_CFG
    with pytest.raises(ConfigError, match=match):
        radar_config_from_ti_cfg(RADARHD_CFG.replace(old, new))


@needs_real_adc
def test_mmwave_json_of_the_real_capture() -> None:
    cfg = radar_config_from_mmwave_json(MMWAVE_JSON)
    assert cfg.start_freq_hz == pytest.approx(60e9)
    assert cfg.slope_hz_per_s == pytest.approx(29.837e12, rel=1e-6)
    assert cfg.samples_per_chirp == 512 and cfg.sample_rate_hz == 4e6
    assert cfg.idle_time_s == pytest.approx(280e-6) and cfg.adc_start_time_s == pytest.approx(6e-6)
    assert cfg.ramp_end_time_s == pytest.approx(134e-6)
    assert cfg.tx_order == (0, 1, 2) and cfg.num_loops == 85 and cfg.num_chirps == 255 and cfg.num_rx == 4
    assert cfg.frame_period_s == pytest.approx(0.150) and cfg.iq_swap == 0
    assert cfg.range_resolution_m * 39 == pytest.approx(1.53, abs=0.005)
    assert load_radar_config(MMWAVE_JSON) == dataclasses.replace(cfg, name="mmwaveDevice.mmwave")


@needs_real_adc
@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda rf, cap: rf["rlAdcOutCfg_t"]["fmt"].update(b2AdcOutFmt=0), "b2AdcOutFmt 0 is not complex"),
        (lambda rf, cap: cap["rlDevDataFmtCfg_t"].update(chInterleave=0), "chInterleave is not 1"),
        (lambda rf, cap: cap["rlDevLaneEnable_t"].update(laneEn="0xF"), "laneEn enables 4 LVDS lanes"),
        (lambda rf, cap: rf["rlFrameCfg_t"].update(chirpEndIdx=3), "frame uses chirp 3"),
        (lambda rf, cap: rf["rlChirps"][1]["rlChirpCfg_t"].update(txEnable="0x3"), "chirp 1 enables TX mask 0x3"),
        (lambda rf, cap: rf.update(MIMOScheme="BPM"), "MIMOScheme 'BPM'; only TDM"),
        (lambda rf, cap: rf["rlProfiles"][0]["rlProfileCfg_t"].pop("numAdcSamples"), "missing numAdcSamples"),
        (lambda rf, cap: rf["rlChanCfg_t"].update(txChannelEn="seven"), "txChannelEn: expected an integer or hex"),
    ],
)
def test_mmwave_json_rejects_unsupported_captures(edit, match: str) -> None:
    data = copy.deepcopy(json.loads(MMWAVE_JSON.read_text()))
    device = data["mmWaveDevices"][0]
    edit(device["rfConfig"], device["rawDataCaptureConfig"])
    with pytest.raises(ConfigError, match=match):
        radar_config_from_mmwave_json(data)


def test_load_dispatches_on_extension(tmp_path: Path, config: RadarConfig) -> None:
    (tmp_path / "a.yaml").write_text(radar_config_to_yaml(config))
    (tmp_path / "b.yml").write_text(radar_config_to_yaml(config))
    (tmp_path / "c.json").write_text(json.dumps(radar_config_to_dict(config)))
    (tmp_path / "radarhd.cfg").write_text(RADARHD_CFG)
    assert load_radar_config(tmp_path / "a.yaml") == config
    assert load_radar_config(tmp_path / "b.yml") == config
    assert load_radar_config(tmp_path / "c.json") == config
    assert load_radar_config(tmp_path / "radarhd.cfg").name == "radarhd"
    (tmp_path / "d.txt").write_text("")
    with pytest.raises(ConfigError, match=r"unsupported radar config extension '\.txt'"):
        load_radar_config(tmp_path / "d.txt")
    with pytest.raises(ConfigError, match="cannot read radar config"):
        load_radar_config(tmp_path / "missing.yaml")
    (tmp_path / "e.json").write_text("{not json")
    with pytest.raises(ConfigError, match="is not valid JSON"):
        load_radar_config(tmp_path / "e.json")
