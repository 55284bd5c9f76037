"""Tests of core/metrics.py (Ch. 6.1 criteria, closed-loop builders eq 7.12-7.14)."""

import math

import control
import numpy as np
import pytest

from antenna_pointing.core.metrics import (
    bandwidth_hz, overshoot_abs, overshoot_pct, peak, pi_closed_loop, pi_closed_loop_continuous,
    ramp_steady_state_error, rms, settling_time_s)


def test_settling_time_first_order():
    T = 2.0
    t = np.linspace(0, 30, 30001)
    y = 1 - np.exp(-t / T)
    assert settling_time_s(t, y, 1.0) == pytest.approx(-math.log(0.03) * T, rel=1e-6)
    # offset step from a base position, step at t0
    y2 = 10.0 + 0.02 * (1 - np.exp(-(t - 1.0).clip(0) / T))
    assert settling_time_s(t, y2, 10.02, initial=10.0, t0=1.0) == pytest.approx(
        -math.log(0.03) * T, rel=1e-5)
    assert settling_time_s(t, np.ones_like(t), 1.0, initial=0.0) == 0.0
    assert settling_time_s(t, 0.5 * np.ones_like(t), 1.0, initial=0.0) == math.inf


def test_overshoot_second_order():
    z, wn = 0.3, 1.0
    t = np.linspace(0, 60, 60001)
    _, y = control.step_response(control.tf([wn ** 2], [1, 2 * z * wn, wn ** 2]), T=t)
    expected = 100 * math.exp(-z * math.pi / math.sqrt(1 - z * z))
    assert overshoot_pct(y, 1.0, initial=0.0) == pytest.approx(expected, rel=1e-4)
    assert overshoot_abs(10 * y, 10.0, initial=0.0) == pytest.approx(expected / 10, rel=1e-4)
    assert overshoot_pct(-y, -1.0, initial=0.0) == pytest.approx(expected, rel=1e-4)
    assert overshoot_pct(1 - np.exp(-t), 1.0) == 0.0


def test_rms_peak_ramp_error():
    x = np.array([3.0, -4.0, 3.0, -4.0])
    assert rms(x) == pytest.approx(math.sqrt(12.5))
    assert rms(x, remove_mean=True) == pytest.approx(3.5)
    assert peak(x) == 4.0
    t = np.linspace(0, 10, 1001)
    r = 0.1 * t
    y = r - 0.003 * (1 - np.exp(-t))
    assert ramp_steady_state_error(t, r, y, tail_fraction=0.2) == pytest.approx(0.003, rel=1e-3)


def test_bandwidth_first_order_continuous_and_discrete():
    T = 2.0
    sys = control.tf([1.0], [T, 1.0])
    assert bandwidth_hz(sys) == pytest.approx(1 / (2 * math.pi * T), rel=1e-4)
    sysd = control.sample_system(sys, 0.02, method="zoh")
    assert bandwidth_hz(sysd) == pytest.approx(1 / (2 * math.pi * T), rel=1e-3)
    assert bandwidth_hz(control.ss(sys)) == pytest.approx(1 / (2 * math.pi * T), rel=1e-4)


def test_bandwidth_resonant_second_order():
    z, wn = 0.1, 2.0  # resonance peak above the 0 dB level before the roll-off
    sys = control.tf([wn ** 2], [1, 2 * z * wn, wn ** 2])
    wb = wn * math.sqrt(1 - 2 * z * z + math.sqrt(4 * z ** 4 - 4 * z * z + 2))
    assert bandwidth_hz(sys) == pytest.approx(wb / (2 * math.pi), rel=1e-5)


def test_bandwidth_never_drops():
    assert bandwidth_hz(control.tf([1.0], [1.0])) == math.inf


def test_closed_loops_rigid_match_eq_7_4():
    kp, ki = 1.0, 0.2
    G = control.tf([1.0], [1.0, 0.0])
    T74 = control.tf([kp, ki], [1.0, kp, ki])
    clc = pi_closed_loop_continuous(G, kp, ki)
    w = np.logspace(-3, 2, 50)
    assert np.allclose(np.abs(clc(1j * w)), np.abs(T74(1j * w)), rtol=1e-9)
    cld = pi_closed_loop(G, kp, ki, dt_s=1e-3)
    assert cld.dt == 1e-3
    assert bandwidth_hz(cld) == pytest.approx(bandwidth_hz(T74), rel=1e-2)
    # feedforward with an ideal integrator: T = 1 (Ch. 7.5, Fig. 7.9)
    assert bandwidth_hz(pi_closed_loop(G, kp, ki, dt_s=0.02, feedforward=True)) == math.inf
    # a discrete plant is accepted directly
    Gd = control.sample_system(G, 0.02)
    assert bandwidth_hz(pi_closed_loop(Gd, kp, ki)) == pytest.approx(
        bandwidth_hz(pi_closed_loop(G, kp, ki, dt_s=0.02)), rel=1e-9)
    with pytest.raises(ValueError):
        pi_closed_loop(Gd, kp, ki, dt_s=0.01)
    with pytest.raises(ValueError):
        pi_closed_loop(G, kp, ki)


def test_feedforward_widens_bandwidth_fig_7_11():
    # velocity loop ~ integrator with a 2 Hz lag (G_r of Fig. 7.9)
    G = control.tf([1.0], [1 / (2 * math.pi * 2.0), 1.0, 0.0])
    bw = bandwidth_hz(pi_closed_loop(G, 0.6, 0.06, dt_s=0.02))
    bw_ff = bandwidth_hz(pi_closed_loop(G, 0.6, 0.06, dt_s=0.02, feedforward=True))
    assert 0.05 < bw < 0.2
    assert bw_ff > 5 * bw
