"""Raw ADC synthesis of a TDM-MIMO FMCW radar (any :class:`RadarConfig`; AWR1843BOOST by default).

Signal model (one term per propagation path p, per TX i / RX j, ADC sample n)::

    s_ij[n] = sum_p  c_p * exp(j * (2 pi (f0 + S t_adc) tau_pij - pi S tau_pij^2)) * exp(j 2 pi S tau_pij n / fs)
    tau_pij = (|q_tx,p - T_i| + |q_rx,p - R_j|) / c

the de-chirped IF of a linear chirp ``f(t) = f0 + S t`` sampled from ``t_adc`` (ADC start) at
``fs``, with the exact round-trip delay to every scatterer for every antenna (the TDM-MIMO
phases follow from the antenna positions of the config, in wavelengths at its centre
frequency: azimuth -> +y (left), elevation -> +z). The beat tone is a positive frequency
``S tau`` (complex baseband, as measured on real DCA1000 data), and a target on the left
(y > 0) lands at positive azimuth in the RadarHD BEV.

``c_p`` is the radar equation in amplitude: ``gain * sqrt(sigma_p) / (R_tx R_rx)`` (1/R^2 for
a monostatic path) times the two-way azimuth pattern ``cos(az)^pattern_exponent``, the IF
high-pass filter magnitude at the beat frequency and a per-scatterer random phase (speckle).
``sigma_p`` comes from the surface material and the incidence angle: a specular lobe
``specular * exp(-(inc / lobe)^2)`` plus a weak diffuse ``diffuse * cos^2(inc)``, times the
scatterer's share of wall length, so walls seen at normal incidence are bright and walls
seen at grazing incidence nearly vanish, as in real indoor radar.

Paths: direct returns from scatterers sampled every ``scatterer_spacing_m`` along every
surface visible from the radar (occlusion by ray casting), point targets, first-order
multipath off the most mirror-like nearby walls (radar -> wall -> scatterer -> wall ->
radar through the mirror image of the scatterer, and the two mixed one-bounce paths), the
near-range TX->RX leakage tone and a per-RX DC offset; diffuse floor and ceiling clutter
(constant-gamma patches on a grid, seen through the elevation pattern; no ceiling outdoors,
a 6 m one in halls);
fixed per-device TX / RX complex gain errors (an uncalibrated front end). Then thermal
noise (complex Gaussian, independent per chirp) and int16 quantisation (round, clip).

Static scene: the platform moves between frames but not within one (a frame's 192 chirps
last 14 ms), so there is no Doppler. The noiseless waveform of each (TX, RX) pair is
synthesised once per frame and reused for every loop; only the noise differs between
chirps. The carrier therefore holds every chirp at the cost of 12 waveforms.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from radarsfd_core.errors import SimulationError
from radarsfd_core.radar.config import SPEED_OF_LIGHT_M_S, RadarConfig
from radarsfd_core.sim.raycast import cast_rays, segment_normals
from radarsfd_core.sim.scenes import MATERIALS, Scene

__all__ = [
    "RadarSimParams",
    "RadarSimulator",
    "Scatterers",
    "FloorScatterers",
    "antenna_positions_m",
    "floor_scatterers",
    "scene_scatterers",
    "synthesize_waveforms",
]

_INT16_MIN, _INT16_MAX = -32768, 32767
_POINT, _EDGE = -1, -2  # Scatterers.material of point targets and of vertical edges / corners
_TONE_BLOCK = 32  # samples per block of the factorised tone sum (see _tone_sums)
#: ceiling height (m) of scene families that differ from RadarSimParams.ceiling_height_m; None: open sky
_FAMILY_CEILING_M = {"outdoor": None, "hall": 6.0}


class RadarSimParams(NamedTuple):
    """Knobs of the synthesis, calibrated against RadarHD data (docs/simulator.md)."""

    scatterer_spacing_m: float = 0.015
    max_range_m: float = 20.0
    #: ADC counts of the amplitude of a 1 m^2 target at 1 m, boresight, before the HPF.
    gain_counts: float = 3000.0
    #: thermal noise, ADC counts (standard deviation of each of I and Q).
    noise_std_counts: float = 6.0
    #: two-way amplitude pattern cos(az)^exponent.
    pattern_exponent: float = 1.5
    #: first-order IF high-pass corners: AWR1843 HPF1 / HPF2 settings 700 kHz and 1.4 MHz
    #: (selectable on the chip; chosen because they reproduce RadarHD's empty first metre).
    hpf_corners_hz: tuple[float, ...] = (700e3, 1400e3)
    #: median RCS per metre of height of vertical edges; concave corners get 4x.
    edge_rcs_m2: float = 0.05
    multipath: bool = True
    max_mirror_walls: int = 4
    mirror_search_m: float = 6.0
    #: walls and columns are tall: the radar sees min(2 R tan(half elevation beam), height) of them,
    #: so their RCS per metre of wall grows with range until the beam spans the wall.
    elevation_half_beam_deg: float = 8.0
    wall_height_m: float = 2.5
    #: TX->RX leakage tone before the IF high-pass (counts) and its apparent range.
    leakage_counts: float = 20000.0
    leakage_range_m: float = 0.06
    dc_offset_counts: float = 20.0
    #: per-channel complex gain errors of the uncalibrated front end (RadarHD applies no phase
    #: calibration): std of the phase (deg) and of the gain (dB) of each TX and each RX,
    #: fixed per device. They fill the nulls of the 8-element angle response and raise its
    #: sidelobe floor, so strong returns light whole range rows as in the real images.
    channel_phase_std_deg: float = 25.0
    channel_gain_std_db: float = 2.0
    #: seed of the one channel-error draw (the simulated device), independent of scene and seed
    device_seed: int = 2
    #: diffuse floor and ceiling clutter (constant-gamma model sigma = gamma sin(grazing) dA),
    #: seen through the two-way elevation pattern exp(-(elevation / floor_half_beam_deg)^2);
    #: gamma 0 disables it. Sensor height above the floor and ceiling height in metres.
    floor_gamma: float = 0.3
    ceiling_gamma: float = 0.6
    radar_height_m: float = 1.0
    ceiling_height_m: float = 2.7
    floor_spacing_m: float = 0.15
    floor_max_range_m: float = 11.0
    #: two-way elevation pattern exp(-(elevation / half_beam)^2) of the floor / ceiling patches
    floor_half_beam_deg: float = 15.0


class Scatterers(NamedTuple):
    """Scatterers sampled on a scene's surfaces, fixed per scene (world frame)."""

    xy: np.ndarray  # float64 [scatterer, xy]
    normal: np.ndarray  # float64 [scatterer, xy], zeros for point targets
    material: np.ndarray  # int64 [scatterer]: MATERIALS index, -1 point target, -2 vertical edge/corner
    weight: np.ndarray  # float64 [scatterer]: wall length share (m), or RCS (m^2) of a point target
    phase: np.ndarray  # float64 [scatterer] speckle phase, radians
    surface: np.ndarray  # int64 [scatterer]: segment index, n_segments + circle, or -1


