import pytest

from antenna_pointing.core.stow import NORMAL, STOW, StowParams, WindStow


def test_stow_engages_and_releases_with_hysteresis():
    s = WindStow(StowParams(stow_speed_m_s=20.0, release_speed_m_s=15.0, release_hold_s=60.0))
    assert s.update(0.0, 19.9) == NORMAL
    assert s.update(1.0, 20.5) == STOW
    assert s.update(2.0, 17.0) == STOW          # between the thresholds: stays stowed
    assert s.update(10.0, 14.0) == STOW         # calm starts
    assert s.update(60.0, 14.0) == STOW         # 50 s of calm
    assert s.update(65.0, 16.0) == STOW         # a gust resets the hold
    assert s.update(70.0, 14.0) == STOW
    assert s.update(129.0, 14.0) == STOW
    assert s.update(130.0, 14.0) == NORMAL      # 60 s calm
    assert s.engagements == 1


def test_bad_stow_parameters_rejected_old_values_kept():
    s = WindStow()
    assert 'hysteresis' in s.validate({'release_speed_m_s': 25.0})
    assert s.validate({'stow_speed_m_s': float('nan')})
    with pytest.raises(ValueError):
        s.set_params(release_hold_s=-1.0)
    assert s.params.release_hold_s == 600.0


def test_disabled_never_stows():
    s = WindStow(StowParams(enabled=False))
    assert s.update(0.0, 50.0) == NORMAL
