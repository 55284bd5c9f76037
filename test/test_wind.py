"""core.wind: Davenport filter (eq 5.14-5.17), steady torques (eq 5.1-5.10, Table 5.1), gusts."""
from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
import scipy.integrate as si
import scipy.signal as sps

from antenna_pointing.core import models, wind
from antenna_pointing.core.controller import PositionController
from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant


# ---------------------------------------------------------------- Davenport filter
def test_zoh_of_eq_5_16_is_eq_5_17():
    tf = wind.DavenportFilter(0.02).discrete_tf(normalized=False)
    num = np.asarray(tf.num[0][0]) / tf.den[0][0][0]
    den = np.asarray(tf.den[0][0]) / tf.den[0][0][0]
    num = num[np.argmax(np.abs(num) > 1e-12):]
    assert num == pytest.approx([0.1584, -0.3765, 0.2716, -0.0534], abs=6e-4)
    assert den == pytest.approx([1, -2.9951, 3.0893, -1.1930, 0.0988], abs=6e-4)


@pytest.mark.parametrize("dt", [0.001, 0.005, 0.02, 0.1])
def test_normalized_filter_has_unit_variance_by_impulse_response(dt):
    """Independent of the Lyapunov solution: sum of the squared impulse response."""
    f = wind.DavenportFilter(dt)
    n = int(3000.0 / dt)                      # slowest pole 0.019 rad/s: 3000 s >> 52 s
    imp = np.zeros(n)
    imp[0] = 1.0
    h = f.filter(imp)
    assert float(np.sum(h ** 2)) == pytest.approx(1.0, rel=2e-3)


