"""Tests of core/trajectory.py (profiles, predicts table, factory)."""

import math

import numpy as np
import pytest

from antenna_pointing.core.trajectory import (
    PROFILE_NAMES, AcquireAndTrack, Fixed, PredictsTable, Ramp, Sine, Step, TrajectorySample,
    make_profile)


def test_fixed_and_step():
    s = Fixed(12.0, 34.0).sample(5.0)
    assert (s.az_deg, s.el_deg, s.az_rate_deg_s, s.el_accel_deg_s2) == (12.0, 34.0, 0.0, 0.0)
    st = Step(t0_s=1.0, az_amplitude_deg=0.02, el_amplitude_deg=-0.01, az_base_deg=5.0,
              el_base_deg=40.0)
    assert st.sample(0.99).az_deg == 5.0 and st.sample(0.99).el_deg == 40.0
    assert st.sample(1.0).az_deg == pytest.approx(5.02)
    assert st.sample(2.0).el_deg == pytest.approx(39.99)


def test_ramp():
    r = Ramp(az_rate_deg_s=0.1, el_rate_deg_s=-0.05, t0_s=2.0, az_base_deg=1.0, el_base_deg=30.0)
    assert r.sample(1.0).az_deg == 1.0 and r.sample(1.0).az_rate_deg_s == 0.0
    s = r.sample(12.0)
    assert s.az_deg == pytest.approx(2.0) and s.el_deg == pytest.approx(29.5)
    assert s.az_rate_deg_s == 0.1 and s.el_rate_deg_s == -0.05


def test_sine_derivatives_analytic():
    p = Sine(az_amplitude_deg=2.0, el_amplitude_deg=1.0, period_s=20.0, el_base_deg=45.0)
    h = 1e-5
    for t in (0.3, 4.0, 13.7):
        s, sp, sm = p.sample(t), p.sample(t + h), p.sample(t - h)
        assert s.az_rate_deg_s == pytest.approx((sp.az_deg - sm.az_deg) / (2 * h), rel=1e-6)
        assert s.el_accel_deg_s2 == pytest.approx(
            (sp.el_rate_deg_s - sm.el_rate_deg_s) / (2 * h), rel=1e-5)
    with pytest.raises(ValueError):
        Sine(period_s=0.0)


def test_acquire_and_track_fig_11_7():
    p = AcquireAndTrack(t0_s=1.0)
    assert p.sample(0.0).az_deg == 10.0
    s = p.sample(1.0)
    assert s.az_deg == 24.0 and 0 < s.az_rate_deg_s < 0.05
    assert p.sample(161.0).az_deg == pytest.approx(24.0 + 160 * s.az_rate_deg_s)


def _write(tmp_path, text, name="p.csv"):
    f = tmp_path / name
    f.write_text(text)
    return f


def test_predicts_spline_rates_accels(tmp_path):
    t = np.arange(0.0, 101.0, 5.0)
    az = 100.0 + 0.01 * t ** 2 / 10
    el = 30.0 + 0.2 * t
    text = "time_s,az_deg,el_deg\n# comment\n\n" + "\n".join(
        f"{a},{b},{c}" for a, b, c in zip(t, az, el))
    p = PredictsTable.from_csv(_write(tmp_path, text))
    s = p.sample(42.5)
    assert s.az_deg == pytest.approx(100.0 + 0.001 * 42.5 ** 2, abs=1e-9)   # exact for quadratics
    assert s.az_rate_deg_s == pytest.approx(0.002 * 42.5, abs=1e-9)
    assert s.az_accel_deg_s2 == pytest.approx(0.002, abs=1e-9)
    assert s.el_rate_deg_s == pytest.approx(0.2, abs=1e-9) and not s.out_of_coverage
    lo, hi = p.sample(-1.0), p.sample(1e4)
    assert lo.out_of_coverage and hi.out_of_coverage
    assert lo.az_deg == pytest.approx(az[0]) and hi.el_deg == pytest.approx(el[-1])
    assert hi.az_rate_deg_s == 0.0
    assert p.t_start_s == 0.0 and p.t_end_s == 100.0 and p.covers(50.0)


def test_predicts_without_header(tmp_path):
    p = PredictsTable.from_csv(_write(tmp_path, "0,1,10\n1,2,11\n2,3,12\n3,4,13\n"))
    assert p.sample(1.5).az_deg == pytest.approx(2.5)


