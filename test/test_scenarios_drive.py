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


def test_torque_bias_current_and_gap(bias):
    m, b = bias["metrics"], bias["book"]
    assert m["steady_current_a_0pct"] == pytest.approx(b["steady_current_a_0pct"], rel=REL)
    assert m["bias_opposite_mean_torques_15pct"] is True
    assert m["fraction_time_both_motors_in_gap_0pct"] > 0.005
    assert m["fraction_time_both_motors_in_gap_15pct"] < \
        0.1 * m["fraction_time_both_motors_in_gap_0pct"]


@pytest.mark.xfail(strict=True, reason=(
    "book miss (README, known misses): backlash-induced encoder roughness 0.017 deg/s^2 with "
    "15 % bias vs 0.013 with 0 % (book: chaotic with zero bias, smooth with 15 %): the bias "
    "keeps one motor engaged (both-in-gap time 0), but the square-wave edges load the motors "
    "with ~7.7 A (1.5x max torque), fading the bias out, so each motor still crosses its gap "
    "at each reversal, one after the other (two impacts instead of one); the encoder is "
    "dominated by the 2-3 Hz structural ringing in all runs"))
def test_torque_bias_smooths_encoder(bias):
    assert bias["metrics"]["smoother_with_bias"] is True
