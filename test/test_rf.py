"""core.rf: beam power, scans and their estimators, monopulse, RF controller (Ch. 12)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from antenna_pointing.core import rf

DT = 0.02


def test_beam_power_half_power_at_half_beamwidth():
    assert rf.beam_power(0.0, 0.0) == 1.0
    assert rf.beam_power(8.5, 0.0) == pytest.approx(0.5)          # eq 12.18, h = 17
    assert rf.beam_power(3.0, 4.0, p0=2.0) == pytest.approx(2 * math.exp(-rf.MU * 25 / 289))


@pytest.mark.parametrize("kind", rf.SCAN_KINDS)
@pytest.mark.parametrize("sliding", [False, True])
def test_noise_free_scan_recovers_offset_exactly(kind, sliding):
    pat = rf.book_scan(kind)
    est = rf.ScanEstimator(pat, DT, sliding=sliding and kind == "conscan", update_s=5.0)
    s = (0.9, -0.6)
    got = []
    for i in range(int(75 / DT)):
        t = i * DT
        ae, ax = pat.offset(t)
        r = est.push(t, rf.beam_power(s[0] - ae, s[1] - ax))
        if r is not None:
            got.append(r)
    assert got
    for r in got:
        assert r == pytest.approx(s, abs=1e-9)


@pytest.mark.parametrize("kind", rf.SCAN_KINDS)
def test_exact_for_larger_offsets_and_measured_regressor(kind):
    pat = rf.book_scan(kind)
    est = rf.ScanEstimator(pat, DT)
    t = np.arange(est.samples_per_period) * DT
    ae, ax = pat.offset(t)
    ae, ax = 0.8 * ae + 0.3, 0.8 * ax - 0.2      # antenna lags/attenuates the scan, offset centre
    s = (4.0, 3.0)
    assert est.estimate(rf.beam_power(s[0] - ae, s[1] - ax), ae, ax) == pytest.approx(s, abs=1e-9)


def test_linear_estimator_has_first_order_bias_only():
    pat = rf.book_scan("conscan")
    est = rf.ScanEstimator(pat, DT, estimator="linear")
    t = np.arange(3000) * DT
    ae, ax = pat.offset(t)
    s = (0.2, 0.1)
    e = est.estimate(rf.beam_power(s[0] - ae, s[1] - ax), ae, ax)
    assert e == pytest.approx(s, rel=0.05)


def test_conscan_power_follows_eq_12_20():
    r, h, T = 1.55, 17.0, 60.0
    pat = rf.ScanPattern("conscan", r, T)
    t = np.arange(3000) * DT
    ae, ax = pat.offset(t)
    se, sx = 0.3, -0.2
    p = rf.beam_power(se - ae, sx - ax)
    w = 2 * math.pi / T
    pm = 1 - rf.MU / h ** 2 * (r ** 2 + se ** 2 + sx ** 2)                       # eq 12.21
    p_1220 = pm + 2 * rf.MU * r / h ** 2 * (se * np.cos(w * t) + sx * np.sin(w * t))
    assert np.max(np.abs(p - p_1220)) < 1e-3      # first-order expansion, eq 12.19 (2nd-order rest)
    dp = p - p.mean()                              # eq 12.22: the variation is the sinusoid
    assert np.max(np.abs(dp - (p_1220 - p_1220.mean()))) < 0.02 * np.ptp(dp)
    # and the variation is a sinusoid of amplitude g |s| (eq 12.22-12.23)
    g = 2 * rf.MU * r / h ** 2
    assert (p.max() - p.min()) / 2 == pytest.approx(pm * g * math.hypot(se, sx), rel=0.01)
    on_target = rf.beam_power(-ae, -ax)
    assert np.ptp(on_target) < 1e-12              # constant power when on target (Fig. 12.17a)


def test_sliding_window_updates_every_dT_after_first_period():
    pat = rf.ScanPattern("conscan", 1.55, 60.0)
    est = rf.ScanEstimator(pat, DT, sliding=True, update_s=5.0)
    times = [i * DT for i in range(int(90 / DT)) if est.push(i * DT, 1.0) is not None]
    assert times[0] == pytest.approx(60 - DT)
    assert np.diff(times) == pytest.approx(5.0)


@pytest.mark.parametrize("estimator", ["log", "linear"])
def test_sliding_sums_equal_the_window_least_squares(estimator):
    """push() slides the normal-equation sums by one sample (O(1) per estimate, whatever the
    window); each estimate equals estimate() on the same window's samples, through three
    window lengths of noisy, lagging data updated at every sample."""
    pat = rf.ScanPattern("conscan", 1.55, 2.0)
    est = rf.ScanEstimator(pat, DT, sliding=True, update_s=DT, estimator=estimator)
    rng = np.random.default_rng(3)
    n = est.samples_per_period
    rows, worst, count = [], 0.0, 0
    for i in range(3 * n + 7):
        t = i * DT
        ae, ax = pat.offset(t)
        ae, ax = 0.9 * ae + rng.normal(0, 0.05), 0.9 * ax + rng.normal(0, 0.05)
        p = rf.beam_power(0.4 - ae, -0.3 - ax) * (1 + rng.normal(0, 0.05))
        rows.append((p, ae, ax))
        got = est.push(t, p, ae, ax)
        if got is not None:
            w = np.array(rows[-n:])
            ref = est.estimate(w[:, 0], w[:, 1], w[:, 2])
            worst = max(worst, abs(got[0] - ref[0]), abs(got[1] - ref[1]))
            count += 1
    assert count == 2 * n + 8
    assert worst < 1e-10, worst


def test_monopulse_loop_poles_match_eq_12_9():
    for k, T, w0, f0, z in ((0.75, 1.592, 0.69, 0.11, 0.46), (1.0, 0.159, 2.51, 0.40, 1.25)):
        p = rf.monopulse_loop_parameters(k, T)
        assert p["omega0_rad_s"] == pytest.approx(math.sqrt(k / T), rel=1e-9)
        assert p["zeta"] == pytest.approx(1 / (2 * math.sqrt(k * T)), rel=1e-9)
        assert p["omega0_rad_s"] == pytest.approx(w0, rel=0.01)
        assert p["f0_hz"] == pytest.approx(f0, rel=0.03)
        assert p["zeta"] == pytest.approx(z, rel=0.01)


def test_monopulse_delay_and_linear_detector():
    det = rf.MonopulseDetector(DT, noise_mdeg=0.0, delay_s=0.1)
    outs = [det.step(1.0 * i, -1.0 * i)[:2] for i in range(10)]
    assert outs[5] == pytest.approx((0.0, 0.0))
    assert outs[6] == pytest.approx((1.0, -1.0))


def test_nonlinear_detector_small_error_linear_and_saturates():
    det = rf.MonopulseDetector(DT, detector="nonlinear", snr_db=math.inf, null_depth_db=math.inf,
                               noise_mdeg=0.0, delay_s=0.0)
    el, xel = det.measure(0.2, -0.1)
    assert (el, xel) == pytest.approx((0.2, -0.1), rel=1e-3)
    big, _ = det.measure(40.0, 0.0)
    assert big < det.slope_range_mdeg            # saturates (Fig. 12.10)
    det.set_params(calib_phase_deg=30.0)         # calibration phase error rotates the error
    el, xel = det.measure(1.0, 0.0)
    assert (el, xel) == pytest.approx((math.cos(math.pi / 6), math.sin(math.pi / 6)), rel=5e-3)
    det.set_params(null_depth_db=30.0)           # coherent leakage: bias at boresight
    assert det.measure(0.0, 0.0)[0] == pytest.approx(
        10 ** (-1.5) * det.slope_range_mdeg * math.cos(math.pi / 6))


def test_rf_controller_integrates_and_is_bumpless():
    c = rf.RfBeamController(DT, k=0.75)
    for _ in range(50):
        c.step(1.0, -2.0)
    assert (c.el_mdeg, c.xel_mdeg) == pytest.approx((0.75, -1.5))
    c.set_params(k=1.0)
    assert (c.el_mdeg, c.xel_mdeg) == pytest.approx((0.75, -1.5))
    c.update_scan(2.0, 0.0)
    assert (c.el_mdeg, c.xel_mdeg) == pytest.approx((2.0, 0.0))
    c.set_params(enabled=False)
    c.step(5.0, 5.0)
    assert c.el_mdeg == pytest.approx(2.0)


def _simplified_rf_loop_radius(k: float, T_s: float, delay_s: float, dt: float = 0.01) -> float:
    """Spectral radius of the discrete simplified RF loop: the forward-Euler integrator k/s
    (RfBeamController), a measurement delay of delay_s / dt samples and the position loop
    1/(1 + T s) of eq 12.1 (exact ZOH)."""
    d = int(round(delay_s / dt))
    a = math.exp(-dt / T_s)
    n = 2 + d                      # state [c, y, delay line (e_{k-1} ... e_{k-d})]
    M = np.zeros((n, n))
    # e_k = -y_k (target 0); c_{k+1} = c_k + k dt e_{k-d}; y_{k+1} = a y_k + (1 - a) c_k
    M[0, 0] = 1.0
    if d == 0:
        M[0, 1] = -k * dt
    else:
        M[0, 1 + d] = k * dt
        M[2, 1] = -1.0
        for i in range(3, n):
            M[i, i - 1] = 1.0
    M[1, 0], M[1, 1] = 1.0 - a, a
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def test_monopulse_gain_bound_holds_for_any_position_loop():
    """eq 12.1-12.8 with a measurement delay tau: the critical RF gain lies between 1/tau (a
    slow position loop) and pi/(2 tau) (an instant one), so k tau < 1 is stable and
    k tau >= pi/2 unstable whatever the position-loop time constant T; the node refuses the
    latter (rf_gain 40 or monopulse_delay_s 10 swung the correction clamp to clamp)."""
    tau = 0.1
    for T in (0.02, 0.159, 1.592, 30.0):
        # (the discrete integrator and hold add about 1.5 samples to the delay: 0.9, not 1)
        assert _simplified_rf_loop_radius(0.9 / tau, T, tau, dt=0.002) < 1.0, T
        assert _simplified_rf_loop_radius(1.02 * math.pi / (2 * tau), T, tau) > 1.0, T
    assert rf.monopulse_gain_reason(0.75, 0.1) is None
    assert rf.monopulse_gain_reason(15.0, 0.1) is None          # below pi/2 / tau = 15.7
    assert 'pi/2' in rf.monopulse_gain_reason(40.0, 0.1)
    assert 'below 0.157' in rf.monopulse_gain_reason(0.75, 10.0)
    assert rf.monopulse_gain_reason(40.0, 0.0) is None          # no delay: k dt < 1 rules


def test_rf_controller_opens_an_unstable_loop_and_rearms():
    """An unstable loop (k 15 with a 0.1-s delay over the LQG-like T 0.159 s: critical 10.9)
    swings the correction clamp to clamp; at the third swing the controller opens the loop and
    holds the correction at 0 until rearm(). A target that moves from one clamp to the other
    once (a legitimate -100 -> +100 mdeg move) does not trip it."""
    from collections import deque

    def run(c, target, seconds, T=0.159, delay=0.1):
        line, y = deque([0.0] * int(round(delay / c.dt_s))), 0.0
        for _ in range(int(seconds / c.dt_s)):
            line.append(target - y)
            el, _ = c.step(line.popleft(), 0.0)
            y += c.dt_s * (el - y) / T
        return y
    c = rf.RfBeamController(0.02, k=15.0)
    run(c, 5.0, 30.0)
    assert c.tripped and 'EL correction swung' in c.tripped
    assert (c.el_mdeg, c.xel_mdeg) == (0.0, 0.0)
    assert c.step(10.0, 10.0) == (0.0, 0.0)                     # held open
    c.set_params(k=0.75)
    c.rearm()
    assert abs(run(c, 5.0, 30.0) - 5.0) < 1e-3 and c.tripped is None
    ok = rf.RfBeamController(0.02, k=0.75, max_correction_mdeg=100.0)
    run(ok, -150.0, 60.0)
    assert ok.el_mdeg == -100.0
    run(ok, 150.0, 60.0)
    assert ok.el_mdeg == 100.0 and ok.tripped is None


def test_receiver_noise_from_snr_and_seeded():
    a = rf.RfReceiver(snr_db=20.0, seed=3)
    b = rf.RfReceiver(snr_db=20.0, seed=3)
    pa = a.power(np.zeros(20000), np.zeros(20000))
    assert np.std(pa) == pytest.approx(0.1, rel=0.03)
    assert np.array_equal(pa, b.power(np.zeros(20000), np.zeros(20000)))
    spin = rf.RfReceiver(spin_amplitude=0.1, spin_frequency_hz=0.5)
    assert spin.power(0.0, 0.0, 0.5) == pytest.approx(1.1)


@pytest.mark.parametrize("obj, change, word", [
    (lambda: rf.ScanEstimator(rf.book_scan("conscan")), {"beamwidth_mdeg": 1.0}, "beamwidth"),
    (lambda: rf.ScanPattern(), {"period_s": -60.0}, "period_s"),
    (lambda: rf.ScanPattern(), {"radius_mdeg": math.nan}, "radius_mdeg"),
    (lambda: rf.ScanPattern("lissajous"), {"n": 4}, "n != m"),
    (lambda: rf.RfReceiver(), {"snr_db": math.nan}, "snr_db"),
    (lambda: rf.RfReceiver(), {"bogus": 1}, "unknown"),
    (lambda: rf.MonopulseDetector(), {"delay_s": -0.1}, "delay_s"),
    (lambda: rf.MonopulseDetector(), {"calib_phase_deg": 95.0}, "calib_phase_deg"),
    (lambda: rf.RfBeamController(), {"k": math.nan}, "k"),
    (lambda: rf.RfBeamController(), {"k": -1.0}, "k"),
])
def test_validate_rejects_with_reason_and_keeps_state(obj, change, word):
    o = obj()
    before = o.params()
    reason = o.validate(change)
    assert reason and word in reason
    with pytest.raises(ValueError):
        o.set_params(**change)
    assert o.params() == before


def test_scan_radius_must_be_below_beamwidth():
    est = rf.ScanEstimator(rf.book_scan("conscan"))
    with pytest.raises(ValueError, match="beamwidth"):
        est.set_pattern(radius_mdeg=17.0)
    assert est.pattern.radius_mdeg == 1.55
    with pytest.raises(ValueError, match="beamwidth"):
        rf.ScanEstimator(rf.ScanPattern("conscan", 20.0))


def _node_params(**over):
    from antenna_pointing.nodes.rf_sensor import ALL_PARAMS
    return {**{s.name: s.default for s in ALL_PARAMS}, **over}


def test_node_checks_scan_constraints_of_the_mode_in_use_only():
    """A sliding-window constraint (update_s <= period) does not block conscan; a switch into
    sliding checks it then and is refused with the reason."""
    from antenna_pointing.nodes.rf_sensor import validate_all
    dt = 0.02
    # conscan with a period below sliding_update_s (5 s): a valid conscan (start and change)
    for period in (2.0, 1.0):
        v = _node_params(mode='conscan', scan_period_s=period)
        assert validate_all(v, dt) is None
        assert validate_all(v, dt, {'scan_period_s': period}) is None
    # a scan faster than max_scan_frequency_hz (1 Hz): refused, the antenna would not follow
    # it as a rigid body; a stiffer antenna may raise the limit
    r = validate_all(_node_params(mode='conscan', scan_period_s=0.5), dt, {'scan_period_s': 0.5})
    assert r and 'max_frequency_hz' in r and 'rigid' in r, r
    assert validate_all(_node_params(mode='conscan', scan_period_s=0.5, max_scan_frequency_hz=2.0),
                        dt, {'scan_period_s': 0.5}) is None
    r = validate_all(_node_params(mode='lissajous', scan_period_s=3.0), dt, {'mode': 'lissajous'})
    assert r and '1.33-Hz' in r, r                      # harmonic 4 of a 3-s period
    # ... and in the modes that use no scan at all
    assert validate_all(_node_params(mode='monopulse', scan_period_s=0.16), dt,
                        {'scan_period_s': 0.16}) is None
    # switching into sliding with it: refused, with sliding's reason
    r = validate_all(_node_params(mode='sliding', scan_period_s=2.0), dt, {'mode': 'sliding'})
    assert r and 'mode sliding' in r and 'update_s' in r
    # switching into lissajous (3, 4 harmonics: 32 samples) with 8 samples per period: refused
    r = validate_all(_node_params(mode='lissajous', scan_period_s=0.16), dt, {'mode': 'lissajous'})
    assert r and 'too short' in r
    # a shared parameter is not refused for a scan not in use; switching to it then is
    v = _node_params(mode='monopulse', beamwidth_mdeg=1.0)
    assert validate_all(v, dt, {'beamwidth_mdeg': 1.0}) is None
    r = validate_all({**v, 'mode': 'conscan'}, dt, {'mode': 'conscan'})
    assert r and 'beamwidth' in r
    # a parameter only one inactive scan uses is checked against that scan at once
    r = validate_all(_node_params(mode='monopulse', lissajous_n=2, lissajous_m=2), dt,
                     {'lissajous_n': 2, 'lissajous_m': 2})
    assert r and 'n != m' in r
    r = validate_all(_node_params(mode='conscan', sliding_update_s=10.0, scan_period_s=2.0), dt,
                     {'sliding_update_s': 10.0})
    assert r and 'update_s' in r
    assert validate_all(_node_params(mode='conscan', sliding_update_s=1.0, scan_period_s=2.0),
                        dt, {'sliding_update_s': 1.0}) is None


def test_node_declares_command_timeout():
    from antenna_pointing.nodes.rf_sensor import ALL_PARAMS
    spec = {s.name: s for s in ALL_PARAMS}['command_timeout_s']
    assert spec.default == 0.5 and spec.min > 0 and spec.description


def test_no_scan_estimate_with_the_target_outside_the_beam():
    """A scan window whose mean power is below 0.1 p0 (the target ~0.9 beamwidths off or more:
    the antenna still acquiring) gives no estimate: its fit drove the correction to the clamp
    in real time. The next window on the target estimates again, exactly."""
    pat = rf.book_scan("conscan", period_s=2.0)
    est = rf.ScanEstimator(pat, DT)
    got = []
    for i in range(int(6.0 / DT)):
        t = i * DT
        ae, ax = pat.offset(t)
        s = (40.0, -30.0) if t < 4.0 else (0.9, -0.6)       # 50 mdeg off, then on target
        got.append(est.push(t, rf.beam_power(s[0] - ae, s[1] - ax), ae, ax))
    ests = [g for g in got if g is not None]
    assert est.rejected == 2 and est.last_mean_power > 0.9
    assert len(ests) == 1 and ests[0] == pytest.approx((0.9, -0.6), abs=1e-9)


def test_no_scan_estimate_when_the_antenna_does_not_move():
    """Measured offsets with no spread (the antenna stopped): eq 12.28 is singular, or nearly,
    and its estimate is not a measurement. No estimate, no exception, the reason given."""
    pat = rf.book_scan("conscan", period_s=2.0)
    est = rf.ScanEstimator(pat, DT)
    n = int(2.0 / DT)
    for still in (0.0, 0.1):                       # no motion; a tenth of the radius
        got = []
        for i in range(n):
            ae, ax = (still * x for x in pat.offset(i * DT))
            got.append(est.push(i * DT, rf.beam_power(2.0 - ae, -1.5 - ax), ae, ax))
        assert all(g is None for g in got)
        assert 'did not follow the scan' in est.last_reject_reason
    assert est.rejected == 2 and est.estimates == 0
    for i in range(n):                             # the whole radius: an exact estimate
        ae, ax = pat.offset(i * DT)
        e = est.push(i * DT, rf.beam_power(2.0 - ae, -1.5 - ax), ae, ax)
    assert e == pytest.approx((2.0, -1.5), abs=1e-9) and est.last_reject_reason is None


def test_log_estimator_power_floor_at_low_snr():
    """A noise sample near zero or below entered the log estimator at 1e-6 (ln = -13.8): at
    0 dB SNR the estimates scattered by 4.7 mdeg. At the 0.05 p0 floor they scatter less than
    the 1.55-mdeg scan radius, and at 40 dB the floor changes nothing."""
    pat = rf.book_scan("conscan")
    t = np.arange(3000) * DT
    ae, ax = pat.offset(t)
    for snr, bound in ((0.0, 1.5), (40.0, 0.02)):
        est = rf.ScanEstimator(pat, DT)
        rx = rf.RfReceiver(snr_db=snr, seed=1)
        e = np.array([est.estimate(rx.power(2 - ae, -1.5 - ax, t), ae, ax) for _ in range(100)])
        assert np.std(e[:, 0]) < bound, (snr, np.std(e[:, 0]))


def test_a_lower_correction_clamp_holds_at_once():
    """max_correction_mdeg lowered at runtime clamps the correction from the next sample (it
    waited for the next estimate: up to a scan period, or for ever with the loop open), and is
    not counted as a swing towards the trip."""
    c = rf.RfBeamController(DT, scan_gain=1.0)
    c.update_scan(4.0, -3.0, period_s=2.0)
    c.set_params(max_correction_mdeg=1.0)
    assert (c.el_mdeg, c.xel_mdeg) == (1.0, -1.0)
    assert c.tripped is None and c._rails == {"el": [], "xel": []}


def test_a_scan_that_reaches_outside_the_beam_is_refused():
    """The radius was held below the beamwidth, but a Lissajous reaches sqrt 2 r from its
    centre and a rosette 2 r: a rosette of r = 12 in a 17-mdeg beam estimated a (3, -2) mdeg
    offset as (0.63, -0.41), its weak samples clipped at the floor (audit of 2026-12-23).
    Now refused with the reach named; just inside it is taken (Lissajous, rosette: their mean
    power there is 0.3-0.4; a conscan just inside is below the power gate, audit helper-162)."""
    est = rf.ScanEstimator(rf.book_scan("conscan"), 0.02)
    h = est.params()["beamwidth_mdeg"]
    for kind, reach in (("conscan", 1.0), ("lissajous", math.sqrt(2.0)), ("rosette", 2.0)):
        pat = rf.book_scan(kind).params()
        over = est.check_pattern(dict(pat, radius_mdeg=1.01 * h / reach))
        assert over and f"the {kind} reaches" in over, over
        inside = est.check_pattern(dict(pat, radius_mdeg=0.99 * h / reach))
        if kind == "conscan":
            assert inside and "itself leaves the beam" in inside, inside
        else:
            assert inside is None, inside


def test_xel_keeps_its_sign_over_the_top():
    """cos(el) held at 0.05 in magnitude near the zenith: above 92.9 deg it returned +0.05
    where cos(el) is negative, the XEL sign flipped (audit of 2026-12-23)."""
    from antenna_pointing.core.wrap import clamped_cos_el
    assert clamped_cos_el(0.0) == pytest.approx(1.0)
    assert clamped_cos_el(89.9) == 0.05 and clamped_cos_el(90.1) == -0.05
    assert clamped_cos_el(120.0) == pytest.approx(-0.5)


def _noisy_scan_estimates(kind: str, radius_mdeg: float, snr_db: float, seeds: int,
                          s=(0.3, -0.2), **est_kw):
    """Estimates and their eq 12.28 sigmas of one 60-s window per seed (receiver noise)."""
    out, sig = [], []
    for seed in range(seeds):
        pat = rf.book_scan(kind)
        pat.set_params(radius_mdeg=radius_mdeg)
        est = rf.ScanEstimator(pat, DT, **est_kw)
        rx = rf.RfReceiver(snr_db=snr_db, seed=seed)
        r = None
        for i in range(int(60 / DT)):
            t = i * DT
            ae, ax = pat.offset(t)
            r = est.push(t, rx.power(s[0] - ae, s[1] - ax, t), ae, ax) or r
        out.append(r)
        sig.append(est.last_sigma_mdeg)
    return out, np.array(sig), est


@pytest.mark.parametrize("kind,estimator", [("conscan", "log"), ("lissajous", "linear"),
                                            ("rosette", "log")])
def test_estimate_sigma_from_the_residuals_matches_the_scatter(kind, estimator):
    """eq 12.28's covariance sigma^2 (K^T K)^-1, sigma^2 from the window's residuals, predicts
    the estimates' scatter over receiver-noise seeds (10 % power noise, Table 12.5)."""
    est, sig, _ = _noisy_scan_estimates(kind, rf.book_scan(kind).radius_mdeg, 20.0, 30,
                                        estimator=estimator)
    scatter = np.array(est).std(axis=0)
    assert sig.mean(axis=0) == pytest.approx(scatter, rel=0.35), (sig.mean(axis=0), scatter)
    assert 0.05 < sig.mean() < 0.15


