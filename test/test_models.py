"""Tests of core/models.py: rigid loop (eq 2.1-2.3), discretization (eq 2.34-2.40), the 34-m
velocity loop (Fig. 2.8-2.10, Ch. 2.5, Ch. 3.2.4) and the position-loop calibration of Fig. 7.7."""

import math
import warnings

import numpy as np
import pytest
import control as ct
from scipy.linalg import expm

from antenna_pointing.core import models as M

warnings.filterwarnings("ignore", category=FutureWarning)

DT_SERVO = 0.02  # 50 Hz position loop


# ---------------------------------------------------------------- helpers (local, no metrics.py)
def settling_time(t, y, target, band=0.03):
    out = np.nonzero(np.abs(y - target) > band * abs(target))[0]
    if len(out) == 0:
        return 0.0
    if out[-1] + 1 >= len(t):
        return math.inf
    return t[out[-1] + 1]


def p_loop(G, kp, dt=DT_SERVO):
    """Discrete P position loop u = kp (r - encoder) around the ZOH-sampled plant (Fig. 7.1)."""
    P = M.discretize(G[0, 0], dt)
    return ct.feedback(kp * P, 1)


def max_abs_pole(G, kp):
    return float(np.max(np.abs(np.linalg.eigvals(p_loop(G, kp).A))))


def freq_hz_mag(sys, f):
    return np.abs(np.asarray(sys(2j * np.pi * np.asarray(f))))


def bandwidth_hz(G):
    f = np.logspace(-2, 1.5, 4000)
    h = freq_hz_mag(G[1, 0], f)
    return f[np.nonzero(h < 1 / math.sqrt(2))[0][0]]


@pytest.fixture(scope="module")
def el_model():
    return M.dsn34m_velocity_loop("el")


@pytest.fixture(scope="module")
def az_model():
    return M.dsn34m_velocity_loop("az", 45.0)


# ---------------------------------------------------------------- rigid (eq 2.1-2.3)
def test_rigid_step_matches_eq_2_3():
    J, ko = 2.0, 30.0
    T = J / ko
    G = M.rigid_velocity_loop(J, ko)
    t = np.linspace(0, 1.0, 501)
    r = ct.step_response(G, t)
    pos, rate = r.outputs[0][0], r.outputs[1][0]
    np.testing.assert_allclose(rate, 1 - np.exp(-t / T), atol=1e-9)
    np.testing.assert_allclose(pos, t - T * (1 - np.exp(-t / T)), atol=1e-9)
    # bandwidth B = ko/J rad/s (Ch. 2.1)
    assert abs(freq_hz_mag(G[1, 0], ko / J / (2 * np.pi)) - 1 / math.sqrt(2)) < 1e-9


def test_rigid_defaults_and_disturbance_form():
    G = M.rigid_velocity_loop()
    assert G.ninputs == 1 and G.noutputs == 2
    Gd = M.rigid_velocity_loop(1.0, 20.0, with_disturbances=True)
    assert Gd.ninputs == 3 and Gd.noutputs == 3
    # constant torque tau gives a steady rate error tau/ko rad/s
    rate_per_nm = float(freq_hz_mag(Gd[1, 1], 1e-6))
    assert rate_per_nm == pytest.approx(math.degrees(1 / 20.0))
    with pytest.raises(ValueError):
        M.rigid_velocity_loop(0.0, 20.0)


# ---------------------------------------------------------------- discretization (eq 2.34-2.40)
def test_discretize_is_eq_2_34():
    G = M.dsn34m_velocity_loop("el")
    dt = 0.001
    Gd = M.discretize(G, dt)
    A, B = np.asarray(G.A), np.asarray(G.B)
    n, m = B.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = A * dt, B * dt
    E = expm(big)
    np.testing.assert_allclose(Gd.A, E[:n, :n], atol=1e-9)
    np.testing.assert_allclose(Gd.B, E[:n, n:], atol=1e-9)
    np.testing.assert_allclose(Gd.C, G.C)
    assert Gd.dt == dt


