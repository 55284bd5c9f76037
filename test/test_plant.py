"""Tests of core/plant.py: VelocityLoopPlant (limiters of Fig. 3.7, encoder, brake, params)."""

import math
import time
import warnings

import numpy as np
import pytest
import control as ct

from antenna_pointing.core import models as M
from antenna_pointing.core.plant import PlantConfig, PlantSample, VelocityLoopPlant, validate_config

warnings.filterwarnings("ignore", category=FutureWarning)

TICK = 0.02


def run(plant, az_cmd, el_cmd, seconds, **kw):
    out = []
    for _ in range(int(round(seconds / TICK))):
        out.append(plant.step(az_cmd, el_cmd, TICK, **kw))
    return out


def test_at_rest_after_reset():
    p = VelocityLoopPlant(PlantConfig(), az_deg=123.0, el_deg=33.0)
    s = run(p, 0.0, 0.0, 2.0)[-1]
    assert isinstance(s, PlantSample)
    assert s.t_s == pytest.approx(2.0)
    assert s.az_deg == pytest.approx(123.0, abs=1e-9)
    assert s.el_deg == pytest.approx(33.0, abs=1e-9)
    assert s.beam_el_deg == pytest.approx(33.0, abs=1e-9)
    assert abs(s.az_rate_deg_s) < 1e-9 and abs(s.el_rate_deg_s) < 1e-9
    p.reset(1.0, 2.0)
    s = p.step(0.0, 0.0, TICK)
    assert (s.az_deg, s.el_deg) == pytest.approx((1.0, 2.0), abs=1e-9)
    assert s.t_s == pytest.approx(TICK)


def naive_axis(plant, i, cmds_per_tick, n_per_tick, rl, al, torque=0.0, dish=0.0):
    """Reference: step the internal discrete model sample by sample with the Fig. 3.7 limiter."""
    ax = plant._axes[i]
    x = plant._x[i].copy()
    u = 0.0
    dt = plant.dt_s
    ys = []
    for c in cmds_per_tick:
        tgt = min(max(c, -rl), rl)
        for _ in range(n_per_tick):
            u += min(max(tgt - u, -al * dt), al * dt)
            x = ax.A @ x + ax.B @ np.array([u, torque, 0.0, dish])
        ys.append((ax.C @ x)[0])
    return np.array(ys), u


@pytest.mark.parametrize("model", ["dsn34m", "rigid"])
def test_closed_form_multistep_equals_sample_by_sample(model):
    # the torque drives the rigid axis thousands of degrees: no final limit switches here
    p = VelocityLoopPlant(PlantConfig(model=model, final_limits_enabled=False), 0.0, 40.0)
    rng = np.random.default_rng(3)
    cmds = np.concatenate([rng.uniform(-1.5, 1.5, 40), np.full(40, 0.3), np.zeros(40)])
    ref, u_ref = naive_axis(p, 1, cmds, 20, 0.8, 0.4, torque=500.0, dish=300.0)
    got = [p.step(0.0, c, TICK, disturbance={"el_torque_nm": 500.0,
                                             "el_dish_moment_nm": 300.0}).el_deg for c in cmds]
    np.testing.assert_allclose(got, ref, atol=1e-9)
    assert p.applied_rate_cmd_deg_s()[1] == pytest.approx(u_ref, abs=1e-12)


def test_rate_and_accel_limits_respected():
    p = VelocityLoopPlant(PlantConfig(), 0.0, 45.0)
    dt = p.dt_s
    u_prev = 0.0
    flags = []
    for k in range(6000):  # 6 s at the internal rate
        s = p.step(5.0, -5.0, dt)
        u_az, u_el = p.applied_rate_cmd_deg_s()
        assert abs(u_az) <= 0.8 + 1e-12 and abs(u_el) <= 0.8 + 1e-12
        assert abs(u_az - u_prev) <= 0.4 * dt * (1 + 1e-9)
        u_prev = u_az
        flags.append((s.az_rate_limited, s.az_accel_limited))
    assert all(f[0] for f in flags)
    assert flags[10][1] and not flags[-1][1]  # accelerating at first, at the rate limit later
    assert u_prev == pytest.approx(0.8)
    s = run(p, 5.0, -5.0, 10.0)[-1]
    assert s.az_rate_deg_s == pytest.approx(0.8, abs=1e-3)
    assert s.el_rate_deg_s == pytest.approx(-0.8, abs=1e-3)


def test_accel_limit_timing_at_servo_rate():
    p = VelocityLoopPlant(PlantConfig(), 0.0, 45.0)
    samples = run(p, 0.8, 0.0, 3.0)
    # 0.8 deg/s at 0.4 deg/s^2 takes 2 s: accel-limited during the first 2 s only
    lim = [s.az_accel_limited for s in samples]
    assert all(lim[:99]) and not any(lim[101:])
    assert not any(s.az_rate_limited for s in samples)
    # a command increment within accel_limit*tick is not flagged
    p2 = VelocityLoopPlant(PlantConfig(), 0.0, 45.0)
    assert not p2.step(0.4 * TICK, 0.0, TICK).az_accel_limited


def test_limits_disabled():
    p = VelocityLoopPlant(PlantConfig(limits_enabled=False), 0.0, 45.0)
    samples = run(p, 5.0, 0.0, 20.0)
    assert max(s.az_rate_deg_s for s in samples) > 5.0  # the step excites the resonances
    s = samples[-1]
    assert s.az_rate_deg_s == pytest.approx(5.0, rel=1e-2)
    assert not s.az_rate_limited and not s.az_accel_limited


def test_brake_decelerates_and_stops():
    p = VelocityLoopPlant(PlantConfig(), 0.0, 45.0)
    run(p, 0.8, 0.8, 5.0)
    samples = run(p, 0.8, 0.8, 6.0, brake=True)
    # decelerating through the accel limiter: ~2 s from 0.8 deg/s
    assert samples[25].az_rate_deg_s > 0.1
    assert p.applied_rate_cmd_deg_s() == (0.0, 0.0)
    last = samples[-1]
    # only the lightly damped structural ringing remains (a few mdeg/s)
    assert abs(last.az_rate_deg_s) < 0.01 and abs(last.el_rate_deg_s) < 0.01
    assert abs(samples[-1].az_deg - samples[-50].az_deg) < 1e-3
    # distance covered while braking ~ v^2/(2a) = 0.8 deg
    assert samples[-1].az_deg - samples[0].az_deg == pytest.approx(0.8, abs=0.05)


