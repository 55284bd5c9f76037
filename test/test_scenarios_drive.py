"""Ch. 11.2-11.3 batch scenarios (core.scenarios_drive) against the book."""
from __future__ import annotations

import pytest

from antenna_pointing.core.scenario_index import run_scenario

REL = 0.30


@pytest.fixture(scope="module")
def dither():
    return run_scenario("fig11_17_dither")


@pytest.fixture(scope="module")
def bias():
    return run_scenario("fig11_24_torque_bias")


def test_dither_calibrated_no_dither_error(dither):
    m, b = dither["metrics"], dither["book"]
    # calibration (notes): friction chosen to give the book's 1.4 mdeg without dither
    assert m["peak_error_mdeg_without_dither"] == pytest.approx(
        b["peak_error_mdeg_without_dither"], rel=REL)


def test_dither_lowers_the_error(dither):
    m, b = dither["metrics"], dither["book"]
    assert m["peak_error_mdeg_with_dither"] < m["peak_error_mdeg_without_dither"]
    assert m["peak_error_mdeg_with_dither"] == pytest.approx(b["peak_error_mdeg_with_dither"],
                                                             rel=REL)
    assert m["reduction"] == pytest.approx(b["reduction"], rel=REL)
    # friction is what causes the error
    assert m["peak_error_mdeg_without_friction"] < 0.05 * m["peak_error_mdeg_without_dither"]


def test_dither_rows_say_the_10hz_input(dither):
    """Audit helper-167, F5: the with-dither rows are the 10-Hz run, not the book's 30 Hz, and
    are marked so; the notes' motor rms is the plant's 60-s window over a 40-s run (the time
    before it counted as zero current), and the run's own rms is given beside it."""
    import math
    from antenna_pointing.core.scenarios_drive import TRACK_DURATION_S
    m, k = dither["metrics"], dither["kinds"]
    assert m["dither_frequency_hz"] == 10.0
    assert k["peak_error_mdeg_with_dither"] == "other input" and k["reduction"] == "other input"
    assert "peak_error_mdeg_with_30hz_dither" in dither["book"]
    assert "rms over the last 60 s" not in dither["notes"]
    assert m["rms_motor_current_a_with_dither_over_run"] == pytest.approx(
        m["rms_motor_current_a_with_dither"] * math.sqrt(60.0 / TRACK_DURATION_S))


@pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    "book miss (README, friction): with the book's 30-Hz dither the error stays 1.51 mdeg "
    "(1.48 without; book 0.08): at 30 Hz this drive passes 8x less torque than at 10 Hz"))
def test_dither_at_the_books_30hz(dither):
    m, b = dither["metrics"], dither["book"]
    assert m["peak_error_mdeg_with_30hz_dither"] == pytest.approx(
        b["peak_error_mdeg_with_30hz_dither"], rel=REL)


def test_controller_dither_works_only_past_the_acceleration_limit(dither):
    """position_controller's dither (servo rate, before the plant's limiter): with the limits
    off it lowers the error as the plant-side dither does; the 34-m 0.4 deg/s^2 limit cuts a
    10-Hz, 0.18-deg/s dither (11 deg/s^2) to a few mdeg/s, and the error grows instead."""
    m = dither["metrics"]
    assert m["peak_error_mdeg_with_controller_dither_limits_off"] < \
        0.2 * m["peak_error_mdeg_without_dither_limits_off"]
    assert m["peak_error_mdeg_with_controller_dither"] > m["peak_error_mdeg_without_dither"]


def test_dither_motor_overload_is_computed_and_stated(dither):
    """Audit helper-145, R2: the dithered run's motor currents are a metric, computed from the
    plant's motor_overload(), and the notes quote them: the 0.18-deg/s dither runs the motors
    at > 20x their continuous rating and above their peak rating at every tick."""
    m = dither["metrics"]
    i_max = m["motor_current_continuous_rating_a"]
    assert m["peak_motor_current_a_with_dither"] > 20.0 * i_max
    assert m["peak_motor_current_a_with_dither"] > 4.0 * m["motor_current_peak_rating_a"]
    assert m["peak_motor_current_a_without_dither"] < m["motor_current_peak_rating_a"]
    assert m["ticks_over_peak_rating_with_dither"] == m["ticks_with_dither"]
    assert m["rms_motor_current_a_with_dither"] > i_max
    assert f"{m['peak_motor_current_a_with_dither']:.1f} A peak" in dither["notes"]


def test_track_low_rate_reports_the_motor_currents():
    """Audit helper-145, R2 (short): the dithered GBT-like run reports its motor currents."""
    from antenna_pointing.core.scenarios_drive import (DITHER_AMPLITUDE_DEG_S,
                                                       DITHER_FREQUENCY_HZ, GBT_LIKE,
                                                       track_low_rate)
    r = track_low_rate(dict(GBT_LIKE, dither_enabled=True,
                            dither_amplitude_deg_s=DITHER_AMPLITUDE_DEG_S,
                            dither_frequency_hz=DITHER_FREQUENCY_HZ), duration_s=1.0)
    ov = r["motor_overload"]
    assert r["ticks"] == 50 and ov["current_over_peak_rating_steps"] == 50
    assert ov["peak_motor_current_a"][0] > 20.0 * ov["continuous_rating_a"]


def test_torque_bias_current_calibration_and_gap(bias):
    """The ~1 A constant-velocity current is the friction calibration read back (Tc is set
    from the book's +-1 A); the gap times and the opposite mean torques are results."""
    m, b = bias["metrics"], bias["book"]
    assert m["steady_current_a_0pct"] == pytest.approx(b["steady_current_a_0pct"], rel=REL)
    assert m["bias_opposite_mean_torques_15pct"] is True
    assert m["fraction_time_both_motors_in_gap_0pct"] > 0.005
    assert m["fraction_time_both_motors_in_gap_15pct"] < \
        0.1 * m["fraction_time_both_motors_in_gap_0pct"]


def test_torque_bias_lowers_encoder_roughness(bias):
    """Measured (not the book's contrast, see the xfail below): with the friction in the
    gearboxes (Fig. 11.21d) the bias lowers both the encoder roughness and its
    backlash-induced part, and the gap at the axis is below the largest the bias can close."""
    m = bias["metrics"]
    assert m["encoder_roughness_15pct"] < m["encoder_roughness_0pct"]
    assert m["backlash_roughness_15pct"] < m["backlash_roughness_0pct"]
    assert m["largest_gap_closed_by_15pct_bias_deg"] > 0.003      # Ch. 11.3.1: bias > 2 k b
    assert m["gap_at_axis_mdeg"] < 0.1


@pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    "book miss (README, known misses): the 15 % bias lowers the backlash-induced encoder "
    "roughness by ~6 % (0.030 -> 0.028 deg/s^2) and the encoder roughness by ~9 %, not the "
    "book's chaotic-to-smooth contrast (criterion: halved): the gap seen at the axis is "
    "0.07 mdeg (0.38 mdeg at most under the book's bias > 2 k b rule) while the square-wave "
    "edges ring the 2-3 Hz structure by ~2 mdeg in every run"))
def test_torque_bias_smooths_encoder(bias):
    assert bias["metrics"]["smoother_with_bias"] is True