def test_a_noisy_estimate_is_rejected_by_its_uncertainty():
    """A 0.1-mdeg conscan at 20 dB SNR: the estimates scatter by ~1.4 mdeg, all inside the
    beam, and each stepped the correction on noise; above max_sigma_mdeg none is made."""
    est, sig, e = _noisy_scan_estimates("conscan", 0.1, 20.0, 3)
    assert est == [None] * 3 and e.rejected == 1 and e.estimates == 0
    assert "uncertainty" in e.last_reject_reason and (sig > 1.0).all()
    est, sig, e = _noisy_scan_estimates("conscan", 0.1, 20.0, 3, max_sigma_mdeg=5.0)
    assert None not in est and e.estimates == 1


def test_a_non_finite_sample_is_dropped_not_summed():
    """One NaN power in a sliding conscan (10-s window, 1-s updates): it entered the running
    sums and every estimate for about two windows was rejected as noise."""
    pat = rf.ScanPattern("conscan", 1.55, 10.0)
    est = rf.ScanEstimator(pat, DT, sliding=True, update_s=1.0)
    got = []
    for i in range(int(40 / DT)):
        t = i * DT
        ae, ax = pat.offset(t)
        p = math.nan if i == int(10.2 / DT) else rf.beam_power(0.5 - ae, -0.3 - ax)
        r = est.push(t, p)
        if r is not None:
            got.append(r)
    assert est.rejected == 0 and est.dropped_nonfinite == 1
    assert len(got) >= 29
    assert np.allclose(got, [(0.5, -0.3)] * len(got), atol=1e-9)


