"""core.tlc: axis-tilt estimate, table creation, file format, periodic lookup (Ch. 13)."""
import math

import numpy as np
import pytest

from antenna_pointing.core.tlc import (TlcTable, build_table, build_table_from_recording,
                                       estimate_axis_tilt, read_recording, write_recording)
from antenna_pointing.core.track import TrackConfig, TrackModel
from antenna_pointing import tlc_cli
from antenna_pointing.core import tlc


def test_tilt_estimate_exact_on_noise_free_data():
    """eq 13.1-13.9: a pure tilt harmonic is recovered exactly (any sampling)."""
    e = np.sort(np.random.default_rng(0).uniform(0, 360, 500))
    a, phi = 4.2, 274.5
    ax = a * np.cos(np.radians(e + phi))
    ay = a * np.sin(np.radians(e + phi))
    t = estimate_axis_tilt(e, ax, ay)
    assert t.amplitude_mdeg == pytest.approx(a, abs=1e-12)
    assert t.phase_deg == pytest.approx(phi, abs=1e-9)


def test_tilt_estimate_exact_with_noise_free_track():
    """Noise-free slew over the model track: the track has no once-per-rev part, so the tilt
    comes out exactly (up to the grid discretisation) and the table equals the rotations."""
    m = TrackModel(TrackConfig(track_seed=1, inclinometer_noise_mdeg=0.0))
    rec = m.simulate_slew(sample_rate_hz=1.0, noise=False)
    b = build_table(rec['az_deg'], rec['x_mdeg'], rec['y_mdeg'], cutoff_cycles_per_deg=0.0)
    assert b.tilt.amplitude_mdeg == pytest.approx(4.2, abs=1e-3)
    assert b.tilt.phase_deg == pytest.approx(274.5, abs=0.02)
    az = np.arange(0, 360, 0.25)
    for got, want in zip(b.table.rotations(az), m.rotations(az)):
        assert np.max(np.abs(got - want)) < 0.05


def test_noisy_slew_table_accuracy():
    m = TrackModel(TrackConfig(track_seed=3, inclinometer_noise_mdeg=4.0, noise_seed=9))
    rec = m.simulate_slew(sample_rate_hz=10.0, az0_deg=37.0)
    b = build_table(rec['az_deg'], rec['x_mdeg'], rec['y_mdeg'])
    assert abs(b.tilt.amplitude_mdeg - 4.2) < 0.2
    assert abs((b.tilt.phase_deg - 274.5 + 180) % 360 - 180) < 3.0
    az = np.arange(0, 360, 0.25)
    X, Y, _ = m.rotations(az)
    tX, tY, _ = b.table.rotations(az)
    assert np.std(tX - X) < 0.3 and np.std(tY - Y) < 0.3


def test_table_round_trip(tmp_path):
    m = TrackModel(TrackConfig(track_seed=2, inclinometer_noise_mdeg=1.0))
    rec = m.simulate_slew(sample_rate_hz=2.0)
    tab = build_table(rec['az_deg'], rec['x_mdeg'], rec['y_mdeg']).table
    f = tmp_path / 't.csv'
    tab.to_file(str(f))
    assert f.read_text().startswith('#')
    back = TlcTable.from_file(str(f))
    az = np.linspace(-720, 720, 3001)
    for a, b in zip(tab.rotations(az), back.rotations(az)):
        assert np.max(np.abs(a - b)) < 1e-5
    assert any('tilt' in c for c in back.comments)


def _ramp_table(first=0.0, last=355.0, step=5.0, x=None):
    az = np.arange(first, last + 1e-9, step)
    xs = az.copy() if x is None else x(az)
    return TlcTable(az, xs, 2 * xs, 0 * az)


def test_interpolation_across_the_seam():
    """X = az on 0..355 deg: between 355 and 360 (= 0) it falls linearly from 355 to 0."""
    tab = _ramp_table()
    X, Y, _ = tab.rotations(np.array([355.0, 357.5, 359.0, 360.0, -2.5, 722.5, 2.5]))
    assert X == pytest.approx([355.0, 177.5, 71.0, 0.0, 177.5, 2.5, 2.5])
    assert Y[1] == pytest.approx(355.0)
    # a table given from 5 to 360 deg: the 360 row is azimuth 0
    t2 = _ramp_table(5.0, 360.0)
    assert t2.rotations(0.0)[0] == pytest.approx(360.0)
    assert t2.rotations(2.5)[0] == pytest.approx(182.5)
    # both 0 and 360 given (agreeing): same lookup as without the 360 row
    t3 = _ramp_table(0.0, 360.0, x=lambda a: np.cos(np.radians(a)))
    assert t3.rotations(359.0)[0] == pytest.approx(
        np.cos(np.radians(355.0)) + 0.8 * (1 - np.cos(np.radians(355.0))))


def test_pointing_error_and_correction_signs():
    az = np.arange(0.0, 360.0, 5.0)
    tab = TlcTable(az, 0 * az + 2.0, 0 * az + 3.0, 0 * az + 7.0)
    d_el, d_xel = tab.pointing_error_mdeg(10.0, 30.0)
    assert d_el == pytest.approx(2.0)                                # eq 13.16
    assert d_xel == pytest.approx(-3.0 * 0.5)                        # eq 13.18 (no Z)
    c_el, c_xel = tab.correction_mdeg(10.0, 30.0)
    assert (c_el, c_xel) == pytest.approx((-2.0, 1.5))


