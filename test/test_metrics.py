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


def test_stability_margins_third_order_analytic():
    """L(s) = 2/(s+1)^3: phase -180 deg at w = sqrt(3) where |L| = 2/8 (gain margin 4, 12 dB);
    |L| = 1 at w = sqrt(2^(2/3) - 1), phase margin 180 - 3 atan(w) deg."""
    from antenna_pointing.core.metrics import stability_margins
    m = stability_margins(control.tf([2.0], [1.0, 3.0, 3.0, 1.0]))
    assert m["gain_margin"] == pytest.approx(4.0, rel=1e-6)
    assert m["gain_margin_db"] == pytest.approx(20 * math.log10(4.0), rel=1e-6)
    assert m["phase_crossover_hz"] == pytest.approx(math.sqrt(3.0) / (2 * math.pi), rel=1e-6)
    wc = math.sqrt(2 ** (2 / 3) - 1)
    assert m["gain_crossover_hz"] == pytest.approx(wc / (2 * math.pi), rel=1e-6)
    assert m["phase_margin_deg"] == pytest.approx(180 - 3 * math.degrees(math.atan(wc)),
                                                  rel=1e-6)


def test_pi_open_loop_margin_matches_closed_loop_stability():
    """The gain margin of the discrete PI loop of a first-order-integrator plant equals the
    factor on (kp, ki) that puts a closed-loop pole of pi_closed_loop on the unit circle."""
    from antenna_pointing.core.metrics import pi_closed_loop, pi_open_loop, stability_margins
    plant = control.tf([1.0], [0.5, 1.0, 0.0])          # velocity loop 1/(0.5 s + 1), then 1/s
    gm = stability_margins(pi_open_loop(plant, 2.0, 0.5, 0.02))["gain_margin"]
    rho = lambda a: max(abs(np.linalg.eigvals(np.asarray(           # noqa: E731
        pi_closed_loop(plant, a * 2.0, a * 0.5, 0.02).A))))
    assert rho(0.98 * gm) < 1.0 < rho(1.02 * gm)


def test_transfer_peak_and_disturbance_step():
    from antenna_pointing.core.metrics import disturbance_step, transfer_peak
    z = 0.1                                              # 1/(s^2 + 2 z s + 1)
    pk, f = transfer_peak(control.tf([1.0], [1.0, 2 * z, 1.0]))
    assert pk == pytest.approx(1 / (2 * z * math.sqrt(1 - z * z)), rel=1e-3)
    assert f == pytest.approx(math.sqrt(1 - 2 * z * z) / (2 * math.pi), rel=5e-3)
    for z in (0.002, 0.0005):                            # narrower than the grid spacing
        wn = 2 * math.pi * 2.3
        for g in (control.tf([wn * wn], [1.0, 2 * z * wn, wn * wn]),
                  control.sample_system(control.tf([wn * wn], [1.0, 2 * z * wn, wn * wn]),
                                        0.002)):
            pk, f = transfer_peak(g)
            exact = 1 / (2 * z * math.sqrt(1 - z * z))
            assert pk == pytest.approx(exact, rel=2e-3 if g.dt else 1e-6), (z, g.dt)
            assert f == pytest.approx(2.3 * math.sqrt(1 - 2 * z * z), rel=1e-4)
    t = np.linspace(0.0, 20.0, 20001)
    y = t * np.exp(-t)                                   # peak 1/e at t = 1
    d = disturbance_step(t, y, band=0.03)
    assert d["peak"] == pytest.approx(math.exp(-1), rel=1e-6)
    assert d["peak_time_s"] == pytest.approx(1.0, abs=1e-3)
    # t e^-t = 0.03/e after the peak: t_s ~ 6.0 (solved here by bisection)
    from scipy.optimize import brentq
    ts = brentq(lambda x: x * math.exp(-x) - 0.03 * math.exp(-1), 2.0, 20.0)
    assert d["settling_time_s"] == pytest.approx(ts, abs=2e-3)
    assert disturbance_step(t, np.zeros_like(t))["settling_time_s"] == 0.0
    assert disturbance_step(t, np.ones_like(t))["settling_time_s"] == math.inf


