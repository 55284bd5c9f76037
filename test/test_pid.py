"""Tests of core/pid.py (PID, eq 10.2, Table 10.1), the single-loop plant (Ch. 10) and 'pid' in
core/switching.py."""
import math
import warnings

import control as ct
import numpy as np
import pytest

from antenna_pointing.core import lmt, models, switching
from antenna_pointing.core.controller import PIAxisController
from antenna_pointing.core.pid import NODE_PARAMS, TABLE_10_1, PIDAxisController
from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant
from antenna_pointing.core.scenarios_control import simulate_axis

warnings.filterwarnings("ignore")
INF = math.inf
DT = 0.001


def _pid(**kw):
    base = dict(antiwindup=False, rate_limit_deg_s=INF, accel_limit_deg_s2=INF, tau_s=0.0)
    return PIDAxisController(DT, **{**base, **kw})


@pytest.mark.parametrize("d_on_measurement", [False, True])
def test_pid_closed_loop_rigid_without_velocity_loop_matches_eq_10_7(d_on_measurement):
    g = TABLE_10_1["without_velocity_loop"]
    cfg = PlantConfig(model="rigid", rigid_inertia=1.0, limits_enabled=False,
                      velocity_loop=False)
    r = simulate_axis(_pid(kp=g["kp"], ki=g["ki"], kd=g["kd"], d_on_measurement=d_on_measurement),
                      4.0, "el", r_func=lambda t: 1.0, plant_config=cfg, dt_s=DT)
    s = ct.tf("s")
    num = (g["kp"] * s + g["ki"]) if d_on_measurement else (g["kd"] * s ** 2 + g["kp"] * s + g["ki"])
    T = num / (s ** 3 + g["kd"] * s ** 2 + g["kp"] * s + g["ki"])     # eq 10.7
    y = ct.forced_response(T, r["t"], np.ones_like(r["t"])).y[0]
    # discrete 1 kHz controller vs the continuous eq 10.7: after the first 20 ms (the derivative
    # kick of a raw step is one tick long in discrete time) they agree to < 1 % of the step
    m = r["t"] >= 0.02
    assert np.max(np.abs(r["y"][m] - y[m])) < 0.03
    assert abs(r["y"][-1] - 1.0) < 0.03          # 3 % band at 4 s (settling 3.5 s, Fig. 10.2a)
    # exact: the discrete closed loop (ZOH J s^2 plant + the PID's linear form) tick for tick
    pd = ct.sample_system(models.rigid_torque_plant(1.0)[0, 0], DT, "zoh")
    k = lmt.controller_ss(_pid(kp=g["kp"], ki=g["ki"], kd=g["kd"],
                               d_on_measurement=d_on_measurement))
    k = ct.ss(k.A, k.B, k.C, k.D, DT, inputs=["r", "y"], outputs=["u"], name="k")
    pd = ct.ss(pd.A, pd.B, pd.C, pd.D, DT, inputs=["u"], outputs=["y"], name="p")
    cl = ct.interconnect([k, pd], connections=[["p.u", "k.u"], ["k.y", "p.y"]],
                         inplist=["k.r"], outlist=["p.y"])
    yd = ct.forced_response(cl, r["t"], np.ones_like(r["t"])).y[0]
    assert np.max(np.abs(r["y"] - yd)) < 1e-6


def test_pid_closed_loop_rigid_with_velocity_loop_matches_eq_10_3():
    g = TABLE_10_1["with_velocity_loop"]
    cfg = PlantConfig(model="rigid", rigid_inertia=1.0, rigid_ko=g["ko"], limits_enabled=False)
    r = simulate_axis(_pid(kp=g["kp"], ki=g["ki"], kd=0.0), 8.0, "el", r_func=lambda t: 1.0,
                      plant_config=cfg, dt_s=DT)
    s = ct.tf("s")
    T = g["ko"] * (g["kp"] * s + g["ki"]) / (s ** 3 + g["ko"] * s ** 2 + g["ko"] * g["kp"] * s
                                             + g["ko"] * g["ki"])
    y = ct.forced_response(T, r["t"], np.ones_like(r["t"])).y[0]
    assert np.max(np.abs(r["y"] - y)) < 0.01