def _csv(rows, header='az_deg,x_mdeg,y_mdeg,z_mdeg'):
    return header + '\n' + ''.join(r + '\n' for r in rows)


_GOOD = [f'{a},0,0,0' for a in range(0, 360, 5)]


@pytest.mark.parametrize('text, match', [
    ('az_deg,x_mdeg,y_mdeg\n0,0,0\n', 'columns'),
    (_csv(_GOOD[:10] + ['50,nan,0,0'] + _GOOD[11:]), 'NaN'),
    (_csv(_GOOD[:40]), 'cover'),
    (_csv(_GOOD[:10] + ['40,0,0,0'] + _GOOD[11:]), 'increasing'),
    (_csv(['-5,0,0,0'] + _GOOD), '0..360'),
    (_csv(_GOOD[:10] + ['50,x,0,0'] + _GOOD[11:]), 'not a number'),
    (_csv(_GOOD[:10] + ['50,0,0'] + _GOOD[11:]), 'fields'),
    (_csv(['0,1,0,0'] + _GOOD[1:] + ['360,2,0,0']), 'disagree'),
    (_csv(_GOOD[:10] + ['50,5000,0,0'] + _GOOD[11:]), 'not a track table'),
    ('', 'empty'),
])
def test_malformed_tables_are_refused(tmp_path, text, match):
    f = tmp_path / 'bad.csv'
    f.write_text(text)
    with pytest.raises(ValueError, match=match):
        TlcTable.from_file(str(f))


def test_missing_table_file():
    with pytest.raises(ValueError, match='cannot read'):
        TlcTable.from_file('/nonexistent/table.csv')


@pytest.mark.parametrize('ext', ['csv', 'npz'])
def test_recording_round_trip_and_build(tmp_path, ext):
    m = TrackModel(TrackConfig(track_seed=0, inclinometer_noise_mdeg=1.0))
    rec = m.simulate_slew(sample_rate_hz=1.0)
    f = tmp_path / f'rec.{ext}'
    write_recording(str(f), rec)
    back = read_recording(str(f))
    assert np.allclose(back['x_mdeg'], rec['x_mdeg'], atol=1e-5)
    tab = build_table_from_recording(str(f))
    assert len(tab.az_deg) == 1440


def test_bad_recordings_are_refused(tmp_path):
    m = TrackModel(TrackConfig(inclinometer_noise_mdeg=0.0))
    rec = m.simulate_slew(sample_rate_hz=1.0, span_deg=180.0)
    with pytest.raises(ValueError, match='full revolution'):
        build_table(rec['az_deg'], rec['x_mdeg'], rec['y_mdeg'])
    rec = m.simulate_slew(sample_rate_hz=1.0)
    rec['x_mdeg'][5, 1] = np.nan
    with pytest.raises(ValueError, match='NaN'):
        build_table(rec['az_deg'], rec['x_mdeg'], rec['y_mdeg'])


def test_a_recording_with_a_hole_is_refused():
    """A recording pause or lost /inclinometers messages: the grid bridged a 179-deg hole
    with a straight line and the tilt fit of the whole table went wrong (4.2 -> 2.5 mdeg)."""
    m = TrackModel(TrackConfig(inclinometer_noise_mdeg=0.0))
    rec = m.simulate_slew(sample_rate_hz=10.0)
    keep = (rec['az_deg'] < 180.0) | (rec['az_deg'] > 359.0)
    with pytest.raises(ValueError, match='hole of 179'):
        build_table(rec['az_deg'][keep], rec['x_mdeg'][keep], rec['y_mdeg'][keep])
    keep = (rec['az_deg'] < 100.0) | (rec['az_deg'] > 101.5)      # 1.5 deg: within the rule
    b = build_table(rec['az_deg'][keep], rec['x_mdeg'][keep], rec['y_mdeg'][keep])
    assert b.tilt.amplitude_mdeg == pytest.approx(
        build_table(rec['az_deg'], rec['x_mdeg'], rec['y_mdeg']).tilt.amplitude_mdeg, rel=0.02)


def test_cross_elevation_correction_fades_below_max_el():
    """tlc_lookup max_el_deg: the XEL correction fades to zero over the 2 deg below (no step
    of xel/cos EL in the azimuth command); the EL correction holds at every elevation."""
    from antenna_pointing.core.tlc import XEL_TAPER_DEG
    az = np.arange(0.0, 360.0, 5.0)
    tab = TlcTable(az, 0 * az + 2.0, 0 * az + 3.0, 0 * az + 7.0)
    full = tab.correction_mdeg(10.0, 80.0)
    assert tab.correction_mdeg(10.0, 80.0, 89.0) == pytest.approx(full)
    els = np.linspace(85.0, 90.0, 5001)
    c_el, c_xel = tab.correction_mdeg(10.0, els, 89.0)
    assert np.all(c_el == -2.0)
    assert np.all(c_xel[els >= 89.0] == 0.0)
    assert np.max(np.abs(np.diff(c_xel))) < 3.0 * (els[1] - els[0]) / XEL_TAPER_DEG * 1.01
    mid = tab.correction_mdeg(10.0, 88.0, 89.0)[1]
    assert mid == pytest.approx(0.5 * 3.0 * math.sin(math.radians(88.0)))