def test_stability_margins_first_crossovers_and_closed_loop_stability():
    """Several crossovers (the discrete 34-m P loop at kp 5: |L| = 1 three times around its
    structural modes): the margins are those of the first crossovers (Ch. 6.1), every one is
    listed, and the closed-loop poles decide stability (python-control's choice read a
    continuous version of this unstable loop as GM 1.85, +5.3 dB)."""
    from antenna_pointing.core import models
    from antenna_pointing.core.metrics import pi_open_loop, stability_margins
    g = models.dsn34m_velocity_loop("az")
    p = control.ss(g.A, g.B[:, :1], g.C[:1, :], 0)
    m = stability_margins(pi_open_loop(p, 5.0, 0.0, 0.02))
    assert m["gain_margin"] < 1.0 and not m["closed_loop_stable"]
    assert len(m["gain_crossovers_hz"]) >= 2
    assert m["phase_margin_deg"] == m["phase_margins_deg"][0] > 0.0    # the first looks fine
    assert m["worst_phase_margin_deg"] < 0.0                            # a later one does not
    assert m["phase_crossover_hz"] == min(m["phase_crossovers_hz"])
    ok = stability_margins(pi_open_loop(p, 0.6, 0.0, 0.02))
    assert ok["closed_loop_stable"] and ok["gain_margin"] > 1.0


def test_stability_margins_of_a_low_crossover_discrete_loop():
    """A rigid P loop at 50 Hz with its crossover near 0.03 Hz: the phase margin is read
    there (python-control's fallback grid started at 0.16 Hz and returned inf)."""
    from antenna_pointing.core import models
    from antenna_pointing.core.metrics import pi_open_loop, stability_margins
    g = models.rigid_velocity_loop()
    p = control.ss(g.A, g.B[:, :1], g.C[:1, :], 0)
    m = stability_margins(pi_open_loop(p, 0.2, 0.0, 0.02))
    assert math.isfinite(m["phase_margin_deg"]) and 80.0 < m["phase_margin_deg"] < 95.0
    assert m["gain_crossover_hz"] == pytest.approx(0.2 / (2 * math.pi), rel=0.05)


def test_time_domain_criteria_refuse_non_finite_data_and_unverified_settling():
    """NaN counted as inside the band (a response that diverged to NaN got the clean settling
    time); an oscillation whose last sample is inside the band read as settled at 9.99 s."""
    from antenna_pointing.core.metrics import overshoot_pct, settling_time_s
    t = np.arange(0.0, 10.0, 0.01)
    y = 1.0 - np.exp(-t)
    y_nan = y.copy()
    y_nan[600:] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        settling_time_s(t, y_nan, 1.0, initial=0.0)
    with pytest.raises(ValueError, match="non-finite"):
        overshoot_pct(y_nan, 1.0, initial=0.0)
    wobble = 1.0 + 0.5 * np.sin(2 * np.pi * t)
    wobble[-1] = 1.0
    assert settling_time_s(t, wobble, 1.0, initial=0.0) == math.inf
    assert settling_time_s(t, y, 1.0, initial=0.0) == pytest.approx(-math.log(0.03), abs=0.02)


def test_bandwidth_of_an_unstable_system_is_nan():
    from antenna_pointing.core.metrics import bandwidth_hz
    assert math.isnan(bandwidth_hz(control.tf([1.0], [1.0, -1.0])))
    assert math.isnan(bandwidth_hz(control.tf([1.0], [1.0, -1.12], 0.02)))
    assert bandwidth_hz(control.tf([1.0], [1.0, 1.0])) == pytest.approx(1 / (2 * math.pi),
                                                                       rel=1e-3)