def test_encoder_quantization():
    q = 0.001
    p = VelocityLoopPlant(PlantConfig(encoder_resolution_deg=q), 0.0, 45.0)
    for s in run(p, 0.0123, 0.0071, 3.0):
        for v in (s.az_deg, s.el_deg):
            assert abs(v / q - round(v / q)) < 1e-6
    assert s.beam_az_deg != pytest.approx(s.az_deg, abs=1e-12)  # beam is not quantized


def test_noise_deterministic_with_seed():
    cfg = PlantConfig(encoder_noise_deg=1e-3, seed=42)
    a = [s.az_deg for s in run(VelocityLoopPlant(cfg), 0.0, 0.0, 4.0)]
    b = [s.az_deg for s in run(VelocityLoopPlant(cfg), 0.0, 0.0, 4.0)]
    c = [s.az_deg for s in run(VelocityLoopPlant(PlantConfig(encoder_noise_deg=1e-3, seed=7)),
                               0.0, 0.0, 4.0)]
    assert a == b
    assert a != c
    assert np.std(a) == pytest.approx(1e-3, rel=0.2)


@pytest.mark.parametrize("changes", [
    {"rate_limit_deg_s": -1.0},
    {"accel_limit_deg_s2": float("nan")},
    {"internal_rate_hz": 0.0},
    {"encoder_noise_deg": -1e-3},
    {"encoder_resolution_deg": float("inf")},
    {"model": "70m"},
    {"rigid_ko": 0.0},
    {"model": "rigid", "rigid_ko": 1e12, "rigid_inertia": 1e-3},
    {"seed": -1},
    {"limits_enabled": "yes"},
    {"no_such_param": 1},
])
def test_rejected_params_keep_old_values(changes):
    p = VelocityLoopPlant(PlantConfig(), 0.0, 45.0)
    run(p, 0.3, 0.2, 1.0)
    before_cfg, before_state = p.config, p.state()
    reason = p.validate(changes)
    assert isinstance(reason, str) and reason
    with pytest.raises(ValueError):
        p.set_params(**changes)
    assert p.config == before_cfg
    np.testing.assert_array_equal(p.state()["x_az"], before_state["x_az"])
    with pytest.raises(ValueError):
        VelocityLoopPlant(PlantConfig(**{k: v for k, v in changes.items()
                                         if k != "no_such_param"} or {"model": "bad"}))


def test_set_params_runtime_is_bumpless():
    p = VelocityLoopPlant(PlantConfig(), 0.0, 45.0)
    run(p, 0.5, 0.5, 3.0)
    s0 = p.step(0.5, 0.5, TICK)
    assert p.validate({"rate_limit_deg_s": 0.3}) is None
    p.set_params(rate_limit_deg_s=0.3, accel_limit_deg_s2=0.2)
    s1 = p.step(0.5, 0.5, TICK)
    assert abs(s1.az_deg - s0.az_deg) < 0.02  # no jump, only motion over one tick
    assert s1.az_rate_limited
    # internal-rate change keeps the continuous state
    pos = p.step(0.3, 0.3, TICK).az_deg
    p.set_params(internal_rate_hz=500.0)
    assert p.dt_s == pytest.approx(0.002)
    s2 = p.step(0.3, 0.3, TICK)
    assert abs(s2.az_deg - pos) < 0.6 * TICK
    assert s2.t_s == pytest.approx(s1.t_s + 2 * TICK)
    # model change while moving: the new model in steady motion at the current position and
    # rate (it was put at rest: a 0.3 deg/s stop in one tick, 15 deg/s^2)
    p.set_params(model="rigid")
    s3 = p.step(0.3, 0.3, TICK)
    assert s3.az_deg == pytest.approx(s2.az_deg + s2.az_rate_deg_s * TICK, abs=1e-3)
    assert s3.az_rate_deg_s == pytest.approx(s2.az_rate_deg_s, abs=0.01)
    # a parameter of the model not in use changes nothing
    q = VelocityLoopPlant(PlantConfig(), 0.0, 45.0)
    run(q, 0.5, 0.5, 3.0)
    r0 = q.step(0.5, 0.5, TICK)
    q.set_params(rigid_ko=30.0, rigid_inertia=2.0)
    r1 = q.step(0.5, 0.5, TICK)
    assert r1.az_rate_deg_s == pytest.approx(r0.az_rate_deg_s, abs=0.01)   # not 0.5 -> 0
    # velocity_loop: switched at rest only (the other loop's input is a torque)
    reason = q.validate({"velocity_loop": False})
    assert reason and "stop the antenna first" in reason


#: the wind as velocity_loop_plant feeds it (its _wind_for_model): the 34-m's torques to every
#: model but the rigid one, which takes the gust velocity input only
_SWITCH_WIND = {"az_torque_nm": 6.6e4, "el_torque_nm": -3.0e4, "az_dish_moment_nm": 2.0e4,
                "el_dish_moment_nm": -1.0e4, "az_velocity_deg_s": 0.01, "el_velocity_deg_s": 0.0}


def _switch_wind(plant):
    if plant.config.model != "rigid":
        return _SWITCH_WIND
    return {k: (x if k.endswith("velocity_deg_s") else 0.0) for k, x in _SWITCH_WIND.items()}