def test_descending_slew_gives_same_table():
    m = TrackModel(TrackConfig(track_seed=0, inclinometer_noise_mdeg=0.0))
    up = m.simulate_slew(sample_rate_hz=1.0, noise=False)
    dn = m.simulate_slew(rate_deg_s=-0.05, sample_rate_hz=1.0, az0_deg=360.0, noise=False)
    a = build_table(up['az_deg'], up['x_mdeg'], up['y_mdeg']).table
    b = build_table(dn['az_deg'], dn['x_mdeg'], dn['y_mdeg']).table
    assert np.max(np.abs(a.y_mdeg - b.y_mdeg)) < 0.05


def test_cli_build(tmp_path, capsys):
    rec = tmp_path / 'slew.csv'
    assert tlc_cli.main(['simulate-slew', str(rec), '--rate-hz', '1']) == 0
    assert tlc_cli.main(['build', str(rec)]) == 0
    out = capsys.readouterr().out
    assert 'a = ' in out and (tmp_path / 'slew.tlc.csv').exists()
    TlcTable.from_file(str(tmp_path / 'slew.tlc.csv'))
    bad = tmp_path / 'bad.csv'
    bad.write_text('a,b\n1,2\n')
    assert tlc_cli.main(['build', str(bad)]) == 2
    assert 'columns' in capsys.readouterr().err
    # the recording as its own output, sizes that ran out of memory, a cut-off under the tilt,
    # random bytes named .npz
    size = rec.stat().st_size
    noise = tmp_path / 'noise.npz'
    noise.write_bytes(bytes(range(256)))
    for argv, why in ((['build', str(rec), '-o', str(rec)], 'is the input file'),
                      (['build', str(rec), '--step', '1e-7'], '--step must be >= 0.05'),
                      (['build', str(rec), '--step', '0.001'], '--step must be >= 0.05'),
                      (['build', str(rec), '--cutoff', '1e-4'], 'below 3 cycles per revolution'),
                      (['simulate-slew', str(tmp_path / 'x.csv'), '--rate-hz', '1e9'],
                       '--rate-hz must be in'),
                      (['build', str(noise)], 'not an .npz archive')):     # (said "pickled")
        assert tlc_cli.main(argv) == 2
        assert why in capsys.readouterr().err, argv
    assert rec.stat().st_size == size


def test_empty_table_path_is_refused():
    with pytest.raises(ValueError, match='no TLC table file given'):
        TlcTable.from_file('')
    with pytest.raises(ValueError, match='no recording file given'):
        read_recording('')


def test_table_and_recording_size_limits(tmp_path, monkeypatch):
    """Files beyond what a table / a recording needs are refused before they are read."""
    from antenna_pointing.core import tlc
    assert tlc.MAX_TABLE_FILE_BYTES <= 16 * 2**20 and tlc.MAX_RECORDING_FILE_BYTES <= 64 * 2**20
    tab = tmp_path / 't.csv'
    tab.write_text(_csv(_GOOD))
    TlcTable.from_file(str(tab))
    monkeypatch.setattr(tlc, 'MAX_TABLE_FILE_BYTES', tab.stat().st_size - 1)
    with pytest.raises(ValueError, match='limit for a TLC table'):
        TlcTable.from_file(str(tab))
    rec = tmp_path / 'rec.npz'
    m = TrackModel(TrackConfig(inclinometer_noise_mdeg=0.0))
    write_recording(str(rec), m.simulate_slew(sample_rate_hz=1.0))
    read_recording(str(rec))
    monkeypatch.setattr(tlc, 'MAX_RECORDING_FILE_BYTES', 100)
    for path in (rec, tab):
        with pytest.raises(ValueError, match='limit for a recording'):
            read_recording(str(path))


def test_recording_writer_refuses_bad_paths_with_reason(tmp_path):
    from antenna_pointing.core.tlc import RecordingWriter
    for path, word in ((tmp_path, 'is a directory'), ('/dev/null', 'not a regular file'),
                       (tmp_path / 'missing' / 'r.csv', 'does not exist'), ('', 'no recording')):
        with pytest.raises(ValueError, match=word):
            RecordingWriter(str(path))
    assert not (tmp_path / 'missing').exists()


def test_recording_writer_writes_the_recording_format(tmp_path):
    from antenna_pointing.core.tlc import RecordingWriter
    w = RecordingWriter(str(tmp_path / 'r.csv'))
    for i in range(3):
        assert w.write_row(0.1 * i, 10.0 + i, [1, 2, 3, 4], [5, 6, 7, 8])
    w.close()
    assert w.rows == 3 and not w.open and not w.error
    back = read_recording(str(tmp_path / 'r.csv'))
    assert back['az_deg'].tolist() == [10.0, 11.0, 12.0]
    assert back['y_mdeg'][2].tolist() == [5.0, 6.0, 7.0, 8.0]


def test_recording_writer_reports_a_later_write_failure(tmp_path):
    """Disk full after the file was opened: the recording ends with the reason in `error`
    (the node reports it as ERROR on /diagnostics), and later rows are not written."""
    import errno
    from antenna_pointing.core.tlc import RecordingWriter
    w = RecordingWriter(str(tmp_path / 'r.csv'))
    assert w.write_row(0.0, 1.0, [0] * 4, [0] * 4)

    class Full:
        def write(self, text):
            raise OSError(errno.ENOSPC, 'No space left on device')

        def close(self):
            pass
    w._f = Full()
    assert not w.write_row(0.1, 1.1, [0] * 4, [0] * 4)
    assert 'No space left on device' in w.error and 'after 1 rows' in w.error
    assert not w.open and w.rows == 1
    assert not w.write_row(0.2, 1.2, [0] * 4, [0] * 4)