def test_pi_alone_cannot_stabilize_js2():
    """eq 10.6: J s^3 + kp s + ki is unstable for any positive kp, ki."""
    A = np.asarray(models.rigid_torque_plant(1.0).A)
    assert np.allclose(A, [[0, 1], [0, 0]])
    s = ct.tf("s")
    T = (300 * s + 240) / (s ** 3 + 300 * s + 240)
    assert max(np.real(T.poles())) > 0


def test_rigid_torque_plant_and_34m_without_velocity_loop():
    p = VelocityLoopPlant(PlantConfig(model="rigid", velocity_loop=False, limits_enabled=False))
    for _ in range(50):
        s = p.step(0.0, 2.0, 0.02)            # drive command 2 -> 2 deg/s^2 (J = 1)
    assert s.el_deg - 45.0 == pytest.approx(0.5 * 2.0 * 1.0 ** 2, rel=1e-6)
    sys = models.dsn34m_no_velocity_loop("el")
    w = 1e-2
    assert abs(sys(1j * w)[0, 0]) * w * w == pytest.approx(1.0, rel=1e-3)   # normalized 1/s^2
    q = VelocityLoopPlant(PlantConfig(velocity_loop=False, limits_enabled=False))
    q.step(0.0, 0.0, 0.02)
    with pytest.raises(ValueError):
        VelocityLoopPlant(PlantConfig(model="lmt50m", velocity_loop=False))
    assert VelocityLoopPlant().validate({"velocity_loop": 1}) is not None


def test_bumpless_set_params():
    """Gain changes with a 5-mdeg error standing (the antenna held off the command): the
    unlimited output for the last inputs is unchanged by each, and the next tick's output at
    the same inputs moves by about one integral step, not by the gain change (kp 10 -> 20
    alone would bump it 50 mdeg/s; audit helper-106: the last check could not fail)."""
    c = PIDAxisController(DT, kp=10.0, ki=6.0, kd=5.0, tau_s=0.05, feedforward=True)
    c.reset(0.0)
    for k in range(300):
        u, _ = c.step(0.01 * min(1.0, k / 100), 0.0, 0.005)
    before = c._uo_at_last_inputs()
    for change in (dict(kp=20.0), dict(kd=1.0), dict(ki=3.0), dict(d_on_measurement=True),
                   dict(tau_s=0.2)):
        c.set_params(**change)
        assert c._uo_at_last_inputs() == pytest.approx(before, abs=1e-9), change
    c.step(c._last_r, 0.0, c._last_y)
    assert abs(c._last_uo - before) < 0.005, (c._last_uo, before)


@pytest.mark.parametrize("bad", [dict(kp=-1.0), dict(kd=float("nan")), dict(tau_s=-0.1),
                                 dict(ki=float("inf")), dict(kd="5"), dict(d_on_measurement=1),
                                 dict(ki_guard=True), dict(nope=1.0), dict(cpp_kv=5000.0)])
def test_rejected_gains(bad):
    c = PIDAxisController(DT, kp=1.0, ki=0.5, kd=0.1)
    before = c.params()
    assert c.validate(bad) is not None
    with pytest.raises(ValueError):
        c.set_params(**bad)
    assert c.params() == before
    if not ({"nope", "ki_guard"} & set(bad)):   # unknown keywords: TypeError at construction
        with pytest.raises(ValueError):
            PIDAxisController(DT, **{**dict(kp=1.0), **bad})


def test_linear_model_matches_object():
    c = PIDAxisController(DT, kp=10.0, ki=6.0, kd=5.0, tau_s=0.2, feedforward=True,
                          antiwindup=False, rate_limit_deg_s=INF, accel_limit_deg_s2=INF)
    k = lmt.controller_ss(c)
    rng = np.random.default_rng(0)
    r, y = rng.standard_normal(200), rng.standard_normal(200)
    c.reset(0.0)
    u_obj = []
    rp = 0.0
    for rk, yk in zip(r, y):
        u_obj.append(c.step(rk, (rk - rp) / DT, yk)[0])
        rp = rk
    u_lin = ct.forced_response(k, np.arange(200) * DT, np.vstack([r, y])).y[0]
    assert np.allclose(u_obj, u_lin, atol=1e-9 * max(1, np.max(np.abs(u_obj))))