@pytest.mark.parametrize("detector", ["linear", "nonlinear"])
def test_monopulse_out_of_lock_in_a_slew_holds_the_correction(detector):
    """Slews with a 300-mdeg lag, 5 s each in alternating directions (on/off nodding): the
    linear detector measured the lag as it stood, ran the integrator to its 100-mdeg clamp
    (5.7 s to unwind after each slew) and tripped the loop as unstable after 4 slews. Both
    detectors are out of lock beyond the sum channel's null leakage (1.58 beamwidths)."""
    mono = rf.MonopulseDetector(DT, detector=detector, noise_mdeg=0.0, snr_db=math.inf)
    rfc = rf.RfBeamController(DT, k=0.75)
    peak = 0.0
    for n in range(4):
        sign = 1 if n % 2 == 0 else -1
        for i in range(int(20 / DT)):
            t = i * DT
            lag = 300.0 * min(t / 0.5, 1.0, max(0.0, (5.5 - t) / 0.5))
            m_el, m_xel, _ = mono.step(sign * lag - rfc.el_mdeg, 0.0)   # target - beam
            c = rfc.step(m_el, m_xel)
            peak = max(peak, abs(c[0]))
    assert rfc.tripped is None
    assert peak < 3.0, peak
    assert math.isnan(mono.measure(300.0, 0.0)[0])
    assert math.isfinite(mono.measure(20.0, 0.0)[0])               # in lock inside 1.58 h