@pytest.mark.parametrize("frm,to", [
    ({}, {"model": "rigid"}), ({}, {"model": "lmt50m"}),
    ({"model": "lmt50m"}, {"model": "rigid"}), ({"model": "lmt50m"}, {"model": "dsn34m"}),
    ({"model": "rigid"}, {"model": "dsn34m"}), ({"model": "rigid"}, {"model": "lmt50m"}),
    ({"model": "lmt50m"}, {"velocity_controller": "lqg"}),
    ({"model": "lmt50m", "velocity_controller": "lqg"}, {"velocity_controller": "pi"}),
    ({"model": "rigid"}, {"rigid_ko": 40.0, "rigid_inertia": 2.0}),
])
def test_model_switch_under_wind_torques_is_bumpless(frm, to):
    """A model switch under the wind starts the new model under the disturbances it takes:
    the 34-m's held torques started the rigid model in a droop it never took again, and it
    unwound at 1e5 deg/s through both final limits (audit helper-174, F1). Every model pair,
    both ways, and the LMT's velocity controller."""
    p = VelocityLoopPlant(PlantConfig(**frm), 0.0, 45.0)
    run(p, 0.2, 0.1, 3.0, disturbance=_switch_wind(p))
    s0 = p.step(0.2, 0.1, TICK, disturbance=_switch_wind(p))
    assert p.validate(to) is None
    p.set_params(**to)
    lim = p.config.rate_limit_deg_s
    prev = s0
    for k in range(100):
        s = p.step(0.2, 0.1, TICK, disturbance=_switch_wind(p))
        for ax in ("az", "el"):
            step_deg = abs(getattr(s, f"{ax}_deg") - getattr(prev, f"{ax}_deg"))
            assert step_deg <= 1.05 * lim * TICK + 1e-4, (k, ax, step_deg)
            assert abs(getattr(s, f"{ax}_rate_deg_s")) <= 1.05 * lim, (k, ax)
            assert getattr(s, f"{ax}_final_limit") == 0, (k, ax)
        assert p.overspeed == [False, False]
        if k == 0:      # the first tick continues the motion before the switch
            for ax in ("az", "el"):
                rate0 = getattr(s0, f"{ax}_rate_deg_s")
                assert getattr(s, f"{ax}_deg") == pytest.approx(
                    getattr(s0, f"{ax}_deg") + rate0 * TICK, abs=2e-3), ax
        prev = s


@pytest.mark.parametrize("change,refused", [
    ({"rigid_ko": 40.0}, False), ({"rigid_inertia": 2.0}, True), ({"model": "dsn34m"}, True)])
def test_single_loop_structural_change_at_speed(change, refused):
    """Without the velocity loop a new model starts at rest: a model or rigid_inertia change
    was taken from a coasting antenna and stopped it in one tick, and so did rigid_ko, which
    the single-loop rigid model (eq 10.5) does not use (review-A, 3). Now the change the model
    uses is refused while moving (as velocity_loop), the unused rigid_ko taken unnoticed, and
    both are taken at rest."""
    p = VelocityLoopPlant(PlantConfig(model="rigid", velocity_loop=False), 0.0, 45.0)
    assert p.validate(change) is None                   # at rest
    run(p, 0.2, 0.0, 1.0)
    s0 = run(p, 0.0, 0.0, 0.2)[-1]                      # coasting (no torque command)
    assert s0.az_rate_deg_s == pytest.approx(0.2, abs=1e-3)
    reason = p.validate(change)
    if refused:
        assert reason and "stop the antenna first" in reason and next(iter(change)) in reason
        with pytest.raises(ValueError):
            p.set_params(**change)
    else:
        assert reason is None
        p.set_params(**change)
    s = p.step(0.0, 0.0, TICK)
    assert s.az_rate_deg_s == pytest.approx(s0.az_rate_deg_s, abs=1e-6)   # still coasting


def test_duration_must_be_multiple_of_internal_step():
    p = VelocityLoopPlant(PlantConfig())
    with pytest.raises(ValueError):
        p.step(0.0, 0.0, 0.0205)
    with pytest.raises(ValueError):
        p.step(float("nan"), 0.0, TICK)
    with pytest.raises(ValueError):
        p.step(0.0, 0.0, TICK, disturbance={"wind": 1.0})


def test_rigid_model_matches_eq_2_3():
    J, ko = 1.0, 20.0
    p = VelocityLoopPlant(PlantConfig(model="rigid", rigid_inertia=J, rigid_ko=ko,
                                      limits_enabled=False), 0.0, 0.0)
    T = J / ko
    for k in range(1, 51):
        s = p.step(0.5, 0.0, 0.001)
        t = k * 0.001
        assert s.az_rate_deg_s == pytest.approx(0.5 * (1 - math.exp(-t / T)), abs=1e-9)


def test_disturbances():
    # the velocity-input disturbance enters after the limiters (compare with limits off)
    p = VelocityLoopPlant(PlantConfig(limits_enabled=False), 0.0, 45.0)
    q = VelocityLoopPlant(PlantConfig(limits_enabled=False), 0.0, 45.0)
    for _ in range(100):
        a = p.step(0.0, 0.0, TICK, disturbance={"el_velocity_deg_s": 0.01})
        b = q.step(0.0, 0.01, TICK)
    assert a.el_deg == pytest.approx(b.el_deg, abs=1e-12)  # velocity-input disturbance
    r = VelocityLoopPlant(PlantConfig(), 0.0, 45.0)
    samples = run(r, 0.0, 0.0, 20.0, disturbance={"az_torque_nm": 1e5})
    s = samples[-1]
    assert abs(s.az_deg) > 1e-4 and s.el_deg == pytest.approx(45.0, abs=1e-9)
    # the rate PI (type 1 on the rate) rejects a constant torque: the antenna stops again
    assert abs(s.az_rate_deg_s) < 1e-5
    assert abs(s.az_deg - samples[-50].az_deg) < 1e-5


def test_axis_models_and_elevation_dependent_az():
    p = VelocityLoopPlant(PlantConfig(az_elevation_dependent=True), 0.0, 10.0)
    m = p.axis_models()
    assert set(m) == {"az", "el"}
    assert isinstance(m["az"], ct.StateSpace) and m["az"].ninputs == 3
    np.testing.assert_allclose(m["az"].A, M.dsn34m_velocity_loop("az", 10.0).A)
    p2 = VelocityLoopPlant(PlantConfig(), 0.0, 10.0)
    np.testing.assert_allclose(p2.axis_models()["az"].A, M.dsn34m_velocity_loop("az", 45.0).A)
    # moving in elevation switches the AZ model; motion stays continuous
    s = run(p, 0.1, 0.8, 40.0)[-1]
    assert s.el_deg > 35.0 and math.isfinite(s.az_deg)
    assert len(p._az_cache) > 3