def scene_scatterers(scene: Scene, spacing_m: float, seed: int = 0, edge_rcs_m2: float = 0.05) -> Scatterers:
    """Jittered scatterers every ``spacing_m`` along every segment and circle, vertical edges and
    corners at segment endpoints (median RCS ``edge_rcs_m2`` per metre of height, corners 4x),
    plus the scene's point targets."""
    if not spacing_m > 0:
        raise SimulationError(f"spacing_m: expected > 0, got {spacing_m!r}")
    rng = np.random.default_rng([int(scene.seed), int(seed), 11])
    xy, nrm, mat, w, surf = [], [], [], [], []
    n_seg = scene.segments.shape[0]
    if n_seg:
        a, b = scene.segments[:, 0], scene.segments[:, 1]
        lengths = np.linalg.norm(b - a, axis=1)
        counts = np.maximum(1, np.ceil(lengths / spacing_m).astype(np.int64))
        seg_idx = np.repeat(np.arange(n_seg), counts)
        k = np.concatenate([np.arange(c) for c in counts])
        u = (k + rng.uniform(0, 1, k.size)) / counts[seg_idx]
        xy.append(a[seg_idx] + (b - a)[seg_idx] * u[:, None])
        nrm.append(segment_normals(scene.segments)[seg_idx])
        mat.append(scene.segment_material[seg_idx])
        w.append(lengths[seg_idx] / counts[seg_idx])
        surf.append(seg_idx)
    for ci, (cx, cy, r) in enumerate(scene.circles):
        n = max(8, int(np.ceil(2 * np.pi * r / spacing_m)))
        ang = (np.arange(n) + rng.uniform(0, 1, n)) * 2 * np.pi / n
        dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        xy.append(np.array([cx, cy]) + r * dirs)
        nrm.append(dirs)
        mat.append(np.full(n, scene.circle_material[ci]))
        w.append(np.full(n, 2 * np.pi * r / n))
        surf.append(np.full(n, n_seg + ci))
    if n_seg and edge_rcs_m2 > 0:
        # vertical edges (door jambs, box corners) and concave wall corners (dihedrals): where
        # segment endpoints meet, strong point-like scatterers the length sampling misses
        ends = scene.segments.reshape(-1, 2)
        key = np.round(ends / 1e-3).astype(np.int64)
        uniq, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        first = np.zeros(len(uniq), np.int64)
        first[inverse[::-1]] = np.arange(len(ends))[::-1]
        m = len(uniq)
        corner = counts >= 2
        rcs = edge_rcs_m2 * rng.lognormal(0.0, 0.7, m) * np.where(corner, 4.0, 1.0)
        xy.append(ends[first])
        nrm.append(np.zeros((m, 2)))
        mat.append(np.full(m, _EDGE))
        w.append(rcs)
        surf.append(np.repeat(np.arange(n_seg), 2)[first])
    if scene.points.shape[0]:
        m = scene.points.shape[0]
        xy.append(scene.points[:, :2])
        nrm.append(np.zeros((m, 2)))
        mat.append(np.full(m, -1))
        w.append(scene.points[:, 2])
        surf.append(np.full(m, -1))
    if not xy:
        raise SimulationError(f"scene {scene.family!r}: has no surfaces or point targets to scatter from")
    xy_a = np.concatenate(xy)
    mat_a = np.concatenate(mat).astype(np.int64)
    # speckle: smooth surfaces keep their geometric phase (coherent), rough ones randomise it
    phase = _ROUGH[np.where(mat_a >= 0, mat_a, 0)] * rng.standard_normal(xy_a.shape[0])
    phase = np.where(mat_a >= 0, phase, rng.uniform(0, 2 * np.pi, xy_a.shape[0]))
    return Scatterers(
        xy=xy_a,
        normal=np.concatenate(nrm),
        material=mat_a,
        weight=np.concatenate(w),
        phase=phase,
        surface=np.concatenate(surf).astype(np.int64),
    )


