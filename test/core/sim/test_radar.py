"""Radar ADC synthesis: geometry -> BEV cell, left/right, incidence, seeds, byte order, int16."""

import numpy as np
import pytest

from radarsfd_core.radar.adc import cube_to_dca1000
from radarsfd_core.radar.geometry import polar_axes
from radarsfd_core.radar.preprocess import radar_bev, range_azimuth_magnitude
from radarsfd_core.radar.config import default_radar_config
from radarsfd_core.sim.radar import RadarSimParams, RadarSimulator, _tone_sums
from radarsfd_core.sim.scenes import MATERIALS, Scene, corner_reflector_scene, generate_scene

CFG = default_radar_config()
QUIET = RadarSimParams(noise_std_counts=0.0, leakage_counts=0.0, dc_offset_counts=0.0, multipath=False)


def _peak_cell(bev):
    return np.unravel_index(np.argmax(bev), bev.shape)


@pytest.mark.parametrize("xy", [(4.0, 0.0), (3.0, 2.0), (5.0, -3.0), (8.0, 1.5)])
def test_corner_reflector_lands_in_its_bev_cell(xy):
    cube = RadarSimulator(corner_reflector_scene(xy), CFG).frame((0.0, 0.0), 0.0, 0)
    row, col = _peak_cell(radar_bev(cube, CFG))
    ranges, az = polar_axes(256, 64)
    r, a = np.hypot(*xy), np.arctan2(xy[1], xy[0])
    assert abs(ranges[row] - r) <= 0.1
    assert abs(np.rad2deg(az[col] - a)) <= 3.5


def test_reflector_pose_is_relative_to_the_radar_pose():
    # radar at (2, 1) facing +y (yaw 90 deg): a target at world (1, 5) is 4 m ahead, 1 m to the left
    cube = RadarSimulator(corner_reflector_scene((1.0, 5.0)), CFG).frame((2.0, 1.0), np.pi / 2, 0)
    row, col = _peak_cell(radar_bev(cube, CFG))
    ranges, az = polar_axes(256, 64)
    assert abs(ranges[row] - np.hypot(4, 1)) <= 0.1
    assert abs(np.rad2deg(az[col]) - np.rad2deg(np.arctan2(1, 4))) <= 3.5


def test_left_target_lands_right_of_centre_column():
    _, col_left = _peak_cell(radar_bev(RadarSimulator(corner_reflector_scene((4.0, 2.0)), CFG).frame((0, 0), 0.0, 0), CFG))
    _, col_right = _peak_cell(radar_bev(RadarSimulator(corner_reflector_scene((4.0, -2.0)), CFG).frame((0, 0), 0.0, 0), CFG))
    assert col_left > 32 > col_right


def _wall_scene(angle_deg: float) -> Scene:
    """A 2 m concrete wall centred 3 m ahead, its normal rotated angle_deg from the line of sight."""
    t = np.deg2rad(angle_deg)
    half = np.array([-np.sin(t), np.cos(t)])  # along the wall
    c = np.array([3.0, 0.0])
    seg = np.array([[c - half, c + half]])
    mat = [m.name for m in MATERIALS].index("concrete")
    return Scene("wall_test", 0, seg, np.array([mat]), np.zeros((0, 3)), np.zeros(0, int), np.zeros((0, 3)), np.zeros((1, 2)))


def test_wall_at_normal_incidence_is_brighter_than_at_grazing():
    peaks = {}
    no_edges = QUIET._replace(edge_rcs_m2=0.0)  # the wall's surface only, not its end edges
    for angle in (0.0, 75.0):
        cube = RadarSimulator(_wall_scene(angle), CFG, no_edges).frame((0.0, 0.0), 0.0, 0)
        peaks[angle] = range_azimuth_magnitude(cube, CFG)[6:].max()
    assert peaks[0.0] > 5 * peaks[75.0] > 0


