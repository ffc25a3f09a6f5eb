"""FMCW radar configuration: one frozen record, validated once, read from four formats.

Conventions (every other signal module relies on them):

- Units are SI throughout the record: Hz, Hz/s, seconds, metres. File formats that use
  TI's units (GHz, MHz/us, ksps, us, ms) are converted at the boundary.
- ``tx_order`` lists the TX antenna index of each chirp of one TDM loop, e.g. ``(0, 1, 2)``;
  a frame is ``num_loops`` repetitions of it, loop-major (loop0 TX0, loop0 TX1, ...).
- Antenna positions are ``(azimuth, elevation)`` in wavelengths (:attr:`RadarConfig.wavelength_m`,
  the centre of the sampled band) in the sensor frame. The azimuth coordinate grows towards
  +y (left, REP-103), elevation towards +z. Under this convention a target on the left
  advances the phase of higher-index virtual elements *less*, which is exactly what
  RadarHD's angle grid ``sin(az) = -2 * linspace(-0.5, 0.5, 64)`` assumes.
- The ADC samples complex baseband (TI complex1x): a target's beat tone is a *positive*
  frequency ``slope * round_trip_delay``.

AWR1843BOOST layout (TI user guide; also RadarML/xwr ``AWR1843Boost``)::

    elevation ^            TX1 .  .  .  .              TX1 virtual row, +0.5 wl
              |   RX0 RX1 RX2 RX3                      RX at 0, .5, 1, 1.5 wl
              +--> azimuth (+y, left)
    TX0 at 0 wl, TX1 at (1 wl, 0.5 wl), TX2 at 2 wl  ->  TX0+TX2 give 8 virtual elements
    at 0, 0.5, ..., 3.5 wl; TX1 gives 4 elevated ones over the middle.

The IWR6843ISK uses the same 3TX/4RX arrangement, so configs read from mmWave Studio or SDK
files get this layout unless positions are given explicitly (an IWR6843AOP would not match).
"""

from __future__ import annotations

import json
import math
from dataclasses import MISSING, asdict, dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import yaml

from radarsfd_core.errors import ConfigError

__all__ = [
    "AWR1843BOOST_RX_POSITIONS_WL",
    "AWR1843BOOST_TX_POSITIONS_WL",
    "SPEED_OF_LIGHT_M_S",
    "RadarConfig",
    "default_radar_config",
    "load_radar_config",
    "radar_config_from_dict",
    "radar_config_from_mmwave_json",
    "radar_config_from_ti_cfg",
    "radar_config_from_yaml",
    "radar_config_to_dict",
    "radar_config_to_yaml",
]

SPEED_OF_LIGHT_M_S = 299_792_458.0
#: (azimuth, elevation) in wavelengths of TX0, TX1, TX2 on the AWR1843BOOST / IWR6843ISK.
AWR1843BOOST_TX_POSITIONS_WL: tuple[tuple[float, float], ...] = ((0.0, 0.0), (1.0, 0.5), (2.0, 0.0))
#: (azimuth, elevation) in wavelengths of RX0..RX3 (lambda/2 uniform line).
AWR1843BOOST_RX_POSITIONS_WL: tuple[tuple[float, float], ...] = ((0.0, 0.0), (0.5, 0.0), (1.0, 0.0), (1.5, 0.0))

#: tolerance when checking that the ADC window fits the ramp (TI tools round to 10 ns)
_TIME_TOLERANCE_S = 1e-9
_DEFAULT_YAML = "awr1843_radarhd.yaml"


def _scaled(value: float, exponent: int) -> float:
    """``value * 10**exponent`` rounded once, as if written in decimal (77 GHz -> 77e9 exactly)."""
    try:
        return float(f"{float(value)!r}e{exponent}")
    except (TypeError, ValueError):
        raise ConfigError(f"expected a number, got {value!r}") from None


def _bits(mask: int) -> tuple[int, ...]:
    """Indices of the set bits of a channel mask, lowest first."""
    return tuple(i for i in range(mask.bit_length()) if mask >> i & 1)