def test_switching_pid_type_and_node_params():
    names = [p[0] for p in NODE_PARAMS]
    assert names[:4] == ["pid_kp", "pid_ki", "pid_kd", "pid_tau_s"]
    assert all(len(p) == 5 for p in NODE_PARAMS)
    assert "pid" in switching.CONTROLLER_TYPES
    values = dict(controller_type="pi", kp=0.6, ki=0.06, ki_guard=True, kaw=2.0, feedforward=True,
                  antiwindup=True, cpp=False, cpp_ko=0.88, cpp_kv=5.0, cpp_beta=20.0,
                  cpp_accel_fraction=0.9, rate_limit_deg_s=0.8, accel_limit_deg_s2=0.4,
                  pid_kp=1.0, pid_ki=0.2, pid_kd=0.1, pid_tau_s=0.05)
    bank = switching.ControllerBank(0.02, values, model_factory=None)
    y = 0.0
    for _ in range(50):
        u_az, u_el, _ = bank.step(0.01, 45.0, 0.0, 0.0, y, 45.0)
        y += u_az * 0.02
    new = dict(values, controller_type="pid")
    reason, staged = bank.validate(new, {"controller_type": "pid"})
    assert reason is None
    u_last = bank.axes["az"].last_output_deg_s
    bank.apply(new, {"controller_type": "pid"}, staged)
    assert isinstance(bank.axes["az"], PIDAxisController)
    u_first, _, _ = bank.step(0.01, 45.0, 0.0, 0.0, y, 45.0)
    assert abs(u_first - u_last) <= 0.4 * 0.02 + 1e-9
    names, vals = switching.gain_report(bank.axes["az"])
    assert "kd" in names and vals[names.index("kd")] == pytest.approx(0.1)
    bank.apply(dict(new, pid_kd=0.3), {"pid_kd": 0.3}, None)
    assert bank.axes["el"].kd == pytest.approx(0.3)
    bad = dict(new, pid_kd=-1.0)
    assert bank.validate(bad, {"pid_kd": -1.0})[0] is not None


@pytest.mark.parametrize("toggle_on", [True, False])
def test_a_cpp_switch_gives_no_derivative_kick(toggle_on):
    """Audit (helper-59, low): switching cpp on a PID with kd > 0 kept the derivative's last
    input: the next tick differentiated the jump from r to rp (or back), uo about +-65 deg/s
    at kd 0.5, and the anti-windup moved the integral (ei 0.13 -> 3.5, or -16.9)."""
    c = PIDAxisController(kp=2.2, ki=1.4, kd=0.5, tau_s=0.05, cpp=not toggle_on,
                          rate_limit_deg_s=0.8, accel_limit_deg_s2=0.4)
    y, uos = 0.0, []
    for k in range(140):
        if k == 100:
            c.set_params(cpp=toggle_on)
        u, s = c.step(10.0, 0.0, y)
        uos.append(s.velocity_command_unlimited_deg_s)
        y += 0.02 * u
    assert max(abs(v) for v in uos[100:]) < 10.0, max(abs(v) for v in uos[100:])   # was 65


@pytest.mark.parametrize("bad", ["command", "encoder", "intermittent"])
def test_single_loop_bad_inputs_brake_the_axis(bad):
    """Review (helper-62, medium): in single loop the output is a torque, and the bad-input
    tick's zero output let the J s^2 axis coast at 0.8 deg/s through a 6-deg soft limit (to
    8.7 deg). It now brakes the last measured rate at the acceleration limit."""
    dt = 0.02
    c = PIDAxisController(dt, kp=10, ki=6, kd=5, tau_s=0.01, single_loop=True, kaw=2.0,
                          cpp=True, rate_limit_deg_s=0.8, accel_limit_deg_s2=0.4)
    c.limiter.set_position_limits(-270.0, 6.0, 0.5, 0.1)
    y = v = 0.0
    ymax, vmax = -1e9, 0.0
    for k in range(int(12 / dt)):
        late = k * dt >= 5.0
        # intermittent (review helper-64): one good tick in 51 made a one-tick rate of 51
        # ticks of motion, 5.8 deg/s, and the brake drove the axis at it
        cmd_bad = late and (bad == "command" or (bad == "intermittent" and k % 51))
        r = math.nan if cmd_bad else 10.0
        u, _ = c.step(r, 0.0, math.nan if late and bad == "encoder" else y)
        assert abs(u) <= 0.4 + 1e-12
        y += v * dt + 0.5 * u * dt * dt
        v += u * dt
        ymax, vmax = max(ymax, y), max(vmax, abs(v))
    assert ymax < 6.0 + 1e-3 and vmax <= 0.8 * 1.25, (ymax, vmax)
    if bad != "intermittent":
        assert abs(v) < 1e-3, v
    # after a reset at rest, bad inputs leave the axis at rest (a stale rate pushed it)
    c.reset(20.0)
    y, v = 20.0, 0.0
    for _ in range(500):
        u, _ = c.step(math.nan, 0.0, y)
        y += v * dt + 0.5 * u * dt * dt
        v += u * dt
    assert y == pytest.approx(20.0, abs=1e-9) and v == pytest.approx(0.0, abs=1e-9)