@pytest.mark.parametrize("omega,zeta,dt,tol", [(13.2, 0.0, 0.02, 1e-12),
                                                (13.2, 0.01, 0.001, 2e-4),
                                                (24.3, 0.02, 0.01, 6e-3)])
def test_modal_discrete_blocks_vs_zoh(omega, zeta, dt, tol):
    b = 0.7
    A, B, C = M.modal_block(omega, zeta, b, 1.0, 0.0)
    sd = ct.sample_system(ct.ss(A, B, C, 0), dt, "zoh")
    Ad, S = M.modal_discrete_blocks(omega, zeta, dt)
    np.testing.assert_allclose(Ad, sd.A, atol=tol)
    np.testing.assert_allclose(S @ B, sd.B, atol=tol * abs(b) * dt + 1e-15)
    # printed sign convention of eq 2.37/2.39 = diag(-1, 1) similarity
    Adb, Sb = M.modal_discrete_blocks(omega, zeta, dt, book_signs=True)
    T = np.diag([-1.0, 1.0])
    np.testing.assert_allclose(T @ Adb @ T, Ad, atol=1e-15)
    np.testing.assert_allclose(T @ Sb @ T, S, atol=1e-15)
    # poles, eq 2.40
    z = np.sort_complex(np.linalg.eigvals(Ad))
    r = math.exp(-zeta * omega * dt)
    expect = np.sort_complex(r * np.exp(np.array([-1j, 1j]) * omega * dt))
    np.testing.assert_allclose(z, expect, atol=1e-12)


def test_modal_structure_rigid_mode_and_blocks():
    st = M.modal_structure(M.EL_STRUCTURE)
    assert st.nstates == 2 * (1 + len(M.EL_STRUCTURE.modes))
    ev = np.linalg.eigvals(st.A)
    assert np.sum(np.abs(ev) < 1e-9) == 2  # rigid-body double pole at 0 (eq 2.32)
    freqs = sorted({round(abs(e.imag) / (2 * np.pi), 2) for e in ev if abs(e) > 1e-9})
    assert freqs == pytest.approx([2.10, 2.88, 2.99, 3.87], abs=0.01)


# ---------------------------------------------------------------- 34-m velocity loop
@pytest.mark.parametrize("axis", ["az", "el"])
def test_dsn34m_shape_fig_2_10(axis):
    G = M.dsn34m_velocity_loop(axis)
    assert G.ninputs == 3 and G.noutputs == 3
    assert list(G.input_labels) == list(M.INPUTS)
    assert list(G.output_labels) == list(M.OUTPUTS)
    ev = np.linalg.eigvals(G.A)
    assert np.sum(np.abs(ev) < 1e-8) == 1  # only the rigid-body integrator
    assert np.all(ev[np.abs(ev) >= 1e-8].real < 0)
    H = G[1, 0]  # velocity command -> encoder rate
    assert freq_hz_mag(H, 0.001) == pytest.approx(1.0, abs=1e-3)
    # position TF ~ integrator up to ~1 Hz (Fig. 7.2): |P| * w within a factor 1.5 of 1
    f = np.logspace(-2, 0, 50)
    pw = freq_hz_mag(G[0, 0], f) * 2 * np.pi * f
    assert np.all((pw > 0.9) & (pw < 1.5))
    # resonances between 2 and 4 Hz, roll-off above
    f2 = np.linspace(1.0, 10.0, 3000)
    h = freq_hz_mag(H, f2)
    assert 2.0 <= f2[np.argmax(h)] <= 4.0
    assert h.max() > 3.0
    assert freq_hz_mag(H, 10.0) < 0.1
    assert 1.0 < bandwidth_hz(G) < 4.0


def test_beam_includes_structural_deformation(el_model):
    # at low frequency the beam follows the encoder; near the first mode it deviates
    f = 0.01
    assert freq_hz_mag(el_model[2, 0], f) == pytest.approx(freq_hz_mag(el_model[0, 0], f),
                                                           rel=1e-3)
    f1 = 2.1
    assert abs(freq_hz_mag(el_model[2, 0], f1) - freq_hz_mag(el_model[0, 0], f1)) > 1e-3