@pytest.mark.parametrize("text,match", [
    ("0,1,10\n1,2\n2,3,12\n3,4,13\n", "expected 3 columns"),
    ("0,1,10\n1,x,11\n2,3,12\n3,4,13\n", "malformed row"),
    ("0,1,10\n2,2,11\n1,3,12\n3,4,13\n", "strictly increasing"),
    ("0,1,10\n1,1,10\n1,3,12\n3,4,13\n", "strictly increasing"),
    ("0,1,10\n1,nan,11\n2,3,12\n3,4,13\n", "not finite"),
    ("0,1,10\n1,2,96\n2,3,12\n3,4,13\n", "el_deg .* outside"),
    ("0,1,10\n1,2,-6\n2,3,12\n3,4,13\n", "el_deg .* outside"),
    ("0,1,10\n1,400,11\n2,3,12\n3,4,13\n", "az_deg .* outside"),
    ("0,1,10\n1,2,11\n2,3,12\n", "at least 4 rows"),
    ("time,az,el\n0,1,10\n1,2,11\n2,3,12\n3,4,13\n", "header"),
    ("", "at least 4 rows"),
])
def test_predicts_errors(tmp_path, text, match):
    with pytest.raises(ValueError, match=match):
        PredictsTable.from_csv(_write(tmp_path, text))


def test_predicts_error_names_line(tmp_path):
    with pytest.raises(ValueError, match=r"p\.csv:3"):
        PredictsTable.from_csv(_write(tmp_path, "time_s,az_deg,el_deg\n0,1,10\n1,2\n"))


def test_predicts_missing_file(tmp_path):
    with pytest.raises(ValueError, match="cannot read"):
        PredictsTable.from_csv(tmp_path / "nope.csv")


def test_make_profile(tmp_path):
    assert set(PROFILE_NAMES) == {"fixed", "step", "ramp", "sine", "acquire_track", "predicts"}
    assert isinstance(make_profile("fixed", az_deg=1.0), Fixed)
    assert make_profile("step", az_amplitude_deg=0.02).sample(0.0).az_deg == pytest.approx(0.02)
    assert isinstance(make_profile("ramp", az_rate_deg_s=0.1), Ramp)
    assert isinstance(make_profile("sine", period_s=10.0), Sine)
    assert isinstance(make_profile("acquire_track"), AcquireAndTrack)
    f = _write(tmp_path, "0,1,10\n1,2,11\n2,3,12\n3,4,13\n")
    p = make_profile("predicts", path=str(f))
    assert isinstance(p, PredictsTable)
    assert isinstance(p.sample(0.5), TrajectorySample)
    p2 = make_profile("predicts", time_s=[0, 1, 2, 3], az_deg=[1, 2, 3, 4], el_deg=[10] * 4)
    assert p2.sample(1.0).az_deg == pytest.approx(2.0)
    with pytest.raises(ValueError, match="unknown profile"):
        make_profile("zigzag")
    with pytest.raises(ValueError, match="bad parameters"):
        make_profile("step", amplitude=1.0)
    with pytest.raises(ValueError):
        make_profile("predicts")
    with pytest.raises(ValueError):
        make_profile("ramp", az_rate_deg_s=float("nan"))


def test_predicts_table_crossing_north_gaps_and_degenerate_steps():
    """A table crossing north (355 ... 359, 0 ... 5 at 1 s) is unwrapped: commanded through
    360 at 1 deg/s, not through the south at 425 deg/s; rows 1e-9 s apart (rates of 7e19
    deg/s) and a gap beyond 2.5x the median step (the spline bends through it) are refused
    with the reason."""
    from antenna_pointing.core.trajectory import PredictsTable
    t = np.arange(11.0)
    az = [(355.0 + k) % 360.0 for k in range(11)]
    p = PredictsTable(t, az, [45.0] * 11)
    s = [p.sample(x) for x in np.arange(0.0, 10.0, 0.02)]
    assert max(abs(x.az_rate_deg_s) for x in s) == pytest.approx(1.0, abs=0.01)
    assert s[0].az_deg == pytest.approx(355.0) and s[-1].az_deg == pytest.approx(364.98)
    with pytest.raises(ValueError, match='apart'):
        PredictsTable([0.0, 1e-9, 2e-9, 3e-9, 1.0], [10.0] * 5, [45.0] * 5)
    with pytest.raises(ValueError, match='gap of 600'):
        PredictsTable([0, 10, 20, 30, 630, 640], [10.0] * 6, [45.0] * 6)
    # times of 1e300 (evenly spaced: no gap) overflowed the spline's slopes, and scipy's
    # reason ("`dydx` must contain only finite values") named no file
    with pytest.raises(ValueError, match=r'p\.csv: time_s = 1e\+300 at row 1 is beyond'):
        PredictsTable([1e300 * k for k in range(1, 6)], [10.0] * 5, [45.0] * 5, source='p.csv')


