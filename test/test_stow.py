import math

import pytest

from antenna_pointing.core.stow import NORMAL, STOW, StowParams, WindStow


def test_stow_engages_and_releases_with_hysteresis():
    s = WindStow(StowParams(stow_speed_m_s=20.0, release_speed_m_s=15.0, release_hold_s=60.0))
    assert s.update(0.0, 19.9) == NORMAL
    assert s.update(1.0, 20.5) == STOW
    assert s.update(2.0, 17.0) == STOW          # between the thresholds: stays stowed
    for t in range(10, 61):                     # calm starts at 10 (1-Hz samples) ...
        assert s.update(float(t), 14.0) == STOW # ... 50 s of calm
    assert s.update(65.0, 16.0) == STOW         # a gust resets the hold
    for t in range(70, 130):
        assert s.update(float(t), 14.0) == STOW
    assert s.update(130.0, 14.0) == NORMAL      # 60 s calm
    assert s.engagements == 1


def test_bad_stow_parameters_rejected_old_values_kept():
    s = WindStow()
    assert 'hysteresis' in s.validate({'release_speed_m_s': 25.0})
    assert s.validate({'stow_speed_m_s': float('nan')})
    with pytest.raises(ValueError):
        s.set_params(release_hold_s=-1.0)
    assert s.params.release_hold_s == 600.0
    # audit helper-97: a release speed of 0 was accepted, and no wind is below 0 m/s
    assert 'never be released' in s.validate({'release_speed_m_s': 0.0})
    assert s.validate({'release_speed_m_s': 0.1}) is None


def test_disabled_never_stows():
    s = WindStow(StowParams(enabled=False))
    assert s.update(0.0, 50.0) == NORMAL


def test_the_calm_period_is_observed_sample_by_sample():
    """Audit (helper-55): two calm samples release_hold_s apart released the stow with nothing
    seen between them (a clock step forward); time going back held it for the rewind too
    (calm -3702 of 600 s); a lowered release speed kept the calm measured against the old one;
    -inf counted as calm."""
    from antenna_pointing.core.stow import NORMAL, STOW, StowParams, WindStow
    def stowed():
        s = WindStow(StowParams())
        assert s.update(0.0, 25.0) == STOW
        return s
    s = stowed()
    s.update(1.0, 5.0)
    assert s.update(3601.0, 5.0) == STOW                    # a 3600-s jump: starts over
    assert s.update(3601.0 + 600.0, 5.0, max_gap_s=1000.0) == STOW    # gap > hold / 10
    t = 4201.0
    while s.update(t, 5.0, max_gap_s=5.0) == STOW:          # 1-Hz samples: released
        t += 1.0
        assert t < 4201.0 + 601.0
    assert t == pytest.approx(4201.0 + 600.0)
    s = stowed()
    for t in range(1, 100):
        s.update(4000.0 + t, 5.0)
    s.update(0.0, 5.0)                                      # time went back
    assert 'for 0 of' in s.reason
    t = 0.0
    while s.update(t, 5.0) == STOW:
        t += 1.0
    assert t == 600.0
    s = stowed()
    for t in range(1, 400):
        s.update(float(t), 12.0)                            # calm below 15 ...
    s.set_params(release_speed_m_s=10.0)                    # ... not below 10
    assert s.update(400.0, 9.0) == STOW and 'for 0 of' in s.reason
    s = stowed()
    s.update(1.0, 5.0)
    assert s.update(2.0, -math.inf) == STOW and 'no fresh wind data' in s.reason


def test_a_short_hold_is_released_at_the_wind_sample_rate():
    """Review (helper-56): a tenth of a 5-s hold, 0.5 s, was below the 1-Hz sample spacing, so
    the calm period started over at every sample and the stow was never released."""
    from antenna_pointing.core.stow import STOW, StowParams, WindStow
    s = WindStow(StowParams(release_hold_s=5.0))
    assert s.update(0.0, 25.0) == STOW
    t = 1.0
    while s.update(t, 5.0, max_gap_s=5.0) == STOW:
        t += 1.0
        assert t < 10.0
    assert t == 6.0


def test_a_short_hold_over_a_sparse_stream_is_released():
    """Review (helper-58): a short hold (under 20 s) over wind samples more than 2 s apart,
    though fresh (within wind_timeout_s), started over at every sample: never released. A gap
    up to 1.5x the stream's own spacing now keeps the calm going; a jump in a regular stream
    still starts it over."""
    s = WindStow(StowParams(release_hold_s=5.0))
    assert s.update(0.0, 25.0) == STOW
    t, released = 3.0, None
    while t < 30.0:                                 # 3-s samples, re-offered every 0.1 s
        for k in range(30):
            if s.update(t + 0.1 * k, 5.0, t, max_gap_s=5.0) == NORMAL:
                released = t
                break
        if released is not None:
            break
        t += 3.0
    assert released == 9.0                          # calm from 3 s, 6 s of it seen at 9 s
    s = WindStow(StowParams(release_hold_s=5.0))
    assert s.update(0.0, 25.0) == STOW
    for t in (1.0, 2.0, 3.0, 7.0, 8.0):             # 1-Hz samples, one 4-s hole (< 5 s)
        state = s.update(t, 5.0, max_gap_s=5.0)
    assert state == STOW and 'for 1 of' in s.reason # the hole started the calm over at 7 s
    s = WindStow(StowParams(release_hold_s=5.0))
    assert s.update(0.0, 25.0) == STOW
    for t in (3.0, 6.0, 12.0, 15.0):                # a 6-s gap in a 3-s stream, above 5 s
        state = s.update(t, 5.0, max_gap_s=5.0)
    assert state == STOW and 'for 3 of' in s.reason


def test_duplicated_samples_do_not_shrink_the_spacing():
    """Review (helper-62): a sample delivered twice 10 ms apart made the stream's spacing 10 ms
    and the allowed gap 2 s again: a 3-s stream with a 5-s hold was never released. The rule is
    the same without max_gap_s (the core default; a review had it off there, and then the 3-s
    stream was never released either, helper-64); a jump in a regular stream starts over."""
    s = WindStow(StowParams(release_hold_s=5.0))
    assert s.update(0.0, 25.0) == STOW
    released = None
    for k in range(1, 10):
        t = 3.0 * k
        for ts in (t, t + 0.01):                    # each sample twice
            if s.update(ts, 5.0, ts, max_gap_s=5.0) == NORMAL and released is None:
                released = ts
    assert released is not None and released <= 12.01, released
    s = WindStow(StowParams(release_hold_s=5.0))
    assert s.update(0.0, 25.0) == STOW
    t = 3.0
    while s.update(t, 5.0) == STOW:                 # max_gap_s default (inf)
        t += 3.0
        assert t < 30.0
    s = WindStow(StowParams(release_hold_s=60.0))
    assert s.update(0.0, 25.0) == STOW
    for t in range(1, 40):                          # 1-Hz samples, then a 20-s jump
        s.update(float(t), 5.0)
    assert s.update(59.0, 5.0) == STOW and 'for 0 of' in s.reason