def test_drive_parameter_study_ch_2_5():
    base = bandwidth_hz(M.dsn34m_velocity_loop("el"))
    # Fig. 2.12: softer gearbox lowers the bandwidth; Fig. 2.14: heavier motor lowers it a lot
    assert bandwidth_hz(M.dsn34m_velocity_loop("el", kg=1.7e4)) < 0.85 * base
    assert bandwidth_hz(M.dsn34m_velocity_loop("el", Jm=14.0)) < 0.5 * base
    # Fig. 2.13: lighter motor changes the bandwidth insignificantly
    assert bandwidth_hz(M.dsn34m_velocity_loop("el", Jm=0.014)) == pytest.approx(base, rel=0.1)


def test_drive_ratio_consistent_with_table_2_1_and_ch_11():
    d = M.DSN34M_DRIVE
    assert d.n_total == pytest.approx(716.2 * 0.8 / 0.0384)
    assert d.n_total == pytest.approx(9.1e5 / 61, rel=1e-3)  # Ch. 11 friction test: motor vs axis torque


def test_overrides_and_errors():
    with pytest.raises(ValueError):
        M.dsn34m_velocity_loop("xx")
    with pytest.raises(ValueError):
        M.dsn34m_velocity_loop("el", not_a_param=1.0)
    G = M.dsn34m_velocity_loop("el", modes=())
    assert G.nstates == 18 - 8
    G2 = M.dsn34m_velocity_loop("el", inertia=3e7)
    assert not np.allclose(G2.A, M.dsn34m_velocity_loop("el").A)


def test_az_depends_on_elevation_el_does_not():
    a10 = M.dsn34m_velocity_loop("az", 10.0)
    a90 = M.dsn34m_velocity_loop("az", 90.0)
    assert not np.allclose(a10.A, a90.A)
    np.testing.assert_allclose(M.dsn34m_velocity_loop("el", 10.0).A,
                               M.dsn34m_velocity_loop("el", 80.0).A)
    s45 = M.az_structure_at_elevation(45.0)
    assert s45.inertia == pytest.approx(M.AZ_STRUCTURE.inertia)
    assert s45.modes[0].freq_hz == pytest.approx(2.10)
    # inertia grows and first frequency / damping decrease with elevation (Fig. 3.10a)
    s0, s90 = M.az_structure_at_elevation(0.0), M.az_structure_at_elevation(90.0)
    assert s0.inertia < s45.inertia < s90.inertia
    assert s0.modes[0].freq_hz > s90.modes[0].freq_hz
    assert s0.modes[0].zeta > s90.modes[0].zeta
    fixed = M.dsn34m_velocity_loop("az", 90.0, elevation_dependent=False)
    np.testing.assert_allclose(fixed.A, M.dsn34m_velocity_loop("az", 45.0).A)


# ---------------------------------------------------------------- calibration, Fig. 7.7 / Ch. 7.4.2
@pytest.mark.parametrize("axis", ["az", "el"])
def test_fig_7_7_low_gain_settles_in_6_s_without_overshoot(axis):
    G = M.dsn34m_velocity_loop(axis)
    cl = p_loop(G, 0.6)
    assert max_abs_pole(G, 0.6) < 1.0
    t = np.arange(0, 20, DT_SERVO)
    r_mdeg = 20.0
    y = r_mdeg * np.squeeze(ct.step_response(cl, t).outputs)
    ts = settling_time(t, y, r_mdeg)
    overshoot_pct = max(0.0, (y.max() - r_mdeg) / r_mdeg * 100)
    assert 4.2 <= ts <= 7.8, ts       # book: 6 s (+-30 %)
    assert overshoot_pct < 1.0         # book: no overshoot