def test_a_cut_off_below_three_cycles_per_revolution_is_refused():
    """Below 3 cycles per revolution the smoothing ate the axis tilt (4.19 mdeg came out 0.09
    at 1e-3 cycles/deg, the table mean -7.9 mdeg at 1e-4) and exited 0."""
    from antenna_pointing.core.tlc import build_table
    rec = TrackModel(TrackConfig()).simulate_slew(sample_rate_hz=2.0)
    with pytest.raises(ValueError, match='below 3 cycles per revolution'):
        build_table(rec['az_deg'], rec['x_mdeg'], rec['y_mdeg'], cutoff_cycles_per_deg=1e-3)
    b = build_table(rec['az_deg'], rec['x_mdeg'], rec['y_mdeg'], cutoff_cycles_per_deg=3 / 360)
    assert b.tilt.amplitude_mdeg > 1.0
    # the bound as the README and --help round it (refused before: audit helper-61)
    build_table(rec['az_deg'], rec['x_mdeg'], rec['y_mdeg'], cutoff_cycles_per_deg=0.00833)


def test_a_slew_with_encoder_steps_and_servo_jitter_makes_a_table():
    """Audit (helper-57): a strictly monotonic azimuth was required, and a 1-mdeg encoder at
    100 Hz (repeated samples) or 3 mdeg of servo jitter at 10 Hz (steps back) had a valid slew
    refused; the table from the jittered slew is as good as from a clean one. A slew that
    turns back is still refused."""
    from antenna_pointing.core import track
    m = track.TrackModel()
    rec = m.simulate_slew(rate_deg_s=0.05, sample_rate_hz=10.0, noise=True)
    az = rec['az_deg'] + 0.003 * np.random.default_rng(0).standard_normal(len(rec['az_deg']))
    assert np.sum(np.diff(az) <= 0) > 1000
    b = build_table(az, rec['x_mdeg'], rec['y_mdeg'])
    q = np.arange(0.0, 360.0, 0.1)
    for u, v in zip(b.table.rotations(q), m.rotations(q)):
        assert np.sqrt(np.mean((u - v) ** 2)) < 0.4
    az_q = 0.001 * np.round(rec['az_deg'] / 0.001)          # a 1-mdeg encoder
    build_table(az_q, rec['x_mdeg'], rec['y_mdeg'])
    turn = rec['az_deg'].copy()
    turn[2000:2100] = turn[2000] - np.linspace(0.0, 0.5, 100)   # backs up 0.5 deg
    with pytest.raises(ValueError, match='one slew in one direction'):
        build_table(turn, rec['x_mdeg'], rec['y_mdeg'])


def test_a_file_that_reports_no_size_or_unpacks_huge_is_refused(tmp_path):
    """Audit (helper-67, high): the size checks trusted the size the filesystem reports: a
    /proc file reports 0 bytes, and /proc/self/pagemap (no newline) was read without end (300
    MB/s until the node would be killed); a 292-kB .npz of zeros unpacked to 300 MB (one of
    the 32-MiB file limit to about 34 GB). The bytes read and the arrays' unpacked sizes are
    bounded now."""
    import time
    from antenna_pointing.core.tlc import TlcTable, read_recording
    for load in (TlcTable.from_file, read_recording):
        t0 = time.monotonic()
        with pytest.raises(ValueError, match='more than'):
            load('/proc/self/pagemap')
        assert time.monotonic() - t0 < 20.0
    p = tmp_path / 'bomb.npz'
    z = np.zeros(6_000_000)                          # 48 MB per array, 3 arrays
    np.savez_compressed(p, az_deg=z, x_mdeg=z, y_mdeg=z)
    assert p.stat().st_size < 1_000_000
    with pytest.raises(ValueError, match='unpack to more than'):
        read_recording(str(p))


def test_inclinometer_zero_offsets_are_taken_out_of_the_table():
    """Audit helper-87: only the once-per-revolution axis tilt was removed; the constant of
    each channel (an inclinometer zero offset, 25 mdeg on inclinometer 2 y) went into the
    table, a permanent -25-mdeg EL correction. The revolution means are removed, reported and
    warned about above 5 mdeg; the tilt estimate is not affected."""
    from antenna_pointing.core.track import TrackConfig, TrackModel
    g = np.arange(0, 360, 0.25)
    tm = TrackModel(TrackConfig(track_seed=3, inclinometer_noise_mdeg=0.0))
    X, Y, Z = tm.rotations(g)
    rec = tm.simulate_slew(rate_deg_s=0.05, sample_rate_hz=1)
    bx, by = np.array([20., -15., 10., 5.]), np.array([12., 25., -8., 3.])
    b0 = tlc.build_table(rec["az_deg"], rec["x_mdeg"], rec["y_mdeg"])
    b = tlc.build_table(rec["az_deg"], rec["x_mdeg"] + bx, rec["y_mdeg"] + by)
    assert b.tilt.amplitude_mdeg == pytest.approx(b0.tilt.amplitude_mdeg, abs=1e-6)
    tX, tY, tZ = b.table.rotations(g)
    assert np.max(np.abs(tX - X)) < 0.2 and np.max(np.abs(tY - Y)) < 0.5
    assert b.removed_mean_mdeg[0] == pytest.approx(25.0, abs=0.05)       # alpha2y
    assert b.removed_mean_mdeg[1] == pytest.approx(2.5, abs=0.05)        # (20 - 15) / 2
    assert any("constant X of 25" in w for w in b.warnings), b.warnings
    assert any(c.startswith("revolution means removed") for c in b.table.comments)