def test_audit_helper_92_margins_bandwidth_and_disturbance_settling():
    """Audit helper-92: (F1) a discrete loop whose phase reaches -180 deg at Nyquist, L(-1) < 0
    (the ZOH integrator under kp 90 at 50 Hz), read GM inf for 1.11; (F5) the gain margin at a
    crossover on a resonance narrower than the grid step was interpolated, 2.6-5.4 times off;
    (F2) an integrator the output sees (an open loop passed by mistake) read the bandwidth
    sqrt(2) f_min; (F3) a notch before the roll-off counted or not with the grid (0.30 /
    1.0 Hz); (F4) an oscillation whose last sample was near zero settled at the record's end;
    (F6) a negative band, an unstable transfer_peak and a discrete plant without dt_s."""
    from antenna_pointing.core import metrics as M
    s = control.tf('s')
    L = M.pi_open_loop(control.ss(1 / s), 90.0, 0.0, 0.02)
    m = M.stability_margins(L)
    assert m["gain_margin"] == pytest.approx(1.0 / 0.9, rel=1e-9)
    assert m["phase_crossover_hz"] == pytest.approx(25.0)
    # the margin is where the closed loop goes unstable
    assert M.closed_loop_stable(L * 1.1) and not M.closed_loop_stable(L * 1.12)
    w = 2 * np.pi * 2.3
    for zeta in (5e-4, 2e-5):
        Lr = 0.3 / (s * (s / 20 + 1)) * w ** 2 / (s ** 2 + 2 * zeta * w * s + w ** 2)
        mr = M.stability_margins(Lr)
        f = mr["phase_crossover_hz"]
        h = complex(np.asarray(Lr(2j * np.pi * f)).ravel()[0])
        assert abs(np.angle(-h)) < 1e-6 and mr["gain_margin"] == pytest.approx(1 / abs(h))
    assert math.isnan(M.bandwidth_hz(1 / s)) and math.isnan(M.bandwidth_hz(1 / s, f_min_hz=1e-3))
    wz, wb = 2 * np.pi * 0.3, 2 * np.pi * 1.0
    T = wb / (s + wb) * (s ** 2 + 2 * 5e-4 * wz * s + wz ** 2) / (s ** 2 + 2 * 5e-3 * wz * s
                                                                  + wz ** 2)
    got = [M.bandwidth_hz(T, f_min_hz=a, n_points=n) for a, n in
           ((1e-4, 4000), (1e-3, 1000), (2e-3, 1000))]
    assert max(got) - min(got) < 1e-6 and got[0] == pytest.approx(0.2984, abs=1e-3)
    t = np.linspace(0, 10, 1001)
    y = np.sin(2 * np.pi * t) * np.exp(-0.01 * t)
    assert M.disturbance_step(t, y)["settling_time_s"] == math.inf
    yd = np.exp(-t) * np.sin(2 * np.pi * t)
    ts = M.disturbance_step(t, yd)["settling_time_s"]
    assert ts == pytest.approx(M.settling_time_s(t, 1 + yd, 1.0, initial=1 - np.max(
        np.abs(yd))), rel=1e-9)
    with pytest.raises(ValueError, match="band"):
        M.settling_time_s([0, 1, 2, 3], [0, 1, 1, 1], 1.0, band=-0.1, initial=0.0)
    assert all(math.isnan(x) for x in M.transfer_peak(1 / (s ** 2 - 0.1 * s + 4)))
    Gd = control.sample_system(control.ss(1 / s), 0.02, "zoh")
    assert M.pi_open_loop(Gd, 1.0, 0.1, None).dt == 0.02


def test_audit_helper_164_settling_time_never_negative_and_t0_finite():
    """A response that settled before the step time t0 gave a negative settling time, and a NaN
    t0 gave NaN without a word (audit helper-164)."""
    t = np.linspace(0.0, 10.0, 1001)
    y = 1.0 - np.exp(-t)                       # inside the 3 % band for good from t = 3.51 s
    assert settling_time_s(t, y, 1.0, initial=0.0) == pytest.approx(-math.log(0.03), abs=0.01)
    assert settling_time_s(t, y, 1.0, initial=0.0, t0=5.0) == 0.0
    flat = np.ones_like(t)
    # never outside: settled by the record's start, the bound the record gives
    assert settling_time_s(t, flat, 1.0, initial=0.0) == 0.0
    assert settling_time_s(t, flat, 1.0, initial=0.0, t0=-2.0) == pytest.approx(2.0)
    with pytest.raises(ValueError, match='t0 must be finite'):
        settling_time_s(t, y, 1.0, initial=0.0, t0=math.nan)
