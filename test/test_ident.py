"""Tests of core.ident (Ch. 3: white-noise test, eq 3.1-3.5, eq 3.13, eq 3.14) and ident_cli."""
import math

import numpy as np
import pytest

from antenna_pointing.core import ident
from antenna_pointing.core.lqg import LQGAxisController
from antenna_pointing.core.model_prep import load_design_model


@pytest.fixture(scope="module")
def clean_rec():
    return ident.white_noise_test("el", 300.0, seed=0)


@pytest.fixture(scope="module")
def windy_rec():
    return ident.white_noise_test("el", 300.0, wind_kmh=40.0, seed=0, wind_seed=1)


def _assert_modes_match(idm, true, f_tol=0.02, zeta_tol=0.10):
    """Each true mode has an identified one within ``f_tol`` in frequency and ``zeta_tol``
    (relative) in damping: a pole is both (audit helper-80, L5)."""
    for ft, zt in true:
        fi, zi = min(idm, key=lambda m: abs(m[0] - ft))
        assert abs(fi - ft) / ft < f_tol, (ft, zt, idm)
        assert abs(zi - zt) / zt < zeta_tol, (ft, zt, idm)


def test_noise_free_identification_recovers_true_poles(clean_rec):
    res = ident.identify(clean_rec, order=40, reduce=14)
    true = ident.flexible_modes(ident.true_axis_model("el"))
    idm = ident.flexible_modes(res.reduced)
    assert len(true) == 5
    _assert_modes_match(idm, true)
    assert res.reduced.nstates <= 14
    # audit helper-80, M3: the ERA order is where the Hankel singular values drop (14 of 40
    # for noise-free data, + the integrator), no longer 40 + 1 minus the cleaned modes
    assert res.metrics["era_order"] == 14
    assert 12 <= res.metrics["n_states_identified"] <= 15
    fixed = ident.identify_state_space(clean_rec, order=40, sv_tol=0.0)   # the old behaviour
    assert fixed.era_order == 40 and 30 <= fixed.position_d.nstates <= 41
    # the rigid-body pole is kept
    lam = np.linalg.eigvals(np.asarray(res.reduced.A))
    assert np.sum(np.abs(lam) < 1e-6) == 1


def test_coherence_near_one_clean_lower_with_wind(clean_rec, windy_rec):
    c0 = ident.spectral_estimate(clean_rec)
    c1 = ident.spectral_estimate(windy_rec)
    band = (c0.f_hz >= 0.06) & (c0.f_hz <= 6.0)
    assert np.mean(c0.coherence[band]) > 0.97
    assert np.mean(c1.coherence[band]) < np.mean(c0.coherence[band]) - 0.02
    # the position FRF at low frequency ~ integrator 1/(j w)
    k = np.argmin(abs(c0.f_hz - 0.1))
    assert abs(abs(c0.G_position[k]) * 2 * math.pi * c0.f_hz[k] - 1.0) < 0.05


def test_fft_markov_path(clean_rec):
    # the order-40 FFT model carries spurious (window-smoothing) modes; the reduced one not
    im = ident.identify_state_space(clean_rec, order=40, markov="fft")
    red = ident.reduce_identified(im, 14)
    true = ident.flexible_modes(ident.true_axis_model("el"))
    idm = ident.flexible_modes(red)
    assert len(idm) == len(true)
    for (fi, zi), (ft, zt) in zip(idm, true):
        assert abs(fi - ft) / ft < 0.02
        assert abs(zi - zt) / zt < 0.25       # the Hann window widens the peaks (L5)


def test_closed_loop_test_runs_and_identifies():
    rec = ident.white_noise_test("el", 200.0, closed_loop=True, seed=2)
    res = ident.identify(rec)
    assert abs(res.metrics["fundamental_hz"] - 1.9453) / 1.9453 < 0.02


def test_bad_recordings_refused(tmp_path, clean_rec):
    r = clean_rec
    short = ident.Recording(r.t[:500], r.u[:500], r.y[:500], r.rate_hz, {})
    with pytest.raises(ValueError, match="too short"):
        ident.identify(short)
    wrong = ident.Recording(r.t, r.u, r.y, 50.0, {})
    with pytest.raises(ValueError, match="not spaced"):
        ident.spectral_estimate(wrong)
    slow = ident.Recording(r.t * 3, r.u, r.y, 10.0, {})
    assert "too low" in ident.validate_recording(slow)
    bad = tmp_path / "bad.npz"
    np.savez(bad, t=r.t, y=r.y, rate_hz=30.0)
    with pytest.raises(ValueError, match="missing channel"):
        ident.Recording.load(bad)
    csvp = tmp_path / "bad.csv"
    csvp.write_text("# rate_hz=30\nt_s,y_deg\n0,1\n")
    with pytest.raises(ValueError, match="missing channel"):
        ident.Recording.load(csvp)
    with pytest.raises(ValueError, match="mismatch|differ"):
        ident.identify(ident.Recording(r.t, r.u[:-1], r.y, 30.0, {}))


def test_recording_round_trip(tmp_path, clean_rec):
    for name in ("r.npz", "r.csv"):
        p = clean_rec.save(tmp_path / name)
        back = ident.Recording.load(p)
        assert back.rate_hz == clean_rec.rate_hz
        assert back.config == clean_rec.config
        np.testing.assert_allclose(back.u, clean_rec.u)
        np.testing.assert_allclose(back.y, clean_rec.y)


def test_design_model_file_loads_into_lqg(tmp_path, clean_rec):
    res = ident.identify(clean_rec, out_path=tmp_path / "m.npz", axis="el")
    m = load_design_model(tmp_path / "m.npz")
    assert m.dt_s == pytest.approx(0.02) and m.position_first and m.n_rigid == 1
    assert m.nstates <= 14
    np.testing.assert_allclose(m.A, res.design_model.A)
    ctl = LQGAxisController(0.02, m)
    ctl.reset(45.0)
    u, _ = ctl.step(45.01, 0.0, 45.0)
    assert math.isfinite(u) and u > 0