def test_a_table_too_sparse_to_average_the_noise_is_warned_about():
    """Audit helper-87: a slew with a sample every 1.9 deg was built without a word into a
    table whose X error (3.4 mdeg rms) was twice the track's own X; with it the EL error
    doubled. The build now predicts the table's noise (the book's dense slew: within 15 % of
    the error against the truth) and warns when a table value averages too few samples."""
    from antenna_pointing.core.track import TrackConfig, TrackModel
    g = np.arange(0, 360, 0.25)
    tm = TrackModel(TrackConfig(track_seed=3, inclinometer_noise_mdeg=4.0, noise_seed=5))
    X, Y, _ = tm.rotations(g)
    dense = tm.simulate_slew(rate_deg_s=0.05, sample_rate_hz=10)
    b = tlc.build_table(dense["az_deg"], dense["x_mdeg"], dense["y_mdeg"])
    tX, tY, _ = b.table.rotations(g)
    assert b.warnings == []
    assert b.sigma_mdeg[0] == pytest.approx(np.std(tX - X), rel=0.15)
    assert b.sigma_mdeg[1] == pytest.approx(np.std(tY - Y), rel=0.15)
    sparse = tm.simulate_slew(rate_deg_s=1.9, sample_rate_hz=1)
    s = tlc.build_table(sparse["az_deg"], sparse["x_mdeg"], sparse["y_mdeg"])
    assert any("too few samples for the smoothing" in w for w in s.warnings), s.warnings
    assert any(c.startswith("WARNING: too few samples") for c in s.table.comments)


def test_the_cross_elevation_fade_is_by_the_distance_from_the_zenith():
    """Audit helper-87: the XEL correction was 0 at every EL above max_el_deg, over the top
    too (120 deg: |cos EL| 0.5). It fades by the distance from the zenith now."""
    az = np.arange(0.0, 360.0, 10.0)
    t = tlc.TlcTable(az, np.zeros_like(az), np.full_like(az, 10.0), np.zeros_like(az))
    for el, want in ((45.0, 1.0), (88.0, 0.5), (89.5, 0.0), (90.5, 0.0), (92.0, 0.5),
                     (120.0, 1.0), (150.0, 1.0)):
        _, xel = t.correction_mdeg(100.0, el, max_el_deg=89.0)
        assert xel == pytest.approx(want * 10.0 * math.sin(math.radians(el)), abs=1e-9), el


def test_a_recording_is_not_written_over(tmp_path):
    """Audit helper-87: RecordingWriter opened an existing recording for writing and wiped
    it. A file with data rows is refused; an empty one or one with only the header is not."""
    p = tmp_path / "rec.csv"
    tlc.write_recording(str(p), {"az_deg": np.arange(5.0), "x_mdeg": np.zeros((5, 4)),
                                 "y_mdeg": np.zeros((5, 4))})
    with pytest.raises(ValueError, match="holds a recording"):
        tlc.RecordingWriter(str(p))
    assert sum(1 for ln in open(p) if ln[:1].isdigit()) == 5
    w = tlc.RecordingWriter(str(tmp_path / "new.csv"))
    w.close()
    tlc.RecordingWriter(str(tmp_path / "new.csv")).close()     # header only: taken
    (tmp_path / "empty.csv").write_text("")
    tlc.RecordingWriter(str(tmp_path / "empty.csv")).close()
    # a header with a BOM or spaces is no recording either (review helper-88)
    (tmp_path / "bom.csv").write_bytes(b"\xef\xbb\xbf# c\n" + b", ".join(
        c.encode() for c in tlc.RECORDING_COLUMNS) + b"\r\n")
    tlc.RecordingWriter(str(tmp_path / "bom.csv")).close()


def test_a_modulo_360_azimuth_and_the_settling_of_the_stop_are_taken():
    """Audit helper-87: a revolution from an encoder that reports azimuth modulo 360 wrapped
    once and was refused as "not one slew", and so was a slew whose stop overshot by 47 mdeg
    and settled back. Unwrapped and trimmed now (said in the table's comments); a slew that
    turns back further is still refused."""
    from antenna_pointing.core.track import TrackConfig, TrackModel
    tm = TrackModel(TrackConfig(track_seed=3, inclinometer_noise_mdeg=0.0))
    rec = tm.simulate_slew(rate_deg_s=0.05, sample_rate_hz=1)
    ref = tlc.build_table(rec["az_deg"], rec["x_mdeg"], rec["y_mdeg"])
    g = np.arange(0, 360, 0.25)
    shifted = tlc.build_table(np.mod(rec["az_deg"] + 200.0, 360.0), rec["x_mdeg"],
                              rec["y_mdeg"])
    assert any("unwrapped" in c for c in shifted.table.comments)
    assert shifted.tilt.amplitude_mdeg == pytest.approx(ref.tilt.amplitude_mdeg, rel=1e-3)
    # (the same samples at azimuths 200 deg on: the same table, turned by 200 deg)
    assert np.allclose(shifted.table.rotations(g + 200.0)[0], ref.table.rotations(g)[0],
                       atol=0.05)
    k = np.arange(1, 21)
    tail = rec["az_deg"][-1] + 0.05 * np.exp(-k / 8.0) * np.sin(k / 3.0 + 0.5)
    xi, yi = tm.inclinometers(tail, noise=False)
    b = tlc.build_table(np.r_[rec["az_deg"], tail], np.r_[rec["x_mdeg"], xi],
                        np.r_[rec["y_mdeg"], yi])
    assert any("after the slew's end trimmed" in c for c in b.table.comments)
    turn = np.r_[rec["az_deg"], rec["az_deg"][-1] - np.arange(1, 61) * 0.05]
    with pytest.raises(ValueError, match="one slew in one direction"):
        tlc.build_table(turn, np.r_[rec["x_mdeg"], np.zeros((60, 4))],
                        np.r_[rec["y_mdeg"], np.zeros((60, 4))])