class FloorScatterers(NamedTuple):
    """Diffuse floor / ceiling patches on a jittered grid over the scene's extent (world frame)."""

    xy: np.ndarray  # float64 [patch, xy]
    area: np.ndarray  # float64 [patch]: m^2 of floor each patch stands for, times an exponential fading draw
    area_ceiling: np.ndarray  # float64 [patch]: the same for the ceiling patch above it (independent draw)
    phase: np.ndarray  # float64 [patch] floor speckle phase
    phase_ceiling: np.ndarray  # float64 [patch]


def floor_scatterers(scene: Scene, spacing_m: float, seed: int = 0) -> FloorScatterers:
    """Jittered floor patches every ``spacing_m`` over the bounding box of the scene's walls and
    pillars (none for a scene without surfaces). Each patch has a random phase and an exponential
    RCS draw (Rayleigh amplitude, fully developed speckle of a rough floor); walls and furniture
    occlude them through the same 2-D ray casting as the wall scatterers."""
    if not spacing_m > 0:
        raise SimulationError(f"floor_spacing_m: expected > 0, got {spacing_m!r}")
    pts = [scene.segments.reshape(-1, 2)]
    if scene.circles.shape[0]:
        c = scene.circles
        pts.append(np.concatenate([c[:, :2] - c[:, 2:3], c[:, :2] + c[:, 2:3]]))
    pts = np.concatenate(pts)
    if pts.shape[0] == 0:
        z = np.zeros(0)
        return FloorScatterers(np.zeros((0, 2)), z, z, z, z)
    rng = np.random.default_rng([int(scene.seed), int(seed), 31])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    gx = np.arange(lo[0], hi[0], spacing_m)
    gy = np.arange(lo[1], hi[1], spacing_m)
    xy = np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1).reshape(-1, 2)
    xy = xy + rng.uniform(0, spacing_m, xy.shape)
    n = xy.shape[0]
    da = spacing_m**2
    return FloorScatterers(xy, da * rng.exponential(1.0, n), da * rng.exponential(1.0, n),
                           rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n))