def test_single_loop_brake_estimate_is_robust():
    """Review (helper-65): the single-loop brake's rate (1) took the start position for a
    reading (y0 0, encoder 45: +1 deg/s on the first tick, then driven at -1 deg/s on a NaN
    encoder), (2) took one difference over NaN-encoder ticks as one tick's, and (3) braked the
    whole one-tick rate at once: 1e-3 deg of encoder noise gave full torque on 91 % of the
    ticks. Now a filtered estimate, braked over 10 ticks."""
    dt = 0.02
    def make():
        return PIDAxisController(dt, kp=10, ki=6, kd=5, tau_s=0.01, single_loop=True,
                                 kaw=2.0, cpp=True, rate_limit_deg_s=0.8,
                                 accel_limit_deg_s2=0.4)
    c = make()                                   # y0 0, the encoder at 45
    y, v = 45.0, 0.0
    for k in range(500):
        u, _ = c.step(45.0 if k == 0 else math.nan, 0.0, y if k == 0 else math.nan)
        y += v * dt + 0.5 * u * dt * dt
        v += u * dt
    assert abs(y - 45.0) < 0.01 and abs(v) < 1e-6, (y, v)     # (was 45 -> 36.2 deg)
    c = make()
    c.reset(10.0)
    rng = np.random.default_rng(1)
    y, v, full = 10.0, 0.0, 0
    for k in range(3000):                        # bad commands, a noisy encoder at rest
        u, _ = c.step(math.nan, 0.0, y + 1e-3 * rng.standard_normal())
        full += abs(u) >= 0.4 - 1e-12
        y += v * dt + 0.5 * u * dt * dt
        v += u * dt
    assert full < 0.05 * 3000 and abs(y - 10.0) < 0.01, (full, y)


def test_a_single_loop_handover_carries_the_brake_rate_estimate():
    """Review (helper-65, low): a hand-over reset the bad-input brake's rate estimate to rest,
    so a NaN encoder right after it let an axis moving at 0.5 deg/s coast (5 deg in 10 s)."""
    from antenna_pointing.core.switching import handover
    dt = 0.02

    def make():
        return PIDAxisController(dt, kp=10, ki=6, kd=5, tau_s=0.01, single_loop=True,
                                 kaw=2.0, cpp=True, rate_limit_deg_s=0.8,
                                 accel_limit_deg_s2=0.4)
    old = make()
    y, v = 0.0, 0.0
    for k in range(400):                         # a ramp at 0.5 deg/s
        u, _ = old.step(0.5 * k * dt, 0.5, y)
        y += v * dt + 0.5 * u * dt * dt
        v += u * dt
    assert v == pytest.approx(0.5, abs=0.05)
    new = make()
    handover(old, new)
    for _ in range(500):                         # then bad commands and no encoder
        u, _ = new.step(math.nan, 0.0, math.nan)
        y += v * dt + 0.5 * u * dt * dt
        v += u * dt
    assert abs(v) < 0.05, v


#: the servo period of the ramp runs below (the 34-m rate, 50 Hz)
RAMP_DT = 0.02