def p_loop_through_plant(axis, kp, seconds, step_deg=0.020):
    """Discrete P controller at 50 Hz around the 1-kHz plant, no limits (Fig. 7.7)."""
    p = VelocityLoopPlant(PlantConfig(limits_enabled=False), 0.0, 0.0)
    i = 0 if axis == "az" else 1
    y = 0.0
    ys = []
    for _ in range(int(round(seconds / TICK))):
        u = kp * (step_deg - y)
        s = p.step(u, 0.0, TICK) if i == 0 else p.step(0.0, u, TICK)
        y = s.az_deg if i == 0 else s.el_deg
        ys.append(y)
    return np.array(ys)


@pytest.mark.parametrize("axis", ["az", "el"])
def test_fig_7_7_through_plant(axis):
    y = p_loop_through_plant(axis, 0.6, 12.0)
    t = TICK * np.arange(1, len(y) + 1)
    out = np.nonzero(np.abs(y - 0.020) > 0.03 * 0.020)[0]
    ts = t[out[-1] + 1]
    assert 4.2 <= ts <= 7.8
    assert y.max() < 0.020 * 1.01
    # the 1-kHz plant sampled at 50 Hz equals the ZOH model used in the analysis
    G = M.dsn34m_velocity_loop(axis)
    cl = ct.feedback(0.6 * M.discretize(G[0, 0], TICK), 1)
    ref = 0.020 * np.squeeze(ct.step_response(cl, np.arange(0, 12.0 + TICK / 2, TICK)).outputs)
    np.testing.assert_allclose(y, ref[1:], atol=1e-8)
    # kp = 1.6: undying (growing) vibrations
    y16 = p_loop_through_plant(axis, 1.6, 60.0)
    e = y16 - 0.020
    early, late = np.ptp(e[500:1000]), np.ptp(e[2500:3000])
    assert late >= early > 1e-6


def test_full_rate_step_encoder_rate_rings_at_most_5pct_over_the_limit():
    """The rate limiter bounds the drives' command; the encoder rate of the flexible structure
    overshoots it at the end of the accelerating slew (the bound the fuzz test uses, +8 %)."""
    p = VelocityLoopPlant(PlantConfig(), az_deg=0.0, el_deg=45.0)
    peak = 0.0
    for _ in range(1500):
        s = p.step(5.0, -5.0, 0.02)
        peak = max(peak, abs(s.az_rate_deg_s), abs(s.el_rate_deg_s))
    assert 0.8 < peak <= 0.8 * 1.051


@pytest.mark.parametrize("model", ["rigid", "lmt50m"])
def test_dish_moment_is_an_axis_torque_without_dish_participation(model):
    """Models without a dish input (rigid, LMT) take the gust-model-1 dish moment as a torque
    about the axis (the rigid-body equivalent)."""
    a = VelocityLoopPlant(PlantConfig(model=model), 0.0, 45.0)
    b = VelocityLoopPlant(PlantConfig(model=model), 0.0, 45.0)
    for k in range(100):
        sa = a.step(0.01, 0.0, TICK, disturbance={"el_dish_moment_nm": 2e4 * math.sin(0.3 * k)})
        sb = b.step(0.01, 0.0, TICK, disturbance={"el_torque_nm": 2e4 * math.sin(0.3 * k)})
    assert sa.el_deg == sb.el_deg and sa.beam_el_deg == sb.beam_el_deg