def test_fundamental_frequency_check():
    c = ident.fundamental_frequency_check(1.945, 34.0)
    assert c["eq3_14_hz"] == pytest.approx(20 * 34 ** -0.7)
    assert c["stiffer_than_average"]
    assert not ident.fundamental_frequency_check(1.0, 34.0)["stiffer_than_average"]
    with pytest.raises(ValueError):
        ident.fundamental_frequency_check(1.0, 0.0)


def test_az_at_elevations_follow_plant():
    out = ident.identify_az_at_elevations([10.0, 90.0], duration_s=200.0)
    f = [o["fundamental_hz"] for o in out]
    for o in out:
        assert abs(o["fundamental_hz"] - o["true_fundamental_hz"]) / o["true_fundamental_hz"] < 0.02
    assert f[0] > f[1]          # first AZ mode frequency falls with elevation (Ch. 3.2.4)


def test_white_noise_test_validation():
    with pytest.raises(ValueError, match="axis"):
        ident.white_noise_test("x", 10)
    with pytest.raises(ValueError, match="rate_hz"):
        ident.white_noise_test("el", 10, rate_hz=5)


def test_cli_simulate_and_identify(tmp_path, capsys):
    from antenna_pointing import ident_cli
    rec = tmp_path / "rec.npz"
    assert ident_cli.main(["simulate-test", str(rec), "--duration", "120", "--wind-kmh", "12"]) == 0
    out = tmp_path / "m.npz"
    assert ident_cli.main(["identify", str(rec), "--out", str(out), "--plots",
                           str(tmp_path / "p")]) == 0
    assert out.exists()
    for n in ("fig3_4_frf.png", "fig3_5_coherence.png", "fig3_8_identified.png"):
        assert (tmp_path / "p" / n).stat().st_size > 1000
    bad = tmp_path / "bad.csv"
    bad.write_text("# rate_hz=30\nt_s,u_deg_s,y_deg\n0,0,0\n")
    assert ident_cli.main(["identify", str(bad)]) == 2
    assert "too short" in capsys.readouterr().err
    # the recording as its own --out: refused before the identification, the data kept
    size = rec.stat().st_size
    assert ident_cli.main(["identify", str(rec), "--out", str(rec)]) == 2
    assert "is the input file" in capsys.readouterr().err and rec.stat().st_size == size