def test_out_of_lock_for_the_timeout_returns_the_correction_to_zero():
    """A held correction that put the beam out of the lock range (or was held through a slew
    onto another target) kept it out for good; after lock_timeout_s out of lock it returns to
    0 (the predicts), once, and says what it dropped."""
    c = rf.RfBeamController(DT, k=1.0, lock_timeout_s=2.0)
    for _ in range(100):
        c.step(10.0, -5.0)
    held = (c.el_mdeg, c.xel_mdeg)
    assert held == pytest.approx((20.0, -10.0))
    for _ in range(99):
        assert c.step(math.nan, math.nan) == held
    assert c.released is None
    assert c.step(math.nan, math.nan) == (0.0, 0.0)
    assert c.lock_resets == 1 and c.released == pytest.approx(held) and c.released is None
    for _ in range(200):
        c.step(math.nan, math.nan)
    assert c.lock_resets == 1 and c.tripped is None


def test_mono_lock_radius_is_where_the_detector_loses_lock():
    m = rf.MonopulseDetector(DT, noise_mdeg=0.0)
    r = m.lock_radius_mdeg
    assert r == pytest.approx(1.58 * 17.0, rel=0.01)
    assert math.isfinite(m.measure(0.99 * r, 0.0)[0]) and math.isnan(m.measure(1.01 * r, 0.0)[0])


