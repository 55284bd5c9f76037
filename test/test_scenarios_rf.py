"""Ch. 12 scenarios against the book (+-30 % where the model allows; misses asserted as such)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from antenna_pointing.core import scenarios_rf as S
from antenna_pointing.core.scenario_index import SCENARIOS as ALL


def _in_lock(r):
    """The detector output of a simulate_rf_loop run after its delay line filled (NaN before:
    no measurement yet, audit helper-122), NaN where out of lock."""
    fill = int(round(S.MONOPULSE_DELAY_S / (r["t"][1] - r["t"][0])))
    assert np.isnan(r["meas_el"][:fill]).all()
    return r["meas_el"][fill:]


TOL = 0.30


@pytest.fixture(scope="module")
def results():
    return {}


def run(results, name):
    if name not in results:
        results[name] = S.SCENARIOS[name].run()
    return results[name]


def close(r, key, tol=TOL):
    m, b = r["metrics"][key], r["book"][key]
    assert m == pytest.approx(b, rel=tol), f"{key}: {m:.4g} vs book {b}"


def test_registered_in_index():
    for name in S.SCENARIOS:
        assert name in ALL


def test_table12_1(results):
    r = run(results, "table12_1_monopulse_loop")
    # eq 12.9 with the book's T gives Table 12.1 (a formula check: not in `book`)
    table = dict(omega0_rad_s_pi=0.69, omega0_rad_s_lqg=2.51, f0_hz_pi=0.11, f0_hz_lqg=0.40,
                 zeta_pi=0.46, zeta_lqg=1.25)
    for k in ("omega0_rad_s", "f0_hz", "zeta"):
        for c in ("pi", "lqg"):
            close(r, f"{k}_{c}")
            assert r["metrics"][f"{k}_{c}_bookT"] == pytest.approx(table[f"{k}_{c}"], rel=0.01)


def test_table12_2(results):
    r = run(results, "table12_2_monopulse_critical_gain")
    close(r, "critical_gain_pi_az")
    close(r, "critical_gain_lqg_az")
    close(r, "critical_gain_lqg_el")
    # (the PI EL miss, 7.86 against 16.7, is the strict xfail test_table12_2_pi_el)
    for k, v in r["metrics"].items():
        assert v > 4 * (0.75 if "_pi_" in k else 1.0), "nominal gain must be well below critical"


def test_fig12_8(results):
    r = run(results, "fig12_8_monopulse_errors")
    close(r, "total_rms_mdeg_pi_nominal")
    m = r["metrics"]
    # known miss: LQG total (book < 0.2) is dominated by wind-excited 2-4 Hz structural modes of
    # the plant model; below 1 Hz the LQG loop beats the PI loop by more, and in total (with the
    # estimator's velocity-input noise v_u following those modes) by about 1.6x
    assert m["total_rms_mdeg_lqg_nominal"] < 0.7 * m["total_rms_mdeg_pi_nominal"]
    assert m["total_rms_mdeg_lqg_nominal_below_1hz"] < 0.7 * m["total_rms_mdeg_pi_nominal_below_1hz"]
    # the gain sweep of Fig. 12.8 (0.5, 1, 2, 4 x nominal): at 4x the 1-mdeg receiver noise
    # passes a wider RF loop and the error grows, yet stays bounded (4x is below the critical
    # gains of Table 12.2)
    for kind in ("pi", "lqg"):
        for axis in ("az", "el"):
            x1, x4 = m[f"rms_mdeg_{kind}_{axis}_x1"], m[f"rms_mdeg_{kind}_{axis}_x4"]
            assert x1 < x4 < 2.0 * x1, (kind, axis, x1, x4)
            assert m[f"rms_mdeg_{kind}_{axis}_x0.5"] < 1.2 * x1, (kind, axis)


def test_fig12_11(results):
    r = run(results, "fig12_11_monopulse_acquisition")
    m = r["metrics"]
    assert m["circling_radius_mdeg_snr12"] > 2 * m["circling_radius_mdeg_snr40"]
    close(r, "mean_beam_el_mdeg_snr40")
    close(r, "mean_beam_xel_mdeg_snr40")
    # audit helper-162: the circling (about the beam's own mean) and the mean's offset from the
    # target are separate; the rms distance from (5, 5) is both together
    for snr in ("40", "12"):
        for tag in ("", "_detector_only"):
            c, o = m[f"circling_radius_mdeg_snr{snr}{tag}"], m[f"mean_offset_mdeg_snr{snr}{tag}"]
            assert m[f"rms_from_target_mdeg_snr{snr}{tag}"] == pytest.approx(math.hypot(c, o))
    # at 40 dB-Hz the mean sits above the target in EL by the detector's boresight offset,
    # the null leak's (the book's coherent signal in the difference pattern, Ch. 12.2.5),
    # not a circling: the 0.4 mdeg of mean_beam_el_mdeg_snr40 (5.4, book 5) is that offset
    bo = m["detector_zero_beam_above_target_el_mdeg"]
    assert bo > 0.0
    assert m["mean_beam_el_mdeg_snr40"] - 5.0 == pytest.approx(bo, rel=0.1)
    assert m["mean_offset_mdeg_snr40_detector_only"] == pytest.approx(bo, rel=0.1)
    # the detector noise alone circles far less than the book's 0.5 mdeg (the old rms distance
    # from (5, 5), 0.41, matched it through the leak's offset: a coincidence); the wind, servo
    # noise and encoder error give most of the circling, which still misses the book (xfail)
    assert m["circling_radius_mdeg_snr40_detector_only"] < 0.5 * (1 - TOL)
    assert m["circling_radius_mdeg_snr40_detector_only"] < 0.5 * m["circling_radius_mdeg_snr40"]
    assert m["circling_radius_mdeg_snr12"] < 5.0 * (1 + TOL)      # (book about 5: xfail)


# -- book values not reached (README, known misses): kept as strict xfails with the numbers, so
# the day the model reaches them the suite says so (audit helper-60: they were asserted as
# misses in passing tests)
@pytest.mark.xfail(strict=True, raises=AssertionError, reason="book miss: Table 12.2 PI EL critical gain 7.86 against "
                   "16.7 (-53 %): the book's EL and AZ PI loops differ, the suite's are nearly "
                   "identical")
def test_table12_2_pi_el(results):
    close(run(results, "table12_2_monopulse_critical_gain"), "critical_gain_pi_el")


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="book miss: Fig. 12.8 LQG total rms 0.75 mdeg against "
                   "< 0.2: the wind-excited 2-4 Hz structural modes of the plant dominate, the "
                   "0.35-0.4 Hz RF loop removes only the slow part")
def test_fig12_8_lqg(results):
    close(run(results, "fig12_8_monopulse_errors"), "total_rms_mdeg_lqg_nominal")


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="book miss: Fig. 12.11 circling radius (about the "
                   "beam's own mean) 0.77 mdeg at 40 dB-Hz (book 0.5, +53 %) with wind, servo "
                   "noise and encoder errors; the detector noise alone gives 0.10")
def test_fig12_11_snr40(results):
    close(run(results, "fig12_11_monopulse_acquisition"), "circling_radius_mdeg_snr40")


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="book miss: Fig. 12.11 circling radius (about the "
                   "beam's own mean) 2.76 mdeg at 12 dB-Hz (book 5, -45 %)")
def test_fig12_11_snr12(results):
    close(run(results, "fig12_11_monopulse_acquisition"), "circling_radius_mdeg_snr12")


def test_tables12_3_4(results):
    r = run(results, "table12_3_4_scan_position_noise")
    misses = []
    for k in r["book"]:
        m, b = r["metrics"][k], r["book"][k]
        if abs(m / b - 1) > TOL:
            misses.append((k, m, b))
    assert not misses, misses


def test_table12_5(results):
    r = run(results, "table12_5_scan_power_noise")
    for k in r["book"]:
        close(r, k)


def test_fig12_19(results):
    r = run(results, "fig12_19_sliding_window")
    close(r, "time_to_target_s_conscan", 0.05)
    close(r, "time_to_target_s_sliding", 0.05)
    close(r, "final_estimate_el_mdeg_conscan", 0.01)


def test_an_unstable_monopulse_loop_opens_itself():
    """rf_gain 12 over the PI loop (critical 7.86, Table 12.2): the correction swings with a
    growing amplitude; the detector's lock range (27 mdeg) ends before the 100-mdeg clamps, so
    the clamp trip counted nothing, the beam left the lock range and the held correction kept
    it 60 mdeg off the target. Now the lock losses after swinging through the target count,
    the out-of-lock time returns the correction to the predicts, and the loop opens: the beam
    back on the command, 5.8 mdeg from the target."""
    from antenna_pointing.core.scenarios_rf import simulate_rf_loop
    r = simulate_rf_loop("pi", k=12.0, duration_s=60.0, target_offset_mdeg=(5.0, -3.0),
                         detector={"noise_mdeg": 0.0})
    late = r["t"] > 50.0
    assert (r["corr_el"][late] == 0.0).all() and (r["corr_xel"][late] == 0.0).all()
    assert np.hypot(r["err_el"][late], r["err_xel"][late]).max() < 7.0


def test_a_stable_acquisition_near_the_critical_gain_does_not_trip():
    """rf_gain 6 over the PI loop, below the critical 7.86, acquiring a 20-mdeg offset. The
    correction rang from -38 to +78 mdeg (the review of the lock-radius rails found it tripped
    at 5.8 s: swings beyond 27 mdeg counted as clamp hits; the trip wants swings that grow).
    With the anti-windup's lag limit (21 mdeg from the antenna, audit helper-86 / review
    helper-88) the integrator no longer runs ahead of the antenna: 0 to 41 mdeg, settled,
    no trip, no lock loss."""
    from antenna_pointing.core.scenarios_rf import simulate_rf_loop
    r = simulate_rf_loop("pi", k=6.0, duration_s=60.0, target_offset_mdeg=(20.0, 0.0),
                         detector={"noise_mdeg": 0.0})
    assert 20.0 < r["corr_el"].max() < 60.0 and r["corr_el"].min() > -5.0
    assert not np.isnan(_in_lock(r)).any()
    assert abs(r["err_el"][-1]) < 1.0 and r["corr_el"][-1] != 0.0      # settled, not opened


def test_over_the_node_pi_the_rf_loop_has_the_pi_loops_critical_gain():
    """Over the node's PI (feed-forward and the CPP on) the monopulse loop went unstable from
    rf_gain 1.4: the CPP differentiated the RF correction into the feed-forward, through the
    34-m velocity loop's 1.7-Hz resonance (the beam swung 10 mdeg for a 1-mdeg swing of the
    correction). The correction's rate is not fed forward now: the loop acquires a 5-mdeg
    offset at rf_gain 1.5 and 6 as over the plain PI (critical 7.86, Table 12.2)."""
    from antenna_pointing.core.scenarios_rf import simulate_rf_loop
    node_pi = dict(feedforward=True, cpp=True, kp=0.6, ki=0.06)
    for k in (1.5, 6.0):
        r = simulate_rf_loop("pi", k=k, duration_s=40.0, target_offset_mdeg=(5.0, 0.0),
                             detector={"noise_mdeg": 0.0}, pi_kwargs=node_pi)
        plain = simulate_rf_loop("pi", k=k, duration_s=40.0, target_offset_mdeg=(5.0, 0.0),
                                 detector={"noise_mdeg": 0.0})
        late = r["t"] > 30.0        # (at 6, near the critical gain, both still ring 0.75 mdeg)
        assert np.abs(r["err_el"][late]).max() < 1.1 * np.abs(plain["err_el"][late]).max() \
            + 0.05, k
        assert r["corr_el"][-1] != 0.0 and not np.isnan(_in_lock(r)).any(), k  # no trip
    # with the detector's 1-mdeg noise, near the critical gain: the plain PI's errors (the
    # correction's rate subtracted from the feed-forward instead, it stayed in on the ticks at
    # the CPP's acceleration limit, a tick in six, and the loop tripped from rf_gain 4.5)
    for k, seed in ((5.0, 0), (6.0, 1)):
        r = simulate_rf_loop("pi", k=k, duration_s=40.0, target_offset_mdeg=(5.0, 0.0),
                             seed=seed, pi_kwargs=node_pi)
        plain = simulate_rf_loop("pi", k=k, duration_s=40.0, target_offset_mdeg=(5.0, 0.0),
                                 seed=seed)
        assert not np.isnan(_in_lock(r)).any(), seed                    # never out of lock
        late = r["t"] > 30.0
        rms, rms_plain = (float(np.sqrt(np.mean(x["err_el"][late] ** 2))) for x in (r, plain))
        assert rms == pytest.approx(rms_plain, rel=0.05), (k, rms, rms_plain)
    # at rf_gain 1.5 the acquisition is the plain PI's within 0.3 mdeg
    plain = simulate_rf_loop("pi", k=1.5, duration_s=10.0, target_offset_mdeg=(5.0, 0.0),
                             detector={"noise_mdeg": 0.0})
    n = len(plain["t"])
    r = simulate_rf_loop("pi", k=1.5, duration_s=10.0, target_offset_mdeg=(5.0, 0.0),
                         detector={"noise_mdeg": 0.0}, pi_kwargs=node_pi)
    assert np.abs(r["err_el"][:n] - plain["err_el"]).max() < 0.5


def test_an_unstable_loop_that_keeps_losing_lock_trips():
    """Over the node's PI (feed-forward and the CPP on) rf_gain 12 throws the beam out of the
    lock range, again and again (lock, swing, lose it), and each lock reset re-acquires into
    the same instability. Five lock losses from the target (within half a beamwidth of it in
    the 2 s before) in a minute opened the loop, 37 s in (within 20 s when the CPP still fed
    the correction's rate forward). With the anti-windup's lag limit the swings stay in lock
    (bounded at 21 mdeg from the antenna they were a 5-9 mdeg rms oscillation that never
    tripped); the correction's swings between the limits either side of the antenna are
    rails of the trip as the clamps are, and open the loop."""
    from antenna_pointing.core.scenarios_rf import simulate_rf_loop
    r = simulate_rf_loop("pi", k=12.0, duration_s=62.0, target_offset_mdeg=(5.0, -3.0),
                         detector={"noise_mdeg": 0.0},
                         pi_kwargs=dict(feedforward=True, cpp=True, kp=0.6, ki=0.06))
    late = r["t"] > 55.0
    assert (r["corr_el"][late] == 0.0).all() and (r["corr_xel"][late] == 0.0).all()
    assert np.hypot(r["err_el"][late], r["err_xel"][late]).max() < 7.0


def test_the_critical_gain_is_where_the_simulated_rf_loop_turns_unstable():
    """Audit helper-86: Table 12.2's analysis closed the loop with k dt/(z-1), one tick more
    than the integrator the loop steps (the new correction used at once: k dt z/(z-1)); the
    critical gain came out 6.65 where the simulated PI loop is stable to 7.86. Now 3 % below
    the critical gain the simulated loop decays, 3 % above it grows."""
    from antenna_pointing.core.scenarios_rf import (critical_rf_gain, position_loop_beam_tf,
                                                    simulate_rf_loop)
    kc = critical_rf_gain(position_loop_beam_tf("pi", "az"))
    assert kc == pytest.approx(8.3, rel=0.3)                    # Table 12.2 PI AZ (7.86)

    def growth(k):
        r = simulate_rf_loop("pi", k=k, duration_s=40.0, target_offset_mdeg=(0.5, 0.0),
                             detector={"noise_mdeg": 0.0})
        def rms(a, b):
            m = (r["t"] >= a) & (r["t"] < b)
            return float(np.sqrt(np.mean(r["err_el"][m] ** 2)))
        return rms(30.0, 40.0) / rms(10.0, 20.0)
    assert growth(0.97 * kc) < 1.0 < growth(1.03 * kc)
