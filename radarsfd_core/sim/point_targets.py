"""Synthetic ADC cubes of static point targets, from the FMCW radar equation.

The phase model, shared with the simulator: a target seen by TX ``t`` and RX ``r`` has
round-trip delay ``tau = (2 R - (p_t + p_r) . u) / c`` (far field: ``u`` the unit vector to
the target, ``p`` antenna positions in metres, azimuth along +y = left, elevation along +z,
see :mod:`radarsfd_core.radar.config`). The de-chirped complex baseband sample at fast time
``t`` after the ramp starts is::

    s(t) = A * exp(j 2 pi (f0 tau + S tau t - S tau^2 / 2))

i.e. TX phase minus RX phase, a positive beat frequency ``S tau`` (TI complex1x, I + jQ).
Targets are static (no Doppler), so every loop repeats the same chirps.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from radarsfd_core.errors import SimulationError
from radarsfd_core.radar.config import SPEED_OF_LIGHT_M_S, RadarConfig

__all__ = [
    "Target",
    "fast_time_s",
    "point_target_cube",
    "round_trip_delays_s",
]

#: (range_m, azimuth_rad[, amplitude[, elevation_rad]]); azimuth > 0 is left (+y)
Target = Sequence[float]
_INT16_LIMIT = 32767


def fast_time_s(config: RadarConfig) -> np.ndarray:
    """Time of each ADC sample since the start of the ramp, seconds."""
    return config.adc_start_time_s + np.arange(config.samples_per_chirp) / config.sample_rate_hz


def _unpack(targets: Sequence[Target], config: RadarConfig) -> np.ndarray:
    """Targets as an (N, 4) float array of range, azimuth, amplitude, elevation."""
    rows = []
    for i, target in enumerate(targets):
        values = [float(v) for v in target]
        if not 2 <= len(values) <= 4:
            raise SimulationError(
                f"targets[{i}]: expected (range_m, azimuth_rad[, amplitude[, elevation_rad]]), got {target!r}"
            )
        values += [1.0, 0.0][len(values) - 2:]
        rng, az, amp, el = values
        if not (np.isfinite(rng) and 0.0 < rng < config.max_range_m):
            raise SimulationError(f"targets[{i}]: range {rng!r} m outside (0, {config.max_range_m:.2f}) m")
        if not (np.isfinite(az) and abs(az) < np.pi / 2):
            raise SimulationError(f"targets[{i}]: azimuth {az!r} rad outside (-pi/2, pi/2)")
        if not (np.isfinite(el) and abs(el) < np.pi / 2):
            raise SimulationError(f"targets[{i}]: elevation {el!r} rad outside (-pi/2, pi/2)")
        if not (np.isfinite(amp) and amp >= 0.0):
            raise SimulationError(f"targets[{i}]: amplitude {amp!r} must be finite and >= 0")
        rows.append((rng, az, amp, el))
    return np.asarray(rows, dtype=np.float64).reshape(-1, 4)


def round_trip_delays_s(config: RadarConfig, targets: Sequence[Target]) -> np.ndarray:
    """Delay of each target for each (TX position, RX): shape ``(n_tx_positions, num_rx, n_targets)``."""
    t = _unpack(targets, config)
    rng, az, el = t[:, 0], t[:, 1], t[:, 3]
    # unit vector components along the array axes (y = azimuth axis, z = elevation axis)
    u_y, u_z = np.cos(el) * np.sin(az), np.sin(el)
    lam = config.wavelength_m
    tx = np.asarray(config.tx_positions_wl) * lam  # [T, 2] (y, z) metres
    rx = np.asarray(config.rx_positions_wl) * lam  # [R, 2]
    proj_tx = tx[:, 0:1] * u_y + tx[:, 1:2] * u_z  # [T, N]
    proj_rx = rx[:, 0:1] * u_y + rx[:, 1:2] * u_z  # [R, N]
    path = 2.0 * rng[None, None, :] - proj_tx[:, None, :] - proj_rx[None, :, :]  # [T, R, N]
    return path / SPEED_OF_LIGHT_M_S


def point_target_cube(
    config: RadarConfig,
    targets: Sequence[Target],
    noise_std: float = 0.0,
    seed: int | np.random.Generator | None = None,
    quantize: bool = True,
) -> np.ndarray:
    """Complex64 ``(chirp, rx, sample)`` cube of static point targets plus complex Gaussian noise.

    ``amplitude`` is in ADC counts; ``noise_std`` is the standard deviation of each of I and Q.
    With ``quantize`` the components are rounded and saturated to int16 like a real ADC, so
    the cube obeys the project's cube convention and survives :func:`cube_to_dca1000` exactly.
    """
    if not (np.isfinite(noise_std) and noise_std >= 0):
        raise SimulationError(f"noise_std: expected a finite value >= 0, got {noise_std!r}")
    amplitudes = _unpack(targets, config)[:, 2]
    tau = round_trip_delays_s(config, targets)  # [T, R, N]
    t = fast_time_s(config)  # [S]
    slope, f0 = config.slope_hz_per_s, config.start_freq_hz
    phase = 2.0 * np.pi * (
        f0 * tau[..., None] + slope * tau[..., None] * t - 0.5 * slope * tau[..., None] ** 2
    )  # [T, R, N, S]
    per_tx = np.einsum("n,trns->trs", amplitudes, np.exp(1j * phase))  # [T, R, S]
    chirps = per_tx[list(config.tx_order)]  # [num_tx, R, S] one loop
    cube = np.tile(chirps, (config.num_loops, 1, 1))  # [num_chirps, R, S]
    if noise_std > 0:
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        cube = cube + noise_std * (rng.standard_normal(cube.shape) + 1j * rng.standard_normal(cube.shape))
    if quantize:
        real = np.clip(np.rint(cube.real), -_INT16_LIMIT - 1, _INT16_LIMIT)
        imag = np.clip(np.rint(cube.imag), -_INT16_LIMIT - 1, _INT16_LIMIT)
        cube = real + 1j * imag
    return cube.astype(np.complex64)