def test_trajectory_predict_passes_the_earth_orientation_and_tle_age_to_the_plan():
    """build_profile (the node's planner): the polar motion parameters reach the site (1 mdeg
    on a LEO pass; they were not node parameters), and max_tle_age_days bounds the TLE's age
    (3 days by default: SGP4 drifts ~0.1 deg per day on a LEO; the core allowed 14)."""
    import datetime as dt
    from antenna_pointing.core.scenarios_targets import LEO_TLE
    from antenna_pointing.core.wrap import great_circle_deg
    from antenna_pointing.nodes import trajectory_predict as tp
    v = {p.name: p.default for p in tp.PARAMS}
    v.update(profile='tle', tle_line1=LEO_TLE[0], tle_line2=LEO_TLE[1], keyhole_planning=False,
             track_window_s=1800.0)
    epoch = dt.datetime(2024, 3, 20, 0, 10)
    p0, _ = tp.build_profile(v, epoch, 0.0)
    p1, _ = tp.build_profile({**v, 'polar_motion_x_arcsec': 0.3,
                              'polar_motion_y_arcsec': 0.4}, epoch, 0.0)
    t = p0.t_aos_s + 60.0
    a, b = p0.target_sample(t), p1.target_sample(t)
    assert 0.2 < 1000 * great_circle_deg(a.az_deg, a.el_deg, b.az_deg, b.el_deg) < 5.0
    assert v['max_tle_age_days'] == 3.0
    with pytest.raises(ValueError, match="days from its epoch"):
        tp.build_profile(v, dt.datetime(2024, 3, 24, 0, 10), 0.0)
    late = {**v, 'max_tle_age_days': 10.0}
    try:
        tp.build_profile(late, dt.datetime(2024, 3, 24, 0, 10), 0.0)
    except ValueError as exc:               # (no pass in that window is fine; not the age)
        assert "days from its epoch" not in str(exc)


# ---------------------------------------------------------------- audit of the predicts reader
def _rows(n=10):
    return ''.join(f'{i},{10 + 0.1 * i},45\n' for i in range(n))


def test_predicts_file_lines_are_read_one_by_one(tmp_path):
    """Audit (helper-53): one csv.reader over the file let a quote in a comment join the data
    rows after it into the comment, dropped silently; a BOM spoiled the header; a 200-kB line
    raised csv.Error (a traceback at node start); float() read '1_0' as 10."""
    from antenna_pointing.core.trajectory import make_profile
    p = tmp_path / 'q.csv'
    rows = _rows()
    for text in ('#site,"DSS-14\n' + rows[:30] + '#end"\n' + rows[30:],
                 '#site,"DSS-14\n' + rows, '\ufefftime_s,az_deg,el_deg\n' + rows):
        p.write_text(text, encoding='utf-8')
        t = make_profile('predicts', path=p)
        assert len(t.time_s) == 10 and t.t_start_s == 0.0
    for text, why in (('x' * 200000 + '\n' + rows, '1: a line of 200000 characters'),
                      ('1_0,10,45\n' + rows, '1: malformed row'),
                      (rows + '10,11,4\u0665\n', '11: malformed row')):
        p.write_text(text, encoding='utf-8')
        with pytest.raises(ValueError, match=why):
            make_profile('predicts', path=p)


def test_predicts_time_base_and_near_duplicate_rows_are_refused():
    from antenna_pointing.core.trajectory import PredictsTable
    t = 1.8e9 + np.arange(0.0, 600.0)            # Unix seconds: held out of coverage for good
    with pytest.raises(ValueError, match='seconds from the profile start'):
        PredictsTable(t, 100 + 0.01 * np.arange(600), np.full(600, 45.0))
    t = np.arange(0.0, 21.0)
    az = 100 + 0.1 * t
    t2, az2 = np.insert(t, 11, 10.002), np.insert(az, 11, 100 + 0.1 * 10.002 + 0.001)
    with pytest.raises(ValueError, match='duplicated row'):   # the spline swung 85 mdeg
        PredictsTable(t2, az2, np.full(len(t2), 45.0))