def _first_order_rf_loop(target, k=0.75, T_s=1.4, duration_s=600.0, **det):
    """The simplified RF loop of eq 12.1-12.8 (position loop 1/(1 + T s)) with the monopulse
    detector: (time of the trip or None, lock resets)."""
    mono = rf.MonopulseDetector(DT, **det)
    c = rf.RfBeamController(DT, k=k)
    beam, trip = 0.0, None
    for i in range(int(duration_s / DT)):
        m, _, p = mono.step(target(i * DT) - beam, 0.0)
        ce, _ = c.step(m, 0.0, p)
        beam += DT / T_s * (ce - beam)
        if c.tripped and trip is None:
            trip = i * DT
    return trip, c.lock_resets


def _ramps(rate_mdeg_s, top_mdeg=60.0, every_s=40.0):
    """A slew lag: out at `rate` to `top`, held, back, every `every_s`."""
    def f(t):
        u = t % every_s
        return min(rate_mdeg_s * u, top_mdeg, max(0.0, rate_mdeg_s * (every_s - 5.0 - u)))
    return f


def test_the_trip_counts_lock_losses_from_the_target_not_large_corrections():
    """Three reviews: rails at the lock radius tripped stable loops (a target moving +-30 mdeg
    over 2 minutes at 200 s, one stepping +-20 mdeg every 30 s at 104 s), counting lock
    losses the correction drove tripped a loop chasing a 15-mdeg/s slew lag at 48 s, and
    rules on the measured error tripped on detector noise. Five lock losses from the target
    within a minute open the loop: an unstable gain does it within seconds; steps, ramps and
    noise at 12 dB-Hz do not."""
    assert _first_order_rf_loop(lambda t: 30.0 * math.sin(2 * math.pi * t / 120.0),
                                noise_mdeg=1.0)[0] is None
    trip, resets = _first_order_rf_loop(lambda t: 20.0 if int(t // 30) % 2 == 0 else -20.0,
                                        noise_mdeg=1.0)
    assert trip is None and resets >= 15     # each 40-mdeg step leaves the lock range
    assert _first_order_rf_loop(lambda t: 5.0, detector="nonlinear", noise_mdeg=0.0,
                                snr_db=12.0, duration_s=300.0)[0] is None
    for rate, k, T in ((15.0, 0.75, 1.4), (25.0, 1.0, 0.8)):
        trip, resets = _first_order_rf_loop(_ramps(rate), k=k, T_s=T, duration_s=300.0,
                                            noise_mdeg=1.0)
        assert trip is None, (rate, trip)
    trip, _ = _first_order_rf_loop(lambda t: 5.0, k=12.0, T_s=0.2, duration_s=60.0,
                                   noise_mdeg=1.0)
    assert trip is not None and trip < 30.0


def test_null_depth_zero_is_refused_and_the_gate_change_keeps_the_window():
    with pytest.raises(ValueError, match="null_depth_db must be > 0"):
        rf.MonopulseDetector(DT, null_depth_db=0.0)
    pat = rf.book_scan("conscan")
    est = rf.ScanEstimator(pat, DT)
    for i in range(100):
        est.push(i * DT, 1.0)
    est.set_params(max_sigma_mdeg=0.5)
    assert est._count == 100
    est.set_params(estimator="linear")
    assert est._count == 0


# ---------------------------------------------------------------- an oscillation in lock
def test_limit_cycle_monitor_separates_a_slow_oscillation_from_detector_noise():
    """core.rf.LimitCycleMonitor: 15-mdeg white detector noise (12 dB-Hz) is not an
    oscillation; a 5-mdeg, 0.3-Hz swing under 1-mdeg noise is, after two 10-s blocks; an
    acquisition transient fills one block only; out of lock (NaN) gives no value."""
    from antenna_pointing.core.rf import LimitCycleMonitor
    rng = np.random.default_rng(0)
    dt = 0.02
    t = np.arange(0.0, 60.0, dt)
    cases = {
        "noise": (15.0 * rng.standard_normal(t.size), 15.0 * rng.standard_normal(t.size)),
        "cycle": (5.0 * np.sin(2 * np.pi * 0.3 * t) + rng.standard_normal(t.size),
                  5.0 * np.cos(2 * np.pi * 0.3 * t) + rng.standard_normal(t.size)),
        "acquisition": (20.0 * np.exp(-t / 1.5) + rng.standard_normal(t.size),
                        rng.standard_normal(t.size)),
    }
    flags = {}
    for name, (el, xel) in cases.items():
        mon = LimitCycleMonitor(dt)
        blocks, flag = [], []
        for a, b in zip(el, xel):
            v = mon.push(a, b)
            if v is not None:
                blocks.append(v)
                flag.append(mon.oscillating(3.4))
        assert len(blocks) == 6, name
        flags[name] = flag
        if name == "noise":
            assert max(blocks) < 3.0, blocks          # (the threshold: 3.4)
        if name == "cycle":
            assert min(blocks) == pytest.approx(5.0, rel=0.1), blocks   # 2 axes x 5/sqrt 2
    assert flags["cycle"] == [False] + [True] * 5
    assert not any(flags["noise"]) and not any(flags["acquisition"])
    mon = LimitCycleMonitor(dt)
    for _ in range(2000):
        assert mon.push(math.nan, math.nan) is None
    assert mon.slow_rms_mdeg is None and not mon.oscillating(0.1)
    assert not mon.oscillating(0.0)                 # 0: off


def test_the_book_pi_above_its_critical_gain_is_seen_oscillating_in_lock():
    """rf_gain 8 over the book PI (critical 7.86, Table 12.2) grows without tripping (each
    lock loss ends in a lock reset: RfBeamController's doc); a 40-deg calibration phase error
    holds a limit cycle at k 0.75. The monitor flags both within 20 s and not the nominal
    loop (0.75) or the 25 km/h gusts."""
    from antenna_pointing.core.rf import LimitCycleMonitor
    from antenna_pointing.core.scenarios_rf import WIND_25_KMH_M_S, simulate_rf_loop
    runs = {"k8": dict(k=8.0), "phase40": dict(k=0.75, detector={
                "detector": "nonlinear", "calib_phase_deg": 40.0}),
            "nominal": dict(k=0.75), "wind": dict(k=0.75, wind_m_s=WIND_25_KMH_M_S)}
    for name, kw in runs.items():
        r = simulate_rf_loop("pi", duration_s=40.0, target_offset_mdeg=(5.0, -3.0), **kw)
        mon = LimitCycleMonitor(0.02)
        flag = []
        for a, b in zip(r["meas_el"], r["meas_xel"]):
            if mon.push(a, b) is not None:
                flag.append(mon.oscillating(0.2 * 17.0))
        assert flag == ([False, True, True, True] if name in ("k8", "phase40")
                        else [False] * 4), (name, flag)


def test_monopulse_integrator_is_held_while_the_antenna_does_not_follow():
    """Audit helper-86: an antenna that did not carry out the correction (a soft limit, a held
    position loop) with the beam in lock ran the integrator to the 100-mdeg clamp; when it
    followed again the beam was 95 mdeg off and out of lock. Given the achieved offset, the
    integrator is held (not_following), also with the antenna buffeted (review helper-88: the
    rule on the spans of the raw offsets failed in 25 km/h wind), within follow_limit_mdeg of
    the antenna in any case, and runs on once the antenna follows."""
    dt = 0.02
    rng = np.random.default_rng(0)
    for jitter in (0.0, 2.0):                       # the antenna still, or buffeted (mdeg)
        c = rf.RfBeamController(dt, k=0.75)
        for i in range(int(30 / dt)):               # 5-mdeg EL error, the antenna at ~0
            a = jitter * rng.standard_normal(2)
            c.step(5.0, 0.0, achieved=(a[0], a[1]))
            if i == int(1.0 / dt):
                assert not c.not_following          # (the limit not reached yet)
        assert c.not_following, jitter
        assert abs(c.el_mdeg) <= 1.25 * 17.0 + 3 * jitter + 1e-9, (jitter, c.el_mdeg)
        a = c.el_mdeg
        for _ in range(int(10 / dt)):               # the antenna follows: error 5 - c
            c.step(5.0 - a, 0.0, achieved=(a, 0.0))
            a = c.el_mdeg
        assert not c.not_following and c.el_mdeg == pytest.approx(5.0, abs=0.01)
    # the backstop alone (an antenna that moves, a lot, but not with the correction)
    c = rf.RfBeamController(dt, k=0.75)
    for i in range(int(30 / dt)):
        c.step(5.0, 0.0, achieved=(10.0 * math.sin(2 * math.pi * 0.5 * i * dt), 0.0))
    assert not c.not_following and c.el_mdeg <= 1.25 * 17.0 + 10.0 + 1e-9
    # a correction already beyond the limit (a slew moved the antenna) is not pulled to it
    c = rf.RfBeamController(dt, k=0.75)
    c.step(4.0, 0.0, achieved=(0.0, 0.0))
    before = c.el_mdeg
    c.step(4.0, 0.0, achieved=(-500.0, 0.0))        # widening: not taken
    assert c.el_mdeg == pytest.approx(before, abs=1e-12)
    c.step(-4.0, 0.0, achieved=(-500.0, 0.0))       # narrowing: taken
    assert c.el_mdeg == pytest.approx(before - 0.75 * dt * 4.0, abs=1e-12)
    # without `achieved`, the clamp is the only limit
    c2 = rf.RfBeamController(dt, k=0.75)
    for _ in range(int(30 / dt)):
        c2.step(5.0, 0.0)
    assert c2.el_mdeg == 100.0 and not c2.not_following


def test_a_non_finite_scan_estimate_is_not_taken():
    """Audit helper-86: update_scan took a NaN estimate and the correction stayed NaN."""
    c = rf.RfBeamController(0.02, k=0.75)
    c.update_scan(1.0, 2.0)
    assert c.update_scan(math.nan, 0.0) == (1.0, 2.0)
    assert c.update_scan(0.0, math.inf) == (1.0, 2.0)
    assert c.step(0.5, 0.0)[0] == pytest.approx(1.0 + 0.75 * 0.02 * 0.5)


def test_an_snr_whose_noise_would_overflow_is_refused():
    """Audit helper-86: snr_db -7000 was taken and the first power() raised OverflowError."""
    with pytest.raises(ValueError, match="snr_db must be a number of dB >= -100"):
        rf.RfReceiver(snr_db=-7000.0)
    r = rf.RfReceiver(snr_db=-100.0, seed=1)
    assert math.isfinite(r.power(0.0, 0.0))


def test_a_period_changed_on_the_estimators_pattern_starts_a_new_window():
    """Audit helper-86: est.pattern.set_params(period_s=...) left the ring of the old period:
    IndexError at the next samples. Now a new window of the new length, and its estimate."""
    pat = rf.ScanPattern("conscan", 1.55, 2.0)
    est = rf.ScanEstimator(pat, 0.02)
    for i in range(60):
        est.push(i * 0.02, 1.0)
    est.pattern.set_params(period_s=4.0)
    r = rf.RfReceiver(seed=0)
    got = None
    for i in range(200):
        t = i * 0.02
        a = est.pattern.offset(t)
        got = est.push(t, r.power(0.5 - a[0], -0.3 - a[1]), *a) or got
    assert got is not None and got == pytest.approx((0.5, -0.3), abs=1e-6)
    # a period the estimator refuses (review helper-88: taken, and estimated from): windows
    # rejected with the reason, until a good one is set
    est.pattern.set_params(period_s=0.06)
    assert all(est.push(i * 0.02, 1.0) is None for i in range(30))
    assert "too short" in est.last_reject_reason and est.rejected >= 1
    est.set_pattern(period_s=2.0)
    assert any(est.push(i * 0.02, r.power(0.5 - a[0], -0.3 - a[1]), *a) is not None
               for i in range(150) for a in [est.pattern.offset(i * 0.02)])


def test_the_antenna_blown_past_a_small_correction_is_no_rail_of_the_trip():
    """Review helper-91: a cut at the lag limit counted as a rail of the instability trip; in
    19 m/s wind the antenna is blown past a small correction, one side then the other, and
    four such cuts in half an hour opened a stable loop. A cut counts only with the
    correction itself out on that side; and for 3 s after an axis's command jumped
    (command_jumped) its anti-windup is off (nods of 30-100 mdeg tripped a PI loop without
    the CPP)."""
    dt = 0.02
    c = rf.RfBeamController(dt, k=0.75)
    for i in range(int(600 / dt)):
        a = 25.0 * math.sin(2 * math.pi * i * dt / 60.0)       # the antenna blown +-25 mdeg
        c.step(-0.2 * a, 0.0, achieved=(a, 0.0))
    assert c.tripped is None
    n = rf.RfBeamController(dt, k=0.75)
    for i in range(int(120 / dt)):                          # square-wave nods of 60 mdeg
        a = 60.0 if (i * dt) % 20.0 < 10.0 else -60.0
        if (i * dt) % 10.0 < dt / 2:                     # the nod: the command jumped
            n.command_jumped(el=True, xel=False)
        n.step(0.5, 0.0, achieved=(a * math.exp(-((i * dt) % 10.0)), 0.0))
    assert n.tripped is None and not n.not_following


def test_the_anti_windup_holds_through_a_fast_pass_and_a_jump_of_the_other_axis():
    """Review helper-93: rf_sensor calls forget_target at every tick while the command moves
    fast; when that switched the anti-windup off, EL stuck at a soft limit through a LEO pass
    wound up to the 100-mdeg clamp. forget_target is the lock-loss bookkeeping only now, and
    command_jumped switches off the axes that jumped, not the other."""
    dt = 0.02
    c = rf.RfBeamController(dt, k=0.75)
    for i in range(int(30 / dt)):
        c.forget_target()                            # the command moving fast all along
        if i % 500 == 0:
            c.command_jumped(el=False, xel=True)     # and XEL nods
        c.step(5.0, 0.0, achieved=(0.0, 0.0))        # EL stuck
    assert c.el_mdeg <= 1.25 * 17.0 + 1e-9 and c.not_following


def test_each_axis_keeps_its_own_follow_history_and_a_lock_loss_keeps_the_mean():
    """Review helper-94: one shared history refilled as the jump window ended (the position
    loop's transient after a nod was judged, false holds); the rails' 30-s mean started over
    at every lock loss (100-mdeg nods then counted cuts on both sides and tripped a stable
    PI); a scan update or a new mode starts it over."""
    dt = 0.02
    c = rf.RfBeamController(dt, k=0.75)
    for _ in range(200):
        c.step(1.0, 1.0, achieved=(0.0, 0.0))
    c.command_jumped(el=True, xel=False)
    for _ in range(100):                           # 2 s into EL's 3-s window
        c.step(1.0, 1.0, achieved=(0.0, 0.0))
    assert len(c._follow[0]) == 0 and len(c._follow[1]) == c._follow[1].maxlen
    mean = list(c._c_mean)
    c.step(math.nan, math.nan)                     # the lock lost
    assert c._c_mean == mean
    c.update_scan(0.5, 0.5)
    assert c._c_mean == [None, None]


def test_a_stuck_axis_nodded_stays_within_the_limit():
    """Review helper-95: in an axis's jump window the backstop was off too; a stuck axis whose
    own command nodded every 10 s wound up 10-35 mdeg a nod, to 72-91 mdeg. The limit stays
    in the window (its cuts are no rails there)."""
    dt = 0.02
    c = rf.RfBeamController(dt, k=0.75)
    for i in range(int(60 / dt)):
        if i % 500 == 0:
            c.command_jumped(el=True, xel=False)
        c.step(5.0, 0.0, achieved=(0.0, 0.0))
    assert c.el_mdeg <= 1.25 * 17.0 + 1e-9 and c.tripped is None


def test_a_restarted_delay_line_reports_no_measurement_until_one_comes_through():
    """Audit helper-122: a new or reset delay line was filled with a zero error, so for 0.1 s
    the detector reported a valid measurement on the target even out of lock, and the RF
    controller took it for lock (then lost it). Now the fill is NaN (no measurement,
    ``filling``): the controller holds, is not in lock and counts no lock loss."""
    det = rf.MonopulseDetector(DT, noise_mdeg=0.0, delay_s=0.1)
    rfc = rf.RfBeamController(DT, k=0.75)
    d = det.delay_samples
    assert d == 5
    for start in range(2):                       # a new line, then one reset mid-run
        if start:
            for _ in range(20):
                det.step(2.0, 1.0)
            rfc.reset_lock_timer()
            det.reset()
        outs, locked, fills = [], [], []
        for i in range(d + 3):
            el, xel, _ = det.step(40.0, 0.0)     # out of lock (27 mdeg range) all along
            outs.append((el, xel))
            fills.append(getattr(det, "filling", None))
            rfc.step(el, xel, 0.0)
            locked.append(rfc._locked)
        assert all(math.isnan(el) and math.isnan(xel) for el, xel in outs)
        assert fills == [True] * d + [False] * 3
        assert not any(locked) and rfc._losses == []
    det.reset()                                  # in lock: the first real one comes after d
    outs = [det.step(3.0, -1.0)[:2] for _ in range(d + 1)]
    assert all(math.isnan(o[0]) for o in outs[:d]) and outs[d] == pytest.approx((3.0, -1.0))
    assert not det.filling
    det.set_params(delay_s=0.2)                  # a new delay: refilled with the latest one
    assert [det.step(0.5, 0.5)[:2] for _ in range(10)] == [pytest.approx((3.0, -1.0))] * 10
    assert not det.filling
    none = rf.MonopulseDetector(DT, noise_mdeg=0.0, delay_s=0.0)
    assert none.step(1.0, 2.0)[:2] == (1.0, 2.0) and not none.filling


# -- audit helper-162 ----------------------------------------------------------------------------
def _peak_db(h: float, s: float) -> float:
    """The null depth (dB) at which the leak equals the difference pattern's peak, from a
    dense grid of ``g tanh(theta/s)`` (independent of the detector's bisection)."""
    th = np.linspace(0.0, 3.0 * h, 300001)
    peak = np.max(np.exp(-rf.MU * th ** 2 / (2 * h * h)) * np.tanh(th / s))
    return -20.0 * math.log10(float(peak))


@pytest.mark.parametrize("h, slope", [(17.0, None), (17.0, 6.0), (40.0, None)])
def test_a_null_depth_that_leaves_the_detector_without_a_zero_is_refused(h, slope):
    """Audit helper-162, F1: below ~7.44 dB (default values) the real leak exceeds the
    difference pattern everywhere, the EL output never crosses zero in the lock range and the
    loop pushed the beam out of lock and back, for good. Refused, from the actual beamwidth and
    slope range; the linear detector (no leak in its output) is not affected."""
    s = rf.MonopulseDetector.slope_range_for(h) if slope is None else slope
    lim = _peak_db(h, s)
    kw = dict(detector="nonlinear", beamwidth_mdeg=h, slope_range_mdeg=s, snr_db=math.inf,
              noise_mdeg=0.0, delay_s=0.0)
    with pytest.raises(ValueError, match="no zero"):
        rf.MonopulseDetector(DT, null_depth_db=lim - 0.02, **kw)
    det = rf.MonopulseDetector(DT, null_depth_db=lim + 0.02, **kw)
    assert det.validate({"null_depth_db": lim - 0.02}) is not None
    # just above the limit the detector has a zero: its output crosses 0 along EL
    z = det.boresight_offset_mdeg
    assert det.measure(z, 0.0)[0] == pytest.approx(0.0, abs=1e-9)
    el = [det.measure(x, 0.0)[0] for x in np.linspace(-det.lock_radius_mdeg * 0.999, 0, 2001)]
    assert min(el) < 0.0 < max(el)
    assert rf.MonopulseDetector(DT, detector="linear", null_depth_db=lim - 1.0, noise_mdeg=0.0,
                                beamwidth_mdeg=h).measure(0.0, 0.0) == (0.0, 0.0)


def test_the_null_leak_moves_the_detector_boresight_by_leak_over_kappa():
    """Audit helper-162, F1: the book's coherent leak (Ch. 12.2.5) is real, so the detector's
    zero is ~leak/kappa from the target in EL (0.39 mdeg at 30 dB), beam above the target."""
    det = rf.MonopulseDetector(DT, detector="nonlinear", snr_db=math.inf, noise_mdeg=0.0,
                               delay_s=0.0, null_depth_db=30.0, calib_phase_deg=10.0)
    z = det.boresight_offset_mdeg
    assert z == pytest.approx(-10 ** (-1.5) * det.slope_range_mdeg, rel=0.01)
    assert det.measure(z, 0.0) == pytest.approx((0.0, 0.0), abs=1e-9)   # (phase-rotated: 0)
    assert rf.MonopulseDetector(DT, detector="linear").boresight_offset_mdeg == 0.0


def test_a_scan_whose_on_target_power_is_below_the_gate_is_refused():
    """Audit helper-162, F3: a conscan beyond 0.911 h (exp(-mu r^2/h^2) < 0.1) was accepted
    and then every window, on the target too, was rejected as "target outside the beam"."""
    h = rf.KA_BEAMWIDTH_MDEG
    r_lim = h * math.sqrt(math.log(1.0 / rf.ScanEstimator.MIN_POWER_FRACTION) / rf.MU)
    with pytest.raises(ValueError, match="itself leaves the beam"):
        rf.ScanEstimator(rf.ScanPattern("conscan", 1.01 * r_lim, 10.0), DT)
    est = rf.ScanEstimator(rf.ScanPattern("conscan", 0.99 * r_lim, 10.0), DT)
    with pytest.raises(ValueError, match="itself leaves the beam"):
        est.set_pattern(radius_mdeg=1.01 * r_lim)
    got = [est.push(i * DT, rf.beam_power(*(-np.array(est.pattern.offset(i * DT)))))
           for i in range(int(20.0 / DT))]
    assert any(g is not None for g in got), est.last_reject_reason


def test_a_pattern_changed_behind_the_estimator_is_rechecked_on_every_change():
    """Audit helper-162, F4: est.pattern.set_params was re-checked only when the sample count
    changed: a radius leaving the beam was used (biased estimates), and a reason stuck after
    the pattern was fixed at the same period."""
    def run(est, s=(1.0, 0.5), T=None):
        pat, out = est.pattern, None
        for i in range(int((T or 3 * pat.period_s) / DT)):
            t = i * DT
            ae, ax = pat.offset(t)
            out = est.push(t, rf.beam_power(s[0] - ae, s[1] - ax), ae, ax) or out
        return out
    est = rf.ScanEstimator(rf.book_scan("rosette", period_s=10.0), DT)
    est.pattern.set_params(radius_mdeg=10.0)         # reaches 20 mdeg in a 17-mdeg beam
    assert run(est) is None and "reaches" in est.last_reject_reason
    est = rf.ScanEstimator(rf.book_scan("lissajous", period_s=60.0), DT)
    est.pattern.set_params(period_s=2.0)             # 4 / 2 s = 2 Hz > max_frequency_hz
    assert run(est, T=6.0) is None and "max_frequency_hz" in est.last_reject_reason
    est.pattern.set_params(n=1, m=2)                 # 1 Hz, same period: valid again
    est.push(0.0, 1.0, *est.pattern.offset(0.0))
    assert est.last_reject_reason is None            # (the old reason cleared at once)
    assert run(est, T=20.0) == pytest.approx((1.0, 0.5), abs=1e-9)
    # review helper-171 F2: a pattern changed behind the estimator, then the gate alone set
    # (which keeps the window): the change was marked seen without a restart, and the next
    # push indexed past the old 500-sample ring (IndexError)
    est = rf.ScanEstimator(rf.book_scan("conscan", period_s=10.0), DT)
    run(est, T=2.0)
    est.pattern.set_params(period_s=20.0)            # 1000 samples a period
    est.set_params(max_sigma_mdeg=2.0)
    assert run(est, T=60.0) == pytest.approx((1.0, 0.5), abs=1e-9)


def test_a_residual_that_rounding_makes_negative_is_not_sigma_zero():
    """Audit helper-162, F5: at a 1e-9-mdeg radius rounding made y^T y - theta^T b negative,
    the clamp reported sigma (0, 0) and a wrong estimate (1.15, -1.48) for (2, -1.5) passed
    the sigma gate. The residual is floored at the sums' rounding: sigma > 0 and no wrong
    estimate; a noiseless window at a normal radius still gives its exact estimate."""
    s = (2.0, -1.5)
    for radius, exact in ((1e-9, False), (0.01, True), (1.55, True)):
        pat = rf.ScanPattern("conscan", radius_mdeg=radius, period_s=10.0)
        est = rf.ScanEstimator(pat, DT)
        rx = rf.RfReceiver(snr_db=200.0, seed=1)
        got = []
        for i in range(int(30.0 / DT)):
            t = i * DT
            ae, ax = pat.offset(t)
            r = est.push(t, rx.power(s[0] - ae, s[1] - ax, t), ae, ax)
            if r is not None:
                got.append(r)
        assert min(est.last_sigma_mdeg) > 0.0
        for g in got:
            assert g == pytest.approx(s, abs=1e-3)
        assert bool(got) is exact, (radius, est.last_reject_reason)


@pytest.mark.parametrize("estimator", ["log", "linear"])
def test_a_huge_power_sample_costs_only_the_windows_it_is_in(estimator):
    """Audit helper-162, F6: a finite 1e200 power sample absorbed the window's other powers in
    the running sums; after it left, the window read "target outside the beam" until the
    next exact recompute (19 lost 1-s updates on a 10-s window). The sums are recomputed when
    it leaves: only the updates whose window holds it are lost."""
    pat = rf.book_scan("conscan", period_s=10.0)
    est = rf.ScanEstimator(pat, DT, sliding=True, update_s=1.0, estimator=estimator)
    n = est.samples_per_period
    bad = 2 * n + 10
    lost_after = 0
    with np.errstate(over="ignore", invalid="ignore"):
        for i in range(6 * n):
            t = i * DT
            ae, ax = pat.offset(t)
            rej = est.rejected
            est.push(t, 1e200 if i == bad else rf.beam_power(2 - ae, -1.5 - ax), ae, ax)
            if est.rejected > rej and i >= bad + n:
                lost_after += 1
    assert lost_after == 0, est.last_reject_reason
    tol = 0.2 if estimator == "linear" else 1e-9        # (the linear one's first-order bias)
    assert est.last_estimate == pytest.approx((2.0, -1.5), abs=tol)