@dataclass(frozen=True)
class RadarConfig:
    """Chirp, frame and antenna parameters of one TDM-MIMO FMCW radar.

    Validated on construction (``ConfigError`` names the field); see the module docstring for
    units and axis conventions.
    """

    name: str
    start_freq_hz: float
    slope_hz_per_s: float
    sample_rate_hz: float
    samples_per_chirp: int
    idle_time_s: float
    adc_start_time_s: float
    ramp_end_time_s: float
    tx_order: tuple[int, ...]
    num_loops: int
    num_rx: int
    frame_period_s: float
    iq_swap: int = 0
    azimuth_tx: tuple[int, ...] = (0, 2)
    tx_positions_wl: tuple[tuple[float, float], ...] = AWR1843BOOST_TX_POSITIONS_WL
    rx_positions_wl: tuple[tuple[float, float], ...] = AWR1843BOOST_RX_POSITIONS_WL
    #: Upper end of the ``linspace(0, max, n)`` range axis used for BEV binning. RadarHD
    #: hard-codes 21.59 m; ``None`` uses the physical bins ``k * range_resolution_m``.
    range_axis_max_m: float | None = None

    def __post_init__(self) -> None:
        # Normalise sequences so configs built from YAML lists compare and hash equal.
        object.__setattr__(self, "tx_order", tuple(int(t) for t in self.tx_order))
        object.__setattr__(self, "azimuth_tx", tuple(int(t) for t in self.azimuth_tx))
        for name in ("tx_positions_wl", "rx_positions_wl"):
            try:
                value = tuple((float(a), float(e)) for a, e in getattr(self, name))
            except (TypeError, ValueError):
                raise ConfigError(f"{name}: expected (azimuth, elevation) pairs, got {getattr(self, name)!r}") from None
            object.__setattr__(self, name, value)
        self._validate()

    def _validate(self) -> None:
        """Reject physically impossible or internally inconsistent values."""
        for name in ("start_freq_hz", "slope_hz_per_s", "sample_rate_hz", "ramp_end_time_s", "frame_period_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"{name}: expected a positive finite number, got {value!r}")
        for name in ("idle_time_s", "adc_start_time_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"{name}: expected a non-negative finite number, got {value!r}")
        for name in ("samples_per_chirp", "num_loops", "num_rx"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ConfigError(f"{name}: expected a positive integer, got {value!r}")
        if self.iq_swap not in (0, 1) or isinstance(self.iq_swap, bool):
            raise ConfigError(f"iq_swap: expected 0 or 1, got {self.iq_swap!r}")
        adc_end = self.adc_start_time_s + self.samples_per_chirp / self.sample_rate_hz
        if adc_end > self.ramp_end_time_s + _TIME_TOLERANCE_S:
            raise ConfigError(
                f"ramp_end_time_s: ADC window ends at {adc_end * 1e6:.3f} us (adc_start_time_s + "
                f"samples_per_chirp / sample_rate_hz), after the ramp ends at {self.ramp_end_time_s * 1e6:.3f} us"
            )
        n_tx = len(self.tx_positions_wl)
        if not self.tx_order:
            raise ConfigError("tx_order: expected at least one TX, got ()")
        for tx in self.tx_order:
            if not 0 <= tx < n_tx:
                raise ConfigError(f"tx_order: TX index {tx} outside the {n_tx} TX positions, got {self.tx_order}")
        if len(set(self.tx_order)) != len(self.tx_order):
            raise ConfigError(f"tx_order: each TX may fire once per loop, got {self.tx_order}")
        if not self.azimuth_tx or len(set(self.azimuth_tx)) != len(self.azimuth_tx):
            raise ConfigError(f"azimuth_tx: expected distinct TX indices, got {self.azimuth_tx}")
        for tx in self.azimuth_tx:
            if tx not in self.tx_order:
                raise ConfigError(f"azimuth_tx: TX {tx} does not fire in tx_order {self.tx_order}")
        if len(self.rx_positions_wl) != self.num_rx:
            raise ConfigError(
                f"rx_positions_wl: expected {self.num_rx} positions (num_rx), got {len(self.rx_positions_wl)}"
            )
        for name in ("tx_positions_wl", "rx_positions_wl"):
            if not all(math.isfinite(c) for pos in getattr(self, name) for c in pos):
                raise ConfigError(f"{name}: positions must be finite, got {getattr(self, name)}")
        if self.range_axis_max_m is not None and not (
            isinstance(self.range_axis_max_m, (int, float)) and math.isfinite(self.range_axis_max_m)
            and self.range_axis_max_m > 0
        ):
            raise ConfigError(f"range_axis_max_m: expected a positive number or None, got {self.range_axis_max_m!r}")
        active = self.num_chirps * self.chirp_period_s
        if active > self.frame_period_s + _TIME_TOLERANCE_S:
            raise ConfigError(
                f"frame_period_s: {self.num_chirps} chirps x {self.chirp_period_s * 1e6:.2f} us = "
                f"{active * 1e3:.3f} ms do not fit in a frame period of {self.frame_period_s * 1e3:.3f} ms"
            )

    # -- derived quantities -----------------------------------------------------------------
    @property
    def num_tx(self) -> int:
        """Number of TX antennas firing per loop (chirps per TDM loop)."""
        return len(self.tx_order)

    @property
    def num_chirps(self) -> int:
        """Chirps per frame, all TXs and loops."""
        return self.num_tx * self.num_loops

    @property
    def adc_duration_s(self) -> float:
        """Length of the sampled part of a chirp."""
        return self.samples_per_chirp / self.sample_rate_hz

    @property
    def bandwidth_hz(self) -> float:
        """Bandwidth swept while the ADC samples (this, not the ramp, sets range resolution)."""
        return self.slope_hz_per_s * self.adc_duration_s

    @property
    def center_freq_hz(self) -> float:
        """Carrier frequency at the middle of the ADC window."""
        return self.start_freq_hz + self.slope_hz_per_s * (self.adc_start_time_s + 0.5 * self.adc_duration_s)

    @property
    def wavelength_m(self) -> float:
        """Wavelength at :attr:`center_freq_hz`; antenna positions are in these units."""
        return SPEED_OF_LIGHT_M_S / self.center_freq_hz

    @property
    def range_resolution_m(self) -> float:
        """Range bin of a ``samples_per_chirp``-point FFT: c / (2 * bandwidth)."""
        return SPEED_OF_LIGHT_M_S / (2.0 * self.bandwidth_hz)

    @property
    def max_range_m(self) -> float:
        """Unambiguous range of complex sampling: sample_rate * c / (2 * slope)."""
        return self.sample_rate_hz * SPEED_OF_LIGHT_M_S / (2.0 * self.slope_hz_per_s)

    @property
    def chirp_period_s(self) -> float:
        """Idle plus ramp time of one chirp (TDM chirp repetition interval)."""
        return self.idle_time_s + self.ramp_end_time_s

    @property
    def num_virtual_azimuth(self) -> int:
        """Virtual elements of the azimuth array: azimuth TXs x RXs (8 on the AWR1843BOOST)."""
        return len(self.azimuth_tx) * self.num_rx

    @property
    def virtual_azimuth_positions_wl(self) -> tuple[float, ...]:
        """Azimuth position (wl) of each virtual element, TX-major in ``azimuth_tx`` order."""
        return tuple(
            self.tx_positions_wl[tx][0] + rx[0] for tx in self.azimuth_tx for rx in self.rx_positions_wl
        )

    def chirp_index(self, tx: int, loop: int = 0) -> int:
        """Chirp index in the cube of TX ``tx`` in loop ``loop``."""
        if tx not in self.tx_order:
            raise ConfigError(f"tx: TX {tx} does not fire in tx_order {self.tx_order}")
        if not 0 <= loop < self.num_loops:
            raise ConfigError(f"loop: expected 0..{self.num_loops - 1}, got {loop}")
        return loop * self.num_tx + self.tx_order.index(tx)


def default_radar_config() -> RadarConfig:
    """The RadarHD AWR1843BOOST configuration (package file ``data/awr1843_radarhd.yaml``)."""
    text = resources.files("radarsfd_core").joinpath("data", _DEFAULT_YAML).read_text(encoding="utf-8")
    return radar_config_from_yaml(text)


# -- dict / YAML --------------------------------------------------------------------------
_FIELDS = {f.name: f for f in fields(RadarConfig)}
_FLOAT_FIELDS = {
    "start_freq_hz", "slope_hz_per_s", "sample_rate_hz", "idle_time_s", "adc_start_time_s",
    "ramp_end_time_s", "frame_period_s",
}
_INT_FIELDS = {"samples_per_chirp", "num_loops", "num_rx", "iq_swap"}
_REQUIRED = {f.name for f in fields(RadarConfig) if f.default is MISSING and f.default_factory is MISSING}


def _as_float(name: str, value: Any) -> float:
    """Accept numbers and numeric strings (YAML 1.1 reads ``77e9`` as a string)."""
    if isinstance(value, bool):
        raise ConfigError(f"{name}: expected a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: expected a number, got {value!r}") from None


def _as_int(name: str, value: Any) -> int:
    """Accept integers and integral floats, nothing else."""
    number = _as_float(name, value)
    if not number.is_integer():
        raise ConfigError(f"{name}: expected an integer, got {value!r}")
    return int(number)


def radar_config_from_dict(data: Mapping[str, Any]) -> RadarConfig:
    """Build a config from a mapping of field names (the YAML / JSON shape); unknown keys rejected."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"radar config: expected a mapping of fields, got {type(data).__name__}")
    unknown = sorted(set(data) - set(_FIELDS))
    if unknown:
        raise ConfigError(f"radar config: unknown field(s) {unknown}; known: {sorted(_FIELDS)}")
    missing = sorted(_REQUIRED - set(data))
    if missing:
        raise ConfigError(f"radar config: missing field(s) {missing}")
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key in _FLOAT_FIELDS:
            kwargs[key] = _as_float(key, value)
        elif key in _INT_FIELDS:
            kwargs[key] = _as_int(key, value)
        elif key == "range_axis_max_m":
            kwargs[key] = None if value is None else _as_float(key, value)
        elif key in ("tx_order", "azimuth_tx"):
            if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
                raise ConfigError(f"{key}: expected a list of TX indices, got {value!r}")
            kwargs[key] = tuple(_as_int(key, v) for v in value)
        elif key == "name":
            kwargs[key] = str(value)
        else:
            kwargs[key] = value
    return RadarConfig(**kwargs)


def radar_config_to_dict(config: RadarConfig) -> dict[str, Any]:
    """Plain-Python mapping (lists, floats) that :func:`radar_config_from_dict` reads back."""
    data = asdict(config)
    for key in ("tx_order", "azimuth_tx"):
        data[key] = list(data[key])
    for key in ("tx_positions_wl", "rx_positions_wl"):
        data[key] = [list(p) for p in data[key]]
    return data


def radar_config_from_yaml(text: str) -> RadarConfig:
    """Parse a YAML document holding one mapping of :class:`RadarConfig` fields."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"radar config YAML: cannot parse: {exc}") from None
    return radar_config_from_dict(data)


def radar_config_to_yaml(config: RadarConfig) -> str:
    """YAML text of ``config``; floats are written with full precision so it round-trips."""
    return yaml.safe_dump(radar_config_to_dict(config), sort_keys=False, default_flow_style=None)


# -- TI mmWave SDK CLI (.cfg) ---------------------------------------------------------------
def _cli_numbers(command: str, args: list[str], count: int, line_no: int) -> list[float]:
    """Parse the first ``count`` numeric arguments of a CLI command."""
    if len(args) < count:
        raise ConfigError(f"line {line_no}: {command} expects {count} arguments, got {len(args)}: {' '.join(args)}")
    out = []
    for arg in args[:count]:
        try:
            out.append(float(int(arg, 0)) if arg.lower().startswith("0x") else float(arg))
        except ValueError:
            raise ConfigError(f"line {line_no}: {command}: expected a number, got {arg!r}") from None
    return out


def _tdm_tx_order(
    chirp_tx_masks: Mapping[int, int], first: int, last: int, enabled_tx: int, where: str
) -> tuple[int, ...]:
    """TX of each chirp first..last; each chirp must fire exactly one enabled TX (TDM)."""
    order = []
    for idx in range(first, last + 1):
        if idx not in chirp_tx_masks:
            raise ConfigError(f"{where}: frame uses chirp {idx}, which no chirp configuration defines")
        mask = chirp_tx_masks[idx]
        txs = _bits(mask)
        if len(txs) != 1:
            raise ConfigError(f"{where}: chirp {idx} enables TX mask {mask:#x}; TDM needs exactly one TX per chirp")
        if not enabled_tx >> txs[0] & 1:
            raise ConfigError(f"{where}: chirp {idx} uses TX{txs[0]}, not enabled in TX mask {enabled_tx:#x}")
        order.append(txs[0])
    return tuple(order)


def _board_positions(rx_mask: int, tx_mask: int, where: str) -> tuple[tuple, tuple]:
    """AWR1843BOOST / IWR6843ISK positions of the enabled RXs, and all TX positions."""
    rx = _bits(rx_mask)
    if not rx or rx[-1] >= len(AWR1843BOOST_RX_POSITIONS_WL):
        raise ConfigError(f"{where}: RX mask {rx_mask:#x} must enable some of RX0..RX3")
    if not _bits(tx_mask) or _bits(tx_mask)[-1] >= len(AWR1843BOOST_TX_POSITIONS_WL):
        raise ConfigError(f"{where}: TX mask {tx_mask:#x} must enable some of TX0..TX2")
    return AWR1843BOOST_TX_POSITIONS_WL, tuple(AWR1843BOOST_RX_POSITIONS_WL[i] for i in rx)


def _azimuth_tx(tx_order: tuple[int, ...]) -> tuple[int, ...]:
    """TX0 and TX2 when both fire (the 8-element line), else every TX in the elevation-0 row."""
    if 0 in tx_order and 2 in tx_order:
        return (0, 2)
    row = tuple(t for t in sorted(tx_order) if AWR1843BOOST_TX_POSITIONS_WL[t][1] == 0.0)
    return row or (tx_order[0],)


def radar_config_from_ti_cfg(text: str, name: str = "ti_cfg", iq_swap: int = 0) -> RadarConfig:
    """Read a TI mmWave SDK CLI configuration (the ``.cfg`` sent to the demo's UART).

    Uses ``channelCfg``, ``adcCfg``, ``adcbufCfg`` (if present), ``profileCfg``,
    ``chirpCfg`` and ``frameCfg``; other commands are ignored, ``%`` starts a comment.
    The CLI has no DCA1000 LVDS IQ-order field (``adcbufCfg``'s sample swap concerns the
    on-chip buffer), so ``iq_swap`` is a parameter; SDK captures are (I, I, Q, Q) = 0.
    Antenna positions assume the AWR1843BOOST / IWR6843ISK layout.
    """
    profiles: dict[int, list[float]] = {}
    chirps: dict[int, tuple[int, int]] = {}  # chirp index -> (profile id, tx mask)
    channel = adc = frame = None
    for line_no, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("%", 1)[0].strip()
        if not line:
            continue
        command, *args = line.split()
        if command == "channelCfg":
            channel = _cli_numbers(command, args, 2, line_no)
        elif command == "adcCfg":
            adc = _cli_numbers(command, args, 2, line_no)
        elif command == "adcbufCfg":
            buf = _cli_numbers(command, args, 4, line_no)
            if buf[1] != 0:
                raise ConfigError(f"line {line_no}: adcbufCfg output format {buf[1]:g} is real; expected 0 (complex)")
            if buf[3] != 1:
                raise ConfigError(
                    f"line {line_no}: adcbufCfg channel interleave {buf[3]:g}; expected 1 (non-interleaved)"
                )
        elif command == "profileCfg":
            values = _cli_numbers(command, args, 14, line_no)
            profiles[int(values[0])] = values
        elif command == "chirpCfg":
            values = _cli_numbers(command, args, 8, line_no)
            start, end, profile = int(values[0]), int(values[1]), int(values[2])
            if end < start:
                raise ConfigError(f"line {line_no}: chirpCfg end index {end} before start index {start}")
            if any(values[3:7]):
                raise ConfigError(f"line {line_no}: chirpCfg per-chirp variations {values[3:7]} are not supported")
            for idx in range(start, end + 1):
                chirps[idx] = (profile, int(values[7]))
        elif command == "frameCfg":
            frame = _cli_numbers(command, args, 5, line_no)
        elif command == "dfeDataOutputMode":
            mode = _cli_numbers(command, args, 1, line_no)[0]
            if mode != 1:
                raise ConfigError(f"line {line_no}: dfeDataOutputMode {mode:g}; only 1 (frame based) is supported")
    if channel is None or adc is None or frame is None or not profiles:
        present = {"channelCfg": channel, "adcCfg": adc, "frameCfg": frame, "profileCfg": profiles or None}
        raise ConfigError(f"TI cfg: missing {', '.join(k for k, v in present.items() if v is None)}")
    if adc[0] != 2:
        raise ConfigError(f"TI cfg: adcCfg numADCBits {adc[0]:g}; expected 2 (16-bit)")
    if adc[1] not in (1, 2):
        raise ConfigError(f"TI cfg: adcCfg adcOutputFmt {adc[1]:g} is not complex (expected 1 or 2)")
    first, last, loops = int(frame[0]), int(frame[1]), int(frame[2])
    if last < first:
        raise ConfigError(f"TI cfg: frameCfg chirp end {last} before chirp start {first}")
    rx_mask, tx_mask = int(channel[0]), int(channel[1])
    tx_order = _tdm_tx_order({i: m for i, (_, m) in chirps.items()}, first, last, tx_mask, "TI cfg frameCfg")
    used_profiles = {chirps[i][0] for i in range(first, last + 1)}
    if len(used_profiles) != 1 or next(iter(used_profiles)) not in profiles:
        raise ConfigError(f"TI cfg: frame chirps use profile(s) {sorted(used_profiles)}; defined: {sorted(profiles)}")
    p = profiles[used_profiles.pop()]
    tx_pos, rx_pos = _board_positions(rx_mask, tx_mask, "TI cfg channelCfg")
    return RadarConfig(
        name=name,
        start_freq_hz=_scaled(p[1], 9),
        idle_time_s=_scaled(p[2], -6),
        adc_start_time_s=_scaled(p[3], -6),
        ramp_end_time_s=_scaled(p[4], -6),
        slope_hz_per_s=_scaled(p[7], 12),
        samples_per_chirp=int(p[9]),
        sample_rate_hz=_scaled(p[10], 3),
        tx_order=tx_order,
        num_loops=loops,
        num_rx=len(rx_pos),
        frame_period_s=_scaled(frame[4], -3),
        iq_swap=iq_swap,
        azimuth_tx=_azimuth_tx(tx_order),
        tx_positions_wl=tx_pos,
        rx_positions_wl=rx_pos,
    )


# -- mmWave Studio JSON ---------------------------------------------------------------------
def _get(data: Mapping[str, Any], *keys: str | int) -> Any:
    """Nested lookup; a missing key becomes a ConfigError naming the path."""
    node: Any = data
    for key in keys:
        try:
            node = node[key]
        except (KeyError, IndexError, TypeError):
            path = ".".join(str(k) for k in keys)
            raise ConfigError(f"mmWave JSON: missing {path}") from None
    return node


def _hex(value: Any, where: str) -> int:
    """mmWave Studio writes masks as ``"0x7"`` strings or plain integers."""
    try:
        return int(value, 0) if isinstance(value, str) else int(value)
    except (TypeError, ValueError):
        raise ConfigError(f"mmWave JSON: {where}: expected an integer or hex string, got {value!r}") from None


def radar_config_from_mmwave_json(source: str | Path | Mapping[str, Any], name: str = "mmwave_json") -> RadarConfig:
    """Read an mmWave Studio ``*.mmwave.json`` (first device, legacy frame, TDM, 2-lane LVDS).

    Takes a path or the already-parsed dict. Requires complex 16-bit ADC output,
    non-interleaved channels (``chInterleave`` 1) and two LVDS lanes, the layout
    :func:`radarsfd_core.radar.adc.cube_from_dca1000` decodes; ``iqSwapSel`` becomes ``iq_swap``.
    Antenna positions assume the AWR1843BOOST / IWR6843ISK layout.
    """
    if isinstance(source, Mapping):
        data = source
    else:
        try:
            data = json.loads(Path(source).read_text(encoding="utf-8"))
        except OSError as exc:
            raise ConfigError(f"mmWave JSON: cannot read {source}: {exc.strerror}") from None
        except json.JSONDecodeError as exc:
            raise ConfigError(f"mmWave JSON: {source} is not valid JSON: {exc}") from None
    dev = _get(data, "mmWaveDevices", 0)
    rf = _get(dev, "rfConfig")
    if rf.get("waveformType", "legacyFrameChirp") != "legacyFrameChirp":
        raise ConfigError(f"mmWave JSON: waveformType {rf['waveformType']!r}; only legacyFrameChirp is supported")
    if rf.get("MIMOScheme", "TDM") != "TDM":
        raise ConfigError(f"mmWave JSON: MIMOScheme {rf['MIMOScheme']!r}; only TDM is supported")
    fmt = _get(rf, "rlAdcOutCfg_t", "fmt")
    if _get(fmt, "b2AdcBits") != 2:
        raise ConfigError(f"mmWave JSON: b2AdcBits {fmt['b2AdcBits']}; expected 2 (16-bit)")
    if _get(fmt, "b2AdcOutFmt") not in (1, 2):
        raise ConfigError(f"mmWave JSON: b2AdcOutFmt {fmt['b2AdcOutFmt']} is not complex (expected 1 or 2)")
    capture = _get(dev, "rawDataCaptureConfig")
    iq_swap = _get(capture, "rlDevDataFmtCfg_t", "iqSwapSel")
    if _get(capture, "rlDevDataFmtCfg_t", "chInterleave") != 1:
        raise ConfigError("mmWave JSON: chInterleave is not 1; only non-interleaved channel data is supported")
    lanes = _bits(_hex(_get(capture, "rlDevLaneEnable_t", "laneEn"), "laneEn"))
    if len(lanes) != 2:
        raise ConfigError(f"mmWave JSON: laneEn enables {len(lanes)} LVDS lanes; the decoder expects 2")
    rx_mask = _hex(_get(rf, "rlChanCfg_t", "rxChannelEn"), "rxChannelEn")
    tx_mask = _hex(_get(rf, "rlChanCfg_t", "txChannelEn"), "txChannelEn")
    chirp_masks: dict[int, int] = {}
    chirp_profiles: dict[int, int] = {}
    for entry in _get(rf, "rlChirps"):
        c = _get(entry, "rlChirpCfg_t")
        for idx in range(int(_get(c, "chirpStartIdx")), int(_get(c, "chirpEndIdx")) + 1):
            chirp_masks[idx] = _hex(_get(c, "txEnable"), "txEnable")
            chirp_profiles[idx] = int(_get(c, "profileId"))
    frame = _get(rf, "rlFrameCfg_t")
    first, last = int(_get(frame, "chirpStartIdx")), int(_get(frame, "chirpEndIdx"))
    if last < first:
        raise ConfigError(f"mmWave JSON: rlFrameCfg_t chirpEndIdx {last} before chirpStartIdx {first}")
    tx_order = _tdm_tx_order(chirp_masks, first, last, tx_mask, "mmWave JSON rlFrameCfg_t")
    used = {chirp_profiles[i] for i in range(first, last + 1)}
    profiles = {int(_get(p, "rlProfileCfg_t", "profileId")): _get(p, "rlProfileCfg_t") for p in _get(rf, "rlProfiles")}
    if len(used) != 1 or next(iter(used)) not in profiles:
        raise ConfigError(f"mmWave JSON: frame chirps use profile(s) {sorted(used)}; defined: {sorted(profiles)}")
    p = profiles[used.pop()]
    tx_pos, rx_pos = _board_positions(rx_mask, tx_mask, "mmWave JSON rlChanCfg_t")
    return RadarConfig(
        name=name,
        start_freq_hz=_scaled(_get(p, "startFreqConst_GHz"), 9),
        slope_hz_per_s=_scaled(_get(p, "freqSlopeConst_MHz_usec"), 12),
        sample_rate_hz=_scaled(_get(p, "digOutSampleRate"), 3),
        samples_per_chirp=int(_get(p, "numAdcSamples")),
        idle_time_s=_scaled(_get(p, "idleTimeConst_usec"), -6),
        adc_start_time_s=_scaled(_get(p, "adcStartTimeConst_usec"), -6),
        ramp_end_time_s=_scaled(_get(p, "rampEndTime_usec"), -6),
        tx_order=tx_order,
        num_loops=int(_get(frame, "numLoops")),
        num_rx=len(rx_pos),
        frame_period_s=_scaled(_get(frame, "framePeriodicity_msec"), -3),
        iq_swap=int(iq_swap),
        azimuth_tx=_azimuth_tx(tx_order),
        tx_positions_wl=tx_pos,
        rx_positions_wl=rx_pos,
    )


def load_radar_config(path: str | Path) -> RadarConfig:
    """Load a config file, choosing the reader by extension.

    ``.yaml``/``.yml``: our field mapping; ``.cfg``: TI SDK CLI; ``.json``: mmWave Studio
    (if it has ``mmWaveDevices``) or our field mapping.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".yaml", ".yml", ".cfg", ".json"):
        raise ConfigError(
            f"path: unsupported radar config extension {suffix!r} ({path}); use .yaml, .yml, .cfg or .json"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"path: cannot read radar config {path}: {exc.strerror}") from None
    if suffix in (".yaml", ".yml"):
        return radar_config_from_yaml(text)
    if suffix == ".cfg":
        return radar_config_from_ti_cfg(text, name=path.stem)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"path: {path} is not valid JSON: {exc}") from None
    if isinstance(data, Mapping) and "mmWaveDevices" in data:
        return radar_config_from_mmwave_json(data, name=path.stem)
    return radar_config_from_dict(data)
