"""core.track: track profile, alidade rotations, inclinometers, beam/encoder effects (Ch. 13)."""
import math

import numpy as np
import pytest

from antenna_pointing.core.plant import PlantSample
from antenna_pointing.core.track import (H_OVER_L, K_MDEG_PER_MM, TrackConfig, TrackModel,
                                         TrackProfile, pointing_error_mdeg)


def test_generated_profile_is_seeded_scaled_and_has_no_planar_part():
    a = TrackProfile.generate(seed=5, pp_mm=1.2)
    b = TrackProfile.generate(seed=5, pp_mm=1.2)
    c = TrackProfile.generate(seed=6, pp_mm=1.2)
    assert np.array_equal(a.height_mm, b.height_mm)
    assert not np.allclose(a.height_mm, c.height_mm)
    assert a.pp_mm == pytest.approx(1.2)
    spec = np.fft.rfft(a.height_mm)
    assert abs(spec[0]) < 1e-9 and abs(spec[1]) < 1e-9     # mean and once-per-rev removed


def test_profile_file_round_trip_and_errors(tmp_path):
    p = TrackProfile.generate(seed=1)
    f = tmp_path / 'track.csv'
    p.to_file(str(f))
    q = TrackProfile.from_file(str(f))
    th = np.linspace(-30, 400, 777)
    assert np.allclose(p.height(th), q.height(th), atol=1e-8)
    bad = tmp_path / 'bad.csv'
    bad.write_text('az_deg,height_mm\n0,0\n10,0.1\n20,nan\n30,0\n')
    with pytest.raises(ValueError, match='NaN'):
        TrackProfile.from_file(str(bad))
    bad.write_text('az,h\n0,0\n')
    with pytest.raises(ValueError, match='columns'):
        TrackProfile.from_file(str(bad))
    bad.write_text('az_deg,height_mm\n0,0\n5,0\n10,0\n200,0\n')
    with pytest.raises(ValueError, match='cover'):
        TrackProfile.from_file(str(bad))


def test_shim_scaling_under_a_wheel():
    """Ch. 13.2: a 2.5-mm shim under a wheel gives 14.8 mdeg x-tilt at inclinometer 3."""
    az = np.arange(0, 360, 0.05)
    h = np.where(np.abs(((az - 315.0) + 180) % 360 - 180) < 1.0, 2.5, 0.0)
    m = TrackModel(TrackConfig(axis_tilt_mdeg=0.0), profile=TrackProfile(az, h))
    x, _ = m.inclinometers(0.0, noise=False)
    assert x[2] == pytest.approx(14.8)
    assert K_MDEG_PER_MM == pytest.approx(5.92)


def test_inclinometer_equations_return_rotations():
    """eq 13.10, 13.11, 13.14 applied to noise-free, tilt-free inclinometers give X, Y, Z."""
    m = TrackModel(TrackConfig(axis_tilt_mdeg=0.0, track_seed=2))
    az = np.linspace(0, 360, 1001)
    x, y = m.inclinometers(az, noise=False)
    X, Y, Z = m.rotations(az)
    assert np.allclose(y[:, 1], X)
    assert np.allclose(0.5 * (x[:, 0] + x[:, 1]), Y)
    assert np.allclose(H_OVER_L * (x[:, 2] - x[:, 3]), Z)
    assert H_OVER_L == pytest.approx(0.75, abs=0.005)      # eq 13.15


def test_axis_tilt_harmonics_and_noise_are_seeded():
    m = TrackModel(TrackConfig(track_unevenness_pp_mm=0.0, axis_tilt_mdeg=4.2,
                               axis_tilt_phase_deg=274.5, inclinometer_noise_mdeg=0.0))
    x, y = m.inclinometers(np.array([0.0, 90.0]), noise=False)
    assert x[0, 0] == pytest.approx(4.2 * math.cos(math.radians(274.5)))
    assert y[1, 3] == pytest.approx(4.2 * math.sin(math.radians(364.5)))
    n1 = TrackModel(TrackConfig(noise_seed=3)).inclinometers(10.0)
    n2 = TrackModel(TrackConfig(noise_seed=3)).inclinometers(10.0)
    assert np.array_equal(n1[0], n2[0])