def _ramp_run(switch, n=3000, k_switch=1500, rate=0.1):
    """A 0.1-deg/s ramp on an ideal velocity loop (y += u dt), tracked by a PI with
    feedforward; ``switch(ctl)`` at ``k_switch`` returns the controller that goes on. The
    largest |servo error| (mdeg) after the switch."""
    ctl = PIAxisController(RAMP_DT, kp=0.6, ki=0.06, feedforward=True, rate_limit_deg_s=1.0,
                           accel_limit_deg_s2=0.4)
    y, e_max = 0.0, 0.0
    for k in range(n):
        if k == k_switch:
            ctl = switch(ctl)
        r = rate * k * RAMP_DT
        u, _ = ctl.step(r, rate, y)
        if k >= k_switch:
            e_max = max(e_max, abs(1000.0 * (r - y)))
        y += u * RAMP_DT
    return e_max


def _ramp_pid(**kw):
    base = dict(kp=0.6, ki=0.06, kd=1.0, tau_s=0.2, feedforward=True, rate_limit_deg_s=1.0,
                accel_limit_deg_s2=0.4)
    return PIDAxisController(RAMP_DT, **{**base, **kw})


def test_derivative_on_the_encoder_is_bumpless_at_a_hand_over_and_a_toggle():
    """Audit helper-77, H1: with the derivative on the encoder the filtered derivative of an
    axis moving at v is -v, and a hand-over started it at rest (0), a toggle of
    d_on_measurement kept the old signal's: kd v came in unabsorbed, 115 mdeg of servo error
    on a 0.1-deg/s ramp at kd 1 (and the test above only compared the re-solved output)."""
    def to_pid(dmeas):
        def switch(old):
            new = _ramp_pid(d_on_measurement=dmeas)
            switching.handover(old, new)
            return new
        return switch
    assert _ramp_run(to_pid(False)) < 0.05
    assert _ramp_run(to_pid(True)) < 0.05

    def toggled(value):
        def switch(old):
            new = _ramp_pid(d_on_measurement=not value)
            switching.handover(old, new)
            new.set_params(d_on_measurement=value)
            return new
        return switch
    for value in (True, False):
        assert _ramp_run(toggled(value)) < 0.05, value


def test_derivative_restarts_after_bad_inputs():
    """Audit helper-77, L2: the first good tick after a run of bad ones differenced the whole
    gap's change at once (a kick of -0.27 deg/s on a 0.1-deg/s ramp after 10 NaN ticks)."""
    c = _ramp_pid(d_on_measurement=True, tau_s=0.01)
    y, out = 0.0, []
    for k in range(400):
        r = 0.1 * k * RAMP_DT
        bad = 200 <= k < 210
        u, st = c.step(math.nan if bad else r, 0.1, y)
        if k == 210:
            out.append(st.velocity_command_unlimited_deg_s)
        y += u * RAMP_DT
    assert out[0] > 0.0, out


def test_single_loop_is_not_changed_at_runtime():
    """Audit helper-77, L4: set_params(single_loop=True) on a running PID turned its output
    from a velocity command into a torque, silently (the node's parameter is read-only; the
    class took it)."""
    c = _ramp_pid()
    reason = c.validate({"single_loop": True})
    assert reason is not None and "built" in reason
    with pytest.raises(ValueError):
        c.set_params(single_loop=True)
    assert c.single_loop is False and c.validate({"single_loop": False}) is None


def test_derivative_restarts_after_an_encoder_outage():
    """Review helper-79, L4: after an encoder outage (no steps; ControllerBank.resume at the
    return) the first tick differenced the whole outage's motion: -0.57 deg/s on a 0.1-deg/s
    ramp at kd 1 (the bad-input fix did not cover it)."""
    def mk():
        return PIDAxisController(RAMP_DT, kp=2.2, ki=1.4, kd=1.0, tau_s=0.01,
                                 d_on_measurement=True, feedforward=True)
    c, y, rate = mk(), 0.0, 0.1
    for k in range(500):
        u, _ = c.step(rate * k * RAMP_DT, rate, y)
        y += u * RAMP_DT
    y += 10 * rate * RAMP_DT                        # 10 ticks without the encoder
    bank = switching.ControllerBank.__new__(switching.ControllerBank)
    bank.axes = {'az': c, 'el': mk()}
    bank.resume(y, 45.0)
    _, st = c.step(rate * 510 * RAMP_DT, rate, y)
    assert st.velocity_command_unlimited_deg_s > 0.0, st