def test_a_recording_too_big_to_build_is_said_before_it_is_finished(tmp_path, monkeypatch):
    """Audit helper-87: recordings were written without limit and `build` refused those over
    32 MiB only after the 2-h slew (`simulate-slew --rate-hz 50` wrote 36 MB that `build`
    refused). The writer says when it passes the limit; simulate-slew refuses such a rate."""
    monkeypatch.setattr(tlc, "MAX_RECORDING_FILE_BYTES", 2000)
    w = tlc.RecordingWriter(str(tmp_path / "r.csv"))
    while w.bytes <= 2000:
        assert not w.too_big_to_build
        w.write_row(0.0, 0.0, [0.0] * 4, [0.0] * 4)
    assert w.too_big_to_build
    w.close()
    monkeypatch.undo()
    assert tlc_cli.main(["simulate-slew", str(tmp_path / "s.csv"), "--rate-hz", "50"]) == 2
    assert not (tmp_path / "s.csv").exists()


def test_a_drift_over_the_slew_is_taken_out_by_the_recordings_closure():
    """Audit helper-87: a 370-deg slew overlaps itself, and the overlap shows the inclinometers'
    drift over the two hours, but it was thrown away: 1 mdeg of drift biased the tilt (4.03
    for 4.20 mdeg) and put 1.2 mdeg pp into X. The closure is now removed as a drift linear
    in time, said in the comments and warned about above 0.5 mdeg."""
    from antenna_pointing.core.track import TrackConfig, TrackModel
    g = np.arange(0, 360, 0.25)
    tm = TrackModel(TrackConfig(track_seed=3, inclinometer_noise_mdeg=4.0, noise_seed=2))
    X, _, _ = tm.rotations(g)
    rec = tm.simulate_slew(rate_deg_s=0.05, sample_rate_hz=10, span_deg=370)
    ramp = (np.arange(len(rec["az_deg"])) / 72000.0)[:, None]       # 1 mdeg per revolution
    clean = tlc.build_table(rec["az_deg"], rec["x_mdeg"], rec["y_mdeg"])
    b = tlc.build_table(rec["az_deg"], rec["x_mdeg"] + ramp, rec["y_mdeg"] + ramp)
    assert b.tilt.amplitude_mdeg == pytest.approx(clean.tilt.amplitude_mdeg, abs=0.02)
    tX = b.table.rotations(g)[0]
    assert np.std(tX - X) < 1.1 * np.std(clean.table.rotations(g)[0] - X)
    assert any("drifted by up to 1" in w for w in b.warnings), b.warnings
    assert not any("drifted" in w for w in clean.warnings)


def _two_tables():
    az = np.arange(0, 360, 0.25)
    good = TlcTable(az, 3 * np.sin(np.radians(az)), 5 * np.cos(np.radians(2 * az)), 0 * az)
    new = TlcTable(az, 2 * np.sin(np.radians(az)), 4 * np.cos(np.radians(2 * az)), 0 * az)
    return good, new