def test_dish_moment_enters_the_34m_structure_at_the_dish():
    """34-m: the dish moment goes through the structure's input matrix at the dish
    (core.wind.dish_force_velocity_loop): the flexible modes are excited with their
    displacement at the dish, so a 2-Hz moment moves the RF beam more than the same axis
    torque does, by the model's own frequency response."""
    def run(key, f_hz, n=500):
        p = VelocityLoopPlant(PlantConfig(), 0.0, 45.0)
        beam = []
        for k in range(n):
            s = p.step(0.0, 0.0, TICK, disturbance={key: 1e5 * math.sin(2 * math.pi * f_hz
                                                                          * k * TICK)})
            beam.append(s.beam_el_deg - 45.0)
        return np.std(beam[n // 2:])
    from antenna_pointing.core import wind
    assert run("el_dish_moment_nm", 2.0) > 2.0 * run("el_torque_nm", 2.0)
    g = wind.dish_force_velocity_loop("el")(2j * math.pi * 2.0)
    expected = 1e5 * abs(g[2, 3]) / math.sqrt(2.0)     # output 2 (RF beam): steady sine std
    assert run("el_dish_moment_nm", 2.0, 3000) == pytest.approx(expected, rel=0.05)


def test_lmt_lqg_velocity_loop_is_a_plant_parameter():
    """velocity_controller 'lqg' (Ch. 8.5.5, the LP / LL systems) puts the LMT's LQG velocity
    loop in the plant: its 1-s response to a rate step follows the book's 1-ms digital loop
    (core.lmt.velocity_loop_d 'l') and is faster than the PI loop's; a change at runtime
    rebuilds the plant at rest at its position; other models refuse it with the reason."""
    import control as ct
    from antenna_pointing.core import lmt
    n, dt = 1000, 0.001
    ref = ct.forced_response(lmt.velocity_loop_d("el", "l")[1, 0], np.arange(n) * dt,
                             np.full(n, 0.01)).y[0]

    def rates(cfg):
        p = VelocityLoopPlant(cfg, 0.0, 45.0)
        return np.array([p.step(0.0, 0.01, dt).el_rate_deg_s for _ in range(n)])
    lqg = rates(PlantConfig(model="lmt50m", velocity_controller="lqg", limits_enabled=False))
    pi = rates(PlantConfig(model="lmt50m", limits_enabled=False))
    # a step() returns the state after the tick: sample k + 1 of the discrete response
    err = np.max(np.abs(lqg[:-1] - ref[1:]))
    assert err < 0.01 * 0.01, err
    t90 = [float(np.argmax(r > 0.009)) for r in (lqg, pi)]
    assert t90[0] < t90[1]
    p = VelocityLoopPlant(PlantConfig(model="lmt50m"), 0.0, 45.0)
    for _ in range(200):
        s = p.step(0.0, 0.05, TICK)
    p.set_params(velocity_controller="lqg")
    s2 = p.step(0.0, 0.0, TICK)
    assert abs(s2.el_deg - s.el_deg) < 1e-3 and p.config.velocity_controller == "lqg"
    with pytest.raises(ValueError, match="velocity_controller"):
        VelocityLoopPlant(PlantConfig(model="dsn34m", velocity_controller="lqg"))
    with pytest.raises(ValueError, match="velocity_controller"):
        p.set_params(model="dsn34m")                     # still lqg: refused, config kept
    assert p.config.model == "lmt50m"
    with pytest.raises(ValueError, match="velocity_controller must be one of"):
        p.set_params(velocity_controller="pid")


def test_a_final_limit_switch_brakes_a_zero_command_at_the_brake_deceleration():
    """In the switch and still moving into it, a zero (or outward) command, what the position
    controller sends once it knows of the switch, is reached at the brake's 0.4 deg/s^2 at
    least: at a lowered accel_limit_deg_s2 (0.05) the axis ran 6.4 deg past the switch."""
    for after in (0.8, 0.0, -0.001):
        p = VelocityLoopPlant(PlantConfig(accel_limit_deg_s2=0.05), az_deg=240.0, el_deg=45.0)
        s = p.step(0.8, 0.0, TICK)
        while not s.az_final_limit:
            s = p.step(0.8, 0.0, TICK)
        furthest = s.az_deg
        while s.az_rate_deg_s > 0:
            s = p.step(after, 0.0, TICK)
            furthest = max(furthest, s.az_deg)
        # v^2 / 2a at 0.4 deg/s^2 from 0.8 deg/s: 0.8 deg past the 271-deg switch
        assert furthest - 271.0 < 0.85, (after, furthest)
    # without the velocity loop a zero command is zero torque: the brake (it coasted on)
    p = VelocityLoopPlant(PlantConfig(model="rigid", velocity_loop=False), az_deg=270.5,
                          el_deg=45.0)
    s = p.step(0.0, 0.0, TICK)
    for _ in range(50):                          # a torque pulse: 0.4 deg/s towards the switch
        s = p.step(0.4, 0.0, TICK)
    assert s.az_rate_deg_s > 0.3 and not s.az_final_limit
    for _ in range(int(30 / TICK)):
        s = p.step(0.0, 0.0, TICK)
    assert abs(s.az_rate_deg_s) < 1e-3 and s.az_deg < 272.0, (s.az_deg, s.az_rate_deg_s)


def test_a_weak_outward_torque_in_a_final_limit_switch_still_brakes_the_single_loop():
    """Without the velocity loop, in the switch and moving into it, a weak outward drive
    torque (-0.001) is the brake's, or stronger: passed as it was, the rigid axis coasted
    14.7 deg past the switch (audit helper-113). A strong outward torque is passed."""
    ends = {}
    for outward in (0.0, -1e-3, -0.4):
        p = VelocityLoopPlant(PlantConfig(model="rigid", velocity_loop=False), az_deg=269.0,
                              el_deg=45.0)
        s = p.step(0.0, 0.0, 0.0)
        while s.az_rate_deg_s < 0.5:
            s = p.step(0.4, 0.0, TICK)
        while s.az_deg < 271.0:
            s = p.step(0.0, 0.0, TICK)
        furthest = s.az_deg
        for _ in range(int(30 / TICK)):
            s = p.step(outward, 0.0, TICK)
            furthest = max(furthest, s.az_deg)
        ends[outward] = (furthest, s.az_rate_deg_s)
    assert ends[-1e-3][0] < 271.5 and abs(ends[-1e-3][0] - ends[0.0][0]) < 0.01, ends
    assert ends[-0.4][0] <= ends[0.0][0] and ends[-0.4][1] < -0.5, ends   # driven out


def test_the_wind_velocity_input_does_not_drive_an_axis_further_into_a_final_limit():
    """Gust model 3's velocity input is added after the limiter and the brake: 5 deg/s of it
    drove an axis 26 deg past its switch with no command at all (audit helper-113). In the
    switch, the part of it further in is not applied; out of the switch it is."""
    p = VelocityLoopPlant(PlantConfig(), az_deg=270.0, el_deg=45.0)
    wind = {"az_velocity_deg_s": 0.5}
    s = p.step(0.0, 0.0, TICK, disturbance=wind)
    furthest = s.az_deg
    for _ in range(int(20 / TICK)):
        s = p.step(0.0, 0.0, TICK, disturbance=wind)     # a zero command, not braked
        furthest = max(furthest, s.az_deg)
    # (0.5 deg/s: 0.31 deg to stop at 0.4 deg/s^2; 20 s of it: 10 deg)
    assert s.az_final_limit == 1 and furthest < 271.2 and abs(s.az_rate_deg_s) < 1e-3, \
        (furthest, s.az_rate_deg_s)
    # outward it still acts (the brake's zero rate command is all that holds the axis)
    for _ in range(int(2 / TICK)):
        s = p.step(0.0, 0.0, TICK, disturbance={"az_velocity_deg_s": -0.5})
    assert s.az_rate_deg_s < -0.3 and s.az_deg < furthest - 0.3, s


def test_the_missing_command_brake_holds_against_the_wind_velocity_input():
    """Braked (no velocity command: ``brake``), the gust velocity input is not applied: 0.5
    deg/s of it moved a braked axis 5 deg in 10 s (review helper-119)."""
    p = VelocityLoopPlant(PlantConfig(), az_deg=100.0, el_deg=45.0)
    for _ in range(int(10 / TICK)):
        s = p.step(0.0, 0.0, TICK, brake=True, disturbance={"az_velocity_deg_s": 0.5,
                                                             "el_velocity_deg_s": -0.5})
    assert abs(s.az_deg - 100.0) < 1e-3 and abs(s.el_deg - 45.0) < 1e-3, s
    s = p.step(0.0, 0.0, TICK, disturbance={"az_velocity_deg_s": 0.5})
    for _ in range(int(1 / TICK)):
        s = p.step(0.0, 0.0, TICK, disturbance={"az_velocity_deg_s": 0.5})
    assert s.az_rate_deg_s > 0.3          # not braked: it acts


def test_the_rigid_bandwidth_cap_is_for_the_velocity_loop_only():
    """ko / J <= 1e6 rad/s bounds the rigid velocity loop (eq 2.3); without it (single loop,
    J s^2) ko is not used and a small J is taken (review helper-119)."""
    assert validate_config(PlantConfig(
        model="rigid", velocity_loop=False, rigid_inertia=1e-5)) is None
    assert "ko / J" in validate_config(PlantConfig(
        model="rigid", rigid_inertia=1e-5))


def test_non_finite_disturbances_are_refused():
    """A NaN wind made the plant's state NaN for good, and a NaN position trips no limit."""
    p = VelocityLoopPlant(PlantConfig(), az_deg=10.0, el_deg=45.0)
    for bad in (math.nan, math.inf):
        for key in ("az_torque_nm", "el_velocity_deg_s", "az_dish_moment_nm"):
            with pytest.raises(ValueError, match="finite"):
                p.step(0.0, 0.0, TICK, disturbance={key: bad})
    s = p.step(0.0, 0.0, TICK)
    assert math.isfinite(s.az_deg) and abs(s.az_deg - 10.0) < 1e-6


def test_an_overspeed_trip_does_not_outlive_the_single_loop():
    """The trip guards the single loop only; set latched with the limits off it braked the
    axis for good, unreported."""
    q = VelocityLoopPlant(PlantConfig(model="rigid", velocity_loop=False, rate_limit_deg_s=0.1))
    for _ in range(200):
        q.step(0.4, 0.0, TICK)
        if q.overspeed[0]:
            break
    assert q.overspeed[0]
    q.set_params(limits_enabled=False)
    for _ in range(50):
        s = q.step(0.0, 0.0, TICK)
    assert not q.overspeed[0]
    for _ in range(100):
        s = q.step(0.2, 0.0, TICK)
    assert s.az_rate_deg_s > 0.1                 # the torque accelerates it: not braked


def test_switching_to_the_nonlinear_drive_under_steady_wind_is_bumpless():
    """The simulation an axis moves to starts in steady motion under the held wind torque
    (the integrator that holds it, the structure's deflection): without it, a 3.7-mdeg
    transient after the switch under 2e5 N m."""
    wind = {"az_torque_nm": 2.0e5}
    for on, off in (({"torque_bias_pct": 15.0}, {"torque_bias_pct": 0.0}),):
        p = VelocityLoopPlant(PlantConfig(), az_deg=10.0, el_deg=40.0)
        for _ in range(1500):
            ref = p.step(0.0, 0.0, TICK, disturbance=wind)
        for change in (on, off):                 # linear -> nonlinear -> linear
            p.set_params(**change)
            az = [p.step(0.0, 0.0, TICK, disturbance=wind).az_deg for _ in range(250)]
            assert max(abs(a - ref.az_deg) for a in az) < 0.05e-3, change


def test_the_nonlinear_az_axis_follows_the_elevation():
    """az_elevation_dependent: the nonlinear AZ structure changes with the elevation bin, as
    the linear one does (it was fixed at the axis' creation)."""
    from antenna_pointing.core import drive as _drive
    p = VelocityLoopPlant(PlantConfig(az_elevation_dependent=True, friction_enabled=True),
                          az_deg=0.0, el_deg=10.0)
    a10 = p._nl[0].A.copy()
    for _ in range(int(80 / 0.5 / TICK) + 10):     # EL 10 -> 85 at 0.5 deg/s
        s = p.step(0.0, 0.5, TICK)
        if s.el_deg > 85.0:
            break
    ref = _drive.NonlinearAxis(p._nonlinear_model(0, s.el_deg), p.dt_s)
    assert not np.allclose(p._nl[0].A, a10)
    assert np.allclose(p._nl[0].A, ref.A)


# ---------------------------------------------------------------- audit helper-132 (F1, F2)
def _friction_dither_plant():
    return VelocityLoopPlant(PlantConfig(friction_enabled=True, dither_enabled=True,
                                         dither_frequency_hz=30.0))


def test_internal_rate_and_dither_change_together_apply_completely():
    """Audit helper-132, F1: internal_rate_hz 50 with the 30-Hz dither turned off in the same
    call was validated, then refused half way (the new rate checked against the old dither):
    the config said 50 Hz / dither off, the nonlinear axis kept 1 ms and its dither, and ran
    20x slow."""
    p = _friction_dither_plant()
    run(p, 0.0, 0.0, 0.2)
    assert p.validate(dict(internal_rate_hz=50.0, dither_enabled=False)) is None
    p.set_params(internal_rate_hz=50.0, dither_enabled=False)
    nl = p._nl[0]
    assert p.config.internal_rate_hz == 50.0 and not p.config.dither_enabled
    assert nl.dt_s == pytest.approx(1.0 / 50.0) and not nl.effects.dither_enabled
    az0 = p.step(0.01, 0.0, TICK).az_deg
    s = p.step(0.01, 0.0, 2.0)
    assert nl.t_s == pytest.approx(p.t_s)          # the axis keeps the plant's time
    # 2 s at 0.01 deg/s, less the breakaway (20x slow, it moved 1/20 of it)
    assert 0.7 * 0.02 < s.az_deg - az0 < 1.1 * 0.02
    # and back: 1 kHz with the dither on again, in one call
    p.set_params(internal_rate_hz=1000.0, dither_enabled=True)
    assert p._nl[0].dt_s == pytest.approx(1e-3) and p._nl[0].effects.dither_enabled


def test_set_params_failing_half_way_restores_everything(monkeypatch):
    """Audit helper-132, F1: "keeps the old config if invalid" also when the commit raises
    after the linear axes were rebuilt: config, axes, time and the nonlinear axis restored,
    and the plant steps on exactly as an untouched twin."""
    from antenna_pointing.core import drive
    p, twin = _friction_dither_plant(), _friction_dither_plant()
    for q in (p, twin):
        run(q, 0.01, 0.005, 0.3)
    before = (p.config, p.t_s, p._axes[1].A.copy(), p._nl[0].dt_s, p._nl[0].effects)

    def refuse(self, effects, dt_s):
        raise ValueError("refused by the test")
    monkeypatch.setattr(drive.NonlinearAxis, "reconfigure", refuse)
    with pytest.raises(ValueError, match="refused by the test"):
        p.set_params(internal_rate_hz=500.0, dither_enabled=False)
    monkeypatch.undo()
    assert p.config == before[0] and p.t_s == before[1]
    assert np.array_equal(p._axes[1].A, before[2])
    assert p._nl[0].dt_s == before[3] and p._nl[0].effects == before[4]
    a, b = run(p, 0.01, 0.005, 0.5)[-1], run(twin, 0.01, 0.005, 0.5)[-1]
    assert a == b


def test_motor_current_ratings_are_counted():
    """Audit helper-132, F2: the GBT-like plant of fig11_17_dither slides on ~6.5 A per motor,
    above the 5.05 A its motors give (the currents are not limited); its stiction above
    2 T_max N Np is reported. Audit helper-145, R1: i_max is the continuous rating, judged on
    the 60-s rms (a few seconds of it are not an overload), and each step's current against
    the peak rating (the model's rated-acceleration current plus friction, with a margin)."""
    from antenna_pointing.core import drive
    from antenna_pointing.core.scenarios_drive import GBT_LIKE
    gbt = VelocityLoopPlant(PlantConfig(**GBT_LIKE))
    ov = gbt.motor_overload()
    assert ov["friction"] is not None and "158 %" in ov["friction"]
    assert ov["current_over_peak_rating_steps"] == 0
    assert ov["current_over_peak_rating_last_t_s"] is None
    run(gbt, 0.01, 0.0, 5.0)
    ov = gbt.motor_overload()
    i_max = ov["continuous_rating_a"]
    assert i_max == pytest.approx(308.0 / 61.0)
    assert ov["peak_motor_current_a"][0] > 1.2 * i_max
    assert ov["peak_motor_current_a"][1] == 0.0          # EL on the linear path
    # ~6.5 A for 5 s of a cold 60-s window: rms 1.8 A, within the continuous rating
    assert 0.2 * i_max < ov["rms_motor_current_a"][0] < i_max
    assert ov["current_rms_over_rating_steps"] == 0 and ov["current_over_peak_rating_steps"] == 0
    # the peak rating: the model's own current at the rated 0.4 deg/s^2, plus friction, margin
    rating = ov["peak_current_rating_a"]
    assert rating == (drive.rated_peak_motor_current_a("az"), drive.rated_peak_motor_current_a("el"))
    assert rating[0] > 0.4 * models_rated_accel_current_a() * drive.PEAK_CURRENT_MARGIN
    own = VelocityLoopPlant(PlantConfig(friction_enabled=True))      # Tc 5.3e4 N m, ~1 A
    run(own, 0.01, 0.0, 5.0)
    ov = own.motor_overload()
    assert ov["friction"] is None and ov["current_over_peak_rating_steps"] == 0
    assert 0.5 < ov["peak_motor_current_a"][0] < i_max


def models_rated_accel_current_a():
    """The steady current per motor of the 34-m AZ drive per deg/s^2 of acceleration (the
    rigid-body inertia: d(io/u)/ds at s -> 0 of the linear two-motor model), A s^2/deg."""
    from antenna_pointing.core import drive
    sysc = drive.two_motor_axis_model()
    A, B, C = np.asarray(sysc.A), np.asarray(sysc.B), np.asarray(sysc.C)
    w = 1e-4
    g = C[drive.TM_OUTPUTS.index("io1")] @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B[:, 0])
    return float(g.imag / w)


def _repoint(cfg, offset_deg, seconds):
    """The dsn34m PI + CPP (SERVICE_PI) moving both axes by ``offset_deg`` at t = 1 s."""
    from antenna_pointing.core.controller import PositionController
    from antenna_pointing.core.scenarios import SERVICE_PI
    p = VelocityLoopPlant(cfg, az_deg=100.0, el_deg=40.0)
    ctl = PositionController(TICK, az0_deg=100.0, el0_deg=40.0, **SERVICE_PI)
    s = p.step(0.0, 0.0, 0.0)
    for k in range(int(round(seconds / TICK))):
        off = offset_deg if k * TICK >= 1.0 else 0.0
        u_az, u_el, _ = ctl.step(100.0 + off, 40.0 + off, 0.0, 0.0, s.az_deg, s.el_deg)
        s = p.step(u_az, u_el, TICK)
    return p


def test_rated_slews_and_repoints_are_within_the_motor_ratings():
    """Audit helper-145, R1: the drive within its rated acceleration is not overloaded (Ch.
    11.1.1: the 0.4 deg/s^2 limit "expresses the drive capability ... applied to prevent
    overheating of the motors"). A slew at the dsn34m.yaml limits with the demo's drive
    effects, and a 2-mdeg re-point, carry more than i_max at some steps (every one of them
    was an overload against the instantaneous i_max) but are within both ratings; the
    plant-side dither at its defaults (0.18 deg/s, 30 Hz) is a real ~26x overload of both."""
    from antenna_pointing.demo import DRIVE_EFFECTS
    cfg = PlantConfig(model="dsn34m", internal_rate_hz=1000.0, rate_limit_deg_s=0.8,
                      accel_limit_deg_s2=0.4, **DRIVE_EFFECTS)
    p = VelocityLoopPlant(cfg, az_deg=100.0, el_deg=40.0)
    rates = [s.az_rate_deg_s for cmd, sec in ((0.8, 3.0), (-0.8, 5.0), (0.0, 3.0))
             for s in run(p, cmd, cmd, sec)]
    assert max(rates) > 0.79 and min(rates) < -0.79          # the rated rate, both ways
    ov = p.motor_overload()
    i_max = ov["continuous_rating_a"]
    assert min(ov["peak_motor_current_a"]) > 2.0 * i_max
    assert ov["current_over_peak_rating_steps"] == 0, ov
    assert ov["current_rms_over_rating_steps"] == 0 and not ov["rms_over_continuous_rating"], ov
    rep = _repoint(cfg, 0.002, 6.0).motor_overload()
    assert rep["peak_motor_current_a"][0] > i_max
    assert rep["current_over_peak_rating_steps"] == 0 and rep["current_rms_over_rating_steps"] == 0
    dith = VelocityLoopPlant(PlantConfig(dither_enabled=True))        # the node's defaults
    run(dith, 0.0, 0.0, 2.0)
    ov = dith.motor_overload()
    assert ov["peak_motor_current_a"][0] > 20.0 * i_max
    assert ov["current_over_peak_rating_steps"] == round(2.0 / TICK)
    assert ov["rms_over_continuous_rating"] and ov["current_rms_over_rating_steps"] > 0
    assert ov["current_over_peak_rating_last_t_s"] == pytest.approx(dith.t_s)


def test_rms_current_window_is_60_s_of_plant_time():
    """Audit helper-145, R1: the continuous rating is judged on the rms over the last 60 s
    (core.drive.CURRENT_RMS_WINDOW_S), the motors starting cold: a 1-s dither burst keeps it
    above i_max until the burst leaves the window; reset() clears the window, the counts stay."""
    from antenna_pointing.core import drive
    p = VelocityLoopPlant(PlantConfig(friction_enabled=True, dither_enabled=True))
    run(p, 0.0, 0.0, 1.0)
    p.set_params(dither_enabled=False)
    e = p.motor_overload()
    assert e["rms_over_continuous_rating"]
    run(p, 0.0, 0.0, drive.CURRENT_RMS_WINDOW_S - 2.0)
    assert p.motor_overload()["rms_over_continuous_rating"]
    run(p, 0.0, 0.0, 2.0)
    ov = p.motor_overload()
    assert not ov["rms_over_continuous_rating"] and ov["rms_motor_current_a"][0] < 1.5
    n = ov["current_rms_over_rating_steps"]
    # over from early in the 1-s burst until it left the window, 60 s after it
    assert round((drive.CURRENT_RMS_WINDOW_S - 1.0) / TICK) < n <= round(
        (drive.CURRENT_RMS_WINDOW_S + 1.0) / TICK)
    p.reset(0.0, 45.0)
    ov = p.motor_overload()
    assert ov["rms_motor_current_a"] == (0.0, 0.0) and ov["current_rms_over_rating_steps"] == n


@pytest.mark.parametrize("model", ["lmt50m", "rigid", "dsn34m"])
def test_the_peak_rating_is_computed_outside_the_step_and_only_for_a_nonlinear_axis(
        monkeypatch, model):
    """Review helper-154, F3: every plant asked for the peak rating at every step, and the
    first ask of a process (2 x 4000 drive steps of the 34-m) landed in the first servo tick:
    34-126 ms, LMT, rigid and linear 34-m included. It is computed in the constructor or in
    set_params, and only when an axis is nonlinear (the drive effects on)."""
    from antenna_pointing.core import drive
    from antenna_pointing.demo import DRIVE_EFFECTS
    calls = []
    real = drive.rated_peak_motor_current_a
    in_step = [False]

    def counted(axis="az"):
        calls.append((axis, in_step[0]))
        return real(axis)
    monkeypatch.setattr(drive, "rated_peak_motor_current_a", counted)
    original_step = VelocityLoopPlant.step

    def step(self, *a, **kw):
        in_step[0] = True
        try:
            return original_step(self, *a, **kw)
        finally:
            in_step[0] = False
    monkeypatch.setattr(VelocityLoopPlant, "step", step)
    p = VelocityLoopPlant(PlantConfig(model=model), az_deg=0.0, el_deg=45.0)
    for _ in range(3):
        p.step(0.01, 0.01, TICK)
    assert calls == [], calls                           # linear: never asked for
    if model == "dsn34m":
        p.set_params(**DRIVE_EFFECTS)                   # drive effects on: at set_params
        assert sorted(calls) == [("az", False), ("el", False)], calls
        for _ in range(3):
            p.step(0.01, 0.01, TICK)
        nl = VelocityLoopPlant(PlantConfig(model=model, **DRIVE_EFFECTS))   # constructor
        nl.step(0.01, 0.01, TICK)
        assert len(calls) == 4 and not any(inside for _, inside in calls), calls
        assert nl.motor_overload()["peak_current_rating_a"] == (real("az"), real("el"))


@pytest.mark.parametrize("model", ["rigid", "dsn34m"])
def test_without_the_velocity_loop_the_gust_velocity_input_is_not_applied(model):
    """Gust model 3 (eq 5.39-5.40, F = s/kd) is a velocity at the input of a velocity loop
    (kd: that loop's velocity-input-to-torque gain, Fig. 5.11). Without the loop (Ch. 10) it
    was added to the drive (torque) command, an acceleration: a constant 0.01 deg/s grew the
    rate 0.01 deg/s every second (audit helper-185, 1). It is not applied there; the torque
    input still is (the 34-m's N m at the drives, gust model 2); with the velocity loop the
    velocity input still acts."""
    p = VelocityLoopPlant(PlantConfig(model=model, velocity_loop=False))
    s = run(p, 0.0, 0.0, 5.0, disturbance={"az_velocity_deg_s": 0.01,
                                           "el_velocity_deg_s": -0.01})[-1]
    calm = run(VelocityLoopPlant(PlantConfig(model=model, velocity_loop=False)),
               0.0, 0.0, 5.0)[-1]
    assert s == calm, (s, calm)                    # as without the wind (the rate was 0.05)
    assert abs(s.az_rate_deg_s) < 1e-9 and abs(s.el_rate_deg_s) < 1e-9, s
    if model == "dsn34m":
        q = VelocityLoopPlant(PlantConfig(model=model, velocity_loop=False))
        s = run(q, 0.0, 0.0, 1.0, disturbance={"az_torque_nm": 6.6e4})[-1]
        assert abs(s.az_rate_deg_s) > 1e-6, s
    # the models' velocity-loop input is not connected without the loop
    sys = p.axis_models()["az"]
    assert np.allclose(np.asarray(sys.B)[:, 2], 0.0) and np.allclose(np.asarray(sys.D)[:, 2], 0.0)
    r = VelocityLoopPlant(PlantConfig(model=model))
    s = run(r, 0.0, 0.0, 5.0, disturbance={"az_velocity_deg_s": 0.01})[-1]
    assert s.az_rate_deg_s == pytest.approx(0.01, rel=0.1), s      # the velocity loop takes it