def test_beam_effect_eq13_16_17_and_sample_application():
    m = TrackModel(TrackConfig(track_seed=4))
    az, el = 123.4, 50.0
    X, Y, Z = m.rotations(az)
    e = m.beam_effect_mdeg(az, el)
    assert e['el'] == pytest.approx(X)
    assert e['xel_total'] == pytest.approx(Z * math.cos(math.radians(el))
                                           - Y * math.sin(math.radians(el)))
    s = PlantSample(0.0, az, el, 0.0, 0.0, az, el, False, False, False, False)
    t = m.apply_to_sample(s)
    assert t.az_deg - az == pytest.approx(1e-3 * Z)               # encoder sees Z
    assert t.el_deg == el                                          # elevation encoder unaffected
    d_el, d_xel = pointing_error_mdeg(t.beam_az_deg, t.beam_el_deg, az, el)
    assert d_el == pytest.approx(X, abs=1e-9)
    assert d_xel == pytest.approx(e['xel_total'], abs=1e-6)
    # after the servo has put the encoder on the command, only -Y sin(EL) remains (eq 13.18)
    s2 = PlantSample(0.0, az - 1e-3 * Z, el, 0.0, 0.0, az - 1e-3 * Z, el, False, False, False,
                     False)
    t2 = m.apply_to_sample(s2)
    assert t2.az_deg == pytest.approx(az, abs=1e-6)
    _, d_xel2 = pointing_error_mdeg(t2.beam_az_deg, t2.beam_el_deg, az, el)
    assert d_xel2 == pytest.approx(-Y * math.sin(math.radians(el)), abs=0.01)


def test_validate_and_set_params():
    m = TrackModel()
    assert m.validate({'track_unevenness_pp_mm': -1.0})
    assert m.validate({'inclinometer_noise_mdeg': math.nan})
    assert m.validate({'track_file': '/nonexistent/track.csv'})
    assert 'unknown' in m.validate({'bogus': 1})
    before = m.rotations(100.0)
    with pytest.raises(ValueError):
        m.set_params(track_seed=-1)
    assert m.rotations(100.0) == before
    m.set_params(track_unevenness_pp_mm=2.4)
    assert m.profile.pp_mm == pytest.approx(2.4)


def test_simulated_slew_record_shape():
    m = TrackModel(TrackConfig(inclinometer_noise_mdeg=0.0))
    rec = m.simulate_slew(rate_deg_s=0.05, sample_rate_hz=1.0)
    assert rec['x_mdeg'].shape == (7201, 4)
    assert rec['az_deg'][-1] == pytest.approx(360.0)


def test_track_effect_weight_and_encoder_quantization():
    """apply_to_sample(weight, encoder_resolution_deg): the plant fades the track in over 5 s
    (switched on at runtime it stepped the encoder by 3.7 mdeg in one tick) and quantizes the
    azimuth encoder with Z in it (Z was added after the quantization)."""
    from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant
    m = TrackModel(TrackConfig())
    s = VelocityLoopPlant(PlantConfig(), az_deg=49.5, el_deg=45.0).step(0.0, 0.0, 0.02)
    full = m.apply_to_sample(s)
    half = m.apply_to_sample(s, 0.5)
    assert half.beam_el_deg - s.beam_el_deg == pytest.approx(
        0.5 * (full.beam_el_deg - s.beam_el_deg))
    assert m.apply_to_sample(s, 0.0).az_deg == s.az_deg
    q = m.apply_to_sample(s, 1.0, encoder_resolution_deg=1e-3)
    assert q.az_deg == pytest.approx(round(full.az_deg / 1e-3) * 1e-3, abs=1e-12)