def test_a_table_moves_onto_a_wrap_branch_beyond_360_deg():
    """A 540-deg wrap [-90, 450] with the antenna at 400: the table goes 360 up (it was
    refused by the raw files' +-360 range)."""
    from antenna_pointing.core.trajectory import PredictsTable
    from antenna_pointing.core.wrap import TrackLimits, choose_wrap
    t = np.arange(0.0, 20.0)
    table = PredictsTable(t, 30 + t, np.full(20, 40.0))
    w = choose_wrap(table.az_deg, TrackLimits(az_min_deg=-90.0, az_max_deg=450.0),
                    current_az_deg=400.0)
    s = table.shifted(w.offset_deg)
    assert w.offset_deg == 360.0
    assert s.sample(1.0).az_deg == pytest.approx(391.0)
    assert s.sample(1.5).az_rate_deg_s == pytest.approx(1.0)
    assert table.sample(1.0).az_deg == pytest.approx(31.0)        # the original kept


def test_acquire_track_holds_the_start_until_acquire_time():
    """acquire_start_az_deg had no effect in the node (no t0 passed: the jump at once)."""
    import datetime as dt
    from antenna_pointing.nodes.trajectory_predict import PARAMS, build_profile
    v = {p.name: p.default for p in PARAMS}
    v.update(profile='acquire_track', acquire_time_s=5.0)
    prof, _ = build_profile(v, dt.datetime(2026, 1, 1, tzinfo=dt.timezone.utc), None)
    assert prof.sample(4.9).az_deg == 10.0 and prof.sample(5.0).az_deg == 24.0
    v['acquire_time_s'] = 0.0
    prof, _ = build_profile(v, dt.datetime(2026, 1, 1, tzinfo=dt.timezone.utc), None)
    assert prof.sample(0.0).az_deg == 24.0


def test_a_short_end_row_or_an_extra_row_on_the_path_is_a_table():
    """Review (helper-56): the duplicated-row rule refused a 60-s table whose LOS row is 5.3 s
    after the last grid row, and the start rule a table planned 25 h ahead."""
    from antenna_pointing.core.trajectory import PredictsTable
    t = np.append(np.arange(0.0, 3601.0, 60.0), 3605.3)
    PredictsTable(t, 100 + 0.01 * t, 20 + 0.005 * t)
    t = np.insert(np.arange(0.0, 601.0, 60.0), 6, 330.0)       # an extra row on the path
    PredictsTable(t, 100 + 0.01 * t, 20 + 0.005 * t)
    t = 90000.0 + 10.0 * np.arange(10)
    PredictsTable(t, 100 + 0.001 * t, np.full(10, 30.0))


def test_a_duplicated_end_row_or_one_in_a_fast_table_is_refused():
    """Review (helper-58): end steps were never checked, and the tolerance grew with the
    table's rate (a 1-deg/s table's seam passed)."""
    from antenna_pointing.core.trajectory import PredictsTable
    t = np.arange(0.0, 21.0)
    for rate in (0.1, 1.0):
        az = 100 + rate * t
        for k in (1, 11, 21):               # after the first row, inside, after the last
            t2 = np.insert(t, k, t[k - 1] + 0.002)
            az2 = np.insert(az, k, az[k - 1] + rate * 0.002 + 0.001)
            with pytest.raises(ValueError, match='duplicated row'):
                PredictsTable(t2, az2, np.full(len(t2), 45.0))


def test_a_short_step_across_north_is_judged_on_the_unwrapped_azimuth():
    """A row just after the 359 -> 0 crossing, on the path: its rate is the path's, not
    -359 deg over the short step."""
    from antenna_pointing.core.trajectory import PredictsTable
    t = np.arange(0.0, 21.0)
    t2 = np.insert(t, 11, 10.05)
    az = np.mod(350.0 + 1.0 * t2 - 0.0, 360.0)          # 360 at t = 10: 0 from there on
    PredictsTable(t2, az, np.full(len(t2), 45.0))


def test_predicts_errors_name_the_file_line(tmp_path):
    """Audit (helper-53, low): an error named the data row only; behind comments and a header
    the user had to count. The file line is named beside the row."""
    text = "# c\n# c2\ntime_s,az_deg,el_deg\n0,10,45\n10,10,45\n5,10,45\n30,10,45\n40,10,45\n"
    with pytest.raises(ValueError, match=r'row 3 \(line 6\) .* follows row 2 \(line 5\)'):
        PredictsTable.from_csv(_write(tmp_path, text))
    with pytest.raises(ValueError, match=r'follows row 2 \(t'):      # arrays: rows only
        PredictsTable([0, 10, 5, 30, 40], [10.0] * 5, [45.0] * 5)