def antenna_positions_m(config: RadarConfig) -> tuple[np.ndarray, np.ndarray]:
    """TX and RX phase centres ``[antenna, xyz]`` in the radar frame (x boresight, y left, z up)."""
    wl = config.wavelength_m
    tx = np.array([(0.0, az * wl, el * wl) for az, el in config.tx_positions_wl])
    rx = np.array([(0.0, az * wl, el * wl) for az, el in config.rx_positions_wl])
    return tx, rx


_SPEC = np.array([m.specular for m in MATERIALS])
_LOBE = np.deg2rad(np.array([m.lobe_deg for m in MATERIALS]))
_DIFF = np.array([m.diffuse for m in MATERIALS])
_MIRROR = np.array([m.mirror for m in MATERIALS])
_ROUGH = np.array([m.roughness for m in MATERIALS])


def _rcs(sc: Scatterers, idx: np.ndarray, toward: np.ndarray) -> np.ndarray:
    """RCS (m^2) of scatterers ``idx`` seen from direction unit vectors ``toward`` [idx, xy]."""
    mat = sc.material[idx]
    point = mat < 0
    cos_inc = np.abs(np.sum(sc.normal[idx] * toward, axis=1))
    inc = np.arccos(np.clip(cos_inc, 0.0, 1.0))
    m = np.where(point, 0, mat)
    sigma = sc.weight[idx] * (_SPEC[m] * np.exp(-((inc / _LOBE[m]) ** 2)) + _DIFF[m] * cos_inc**2)
    return np.where(point, sc.weight[idx], sigma)


class _Paths(NamedTuple):
    q_tx: np.ndarray  # float64 [path, xyz] radar frame: point whose distance to a TX is the TX leg
    q_rx: np.ndarray  # float64 [path, xyz]
    amp: np.ndarray  # complex128 [path]: everything but the delay-dependent terms