def test_a_runtime_track_change_fades_in_without_a_step():
    """A new track (seed, unevenness, file) or axis tilt stepped the alidade rotations, the
    beam and the inclinometers at once; with fade_s the old geometry fades into the new one
    (the plant node fades a runtime change over its TRACK_FADE_S, as enabling the track)."""
    from antenna_pointing.core.track import TrackConfig, TrackModel
    az = 123.4
    old = TrackModel(TrackConfig(track_seed=1))
    new = TrackModel(TrackConfig(track_seed=7, axis_tilt_mdeg=2.0))
    m = TrackModel(TrackConfig(track_seed=1))
    m.set_params(fade_s=1.0, track_seed=7, axis_tilt_mdeg=2.0)
    assert m.fading
    x0 = np.array(old.rotations(az))
    x1 = np.array(new.rotations(az))
    assert np.max(np.abs(x1 - x0)) > 0.3                    # the two tracks differ
    np.testing.assert_allclose(m.rotations(az), x0, atol=1e-12)
    series = []
    for _ in range(100):                                    # 100 ticks of 10 ms
        m.advance(0.01)
        series.append(np.array(m.rotations(az)))
    steps = np.max(np.abs(np.diff(np.vstack([x0] + series), axis=0)), axis=0)
    assert np.all(steps <= 1.01 * np.abs(x1 - x0) / 100 + 1e-12)
    assert not m.fading
    np.testing.assert_allclose(m.rotations(az), x1, atol=1e-12)
    e_new, e_m = new.beam_effect_mdeg(az, 40.0), m.beam_effect_mdeg(az, 40.0)
    for k in e_new:
        assert e_m[k] == pytest.approx(e_new[k], abs=1e-12)
    np.testing.assert_allclose(m.inclinometers(az, noise=False), new.inclinometers(az, noise=False),
                               atol=1e-12)
    # halfway through a second change: the blend of the first result and the third track
    m.set_params(fade_s=1.0, track_seed=3)
    third = TrackModel(TrackConfig(track_seed=3, axis_tilt_mdeg=2.0))
    for _ in range(50):
        m.advance(0.01)
    np.testing.assert_allclose(m.rotations(az),
                               0.5 * (x1 + np.array(third.rotations(az))), atol=1e-9)
    # a change without fade_s during a fade is at once, the fade dropped; fade_s validated
    m.set_params(track_seed=7)
    assert not m.fading
    np.testing.assert_allclose(m.rotations(az), x1, atol=1e-12)
    for bad in (float("inf"), float("nan"), -1.0):
        with pytest.raises(ValueError, match="fade_s"):
            m.set_params(fade_s=bad, track_seed=2)
    # without fade_s a change is at once, as before
    m2 = TrackModel(TrackConfig(track_seed=1))
    m2.set_params(track_seed=7, axis_tilt_mdeg=2.0)
    assert not m2.fading
    np.testing.assert_allclose(m2.rotations(az), x1, atol=1e-12)


def test_a_360_row_is_azimuth_0_and_must_agree_with_a_0_row():
    """Audit (helper-57, low): the 360-deg row was dropped without a look, as TlcTable does
    not: a profile over 5..360 deg lost its azimuth-0 height (h(357.5) read 0, not 2.5), and a
    0 row unlike the 360 row went through."""
    p = TrackProfile(np.arange(5.0, 361.0, 5.0), np.r_[np.zeros(71), 5.0])
    assert p.height(0.0) == pytest.approx(5.0) and p.height(357.5) == pytest.approx(2.5)
    assert p.height(2.5) == pytest.approx(2.5)
    with pytest.raises(ValueError, match='0 and 360 deg disagree'):
        TrackProfile(np.arange(0.0, 361.0, 5.0), np.r_[np.zeros(72), 5.0])
    p = TrackProfile(np.arange(0.0, 361.0, 5.0), np.r_[1.0, np.zeros(71), 1.0])
    assert len(p.az_deg) == 72 and p.height(360.0) == pytest.approx(1.0)


def test_the_beam_keeps_the_cross_elevation_error_near_the_zenith():
    """Audit (helper-102, low): the cross-elevation error became azimuth through cos(EL) held
    at 0.05, and every consumer reads it back as d_az cos(EL): above EL 87 deg the beam lost
    it (35 % kept at EL 89). Now eq 13.17's -Y sin(EL) is kept to 0.06 deg from the zenith."""
    import math
    from antenna_pointing.core.track import beam_offsets_deg
    for el in (30.0, 87.0, 89.0, 89.9):
        e = {'el': 0.0, 'xel_y': -6.85 * math.sin(math.radians(el)), 'z': 0.0}
        off = beam_offsets_deg(e, el)
        xel_mdeg = 1e3 * off['beam_az'] * math.cos(math.radians(el))
        assert xel_mdeg == pytest.approx(e['xel_y'], rel=1e-9)