@pytest.mark.parametrize("axis", ["az", "el"])
def test_fig_7_7_high_gain_is_unstable(axis):
    G = M.dsn34m_velocity_loop(axis)
    assert max_abs_pole(G, 1.6) >= 1.0  # undying vibrations
    kc = critical_gain(G)
    assert 0.6 * 1.5 < kc < 1.6  # gain margin of kp=0.6 at least 1.5


def critical_gain(G):
    lo, hi = 0.05, 10.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if max_abs_pole(G, mid) < 1.0:
            lo = mid
        else:
            hi = mid
    return lo


def test_flexibility_limits_gain():
    # the same drive with rigid structure (no flexible modes) tolerates a higher gain
    rigid_struct = M.dsn34m_velocity_loop("el", modes=())
    assert critical_gain(rigid_struct) > critical_gain(M.dsn34m_velocity_loop("el")) * 1.3


@pytest.mark.parametrize("el", [0.0, 10.0, 30.0, 60.0, 90.0])
def test_az_calibration_holds_over_elevation(el):
    G = M.dsn34m_velocity_loop("az", el)
    assert max_abs_pole(G, 0.6) < 1.0
    assert max_abs_pole(G, 1.6) >= 1.0


# ---------------------------------------------------------------- models built once per process
def test_built_models_are_kept_and_handed_out_as_copies():
    """`built_once`: the same arguments give the model built the first time (the same
    matrices and signal names), each caller its own arrays; other arguments another model."""
    a = M.dsn34m_velocity_loop("az", 30.0)
    b = M.dsn34m_velocity_loop("az", 30.0)
    assert a is not b and a.A is not b.A
    for m in "ABCD":
        np.testing.assert_array_equal(getattr(a, m), getattr(b, m))
    assert a.input_labels == b.input_labels == list(M.INPUTS)
    assert a.output_labels == b.output_labels == list(M.OUTPUTS)
    assert a.isctime() and b.isctime() and a.name == b.name
    a.A[0, 0] += 1.0                         # a caller changing its copy changes no other one
    c = M.dsn34m_velocity_loop("az", 30.0)
    np.testing.assert_array_equal(c.A, b.A)
    other = M.dsn34m_velocity_loop("az", 60.0)
    assert not np.array_equal(other.A, b.A)  # the AZ model depends on the elevation
    # the same model as building it from its blocks every time
    fresh = M.velocity_loop_from.__wrapped__(*M._dsn34m_parts("az", 30.0, {}))
    np.testing.assert_array_equal(fresh.A, b.A)
    np.testing.assert_array_equal(fresh.B, b.B)


def test_built_once_bounds_its_cache_and_builds_unhashable_arguments_each_time():
    calls = []

    @M.built_once
    def build(k, modes=()):
        calls.append(k)
        return ct.ss([[-1.0 * (k + 1)]], [[1.0]], [[1.0]], [[0.0]])

    for k in range(M.MODEL_CACHE_SIZE + 10):
        build(k)
    assert build.cache_len() == M.MODEL_CACHE_SIZE
    n = len(calls)
    build(M.MODEL_CACHE_SIZE + 9)            # kept: not built again
    assert len(calls) == n
    build(0)                                 # the oldest went first: built again
    assert len(calls) == n + 1
    build(1, modes=[1, 2])                   # a list does not hash: built, not kept
    build(1, modes=[1, 2])
    assert calls[-2:] == [1, 1]


def test_the_models_without_the_velocity_loop_have_no_velocity_input():
    """Gust model 3 enters a velocity loop's input (eq 5.39-5.40); the torque plants of Ch. 10
    keep the input for the 3x3 form, not connected (it was an acceleration: audit helper-185,
    1). The torque input is connected."""
    for sys in (M.rigid_torque_plant(2.0, with_disturbances=True),
                M.dsn34m_no_velocity_loop("az"), M.dsn34m_no_velocity_loop("el")):
        w = 1e-2
        g = np.asarray(sys(1j * w))
        assert np.all(g[:, 2] == 0.0), sys.name
        assert abs(g[0, 1]) > 0.0 and abs(g[0, 0]) > 0.0, sys.name