def _tone_sums(amp: np.ndarray, phase0: np.ndarray, omega: np.ndarray, n_samples: int) -> np.ndarray:
    """``sum_p amp_p exp(j (phase0_ep + omega_ep n))`` for n < n_samples, for every element e.

    ``phase0`` / ``omega`` are [element, path]. Exact, but factorised: with n = B a + b,
    ``exp(j w n) = exp(j w B a) exp(j w b)``, so the sum is a [A, path] x [path, B] matrix
    product per element instead of path x n_samples complex exponentials.
    """
    block = _TONE_BLOCK
    n_blocks = -(-n_samples // block)
    # powers by cumulative products of one exponential each (rounding error ~ block * eps, far
    # below the int16 quantisation); complex64 keeps the products and the matmul cheap
    step_fine = np.exp(1j * omega).astype(np.complex64)[..., None]  # [e, p, 1]
    z_fine = np.cumprod(np.broadcast_to(step_fine, omega.shape + (block,)), axis=-1)  # [e, p, B] = z^(b+1)
    step_coarse = np.exp(1j * omega * block).astype(np.complex64)[..., None]
    z_coarse = np.cumprod(np.broadcast_to(step_coarse, omega.shape + (n_blocks,)), axis=-1)  # [e, p, A] = z^(B(a+1))
    # divide out the extra z^(1 + B) once per path instead of per power
    start = (amp * np.exp(1j * (phase0 - omega * (1 + block)))).astype(np.complex64)[..., None]
    out = np.matmul(np.swapaxes(z_coarse * start, 1, 2), z_fine)  # [e, A, B]
    return out.reshape(omega.shape[0], -1)[:, :n_samples]


def synthesize_waveforms(config: RadarConfig, paths: _Paths, hpf_corners_hz=()) -> np.ndarray:
    """Noiseless IF waveforms ``[tx (config order of positions), rx, sample]`` complex128 for ``paths``."""
    tx, rx = antenna_positions_m(config)
    n_tx, n_rx = tx.shape[0], rx.shape[0]
    out = np.zeros((n_tx, n_rx, config.samples_per_chirp), dtype=np.complex128)
    if paths.amp.size == 0:
        return out
    d_tx = np.linalg.norm(paths.q_tx[None] - tx[:, None], axis=2)  # [tx, path]
    d_rx = np.linalg.norm(paths.q_rx[None] - rx[:, None], axis=2)  # [rx, path]
    tau = (d_tx[:, None, :] + d_rx[None, :, :]) / SPEED_OF_LIGHT_M_S  # [tx, rx, path]
    slope = config.slope_hz_per_s
    f_adc = config.start_freq_hz + slope * config.adc_start_time_s
    phase0 = np.mod(2 * np.pi * f_adc * tau, 2 * np.pi) - np.pi * slope * tau**2
    omega = 2 * np.pi * slope * tau / config.sample_rate_hz
    amp = paths.amp
    if hpf_corners_hz:
        f_beat = slope * tau.mean(axis=(0, 1))
        for fc in hpf_corners_hz:
            amp = amp * f_beat / np.sqrt(f_beat**2 + fc**2)
    sums = _tone_sums(amp, phase0.reshape(n_tx * n_rx, -1), omega.reshape(n_tx * n_rx, -1), config.samples_per_chirp)
    return sums.reshape(n_tx, n_rx, -1)


class RadarSimulator:
    """Synthesises ADC frames of one radar in one scene; deterministic in (scene, seed, frame index)."""

    def __init__(self, scene: Scene, config: RadarConfig, params: RadarSimParams = RadarSimParams(), seed: int = 0):
        self.scene = scene
        self.config = config
        self.params = params
        self.seed = int(seed)
        self.scatterers = scene_scatterers(scene, params.scatterer_spacing_m, seed, params.edge_rcs_m2)
        if config.max_range_m < params.max_range_m:
            # beyond the unambiguous range a complex-sampled tone would alias into the image
            self.params = params._replace(max_range_m=config.max_range_m * 0.98)
        use_floor = params.floor_gamma > 0 or params.ceiling_gamma > 0
        self.floor = floor_scatterers(scene, params.floor_spacing_m, seed) if use_floor else None
        rng = np.random.default_rng([params.device_seed])  # one device: the same channel errors for every scene and seed
        n_tx, n_rx = len(config.tx_positions_wl), len(config.rx_positions_wl)
        ph = np.deg2rad(params.channel_phase_std_deg)
        g = params.channel_gain_std_db / 20 * np.log(10)
        ph_tx, ph_rx = ph * rng.standard_normal(n_tx), ph * rng.standard_normal(n_rx)
        # a phase ramp across the aperture is a boresight offset, which mounting calibration
        # absorbs: remove the least-squares linear-in-azimuth part of the virtual-array phases
        az_tx = np.array([az for az, _ in config.tx_positions_wl])
        az_rx = np.array([az for az, _ in config.rx_positions_wl])
        pos = (az_tx[:, None] + az_rx[None, :]).ravel()
        phv = (ph_tx[:, None] + ph_rx[None, :]).ravel()
        slope = np.polyfit(pos, phv, 1)[0] if np.ptp(pos) > 0 else 0.0
        err_tx = np.exp(g * rng.standard_normal(n_tx) + 1j * (ph_tx - slope * az_tx))
        err_rx = np.exp(g * rng.standard_normal(n_rx) + 1j * (ph_rx - slope * az_rx))
        self.channel_gain = err_tx[:, None] * err_rx[None, :]  # [tx, rx] complex
        self._mirror_idx = np.flatnonzero(
            _MIRROR[scene.segment_material] >= 0.2
        ) if scene.segments.shape[0] else np.zeros(0, np.int64)

    # -- geometry ---------------------------------------------------------------------------
    def _paths(self, radar_xy: np.ndarray, radar_yaw: float) -> _Paths:
        """Every propagation path of the frame, in the radar frame, with its amplitude."""
        sc, p = self.scatterers, self.params
        rel = sc.xy - radar_xy
        dist = np.linalg.norm(rel, axis=1)
        c, s = np.cos(radar_yaw), np.sin(radar_yaw)
        x_r = rel[:, 0] * c + rel[:, 1] * s
        cand = np.flatnonzero((dist > 0.05) & (dist < p.max_range_m) & (x_r > 0.0))
        if cand.size == 0:
            return _Paths(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, complex))
        dirs = rel[cand] / dist[cand, None]
        hits = cast_rays(self.scene, radar_xy, dirs, max_range=p.max_range_m)
        own = (hits.surface == sc.surface[cand])
        visible = cand[(hits.distance >= dist[cand] - 2e-3) | (own & (hits.distance >= dist[cand] - 2e-2))]
        toward = -rel[visible] / dist[visible, None]
        sigma = _rcs(sc, visible, toward) * self._height_seen(sc, visible, dist[visible])
        q = self._to_radar(sc.xy[visible], radar_xy, radar_yaw)
        amp = p.gain_counts * np.sqrt(sigma) / dist[visible] ** 2
        amp = amp * self._pattern(q, q) * np.exp(1j * sc.phase[visible])
        q_tx, q_rx, amps = [q], [q], [amp]
        if self.floor is not None:
            fl = self._floor_paths(radar_xy, radar_yaw)
            q_tx.append(fl.q_tx)
            q_rx.append(fl.q_rx)
            amps.append(fl.amp)
        if p.multipath and self._mirror_idx.size:
            for extra in self._ghost_paths(visible, radar_xy, radar_yaw):
                q_tx.append(extra.q_tx)
                q_rx.append(extra.q_rx)
                amps.append(extra.amp)
        return _Paths(np.concatenate(q_tx), np.concatenate(q_rx), np.concatenate(amps))

    def _floor_paths(self, radar_xy: np.ndarray, radar_yaw: float) -> _Paths:
        """Direct returns of the visible floor and ceiling patches (3-D slant range, elevation pattern)."""
        fl, p = self.floor, self.params
        rel = fl.xy - radar_xy
        dist = np.linalg.norm(rel, axis=1)
        c, s = np.cos(radar_yaw), np.sin(radar_yaw)
        x_r = rel[:, 0] * c + rel[:, 1] * s
        cand = np.flatnonzero((dist > 0.1) & (dist < min(p.floor_max_range_m, p.max_range_m)) & (x_r > 0.0))
        if cand.size == 0:
            return _Paths(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, complex))
        hits = cast_rays(self.scene, radar_xy, rel[cand] / dist[cand, None], max_range=p.max_range_m)
        vis = cand[hits.distance >= dist[cand] - 1e-3]
        q = self._to_radar(fl.xy[vis], radar_xy, radar_yaw)
        pat = self._pattern(q, q)
        beam = np.deg2rad(p.floor_half_beam_deg)
        r = dist[vis]
        out_q, out_a = [], []
        ceiling = _FAMILY_CEILING_M.get(self.scene.family, p.ceiling_height_m)
        layers = [(p.floor_gamma, -p.radar_height_m, fl.area, fl.phase)]
        if ceiling is not None:
            layers.append((p.ceiling_gamma, ceiling - p.radar_height_m, fl.area_ceiling, fl.phase_ceiling))
        for gamma, dz, area, phase in layers:
            if gamma <= 0 or dz == 0:
                continue
            slant = np.hypot(r, dz)
            graze = np.arctan2(abs(dz), r)
            sigma = gamma * np.sin(graze) * area[vis]
            amp = p.gain_counts * np.sqrt(sigma) / slant**2 * np.exp(-((graze / beam) ** 2)) * pat
            qz = q.copy()
            qz[:, 2] = dz
            out_q.append(qz)
            out_a.append(amp * np.exp(1j * phase[vis]))
        if not out_q:
            return _Paths(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, complex))
        qq = np.concatenate(out_q)
        return _Paths(qq, qq, np.concatenate(out_a))

    def _height_seen(self, sc: Scatterers, idx: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Metres of wall height inside the elevation beam at range ``r`` (1 for point targets)."""
        p = self.params
        h = np.minimum(2 * r * np.tan(np.deg2rad(p.elevation_half_beam_deg)), p.wall_height_m)
        return np.where(sc.material[idx] == _POINT, 1.0, h)

    @staticmethod
    def _to_radar(xy: np.ndarray, radar_xy: np.ndarray, yaw: float) -> np.ndarray:
        c, s = np.cos(yaw), np.sin(yaw)
        rel = xy - radar_xy
        return np.stack([rel[:, 0] * c + rel[:, 1] * s, -rel[:, 0] * s + rel[:, 1] * c, np.zeros(len(rel))], axis=1)

    def _pattern(self, q_tx: np.ndarray, q_rx: np.ndarray) -> np.ndarray:
        """Two-way azimuth amplitude pattern, half the exponent per leg; zero behind the radar."""
        e = self.params.pattern_exponent / 2
        cos_tx = np.clip(q_tx[:, 0] / np.maximum(np.linalg.norm(q_tx[:, :2], axis=1), 1e-9), 0, 1)
        cos_rx = np.clip(q_rx[:, 0] / np.maximum(np.linalg.norm(q_rx[:, :2], axis=1), 1e-9), 0, 1)
        return cos_tx**e * cos_rx**e

    def _ghost_paths(self, visible: np.ndarray, radar_xy: np.ndarray, radar_yaw: float) -> list[_Paths]:
        """First-order multipath through the mirror images of visible scatterers."""
        scene, sc, p = self.scene, self.scatterers, self.params
        segs = scene.segments[self._mirror_idx]
        a, b = segs[:, 0], segs[:, 1]
        e = b - a
        u = np.clip(np.sum((radar_xy - a) * e, axis=1) / np.maximum(np.sum(e * e, axis=1), 1e-12), 0, 1)
        wall_dist = np.linalg.norm(a + u[:, None] * e - radar_xy, axis=1)
        coef = _MIRROR[scene.segment_material[self._mirror_idx]]
        order = np.argsort(wall_dist / coef)
        chosen = [i for i in order if wall_dist[i] < p.mirror_search_m][: p.max_mirror_walls]
        out = []
        pts = sc.xy[visible]
        for i in chosen:
            a_i, e_i = a[i], e[i]
            n = np.array([-e_i[1], e_i[0]]) / np.linalg.norm(e_i)
            side_r = np.dot(radar_xy - a_i, n)
            side_p = (pts - a_i) @ n
            keep = (np.sign(side_p) == np.sign(side_r)) & (np.abs(side_p) > 0.05) & (sc.surface[visible] != self._mirror_idx[i])
            if not keep.any():
                continue
            idx = visible[keep]
            mirrored = pts[keep] - 2 * side_p[keep, None] * n  # p*
            # the specular point: where radar -> p* crosses the wall line; it must lie on the segment
            d = mirrored - radar_xy
            denom = d @ n
            t = -side_r / np.where(np.abs(denom) > 1e-12, denom, np.nan)
            hit = radar_xy + t[:, None] * d
            uu = (hit - a_i) @ e_i / np.dot(e_i, e_i)
            ok = np.isfinite(t) & (t > 0) & (t < 1) & (uu >= 0) & (uu <= 1)
            if not ok.any():
                continue
            idx, mirrored = idx[ok], mirrored[ok]
            q_dir = self._to_radar(sc.xy[idx], radar_xy, radar_yaw)
            q_mir = self._to_radar(mirrored, radar_xy, radar_yaw)
            r_dir = np.linalg.norm(q_dir[:, :2], axis=1)
            r_mir = np.linalg.norm(q_mir[:, :2], axis=1)
            far = r_mir < p.max_range_m
            if not far.any():
                continue
            idx, q_dir, q_mir, r_dir, r_mir = idx[far], q_dir[far], q_mir[far], r_dir[far], r_mir[far]
            # incidence at the scatterer: towards the radar's image for the mirrored leg
            radar_img = radar_xy - 2 * side_r * n
            to_img = radar_img - sc.xy[idx]
            to_img /= np.linalg.norm(to_img, axis=1, keepdims=True)
            to_r = radar_xy - sc.xy[idx]
            to_r /= np.linalg.norm(to_r, axis=1, keepdims=True)
            s_mir = _rcs(sc, idx, to_img) * self._height_seen(sc, idx, r_mir)
            s_bi = np.sqrt(s_mir * _rcs(sc, idx, to_r) * self._height_seen(sc, idx, r_dir))
            speckle = np.exp(1j * sc.phase[idx])
            m = coef[i]
            out.append(_Paths(q_mir, q_mir, m * m * p.gain_counts * np.sqrt(s_mir) / r_mir**2 * self._pattern(q_mir, q_mir) * speckle))
            single = m * p.gain_counts * np.sqrt(s_bi) / (r_mir * r_dir) * speckle
            out.append(_Paths(q_mir, q_dir, single * self._pattern(q_mir, q_dir)))
            out.append(_Paths(q_dir, q_mir, single * self._pattern(q_dir, q_mir)))
        return out

    # -- frames -----------------------------------------------------------------------------
    def waveforms(self, radar_xy, radar_yaw: float) -> np.ndarray:
        """Noiseless IF ``[tx, rx, sample]`` (complex128, ADC counts) at one radar pose, leakage and DC included."""
        radar_xy = np.asarray(radar_xy, dtype=np.float64).reshape(2)
        paths = self._paths(radar_xy, float(radar_yaw))
        wave = synthesize_waveforms(self.config, paths, self.params.hpf_corners_hz)
        wave *= self.channel_gain[:, :, None]
        wave += self._leakage_and_dc()
        return wave

    def _leakage_and_dc(self) -> np.ndarray:
        """Direct TX->RX coupling (a tone at ``leakage_range_m``) and a per-RX DC offset; fixed per seed."""
        p, cfg = self.params, self.config
        tx, rx = antenna_positions_m(cfg)
        rng = np.random.default_rng([self.seed, 13])
        n = np.arange(cfg.samples_per_chirp)
        sep = np.linalg.norm(tx[:, None, :] - rx[None, :, :], axis=2) / cfg.wavelength_m  # [tx, rx] wavelengths
        tau = 2 * p.leakage_range_m / SPEED_OF_LIGHT_M_S + sep * cfg.wavelength_m / SPEED_OF_LIGHT_M_S
        amp = p.leakage_counts / (1.0 + 0.3 * sep) * np.exp(1j * rng.uniform(0, 2 * np.pi, sep.shape))
        for fc in p.hpf_corners_hz:
            f_beat = cfg.slope_hz_per_s * tau
            amp = amp * f_beat / np.sqrt(f_beat**2 + fc**2)
        tone = amp[..., None] * np.exp(1j * 2 * np.pi * cfg.slope_hz_per_s * tau[..., None] * n / cfg.sample_rate_hz)
        dc = p.dc_offset_counts * (rng.normal(size=rx.shape[0]) + 1j * rng.normal(size=rx.shape[0])) / np.sqrt(2)
        return tone + dc[None, :, None]

    def frame(self, radar_xy, radar_yaw: float, frame_index: int) -> np.ndarray:
        """One quantised ADC frame, complex64 ``(chirp, rx, sample)`` with exact int16 components."""
        cfg = self.config
        wave = self.waveforms(radar_xy, radar_yaw)
        slots = np.asarray(cfg.tx_order)
        per_loop = wave[slots]  # [slot, rx, sample]
        shape = (cfg.num_loops, cfg.num_tx, cfg.num_rx, cfg.samples_per_chirp)
        rng = np.random.default_rng([self.seed, 17, int(frame_index)])
        noise = rng.standard_normal((2,) + shape, dtype=np.float32) * np.float32(self.params.noise_std_counts)
        re = np.rint(per_loop.real[None].astype(np.float32) + noise[0])
        im = np.rint(per_loop.imag[None].astype(np.float32) + noise[1])
        np.clip(re, _INT16_MIN, _INT16_MAX, out=re)
        np.clip(im, _INT16_MIN, _INT16_MAX, out=im)
        cube = np.empty(shape, dtype=np.complex64)
        cube.real = re
        cube.imag = im
        return cube.reshape(cfg.num_chirps, cfg.num_rx, cfg.samples_per_chirp)
