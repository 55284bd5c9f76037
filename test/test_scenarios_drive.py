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


def test_controller_dither_works_only_past_the_acceleration_limit(dither):
    """position_controller's dither (servo rate, before the plant's limiter): with the limits
    off it lowers the error as the plant-side dither does; the 34-m 0.4 deg/s^2 limit cuts a
    10-Hz, 0.18-deg/s dither (11 deg/s^2) to a few mdeg/s, and the error grows instead."""
    m = dither["metrics"]
    assert m["peak_error_mdeg_with_controller_dither_limits_off"] < \
        0.2 * m["peak_error_mdeg_without_dither_limits_off"]
    assert m["peak_error_mdeg_with_controller_dither"] > m["peak_error_mdeg_without_dither"]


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