def test_a_table_write_that_fails_keeps_the_old_table(tmp_path):
    """Audit helper-133, F1: to_file truncated the table, then wrote it row by row; a write
    that failed midway (a full disk; here a 20-kB file size limit, EFBIG, in a child process)
    left 20 000 bytes of it where the good table was, and tlc_lookup's next start with that
    table_file failed. Now the new table goes to a temporary file renamed over the old one
    when complete: on failure the old table is there, whole, and no temporary file is left."""
    import errno
    import os
    import subprocess
    import sys
    good, new = _two_tables()
    p = tmp_path / 'slew.tlc.csv'
    good.to_file(str(p))
    before = p.read_bytes()
    assert len(before) > 40_000
    child = (
        "import resource, signal, sys, numpy as np\n"
        "from antenna_pointing.core.tlc import TlcTable\n"
        "az = np.arange(0, 360, 0.25)\n"
        "new = TlcTable(az, 2 * np.sin(np.radians(az)), 4 * np.cos(np.radians(2 * az)), 0 * az)\n"
        "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (20000, resource.RLIM_INFINITY))\n"
        "try:\n"
        "    new.to_file(sys.argv[1])\n"
        "except OSError as exc:\n"
        "    print('failed', exc.errno)\n")
    r = subprocess.run([sys.executable, '-c', child, str(p)], capture_output=True, text=True,
                       env=dict(os.environ), timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f'failed {errno.EFBIG}', r.stdout + r.stderr
    assert p.read_bytes() == before
    back = TlcTable.from_file(str(p))
    assert np.array_equal(back.x_mdeg, np.round(good.x_mdeg, 6))
    assert sorted(os.listdir(tmp_path)) == ['slew.tlc.csv']
    # and a write that succeeds replaces it whole
    new.to_file(str(p))
    assert np.array_equal(TlcTable.from_file(str(p)).x_mdeg, np.round(new.x_mdeg, 6))
    assert sorted(os.listdir(tmp_path)) == ['slew.tlc.csv']


def test_a_table_written_over_keeps_its_symlink_and_mode(tmp_path):
    """Audit helper-133, F1 (the atomic write): a station's table_file that is a symlink to
    the current table stays a symlink (the file it names is replaced), the file keeps its
    permission bits, and a path that is not a regular file (/dev/null) is written in place,
    not replaced by a file."""
    import os
    import stat
    good, new = _two_tables()
    real = tmp_path / 'tables' / 'v1.tlc.csv'
    real.parent.mkdir()
    good.to_file(str(real))
    os.chmod(real, 0o640)
    link = tmp_path / 'current.tlc.csv'
    link.symlink_to(real)
    new.to_file(str(link))
    assert link.is_symlink() and os.path.samefile(link, real)
    assert stat.S_IMODE(os.stat(real).st_mode) == 0o640
    assert np.array_equal(TlcTable.from_file(str(link)).x_mdeg, np.round(new.x_mdeg, 6))
    assert sorted(os.listdir(real.parent)) == ['v1.tlc.csv']
    new.to_file(os.devnull)
    assert stat.S_ISCHR(os.stat(os.devnull).st_mode)


def _same_table(path, table) -> bool:
    return bool(np.array_equal(TlcTable.from_file(str(path)).x_mdeg, np.round(table.x_mdeg, 6)))


def test_a_table_with_a_long_valid_name_is_written(tmp_path):
    """Review helper-146, F1: the temporary file's name was the table's + 20 characters, so a
    248-character name, which open() takes, failed with ENAMETOOLONG (naming the temporary
    file) after the whole build. The temporary name is short now."""
    import os
    good, new = _two_tables()
    p = tmp_path / ('a' * 240 + '.tlc.csv')
    with open(p, 'w'):              # the filesystem takes the name
        pass
    assert new.to_file(str(p)) is None
    assert _same_table(p, new) and sorted(os.listdir(tmp_path)) == [p.name]


@pytest.mark.parametrize('code', ['EBUSY', 'EXDEV'])
def test_a_table_that_cannot_be_renamed_over_is_copied_in_place(tmp_path, monkeypatch, code):
    """Review helper-146, F1: a table file bind-mounted into a container (`docker run -v
    /host/x.tlc.csv:/ws/x.tlc.csv`) cannot be renamed over (EBUSY; EXDEV across mounts): the
    build was lost, where open(path, 'w') had worked. The finished, fsynced temporary file is
    copied into it in place (same inode), the temporary file removed, and the returned note
    says so."""
    import errno
    import os
    from antenna_pointing.core import files
    good, new = _two_tables()
    p = tmp_path / 'slew.tlc.csv'
    good.to_file(str(p))
    ino = os.stat(p).st_ino

    def refused(src, dst):
        raise OSError(getattr(errno, code), os.strerror(getattr(errno, code)), src, None, dst)
    monkeypatch.setattr(files.os, 'replace', refused)
    note = new.to_file(str(p))
    assert _same_table(p, new) and os.stat(p).st_ino == ino
    assert sorted(os.listdir(tmp_path)) == ['slew.tlc.csv']
    assert note and 'written in place, not replaced atomically' in note and code in note, note
    # any other rename error is still an error, the old table kept whole
    monkeypatch.setattr(files.os, 'replace', lambda s, d: (_ for _ in ()).throw(
        OSError(errno.EIO, 'Input/output error')))
    with pytest.raises(OSError, match='Input/output'):
        good.to_file(str(p))
    assert _same_table(p, new) and sorted(os.listdir(tmp_path)) == ['slew.tlc.csv']


def test_a_writable_table_in_a_directory_that_is_not_is_written_in_place(tmp_path,
                                                                         monkeypatch):
    """Review helper-146, F1: a writable table in a directory the user cannot write (EACCES on
    the temporary file; the tests run as root, so the refusal is simulated) failed after the
    build, where open(path, 'w') had worked. The complete table is written in place, with a
    note; a new table in such a directory is still an error."""
    import errno
    import os
    from antenna_pointing.core import files
    good, new = _two_tables()
    p = tmp_path / 'slew.tlc.csv'
    good.to_file(str(p))
    ino = os.stat(p).st_ino

    def denied(target, *a):
        raise PermissionError(errno.EACCES, 'Permission denied', os.path.dirname(target))
    monkeypatch.setattr(files, '_open_sibling', denied)
    note = new.to_file(str(p))
    assert _same_table(p, new) and os.stat(p).st_ino == ino
    assert note and 'is not writable' in note and str(tmp_path) in note, note
    with pytest.raises(PermissionError):
        new.to_file(str(tmp_path / 'other.tlc.csv'))
    assert sorted(os.listdir(tmp_path)) == ['slew.tlc.csv']


def test_a_table_with_hard_links_is_written_in_place(tmp_path):
    """Review helper-146, F1: renamed over, a table with a second hard link left that name on
    the old table (open(path, 'w') had written both). A file with st_nlink > 1 gets the
    complete table copied in place: both names read the new one, with a note."""
    import os
    good, new = _two_tables()
    p, other = tmp_path / 'slew.tlc.csv', tmp_path / 'station.tlc.csv'
    good.to_file(str(p))
    os.link(p, other)
    note = new.to_file(str(p))
    assert _same_table(p, new) and _same_table(other, new) and os.path.samefile(p, other)
    assert note and '2 hard links' in note, note
    assert sorted(os.listdir(tmp_path)) == ['slew.tlc.csv', 'station.tlc.csv']


def test_a_table_written_over_keeps_its_owner_best_effort(tmp_path, monkeypatch):
    """Review helper-146, F1: renamed over, the table became the writer's (`sudo tlc build`
    left a root-owned station table). The temporary file gets the old file's owner and group
    (fchown) before the rename; a refusal (EPERM: not the owner) is no error."""
    import errno
    import os
    from antenna_pointing.core import files
    good, new = _two_tables()
    p = tmp_path / 'slew.tlc.csv'
    good.to_file(str(p))
    st = os.stat(p)
    calls = []
    monkeypatch.setattr(files.os, 'fchown', lambda fd, uid, gid: calls.append((uid, gid)))
    assert new.to_file(str(p)) is None and _same_table(p, new)
    assert calls == [(st.st_uid, st.st_gid)]

    def refused(fd, uid, gid):
        raise PermissionError(errno.EPERM, 'Operation not permitted')
    monkeypatch.setattr(files.os, 'fchown', refused)
    assert good.to_file(str(p)) is None and _same_table(p, good)
    assert sorted(os.listdir(tmp_path)) == ['slew.tlc.csv']


def _deny_write(monkeypatch, denied):
    """os.access as for a user who cannot write the directory `denied` (the tests run as
    root, for whom every directory is writable)."""
    import os
    real = os.access

    def access(p, m, *a, **k):
        if os.path.realpath(os.fspath(p)) == os.path.realpath(denied) and m & os.W_OK:
            return False
        return real(p, m, *a, **k)
    monkeypatch.setattr(os, 'access', access)


def test_the_output_check_asks_the_directory_the_table_is_written_in(tmp_path, monkeypatch):
    """Review helper-146, F1: check_output_file checked the directory of the path as given,
    the writer used the real file's: a symlink in a read-only directory to a table in a
    writable one was refused (though writable), and a dangling symlink into a read-only
    directory passed the check, to fail after the build. The new file's real directory is
    checked; an existing writable file passes (written in place when its directory is not
    writable)."""
    import os
    from antenna_pointing.cli import check_output_file
    ro, rw = tmp_path / 'ro', tmp_path / 'rw'
    ro.mkdir()
    rw.mkdir()
    (rw / 't.tlc.csv').write_text('old\n')
    (ro / 'link.tlc.csv').symlink_to(rw / 't.tlc.csv')
    (rw / 'dangling.tlc.csv').symlink_to(ro / 'new.tlc.csv')
    (ro / 'kept.tlc.csv').write_text('old\n')
    _deny_write(monkeypatch, ro)
    assert check_output_file(str(ro / 'link.tlc.csv'), 'table')
    assert check_output_file(str(ro / 'kept.tlc.csv'), 'table')
    with pytest.raises(ValueError, match='is not writable') as exc:
        check_output_file(str(rw / 'dangling.tlc.csv'), 'table')
    assert f'{ro} (where' in str(exc.value), exc.value
    with pytest.raises(ValueError, match='is not writable'):
        check_output_file(str(ro / 'new.tlc.csv'), 'table')
    assert check_output_file(str(rw / 'new.tlc.csv'), 'table')
    assert not os.path.exists(ro / 'new.tlc.csv')


def test_simulate_slew_keeps_a_recording_unless_forced_and_writes_atomically(tmp_path, capsys,
                                                                             monkeypatch):
    """Audit helper-161, L4: `tlc simulate-slew OUT` replaced a real station slew recording
    with a simulated one, exit 0, and wrote in place (a Ctrl-C or a full disk left half a
    CSV). A file that holds a recording is refused without --force (as `record` does), and
    the file is replaced atomically."""
    import errno
    rec = tmp_path / "station_slew.csv"
    assert tlc_cli.main(["simulate-slew", str(rec), "--rate-hz", "0.01", "--seed", "1"]) == 0
    capsys.readouterr()
    station = rec.read_bytes()
    for out in (rec, tmp_path / "slew.npz"):
        if out.suffix == ".npz":
            assert tlc_cli.main(["simulate-slew", str(out), "--rate-hz", "0.01"]) == 0
            capsys.readouterr()
            station_npz = out.read_bytes()
        assert tlc_cli.main(["simulate-slew", str(out), "--rate-hz", "0.01", "--seed", "3"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error:") and "--force" in err[0], err
    assert rec.read_bytes() == station and (tmp_path / "slew.npz").read_bytes() == station_npz
    # a file with the column header only holds no recording: written without --force
    empty = tmp_path / "header_only.csv"
    empty.write_text("# x\n" + ",".join(tlc.RECORDING_COLUMNS) + "\n")
    assert tlc_cli.main(["simulate-slew", str(empty), "--rate-hz", "0.01"]) == 0
    # --force with a write that fails part-way: the old recording is still whole
    real_savetxt = np.savetxt

    def savetxt(f, data, **kw):
        real_savetxt(f, data[:3], **kw)
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(np, "savetxt", savetxt)
    assert tlc_cli.main(["simulate-slew", str(rec), "--rate-hz", "0.01", "--seed", "3",
                         "--force"]) == 2
    assert "No space left" in capsys.readouterr().err
    assert rec.read_bytes() == station
    monkeypatch.undo()
    assert tlc_cli.main(["simulate-slew", str(rec), "--rate-hz", "0.01", "--seed", "3",
                         "--force"]) == 0
    assert rec.read_bytes() != station
    with pytest.raises(SystemExit):
        tlc_cli.main(["simulate-slew", "--help"])
    assert "--force" in capsys.readouterr().out