@pytest.mark.parametrize("dt", [0.02, 0.001])
def test_filter_output_unit_std_and_davenport_shape(dt):
    f = wind.DavenportFilter(dt)
    rng = np.random.default_rng(42)
    f.x = f.stationary_state(rng)
    n = 2_000_000 if dt >= 0.02 else 4_000_000
    y = f.filter(rng.standard_normal(n))
    assert np.std(y) == pytest.approx(1.0, rel=0.06)
    fs = 1.0 / dt
    nper = int(min(n // 16, 1000.0 * fs))
    fr, p = sps.welch(y, fs=fs, nperseg=nper)
    # up to 20 Hz, but below 0.2/dt (= 10 Hz at 0.02 s: the sampled process aliases its
    # 1/f^2 tail near the 25-Hz Nyquist frequency)
    fmax = min(20.0, 0.2 / dt)
    sel = (fr >= 0.003) & (fr <= fmax)
    # average in ~1/3-decade bands to beat the estimation noise
    edges = np.logspace(math.log10(0.003), math.log10(fmax), 12)
    for lo, hi in zip(edges[:-1], edges[1:]):
        b = sel & (fr >= lo) & (fr < hi)
        if not b.any():
            continue
        est = np.mean(p[b])
        dav = np.mean(wind.davenport_normalized_psd(fr[b], wind.DAVENPORT_FIT_SPEED_M_S))
        assert abs(math.log10(est / dav)) < 0.2, (lo, hi, est, dav)


def test_davenport_variance_is_6_kappa_v2():
    kappa = wind.surface_drag_coefficient(20.0, 0.15)
    v = 8.89
    # integrate in log f
    val, _ = si.quad(lambda lf: wind.davenport_spectrum(math.exp(lf), v, kappa) * math.exp(lf),
                     math.log(1e-9), math.log(1e5), limit=400)
    assert val == pytest.approx(6 * kappa * v * v, rel=1e-3)
    assert wind.gust_alpha(20.0, 0.15) == pytest.approx(0.20, abs=0.002)   # eq 5.25, book 0.20


def test_fig5_9_fit_within_band():
    f = np.logspace(-3, math.log10(20), 200)
    H = wind.davenport_filter_tf()
    var = float(ct.norm(ct.ss(H), p=2)) ** 2
    shape = np.sqrt(2 * np.abs(H(2j * np.pi * f)) ** 2 / var)
    dav = np.sqrt(wind.davenport_normalized_psd(f, wind.DAVENPORT_FIT_SPEED_M_S))
    assert np.max(np.abs(np.log10(shape / dav))) < 0.1


# ---------------------------------------------------------------- steady wind
def _direct(key, x):
    a_o, a0, a, b = wind.TABLE_5_1[key]
    return a0 + sum(a[i] * math.sin(2 * math.pi * (i + 1) * x / a_o)
                    + b[i] * math.cos(2 * math.pi * (i + 1) * x / a_o) for i in range(5))


def test_table_5_1_coefficients():
    # yaw 90 at EL 10 (alpha_o = 180: arguments i*pi): a0 - b1 + b2 - b3 + b4 - b5
    v = 0.06197 + 0.07083 - 0.008286 - 0.01181 - 0.005739 - 0.003556
    assert wind.az_torque_coefficient(90.0, 10.0) == pytest.approx(v, abs=1e-9)
    # EL torque at 30 deg: a0 + a1 (sin 90), cos 90 = 0
    assert wind.el_torque_coefficient(30.0) == pytest.approx(0.06066 - 0.03338, abs=1e-9)
    taper = wind.AZ_TORQUE_YAW_TAPER_DEG
    for y in np.linspace(taper, 180.0 - taper, 23):     # the fit itself outside the tapers
        assert wind.az_torque_coefficient(y, 10.0) == pytest.approx(_direct("az_el10", y))
        assert wind.az_torque_coefficient(y, 60.0) == pytest.approx(_direct("az_el60", y))
        assert wind.az_torque_coefficient(-y, 60.0) == pytest.approx(-_direct("az_el60", y))
    mid = 0.5 * (_direct("az_el10", 100.0) + _direct("az_el60", 100.0))
    assert wind.az_torque_coefficient(100.0, 35.0) == pytest.approx(mid)
    # faded from EL 60 (the table's last) to zero at the zenith
    assert wind.az_torque_coefficient(100.0, 80.0) == pytest.approx(
        _direct("az_el60", 100.0) / 3.0)
    assert wind.az_torque_coefficient(100.0, 90.0) == 0.0
    for e in (10, 45, 89):
        assert wind.el_torque_coefficient(e) == pytest.approx(_direct("el", e))
    # coefficient ranges (eq 5.29 text: -0.05..0.25; Fig. 5.5b: 0..0.12)
    c = [wind.az_torque_coefficient(y, e) for y in range(0, 181, 2) for e in (10, 60)]
    assert -0.05 <= min(c) and max(c) <= 0.25
    ce = [wind.el_torque_coefficient(e) for e in range(10, 91)]
    assert 0.0 <= min(ce) and max(ce) <= 0.12


@pytest.mark.parametrize("el", [10.0, 35.0, 60.0, 75.0])
def test_yaw_torque_is_continuous_and_odd_through_yaw_0_and_180(el):
    """The fit is -0.0075 (EL 10) / +0.022 (EL 60) at yaw 0 and 180, where the anti-symmetric
    yaw torque changes sign: tapered there, the torque has no step when the antenna azimuth
    crosses the wind direction (it stepped by 3.5e5 N m at 20 m/s, EL 60)."""
    assert abs(wind.fourier_coefficient(0.0, "az_el60")) > 0.02    # what the taper is for
    for y0 in (0.0, 180.0):
        for eps in (1e-6, 1e-3):
            a = wind.az_torque_coefficient(y0 + eps, el)
            b = wind.az_torque_coefficient(y0 - eps, el)
            assert abs(a - b) < 1e-4 and abs(a) < 1e-4, (y0, eps, a, b)
    ys = np.arange(-360.0, 360.0, 0.05)
    c = np.array([wind.az_torque_coefficient(y, el) for y in ys])
    # no step anywhere: the largest change per 0.05 deg is the slope of the fit or the taper's
    assert np.max(np.abs(np.diff(c))) < 0.05 * 0.03 / wind.AZ_TORQUE_YAW_TAPER_DEG + 1e-3
    for y in (5.0, 40.0, 100.0, 170.0):
        assert wind.az_torque_coefficient(-y, el) == pytest.approx(-wind.az_torque_coefficient(y, el))


def test_steady_torque_scaling():
    sw = wind.SteadyWind(direction_deg=100.0, mean_speed_m_s=10.0)
    taz, tel = sw.torques(0.0, 10.0)
    p = 0.5 * 1.29 * 100.0
    assert taz == pytest.approx(p * 30874 * wind.az_torque_coefficient(100.0, 10.0))
    # eq 5.4: tau = alpha_t T / U^2, alpha_t ~ 0.506e-4 (0.502e-4 from rho A D)
    assert wind.az_torque_coefficient(100.0, 10.0) * 100 / taz == pytest.approx(0.506e-4, rel=0.01)
    sw.set_params(mean_speed_m_s=20.0)
    assert sw.torques(0.0, 10.0)[0] == pytest.approx(4 * taz)
    # yaw = direction - azimuth
    assert wind.SteadyWind(130.0, 10.0).torques(30.0, 10.0)[0] == pytest.approx(taz)
    assert wind.kmh_to_m_s(32.0) == pytest.approx(8.8889, rel=1e-4)
    assert wind.m_s_to_kmh(wind.kmh_to_m_s(50.0)) == pytest.approx(50.0)


def test_steady_wind_rejects_bad_params():
    sw = wind.SteadyWind(10.0, 5.0)
    for bad in ({"mean_speed_m_s": -1.0}, {"mean_speed_m_s": math.nan},
                {"direction_deg": math.inf}, {"speed": 3.0}):
        reason = sw.validate(bad)
        assert reason
        with pytest.raises(ValueError):
            sw.set_params(**bad)
    assert (sw.direction_deg, sw.mean_speed_m_s) == (10.0, 5.0)


# ---------------------------------------------------------------- gusts
def test_gains_reproduce_book():
    assert wind.pinion_torque_gain("az", 1.0) == pytest.approx(44.4, rel=1e-3)   # eq 5.37
    # (eq 5.38's EL 294.7 is not checked: NP_EL is defined from it, so it held for any k_T;
    # audit helper-60)
    assert wind.dish_force_gain(1.0) == pytest.approx(0.000892, rel=1e-3)        # eq 5.27
    assert wind.dish_force_gain(8.94) == pytest.approx(0.0713, rel=1e-2)
    kd = wind.drive_gain_from_model("el")
    assert 0.5e8 < kd < 1.5e8                                  # book 1.1e8 (Fig. 5.11)


def test_same_seed_same_series_and_model_outputs():
    a = wind.GustGenerator(model=2, seed=5).series(500)
    b = wind.GustGenerator(model=2, seed=5).series(500)
    c = wind.GustGenerator(model=2, seed=6).series(500)
    assert np.array_equal(a["az_torque_nm"], b["az_torque_nm"])
    assert not np.allclose(a["az_torque_nm"], c["az_torque_nm"])
    assert np.all(a["az_velocity_deg_s"] == 0) and np.all(a["dish_force_n"] == 0)
    g3 = wind.GustGenerator(model=3, seed=5).series(500)
    assert np.all(g3["az_torque_nm"] == 0) and np.any(g3["el_velocity_deg_s"] != 0)
    # model 3 = (1/kd) backward difference of the model-2 torque (eq 5.40), same white noise
    t = a["el_torque_nm"]
    assert g3["el_velocity_deg_s"][1:] == pytest.approx(np.diff(t) / (1.1e8 * 0.02))
    gen1 = wind.GustGenerator(model=1, seed=5)
    g1 = gen1.series(500)
    assert g1["dish_force_n"] == pytest.approx(wind.dish_force_gain(8.89, gen1.alpha) * g1["dv_el"])
    # front wind (yaw 0): the EL moment rocks the dish; as a moment it equals the model-2 torque
    assert g1["el_dish_moment_nm"] == pytest.approx(t)
    assert np.all(g1["el_torque_nm"] == 0)


def test_gust_std_matches_gain():
    g = wind.GustGenerator(model=2, mean_speed_m_s=10.0, seed=1)
    s = g.series(100_000)
    assert np.std(s["dv_az"]) == pytest.approx(1.0, rel=0.15)
    assert np.std(s["az_torque_nm"]) / np.std(s["dv_az"]) == pytest.approx(
        wind.axis_torque_gain(10.0, g.alpha))


def test_gust_generator_rejects_bad_params():
    g = wind.GustGenerator(model=2, mean_speed_m_s=8.0, seed=1)
    cases = [({"mean_speed_m_s": -1.0}, "mean_speed_m_s"), ({"mean_speed_m_s": math.nan}, "finite"),
             ({"z_m": 0.1}, "z0_m"), ({"z0_m": 25.0}, "z_m"), ({"z0_m": 0.0}, "z0_m"),
             ({"z_m": 0.15}, "z0_m"), ({"z0_m": 20.0}, "z_m"),          # z = z0: log(z/z0) = 0
             ({"z0_m": 2.5}, "log law"),          # z/z0 = 8: alpha 0.47 (book 0.2)
             ({"model": 4}, "model"), ({"model": 2.0}, "model"), ({"seed": -3}, "seed"),
             ({"kd_nms_deg": 0.0}, "kd"), ({"bogus": 1}, "unknown")]
    before = g.params()
    for changes, word in cases:
        reason = g.validate(changes)
        assert reason and word in reason, (changes, reason)
        with pytest.raises(ValueError):
            g.set_params(**changes)
    assert g.params() == before
    with pytest.raises(ValueError):
        wind.GustGenerator(z_m=1.0, z0_m=2.0)


def test_speed_change_rescales_without_spike():
    g = wind.GustGenerator(model=3, mean_speed_m_s=8.0, seed=2)
    v = [g.step()["el_velocity_deg_s"] for _ in range(200)]
    g.set_params(mean_speed_m_s=16.0)
    v2 = [g.step()["el_velocity_deg_s"] for _ in range(200)]
    assert max(map(abs, v2)) < 4 * max(map(abs, v)) * 2      # no differentiation spike
    g2 = wind.GustGenerator(model=2, mean_speed_m_s=8.0, seed=2)
    g2.series(200)
    g2.set_params(mean_speed_m_s=16.0)
    ref = wind.GustGenerator(model=2, mean_speed_m_s=16.0, seed=2)
    ref.series(200)
    assert g2.step()["az_torque_nm"] == pytest.approx(ref.step()["az_torque_nm"])


def test_a_new_sample_period_continues_the_gusts():
    """`set_dt` (the node's output_rate_hz): the new filters start where the gusts are, not
    from a fresh stationary draw (a median jump of 0.8 sigma), and the output keeps unit std."""
    jumps, steps = [], []
    for seed in range(20):
        g = wind.GustGenerator(model=2, mean_speed_m_s=10.0, seed=seed)
        s = g.series(400)["az_torque_nm"]
        steps.append(abs(s[-1] - s[-2]))
        g.set_dt(0.01)
        jumps.append(abs(g.step()["az_torque_nm"] - s[-1]))
    sigma = wind.axis_torque_gain(10.0, wind.gust_alpha())
    assert np.median(jumps) < 3.0 * np.median(steps) and np.median(jumps) < 0.3 * sigma, \
        (np.median(jumps) / sigma, np.median(steps) / sigma)
    g = wind.GustGenerator(model=2, mean_speed_m_s=10.0, seed=1)
    g.series(100)
    g.set_dt(0.01)
    assert g.dt_s == 0.01
    assert np.std(g.series(200_000)["dv_az"]) == pytest.approx(1.0, rel=0.15)
    with pytest.raises(ValueError):
        g.set_dt(0.0)


def test_a_new_sample_period_gives_no_model3_velocity_spike():
    """Audit (helper-57, low): after set_dt the model-3 velocity's first sample was a dt_old
    difference of dv_o over dt_new (3.4 sigma of the new series from 0.02 to 0.002 s); a
    set_dt to the same period drew new states and moved the white-noise stream on."""
    firsts = []
    for seed in range(20):
        g = wind.GustGenerator(model=3, dt_s=0.02, seed=seed)
        g.series(2000)
        g.set_dt(0.002)
        s = g.series(2000)["az_velocity_deg_s"]
        firsts.append(abs(s[0]) / np.std(s[5:]))
    assert max(firsts) < 2.0, firsts              # was 3.4 sigma for seed 2 (10x a sample)
    g = wind.GustGenerator(model=3, dt_s=0.02, seed=2)
    ref = wind.GustGenerator(model=3, dt_s=0.02, seed=2)
    g.set_dt(0.02)
    assert all(g.step() == ref.step() for _ in range(10))


def test_node_passes_only_the_changed_gust_parameters():
    """A direction or speed change must not pass the seed again (the core restarts the noise
    stream on a seed change: a sweep replayed the same gusts at every step)."""
    from antenna_pointing.nodes.wind_disturbance import gust_changes
    v = {'mean_speed_m_s': 5.0, 'terrain_z_m': 20.0, 'terrain_z0_m': 0.15, 'gust_model': 2,
         'seed': 7, 'drive_gain_nms_deg': 1.1e8, 'direction_deg': 30.0, 'mean_speed_kmh': 18.0}
    assert gust_changes(v, {'direction_deg': 30.0}) == {'direction_deg': 30.0}
    assert gust_changes(v, {'mean_speed_kmh': 18.0}) == {'mean_speed_m_s': 5.0}
    assert gust_changes(v, {'steady_enabled': False}) == {}
    assert gust_changes(v, {'seed': 7}) == {'seed': 7}
    g = wind.GustGenerator(model=2, seed=7)
    ref = wind.GustGenerator(model=2, seed=7)
    a = [g.step()["az_torque_nm"] for _ in range(100)]
    g.set_params(**gust_changes(v, {'direction_deg': 30.0}))
    b = [g.step()["az_torque_nm"] for _ in range(100)]
    r = [ref.step()["az_torque_nm"] for _ in range(200)]
    assert np.allclose(a + b, r)                     # the stream went on


def _servo_std(speed, seed=3, dur=120.0):
    g = wind.GustGenerator(model=2, mean_speed_m_s=speed, seed=seed)
    plant = VelocityLoopPlant(PlantConfig(), el_deg=45.0)
    ctl = PositionController(0.02, kp=0.6, ki=0.06, el0_deg=45.0)
    s = plant.step(0, 0, 0)
    e = []
    for _ in range(int(dur / 0.02)):
        u1, u2, st = ctl.step(0.0, 45.0, 0, 0, s.az_deg, s.el_deg)
        e.append(st[1].servo_error_mdeg)
        s = plant.step(u1, u2, 0.02, disturbance=g.plant_disturbance(g.step()))
    return float(np.std(e[500:]))


def test_servo_error_scales_with_speed_squared():
    a, b = _servo_std(6.0), _servo_std(12.0)
    assert b / a == pytest.approx(4.0, rel=0.01)
    assert a > 0


def test_dish_velocity_loop_matches_models_for_standard_inputs():
    for axis in ("az", "el"):
        a = wind.dish_force_velocity_loop(axis)
        b = models.dsn34m_velocity_loop(axis)
        for f in (0.05, 1.0, 2.3, 6.0):
            ga, gb = a(2j * np.pi * f), b(2j * np.pi * f)
            assert np.allclose(ga[:, :3], gb, rtol=1e-6, atol=1e-12 * np.abs(gb).max())
        # at low frequency the dish moment moves the rigid body like a drive torque plus the
        # static deformation of the dish modes
        assert abs(a(2j * np.pi * 0.05)[0, 3]) > abs(b(2j * np.pi * 0.05)[0, 1])


def test_model1_fractions():
    assert wind.model1_dish_fractions(0.0) == pytest.approx((0.0, 1.0))
    assert wind.model1_dish_fractions(90.0) == pytest.approx((1.0, 0.0))
    d = wind.model1_equivalent_disturbance(1.0)
    assert d["az_torque_nm"] == pytest.approx(wind.K_T_34M / wind.K_F_34M)


def test_model1_moment_split_by_yaw_through_the_dish():
    """Gust model 1 at the plant inputs (model1_plant_disturbance): front wind rocks the dish
    about EL, side wind about AZ; the rest of each axis moment is an axis torque; the yaw angle
    is the direction minus the antenna azimuth."""
    m = wind.K_T_34M / wind.K_F_34M
    front = wind.model1_plant_disturbance(1.0, 0.0)
    assert front == pytest.approx({"az_torque_nm": m, "el_torque_nm": 0.0,
                                   "az_dish_moment_nm": 0.0, "el_dish_moment_nm": m})
    side = wind.model1_plant_disturbance(1.0, 90.0)
    assert side == pytest.approx({"az_torque_nm": 0.0, "el_torque_nm": m,
                                  "az_dish_moment_nm": m, "el_dish_moment_nm": 0.0}, abs=1e-6)
    g1 = wind.GustGenerator(model=1, mean_speed_m_s=8.0, dt_s=0.02, seed=4, direction_deg=90.0)
    g2 = wind.GustGenerator(model=1, mean_speed_m_s=8.0, dt_s=0.02, seed=4, direction_deg=0.0)
    a, b = g1.step(antenna_az_deg=90.0), g2.step()       # the same yaw 0, the same gust
    assert a == pytest.approx(b)
    assert a["el_dish_moment_nm"] == pytest.approx(m * a["dish_force_n"])
    assert set(wind.DISTURBANCE_KEYS) <= set(a)


def test_reset_at_a_sample_period_is_a_new_generator_at_it():
    """`reset(dt_s=...)` (the lock-step node's restart, audit helper-115): after a set_dt the
    series starts over as a new generator at that period gives it, bit for bit (a plain
    reset kept the re-discretized filters, and a restarted run's first sample differed)."""
    for model in (1, 2, 3):
        g = wind.GustGenerator(model=model, seed=4)
        g.series(30)
        g.set_dt(0.001)
        g.series(30)
        g.reset(dt_s=0.02)
        ref = wind.GustGenerator(model=model, seed=4)
        assert g.dt_s == 0.02
        a, b = g.series(50), ref.series(50)
        assert all(np.array_equal(a[k], b[k]) for k in a), model
    with pytest.raises(ValueError):
        g.reset(dt_s=-1.0)


def test_eq_5_32_gives_4728_and_the_book_prints_4661():
    """Eq 5.32 with the book's values, 0.25 x 0.6126 x pi 34^3 / 4, is 4728 N s^2/m; the book
    prints k_T = 4661 (1.4 % less), which the gust gains use as printed (eq 5.37: 44.4 v^2)
    (audit helper-185, 5: ALPHA_P was defined and unused, the gap not said)."""
    k = wind.quadratic_law_torque_coefficient(0.25, 34.0)
    assert k == pytest.approx(4727.7, abs=0.5)
    assert wind.K_T_34M == 4661.0 and (k - wind.K_T_34M) / k == pytest.approx(0.014, abs=1e-3)
    assert wind.quadratic_law_torque_coefficient() == k     # the 34-m defaults
    # the steady part's pressure rho/2 (eq 5.3) vs the gust part's alpha_p (eq 5.30): 5 % apart
    assert 0.5 * wind.RHO_AIR / wind.ALPHA_P == pytest.approx(1.053, abs=1e-3)


def test_the_davenport_filter_low_frequency_density_at_low_rates():
    """DavenportFilter's unit-variance normalization puts the power of eq 5.16 above the Nyquist
    frequency back into the band: its low-frequency density is above eq 5.16's by 1.001x at dt
    0.02 s, 1.010x at 0.1, 1.077x at 0.5, 1.123x at 1 s (audit helper-185, 7, said in its
    docstring)."""
    H = wind.davenport_filter_tf()
    var_c = float(ct.norm(ct.ss(H), p=2)) ** 2
    f = np.array([1e-4])
    cont = 2.0 * np.abs(H(2j * np.pi * f)) ** 2 / var_c
    for dt, ratio in ((0.02, 1.001), (0.1, 1.010), (0.5, 1.077), (1.0, 1.123)):
        assert wind.DavenportFilter(dt).one_sided_psd(f)[0] / cont[0] == pytest.approx(
            ratio, abs=1.5e-3), dt
    assert "1.123x at 1 s" in " ".join(wind.DavenportFilter.__doc__.split())