def test_identify_refuses_an_output_unrelated_to_the_input(tmp_path, capsys):
    """White noise in, independent noise out (coherence 0.03): no model is identified; it used
    to write a 'fundamental 6.19 Hz' design model and exit 0."""
    import json
    from antenna_pointing import ident_cli
    rng = np.random.default_rng(1)
    n = 4096
    path = tmp_path / "noise.npz"
    np.savez(path, t=np.arange(n) / 30.0, u=0.01 * rng.standard_normal(n),
             y=rng.standard_normal(n), rate_hz=30.0, config=json.dumps({}))
    out = tmp_path / "model.npz"
    assert ident_cli.main(["identify", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "does not follow its input" in err and "0 %" in err, err
    assert not out.exists()


class _NoRosNode:
    """Stands in for an rclpy node: the Recorder only subscribes through it."""

    def create_subscription(self, *args, **kwargs):
        return None

    def destroy_subscription(self, sub):
        pass


def _servo_mcap(path, ticks):
    from antenna_interfaces.msg import ServoState
    from antenna_pointing.record import Recorder
    rec = Recorder(_NoRosNode(), path, ['/servo_state'])
    for k in ticks:
        m = ServoState()
        m.mode, m.ticks = "IDENT", k
        m.header.stamp.sec, m.header.stamp.nanosec = k // 50, (k % 50) * 20_000_000
        m.el.velocity_command_deg_s = 0.01 * math.sin(k)
        rec.write('/servo_state', m, t_ns=k * 20_000_000)
    rec.close()
    return path


def test_mcap_with_dropped_ticks_is_refused_with_where(tmp_path):
    from antenna_pointing.ident_cli import recording_from_mcap
    ok = recording_from_mcap(_servo_mcap(tmp_path / "ok.mcap", range(1, 101)))
    assert len(ok.t) == 100 and ok.rate_hz == pytest.approx(50.0)
    ticks = [k for k in range(1, 101) if not (40 <= k < 47 or k == 80)]
    with pytest.raises(ValueError, match=r"8 servo ticks missing .* 2 gap\(s\), the longest 7 "
                                         r"ticks after tick 39"):
        recording_from_mcap(_servo_mcap(tmp_path / "gaps.mcap", ticks))
    with pytest.raises(ValueError, match="out of order or repeated"):
        recording_from_mcap(_servo_mcap(tmp_path / "rep.mcap", [1, 2, 3, 3, 4]))


def test_malformed_recordings_and_test_arguments_are_refused_with_the_reason(tmp_path):
    """Each of these ended in a traceback (TypeError, AttributeError, ZeroDivisionError, out
    of memory) or ran silently wrong (NaN wind: no wind; el 200)."""
    import json
    from antenna_pointing.core import ident
    n = 64
    t, u, y = np.arange(n) / 30.0, np.zeros(n), np.zeros(n)
    np.savez(tmp_path / "rate.npz", t=t, u=u, y=y, rate_hz=np.array([30.0, 30.0]))
    np.savez(tmp_path / "cfg.npz", t=t, u=u, y=y, rate_hz=30.0, config=json.dumps([1, 2]))
    (tmp_path / "t.csv").write_text("t_s,u_deg_s,y_deg\n" + "0.0,0.0,0.0\n" * n)
    for name, why in (("rate.npz", "rate_hz must be one number"),
                      ("cfg.npz", "config must be a JSON object"),
                      ("t.csv", "t_s does not increase")):
        with pytest.raises(ValueError, match=why):
            ident.Recording.load(tmp_path / name)
    for kw, why in ((dict(duration_s=1e12), "duration_s must be in"),
                    (dict(wind_kmh=math.nan), "wind_kmh must be finite"),
                    (dict(el_deg=200.0), "el_deg must be in")):
        with pytest.raises(ValueError, match=why):
            ident.white_noise_test("el", **{"duration_s": 10.0, **kw})


def _db_from_truth(rec, model):
    est = ident.spectral_estimate(rec)
    band = (est.f_hz >= 0.06) & (est.f_hz <= 6.0)
    true = ident.discrete_frf(ident.true_axis_model("el"), est.f_hz, 1.0 / rec.rate_hz)
    got = ident.discrete_frf(model, est.f_hz, 1.0 / rec.rate_hz)
    return float(np.max(np.abs(20 * np.log10(np.abs(got[band] / true[band])))))


@pytest.mark.parametrize("rate_hz", [30.0, 50.0])
def test_okid_in_wind_follows_the_truth_at_any_sample_rate(rate_hz):
    """The OKID observer and ERA horizons are 5 s, not 60 / 100 samples: in 12-km/h wind the
    order-40 model was 3.9 dB (30 Hz) and 7.3 dB (50 Hz) from the true 34-m EL model, farther
    than the spectral data it was fitted to (1.7-1.9 dB)."""
    rec = ident.white_noise_test("el", 300.0, rate_hz=rate_hz, wind_kmh=12.0, seed=0,
                                 wind_seed=1)
    im = ident.identify_state_space(rec, order=40)
    assert _db_from_truth(rec, im.position_d) < 1.0


def test_fft_markov_keeps_the_rigid_body_gain(clean_rec):
    """A real mode slower than the Hankel span (the Welch window's bias) took over the rigid-
    body gain of the FFT path (-0.36 for 1.0) and the design model was unusable."""
    from antenna_pointing.core.reduction import split_rigid
    res = ident.identify(clean_rec, markov="fft", axis="el")
    rigid, _ = split_rigid(res.reduced, 1e-6)
    assert float((rigid.C @ rigid.B)[0, 0]) == pytest.approx(1.0, abs=0.02)


def test_identify_reports_the_reduction_error(clean_rec):
    """The truncated model against the full one where the data are coherent, and a warning
    above 1 dB (a real mode dropped for noise modes went unsaid)."""
    res = ident.identify(clean_rec, order=40, reduce=14)
    assert res.metrics["reduction_error_db_max"] < 0.1 and res.metrics["warnings"] == []
    small = ident.identify(clean_rec, order=40, reduce=4)
    assert small.metrics["reduction_error_db_max"] > 1.0
    assert "try a larger --reduce" in small.metrics["warnings"][0]


@pytest.mark.parametrize("rate_hz", [30.0, 50.0, 200.0, 333.0, 1 / 0.03, 1 / 0.007])
def test_mcap_servo_rate_is_read_from_the_stamps_exactly(rate_hz):
    """The period was the median stamp spacing rounded to 0.1 ms: a 30-Hz test read 30.03 Hz
    (every frequency of the identified model 0.1 % off) and 333 Hz read 333.3.  Now the
    least-squares slope of stamp over tick, with the real-time timer's jitter in it."""
    from antenna_pointing.ident_cli import servo_period_s
    rng = np.random.default_rng(1)
    ticks = np.arange(7, 3007)
    t0_ns = 1_766_000_000 * 10**9
    stamps_ns = t0_ns + np.round((ticks / rate_hz + rng.normal(0, 2e-4, ticks.size)) * 1e9)
    dt = servo_period_s(ticks, 1e-9 * (stamps_ns - stamps_ns[0]))
    assert 1.0 / dt == pytest.approx(rate_hz, rel=1e-12)
    odd = 29.97                                     # not a round rate: the fit itself
    assert 1.0 / servo_period_s(ticks, ticks / odd) == pytest.approx(odd, rel=1e-6)
    assert servo_period_s(ticks, np.zeros(ticks.size)) <= 0


def test_closed_loop_test_with_destabilizing_gains_is_refused_with_the_reason():
    """kp 2 destabilizes the 34-m EL position loop: the simulated test ran on to an encoder at
    91 582 deg and handed that recording on (whatever identify then said was about a test
    that never was).  Now the test stops when the loop diverges and says so."""
    with pytest.raises(ValueError, match=r"closed loop diverged.*kp 2.*lower kp"):
        ident.white_noise_test("el", 60.0, closed_loop=True, pi_gains=dict(kp=2.0), seed=0)
    ok = ident.white_noise_test("el", 60.0, closed_loop=True, pi_gains=dict(kp=1.5), seed=0)
    assert np.all(np.isfinite(ok.y))


# --------------------------------------------------------------------------------------------
# audit helper-80 (H1, M2, M3, L2, L3, L5)
# --------------------------------------------------------------------------------------------
def _zoh_recording(sys_c, fs=30.0, duration_s=300.0, seed=0, config=None):
    """A noise-free open-loop test (Fig. 3.2) of a continuous model, ZOH at ``fs``."""
    import control as ct
    import scipy.signal as sps
    d = ct.sample_system(sys_c, 1.0 / fs, method="zoh")
    n = int(round(duration_s * fs))
    u = 0.008 + 0.01 * np.random.default_rng(seed).standard_normal(n)
    _, y, _ = sps.dlsim(tuple(np.asarray(M) for M in (d.A, d.B, d.C, d.D)) + (1.0 / fs,), u)
    return ident.Recording(np.arange(n) / fs, u, 45.0 + y[:, 0], fs,
                           {"axis": "el"} if config is None else config)


@pytest.fixture(scope="module")
def light_rec():
    """The 34-m EL model with its modal damping x 0.4: zeta 1.1 % at 1.95 Hz, 0.62 % at
    2.94 Hz (zeta wn 0.14 and 0.11 rad/s, below the old 0.2 rad/s cut)."""
    import control as ct
    from antenna_pointing.core.model_prep import modal_form
    m, _ = modal_form(ident.true_axis_model("el"))
    A, k = m.A.copy(), m.n_rigid
    for sz in m.mode_sizes:
        if sz == 2:
            A[k + 1, k + 1] *= 0.4
        k += sz
    sys_c = ct.ss(A, m.B, m.C, m.D)
    return _zoh_recording(sys_c), sys_c


def test_lightly_damped_modes_are_kept(light_rec):
    """H1: the Hankel-span cut |z| < exp(-1/rows) threw away every complex mode with
    zeta wn < 0.2 rad/s: here the 1.95- and 2.94-Hz modes (the fundamental read 2.46 Hz, the
    model 16 dB from the data, no warning).  identify() now also realizes the model without
    that cut on complex pairs and keeps the one that fits the data better: this one."""
    rec, sys_c = light_rec
    res = ident.identify(rec, axis="el")
    assert res.metrics["slow_pairs_cut"] is False
    true = [m for m in ident.flexible_modes(sys_c) if m[0] < 6.0 and m[1] < 0.1]
    assert min(z for _, z in true) < 0.007
    _assert_modes_match(ident.flexible_modes(res.reduced), true)
    assert res.metrics["fundamental_hz"] == pytest.approx(1.9453, rel=0.005)
    assert res.metrics["fit_error_db_max"] < 0.5 and res.metrics["warnings"] == []


def test_identify_warns_when_the_model_is_far_from_the_data(light_rec, monkeypatch):
    """H1: a model that lost a mode went to the design-model file without a word (only the
    reduction error was checked).  The fit error -- the model's response to the recorded
    input, estimated like the data -- is warned about above 3 dB."""
    rec, _ = light_rec
    orig = ident._clean_modes

    def old_cut(A, B, C, z_min=1e-4, r_max=0.99999, r_max_real=None):   # the span on all
        return orig(A, B, C, z_min, min(r_max, r_max_real or r_max))
    monkeypatch.setattr(ident, "_clean_modes", old_cut)
    res = ident.identify(rec, axis="el")
    assert res.metrics["fit_error_db_max"] > 10.0
    assert any("from the data" in w and "a mode may be missing" in w
               for w in res.metrics["warnings"]), res.metrics["warnings"]


def test_rigid_antenna_is_identified_as_rigid():
    """M3: the ERA order was always 40 and the reduction always 14 states: a rigid antenna
    (poles 0 and -20) came out as 14 states of numerical-noise modes, "fundamental 1.47 Hz,
    softer than average".  The order now follows the Hankel singular values."""
    from antenna_pointing.core.plant import PlantConfig
    cfg = PlantConfig(model="rigid", limits_enabled=False)
    rec = ident.white_noise_test("el", 120.0, plant_config=cfg)
    res = ident.identify(rec, axis="el")
    assert res.metrics["era_order"] == 1
    assert res.reduced.nstates == 2 and res.design_model.nstates == 2
    assert ident.flexible_modes(res.reduced) == []
    assert res.metrics["fundamental_hz"] is None and res.metrics["eq3_14"] is None
    assert any("no lightly damped mode" in w for w in res.metrics["warnings"])
    lam = sorted(np.linalg.eigvals(np.asarray(res.reduced.A)).real)
    assert lam[0] == pytest.approx(-20.0, rel=0.01) and abs(lam[1]) < 1e-6
    # the old fixed order stays available
    old = ident.identify(rec, axis="el", sv_tol=0.0)
    assert old.metrics["era_order"] == 40 and old.reduced.nstates == 14
    # the reduction alone also drops the states that carry nothing (Hankel SVs ~1e-10)
    assert ident.reduce_identified(old.identified, 14).nstates == 2


def test_okid_least_squares_stays_within_its_memory_budget(clean_rec, monkeypatch):
    """M2: OKID built an N x (2p + 1) regressor for any N (a 600 000-sample 50-Hz record:
    2.4 GB, a MemoryError traceback).  Above MAX_OKID_LSQ_BYTES the equations are reduced
    block by block (a tall-skinny QR): no matrix over the budget, every equation used (the
    full least squares' answer; before, every m-th equation), the identified modes stay."""
    budget = 4 * 2**20                 # the 9000-sample test needs 21 MB without the limit
    u, v = ident._velocity(clean_rec)
    p = ident.okid_observer_order(clean_rec.rate_hz, 40)
    h_full = ident.okid_markov(u, v, 200, p=p, max_bytes=2**40)
    monkeypatch.setattr(ident, "MAX_OKID_LSQ_BYTES", budget)
    sizes = []
    lstsq, qr = np.linalg.lstsq, np.linalg.qr

    def spy(a, b, **kw):
        sizes.append(a.nbytes)
        return lstsq(a, b, **kw)

    def spy_qr(a, **kw):
        sizes.append(a.nbytes)
        return qr(a, **kw)
    monkeypatch.setattr(np.linalg, "lstsq", spy)
    monkeypatch.setattr(np.linalg, "qr", spy_qr)
    h_blocks = ident.okid_markov(u, v, 200, p=p)
    assert len(sizes) > 2 and max(sizes) <= budget
    assert np.max(np.abs(h_blocks - h_full)) <= 1e-9 * np.max(np.abs(h_full))
    sizes.clear()
    res = ident.identify(clean_rec, axis="el")
    assert sizes and max(sizes) <= budget
    _assert_modes_match(ident.flexible_modes(res.reduced),
                        ident.flexible_modes(ident.true_axis_model("el")))
    # not even the 3p + 2 equations fit: refused before allocating, with the reason
    with pytest.raises(ValueError, match=r"over the 0 MiB budget.*resample"):
        ident.okid_markov(u, v, 100, p=150, max_bytes=100_000)


def test_okid_rate_too_high_for_the_budget_is_refused_by_the_validator():
    """M2/L3: at 400 Hz the 5-s observer (p = 2000) alone needs 275 MiB: the validator says
    so (before any allocation); the FFT path (no OKID) is not concerned."""
    n = 8003
    rng = np.random.default_rng(0)
    rec = ident.Recording(np.arange(n) / 400.0, rng.standard_normal(n),
                          np.cumsum(rng.standard_normal(n)), 400.0, {})
    assert "too high for OKID" in ident.validate_recording(rec)
    assert ident.validate_recording(rec, okid_order=None) is None
    with pytest.raises(ValueError, match="too high for OKID"):
        ident.identify_state_space(rec)


def test_cli_out_of_memory_is_a_reason_not_a_traceback(tmp_path, capsys, clean_rec,
                                                       monkeypatch):
    """M2: the CLI caught ValueError/OSError only; a MemoryError escaped as a traceback."""
    from antenna_pointing import ident_cli

    def boom(*a, **k):
        raise MemoryError()
    p = clean_rec.save(tmp_path / "r.npz")
    monkeypatch.setattr(ident, "identify", boom)
    assert ident_cli.main(["identify", str(p)]) == 2
    assert "out of memory" in capsys.readouterr().err


def test_axis_is_honoured_or_a_mismatch_refused(tmp_path, capsys, clean_rec):
    """L2: --axis was ignored for .npz/.csv: an EL test written as an 'az' request gave an
    EL design model, rc 0.  Now a mismatch with the recording's config is refused, and a
    recording without an axis takes --axis."""
    from antenna_pointing import ident_cli
    el = clean_rec.save(tmp_path / "el.npz")
    assert ident_cli.main(["identify", str(el), "--axis", "az"]) == 2
    assert "is a test of EL" in capsys.readouterr().err
    with pytest.raises(ValueError, match="is a test of EL"):
        ident.identify(clean_rec, axis="az")
    bare = ident.Recording(clean_rec.t, clean_rec.u, clean_rec.y, clean_rec.rate_hz, {})
    p = bare.save(tmp_path / "bare.csv")
    out = tmp_path / "m.npz"
    assert ident_cli.main(["identify", str(p), "--axis", "az", "--out", str(out)]) == 0
    assert load_design_model(out).axis == "az"


def test_min_samples_and_the_rate_aware_minimum():
    """L3: MIN_SAMPLES said "8 segments of 256" but 2048 samples (2047 velocity samples)
    made 128-sample segments; and a 2048-sample 200-Hz record passed the validator, then OKID
    (p = 1000 needs 4p + 3) refused it with another reason."""
    rng = np.random.default_rng(0)

    def rec(n, fs):
        return ident.Recording(np.arange(n) / fs, rng.standard_normal(n),
                               np.cumsum(rng.standard_normal(n)), fs, {})
    assert ident.MIN_SAMPLES == 2049
    assert ident.spectral_estimate(rec(2049, 30.0)).nperseg == 256
    assert "too short" in ident.validate_recording(rec(2048, 30.0))
    assert ident.min_samples_at(30.0) == 2049 and ident.min_samples_at(200.0) == 4003
    r200 = rec(2049, 200.0)
    why = ident.validate_recording(r200)
    assert "too short for OKID at 200 Hz" in why and "4003" in why
    assert ident.validate_recording(r200, okid_order=None) is None      # spectra, FFT path
    assert ident.validate_recording(rec(4003, 200.0)) is None


def test_cli_rigid_recording_reports_no_fundamental(tmp_path, capsys):
    """M3: the CLI printed the eq 3.14 verdict of whatever mode there was; with no lightly
    damped mode it says so (and does not fail on the missing check)."""
    from antenna_pointing import ident_cli
    from antenna_pointing.core.plant import PlantConfig
    rec = ident.white_noise_test("el", 90.0, plant_config=PlantConfig(model="rigid",
                                                                      limits_enabled=False))
    p = rec.save(tmp_path / "rigid.npz")
    assert ident_cli.main(["identify", str(p), "--axis", "el"]) == 0
    cap = capsys.readouterr()
    assert "no lightly damped mode identified" in cap.out
    assert "ERA order 1," in cap.out and "WARNING: no lightly damped mode" in cap.err


def test_a_windy_record_keeps_the_cut_of_slow_pairs_when_it_fits_better():
    """Review helper-82: with the Hankel-span cut on real poles only, a 70-s record in 12 km/h
    wind kept spurious slow pairs (2.58 Hz at zeta 0.4 %, 1.18 Hz, 3.29 Hz) that the balanced
    truncation kept in place of the 2.94-Hz mode: 2.87 dB from the true plant, 0.25 dB with
    the cut. identify() realizes both and keeps the one that fits the recorded data better."""
    rec = ident.white_noise_test("el", 70, wind_kmh=12, seed=108, wind_seed=208)
    res = ident.identify(rec, axis="el")
    true = ident.true_axis_model("el")
    est = res.estimate
    mask = est.band(0.06, 6.0, 0.8)
    err = ident._db_err(ident.discrete_frf(res.reduced, est.f_hz, 1 / 30),
                        ident.discrete_frf(true, est.f_hz, 1 / 30), mask)
    assert res.metrics["slow_pairs_cut"] is True and err < 1.0, err
    got = ident.flexible_modes(res.reduced)
    for f_true, _ in (m for m in ident.flexible_modes(true) if m[0] < 6.0 and m[1] < 0.1):
        assert min(abs(f - f_true) / f_true for f, _ in got) < 0.02, (f_true, got)


def test_okid_blocks_solve_a_rank_deficient_input_as_the_full_least_squares():
    """Review helper-89: the block path's lstsq on R used the default cut-off of its small
    matrix, 500 times below the full solve's: a sine input (a rank-deficient regressor) gave
    Markov parameters 8.5e6 times too large. With the full solve's cut-off they agree; and a
    block is half the budget, so the peak with LAPACK's copy stays near the budget."""
    import tracemalloc
    from scipy.signal import lfilter
    n, p = 60000, 60
    t = np.arange(n) / 30.0
    u = np.sin(2 * np.pi * 0.37 * t)
    v = lfilter([0.0, 0.1, 0.05], [1.0, -1.8, 0.9], u) \
        + 1e-4 * np.random.default_rng(0).standard_normal(n)
    full = ident.okid_markov(u, v, 100, p=p, max_bytes=2**40)
    tracemalloc.start()
    blocks = ident.okid_markov(u, v, 100, p=p, max_bytes=16 * 2**20)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert np.max(np.abs(blocks - full)) <= 1e-6 * np.max(np.abs(full)) + 1e-9
    assert peak < 1.5 * 16 * 2**20


# --- audit helper-135 ------------------------------------------------------------------------
def _servo_mcap_runs(path, samples, encoder_rate_hz=None):
    """An MCAP of /servo_state: ``samples`` is a list of ``(tick, stamp_s, mode)``; with
    ``encoder_rate_hz`` an /encoder message reporting that plant servo rate."""
    from antenna_interfaces.msg import EncoderState, ServoState
    from antenna_pointing.record import Recorder
    rec = Recorder(_NoRosNode(), path, ['/servo_state', '/encoder'])
    for k, s, mode in samples:
        ns = int(round(s * 1e9))
        m = ServoState()
        m.mode, m.ticks = mode, k
        m.header.stamp.sec, m.header.stamp.nanosec = ns // 10**9, ns % 10**9
        m.el.velocity_command_deg_s = 0.01 * math.sin(k)
        rec.write('/servo_state', m, t_ns=ns)
        if encoder_rate_hz is not None and k == samples[0][0]:
            e = EncoderState()
            e.servo_rate_hz = float(encoder_rate_hz)
            rec.write('/encoder', e, t_ns=ns)
    rec.close()
    return path


def test_mcap_test_interrupted_by_an_encoder_loss_is_refused(tmp_path):
    """M1: the tick count stops during an encoder outage (no servo state), the clock does
    not: a 3-s outage of a 50-Hz test was spliced into the record, its rate read as 38 Hz.
    Now a stamp step above 1.5 servo periods is refused, saying where and how long; so is a
    stamp rate that disagrees with the plant's servo_rate_hz on /encoder."""
    from antenna_pointing.ident_cli import recording_from_mcap
    ok = [(k, k / 50.0, "IDENT") for k in range(1, 801)]
    assert recording_from_mcap(_servo_mcap_runs(tmp_path / "ok.mcap", ok, 50.0)).rate_hz \
        == pytest.approx(50.0)
    cut = [(k, k / 50.0 + (3.0 if k > 400 else 0.0), "IDENT") for k in range(1, 801)]
    with pytest.raises(ValueError, match=r"interrupted for 3.02 s after tick 400 .*encoder "
                                         r"loss"):
        recording_from_mcap(_servo_mcap_runs(tmp_path / "cut.mcap", cut))
    with pytest.raises(ValueError, match=r"servo rate of 50 Hz, but the plant on /encoder "
                                         r"reports servo_rate_hz 100"):
        recording_from_mcap(_servo_mcap_runs(tmp_path / "rate.mcap", ok, 100.0))


def _servo_mcap_timed(path, samples, encoder=()):
    """An MCAP of /servo_state ``samples`` ``(tick, stamp_s, mode)``, logged at their stamps
    (or at ``log_s``, a 4th item), and /encoder messages ``encoder``: ``(log_s, rate_hz)``."""
    from antenna_interfaces.msg import EncoderState, ServoState
    from antenna_pointing.record import Recorder
    rec = Recorder(_NoRosNode(), path, ['/servo_state', '/encoder'])
    out = [(x[3] if len(x) > 3 else x[1], 0, x) for x in samples] + \
        [(t, 1, (t, rate)) for t, rate in encoder]
    for log_s, kind, x in sorted(out, key=lambda o: (o[0], -o[1])):
        if kind:
            e = EncoderState()
            e.servo_rate_hz = float(x[1])
            rec.write('/encoder', e, t_ns=int(round(log_s * 1e9)))
            continue
        k, stamp_s, mode = x[:3]
        ns = int(round(stamp_s * 1e9))
        m = ServoState()
        m.mode, m.ticks = mode, k
        m.header.stamp.sec, m.header.stamp.nanosec = ns // 10**9, ns % 10**9
        m.el.velocity_command_deg_s = 0.01 * math.sin(k)
        rec.write('/servo_state', m, t_ns=int(round(log_s * 1e9)))
    rec.close()
    return path


def _jittered(rate_hz, n, late_ms, t0_s=1000.0, seed=0):
    """``n`` consecutive ticks at ``rate_hz`` stamped at their publish time: 0.5-1 ms after
    the tick, plus ``late_ms(k)`` (a late callback), logged 1 ms after the tick."""
    rng = np.random.default_rng(seed)
    return [(k, t0_s + k / rate_hz + 1e-3 * (0.5 + 0.5 * rng.random() + late_ms(k)),
             "IDENT", t0_s + k / rate_hz + 5e-3) for k in range(1, n + 1)]


def test_mcap_scheduling_jitter_is_not_an_interruption_an_offset_is(tmp_path):
    """Review helper-143, F2: outside lock-step the /servo_state stamps are the controller's
    publish times; one callback 5 ms late in a complete 200-Hz test (every tick recorded) was
    refused as "interrupted", and so was 0.5-4.5 ms of latency.  The offset of the stamps
    against the tick line is judged: jitter and a short stall-and-catch-up pass, an outage
    of two servo periods (every later stamp 10 ms late) is refused."""
    from antenna_pointing.ident_cli import recording_from_mcap
    rng = np.random.default_rng(3)
    cases = {
        "late200": (200.0, 6000, lambda k: 5.0 if k == 3000 else 0.0),
        "late50": (50.0, 3000, lambda k: 12.0 if k == 1500 else 0.0),
        "uniform200": (200.0, 6000, lambda k: 4.0 * rng.random() - 0.5),
        # the executor stalled 3 ticks, then caught up: stamped together, 1 ms apart
        "stall200": (200.0, 6000, lambda k: {3000: 10.0, 3001: 6.0, 3002: 2.0}.get(k, 0.0)),
    }
    for name, (rate, n, late) in cases.items():
        rec = recording_from_mcap(_servo_mcap_timed(tmp_path / f"{name}.mcap",
                                                    _jittered(rate, n, late)))
        assert len(rec.t) == n and rec.rate_hz == pytest.approx(rate, rel=1e-4), name
    out = _jittered(200.0, 6000, lambda k: 10.0 if k > 3000 else 0.0)
    with pytest.raises(ValueError, match=r"interrupted for 0.01\d* s after tick 3000 .*"
                                         r"encoder loss.*or a clock step"):
        recording_from_mcap(_servo_mcap_timed(tmp_path / "out.mcap", out))


@pytest.mark.parametrize('rate_hz, stall_ms', [(200.0, 55.0), (1000.0, 12.0), (50.0, 200.0)])
def test_mcap_a_burst_of_queued_samples_after_a_stall_is_not_an_interruption(tmp_path, rate_hz,
                                                                              stall_ms):
    """Review helper-154, F2: after a stall of the controller's executor the samples queued
    meanwhile (/encoder RELIABLE, depth 10) are worked in a burst, every tick present; a
    running median over +-5 ticks stepped with a burst of 6 or more and refused the complete
    test (200 Hz: a 30-ms stall; 1 kHz: 7 ms). The stamps can only be late: the lower envelope
    is judged, and a burst of 10 and more ticks passes; an outage of 1.2 periods and one of
    3 s (also with one tick after it at the end) are still refused."""
    from antenna_pointing.ident_cli import recording_from_mcap, stamp_interruption_reason
    period_ms = 1e3 / rate_hz
    k0 = int(3 * rate_hz)

    def late(k):    # tick k0's callback stalled, the ones queued after it worked 0.2 ms apart
        j = k - k0
        return max(0.0, stall_ms + 0.2 * j - j * period_ms) if j >= 0 else 0.0
    n = int(6 * rate_hz)
    burst = sum(late(k) > 0 for k in range(1, n + 1))
    assert burst >= 10, burst
    rec = recording_from_mcap(_servo_mcap_timed(tmp_path / "burst.mcap",
                                                _jittered(rate_hz, n, late)))
    assert len(rec.t) == n and rec.rate_hz == pytest.approx(rate_hz, rel=1e-4)
    ticks = np.arange(1, n + 1)
    stamps = np.array([x[1] for x in _jittered(rate_hz, n, lambda k: 0.0)]) - 1000.0
    for shift in (1.2 * period_ms, 3000.0):
        out = stamps + np.where(ticks > k0, 1e-3 * shift, 0.0)
        assert "interrupted" in (stamp_interruption_reason(ticks, out) or ""), shift
    end = stamps + np.where(ticks == n, 3.0, 0.0)
    assert "interrupted for 3" in (stamp_interruption_reason(ticks, end) or "")


def test_mcap_clock_step_back_is_refused_and_the_plant_rate_is_taken(tmp_path):
    """Review helper-143, F3: a step back of the system clock during a test was accepted and
    the least-squares rate biased (-1.5 s at 50 Hz over 300 s: 50.38 Hz, every identified
    frequency +0.76 %).  It is refused; a jittered test takes the plant's servo_rate_hz when
    /encoder is recorded and agrees within 1 %."""
    from antenna_pointing.ident_cli import recording_from_mcap
    for step_s in (-1.5, -0.03):
        back = [(k, s + (step_s if k > 7500 else 0.0), m, lg)
                for k, s, m, lg in _jittered(50.0, 15000, lambda k: 0.0)]
        with pytest.raises(ValueError, match=r"the clock stepped back by .* tick 7500"):
            recording_from_mcap(_servo_mcap_timed(tmp_path / "back.mcap", back, [(1000.0, 50.0)]))
    rec = recording_from_mcap(_servo_mcap_timed(
        tmp_path / "j.mcap", _jittered(50.0, 3000, lambda k: 12.0 if k == 1500 else 0.0),
        [(1000.0, 50.0)]))
    assert rec.rate_hz == 50.0


def test_mcap_tests_at_two_servo_rates_are_each_checked_with_their_own(tmp_path):
    """Review helper-143, F4: the picked test's stamp rate was compared with the plant's
    servo_rate_hz of every /encoder message in the file: with a 50-Hz test and then a 30-Hz
    one (the plant and controller restarted) both were refused, each naming the other's
    rate.  Each is compared with the /encoder messages of its own time span."""
    from antenna_pointing.ident_cli import recording_from_mcap
    one = [(k, 1000.0 + k / 50.0, "IDENT") for k in range(1, 401)]
    hold = [(k, 1010.0 + k / 30.0, "HOLD") for k in range(1, 31)]
    two = [(k, 1020.0 + k / 30.0, "IDENT") for k in range(31, 331)]
    enc = [(1000.0 + k / 50.0, 50.0) for k in range(0, 401, 50)] + \
        [(1010.0 + k / 30.0, 30.0) for k in range(0, 31, 10)] + \
        [(1020.0 + k / 30.0, 30.0) for k in range(40, 331, 50)]
    p = _servo_mcap_timed(tmp_path / "two_rates.mcap", one + hold + two, enc)
    assert recording_from_mcap(p, test=1).rate_hz == 50.0
    assert recording_from_mcap(p, test=2).rate_hz == 30.0
    # a test without an /encoder message inside it: the last one before it
    p = _servo_mcap_timed(tmp_path / "before.mcap", one + hold + two,
                          [(999.0, 50.0), (1010.5, 30.0)])
    assert recording_from_mcap(p, test=2).rate_hz == 30.0
    # and a wrong rate in its own span is still refused
    p = _servo_mcap_timed(tmp_path / "wrong.mcap", one + hold + two,
                          [(1001.0, 50.0), (1021.0, 50.0)])
    with pytest.raises(ValueError, match=r"servo rate of 30 Hz, but the plant on /encoder "
                                         r"reports servo_rate_hz 50"):
        recording_from_mcap(p, test=2)


def test_mcap_with_two_tests_names_them_and_test_picks_one(tmp_path):
    """L4: a second test in the recording (IDENT_DONE / IDENT_POSITIONING ticks between) was
    refused as "1000 servo ticks missing (dropped messages)".  Now the tests are listed and
    --test N picks one; a gap inside one test is still "dropped messages"."""
    from antenna_pointing import ident_cli
    from antenna_pointing.ident_cli import recording_from_mcap
    runs = [(k, k / 50.0, "IDENT" if k <= 400 or k > 500 else
             ("IDENT_DONE" if k < 420 else "IDENT_POSITIONING")) for k in range(1, 901)]
    p = _servo_mcap_runs(tmp_path / "two.mcap", runs)
    with pytest.raises(ValueError, match=r"2 white-noise tests in the recording \(1: ticks "
                                         r"1-400, 2: ticks 501-900\): pick one with --test N"):
        recording_from_mcap(p)
    second = recording_from_mcap(p, test=2)
    assert len(second.t) == 400 and second.config["test"] == 2
    assert len(recording_from_mcap(p, test=1).t) == 400
    with pytest.raises(ValueError, match=r"--test 3 asked for, but the recording holds 2"):
        recording_from_mcap(p, test=3)
    with pytest.raises(ValueError, match="holds one test"):
        ident_cli.load_recording(ident.white_noise_test("el", 10.0).save(tmp_path / "a.csv"),
                                 test=1)
    gap = [s for s in runs if s[0] != 600]
    with pytest.raises(ValueError, match="1 servo ticks missing"):
        recording_from_mcap(_servo_mcap_runs(tmp_path / "gap.mcap", gap), test=2)


def test_cli_axis_matches_the_recordings_axis_whatever_its_case(tmp_path, capsys, clean_rec):
    """L3: `identify EL.csv --axis el` was refused "--axis el given, but ... is a test of EL
    (config axis 'EL')"; the core normalises the case, the CLI now does too."""
    from antenna_pointing import ident_cli
    rec = ident.Recording(clean_rec.t, clean_rec.u, clean_rec.y, clean_rec.rate_hz,
                          {**clean_rec.config, "axis": " EL"})
    p = rec.save(tmp_path / "EL.csv")
    assert ident_cli.main(["identify", str(p), "--axis", "el"]) == 0, capsys.readouterr().err
    assert ident_cli.main(["identify", str(p), "--axis", "az"]) == 2
    assert "is a test of EL" in capsys.readouterr().err


def test_truncated_or_short_csv_rows_and_a_diverging_okid_are_refused_with_the_reason(
        tmp_path, capsys):
    """L6: a CSV cut mid-number loaded, and its last sample (5.6e-9 deg off) made the OKID
    recursion overflow: "SVD did not converge".  L7: 2-field rows under a 3-column header
    were reshaped into scrambled channels.  Review helper-143, F5: a complete CSV without a
    final newline ('\\n'.join(rows)) was refused as truncated: it loads; a last row short
    of fields is the cut one, refused; a number cut in half in the last field is caught by
    the OKID divergence check."""
    from antenna_pointing import ident_cli
    rec = ident.white_noise_test("el", 120.0, seed=0)
    txt = rec.save(tmp_path / "el.csv").read_text()
    assert txt.endswith("\n")
    for name, body in (("lf", txt[:-1]), ("crlf", txt.replace("\n", "\r\n")[:-2])):
        (tmp_path / f"{name}.csv").write_text(body, newline="")
        full = ident.Recording.load(tmp_path / f"{name}.csv")
        assert len(full.t) == len(rec.t) and full.y[-1] == rec.y[-1], name
    last = txt.rstrip("\n").rsplit("\n", 1)[1]
    (tmp_path / "short.csv").write_text(txt[:-(len(last) - last.rindex(",") + 2)])
    assert ident_cli.main(["identify", str(tmp_path / "short.csv")]) == 2
    assert "has no newline and 2 field(s)" in capsys.readouterr().err
    (tmp_path / "trunc.csv").write_text(txt[:-7])          # the last number cut in half
    assert ident_cli.main(["identify", str(tmp_path / "trunc.csv")]) == 2
    assert "OKID diverged" in capsys.readouterr().err
    (tmp_path / "bad.csv").write_text("t_s,u_deg_s,y_deg\n" + "".join(
        f"{k / 30},{0.01 * math.sin(k)}\n" for k in range(3000)))
    with pytest.raises(ValueError, match=r"line 2 has 2 field\(s\), the header 3"):
        ident.Recording.load(tmp_path / "bad.csv")
    y = rec.y.copy()
    y[-1] -= 5.58e-9
    cut = ident.Recording(rec.t, rec.u, y, rec.rate_hz, dict(rec.config))
    with pytest.raises(ValueError, match=r"OKID diverged.*truncated sample.*markov='fft'"):
        ident.identify(cut, axis="el")
    assert ident.identify(rec, axis="el").metrics["fundamental_hz"] == pytest.approx(
        ident.fundamental_frequency_hz(ident.true_axis_model("el")), rel=0.01)


def test_identified_design_model_starts_with_the_fundamental_in_wind():
    """M2: in the book's test wind (scenario fig3_8_identification: 12 km/h, 300 s) the
    truncation to 13 stable states split a mode, and the half left was a real pole at
    0.08 Hz: the design model's first block, which q_f[0] (Fig. 8.17b) weighted instead of
    the 1.95-Hz fundamental.  Within --reduce the mode cannot be kept whole (audit helper-54's
    rule: one state more), so the pole goes after the flexible modes, with a warning."""
    from antenna_pointing.core.lqg import expand_mode_weights
    from antenna_pointing.core.model_prep import prepare_design_model
    rec = ident.white_noise_test("el", 300.0, wind_kmh=12.0, seed=0, wind_seed=1)
    res = ident.identify(rec, order=40, reduce=14, axis="el")
    dm, f0 = res.design_model, res.metrics["fundamental_hz"]
    assert res.reduced.nstates <= 14
    assert f0 == pytest.approx(ident.fundamental_frequency_hz(ident.true_axis_model("el")),
                               rel=0.01)
    assert dm.mode_sizes[0] == 2 and dm.mode_freqs_hz[0] == pytest.approx(f0, rel=1e-6)
    assert np.all(expand_mode_weights(dm, [5.0])[:2] == 5.0)
    lam = np.linalg.eigvals(np.asarray(res.reduced.A))
    slow = [x for x in lam if abs(x.imag) < 1e-9 and 1e-6 < abs(x) < 2 * np.pi * f0]
    assert slow, "the record of the finding has the slow real pole"
    assert dm.mode_sizes[-1] == 1 and dm.mode_freqs_hz[-1] < f0
    assert [w for w in res.metrics["warnings"] if "lqg_q_f[0]" in w and "real pole" in w]
    # the same model: only its states are permuted
    before = prepare_design_model(res.reduced, order=None, axis="el")
    f = np.array([0.1, 1.0, 1.95, 3.0, 6.0])
    assert np.allclose(ident.discrete_frf(dm.to_ss(), f), ident.discrete_frf(before.to_ss(), f),
                       rtol=1e-8)