def test_seed_reproduces_frames_exactly():
    scene = generate_scene("corridor", 3)
    a = RadarSimulator(scene, CFG, seed=4).frame((0.5, 0.1), 0.05, 7)
    b = RadarSimulator(scene, CFG, seed=4).frame((0.5, 0.1), 0.05, 7)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, RadarSimulator(scene, CFG, seed=5).frame((0.5, 0.1), 0.05, 7))
    assert not np.array_equal(a, RadarSimulator(scene, CFG, seed=4).frame((0.5, 0.1), 0.05, 8))  # fresh noise


def test_cube_is_int16_valued_with_headroom_and_every_chirp():
    cube = RadarSimulator(generate_scene("room", 0), CFG).frame((1.0, 1.0), 0.3, 0)
    assert cube.shape == (CFG.num_chirps, CFG.num_rx, CFG.samples_per_chirp) and cube.dtype == np.complex64
    for part in (cube.real, cube.imag):
        assert np.array_equal(part, np.rint(part))
        assert np.abs(part).max() < 32767 / 4  # headroom: nowhere near clipping
    # static scene: loops repeat the same waveform, only the noise differs
    loop0, loop5 = cube[0:3], cube[15:18]
    assert 0 < np.abs(loop0 - loop5).std() < 4 * RadarSimParams().noise_std_counts


def test_beat_tone_is_positive_in_the_measured_dca1000_byte_order():
    cube = RadarSimulator(corner_reflector_scene((3.0, 0.0)), CFG, QUIET).frame((0, 0), 0.0, 0)
    stream = np.frombuffer(cube_to_dca1000(cube, iq_swap=0), dtype="<i2").reshape(-1, 4)
    # iqSwapSel 0, measured on real captures: groups are (I0, I1, Q0, Q1)
    i = stream[:, 0:2].reshape(-1).astype(float)
    q = stream[:, 2:4].reshape(-1).astype(float)
    first_chirp = (i + 1j * q)[: CFG.samples_per_chirp]
    spectrum = np.abs(np.fft.fft(first_chirp))
    expected_bin = 3.0 / CFG.range_resolution_m
    assert abs(np.argmax(spectrum) - expected_bin) <= 1.5  # positive frequency bin ~71, not 512 - 71
    swapped = (q + 1j * i)[: CFG.samples_per_chirp]
    assert np.argmax(np.abs(np.fft.fft(swapped))) > CFG.samples_per_chirp / 2


def test_multipath_adds_a_ghost_behind_a_metal_wall():
    metal = [m.name for m in MATERIALS].index("metal")
    seg = np.array([[[0.5, 1.5], [8.0, 1.5]]])  # metal wall along the left side
    scene = Scene("ghost_test", 0, seg, np.array([metal]), np.zeros((0, 3)), np.zeros(0, int),
                  np.array([[4.0, -0.5, 5.0]]), np.zeros((1, 2)))
    quiet_mp = QUIET._replace(multipath=True)
    on = range_azimuth_magnitude(RadarSimulator(scene, CFG, quiet_mp).frame((0, 0), 0.0, 0), CFG)
    off = range_azimuth_magnitude(RadarSimulator(scene, CFG, QUIET).frame((0, 0), 0.0, 0), CFG)
    # the mirror image of the target, (4, 3.5), is 5.3 m away: only the multipath frame has energy there
    r_bin = int(round(np.hypot(4.0, 3.5) / (CFG.range_axis_max_m / (CFG.samples_per_chirp - 1))))
    assert on[r_bin - 2 : r_bin + 3].max() > 3 * off[r_bin - 2 : r_bin + 3].max()


def test_factorised_tone_sum_matches_direct_sum():
    rng = np.random.default_rng(0)
    amp, phase0 = rng.uniform(0, 100, 200), rng.uniform(0, 2 * np.pi, (3, 200))
    omega = rng.uniform(0, np.pi, (3, 200))
    n = np.arange(512)
    direct = ((amp * np.exp(1j * phase0))[..., None] * np.exp(1j * omega[..., None] * n)).sum(axis=1)
    np.testing.assert_allclose(_tone_sums(amp, phase0, omega, 512), direct, atol=1e-3 * np.abs(direct).max())
