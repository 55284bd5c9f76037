"""Safety limits of the position loop (ROS-free): soft-limit braking in the limiter, the PI / PID
stability guard on the design model, and the wind stow on stale wind data."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from antenna_pointing.core.controller import RateAccelLimiter
from antenna_pointing.core.model_prep import design_model_builtin
from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant
from antenna_pointing.core.stow import NORMAL, STOW, StowParams, WindStow
from antenna_pointing.core.switching import ControllerBank, loop_spectral_radius

DT = 0.02


def node_values(params_file: str = 'params/dsn34m.yaml') -> dict:
    """The position_controller's parameter set: descriptors' defaults under a params file."""
    from antenna_pointing.nodes import position_controller as pc
    v = {sp.name: sp.default for sp in pc.ALL_PARAMS}
    for node, d in yaml.safe_load(open(params_file)).items():
        if 'position_controller' in node:
            v.update(d['ros__parameters'])
    return v


# -- the limiter's braking envelope -------------------------------------------------------------
def test_envelope_holds_the_rate_to_what_can_stop_at_the_limit():
    lim = RateAccelLimiter(0.8, 0.4, DT)
    lim.set_position_limits(-270.0, 270.0, 0.5)
    lim.reset(0.0)
    # far from the limits: the rate limit alone
    u, rate_lim, _ = lim.step(5.0, 0.0)
    assert u == pytest.approx(0.008) and not lim.position_limited
    # 0.1 deg short of the upper limit: at most the v with v t + v^2 / (2 a) = 0.1 deg toward
    # it (a = 0.5 * 0.4, t = t_r + 1.5 dt = 0.13 s, the discrete stopping distance: 0.176 deg/s)
    t = 0.1 + 1.5 * DT
    v_max = math.sqrt((0.2 * t) ** 2 + 2 * 0.2 * 0.1) - 0.2 * t
    assert v_max * t + v_max ** 2 / 0.4 == pytest.approx(0.1)
    lim.reset(0.8)
    u, rate_lim, acc_lim = lim.step(5.0, 269.9)
    assert rate_lim and lim.position_limited
    # the envelope wins over the acceleration limit (safety first: a ramp down at 0.4 deg/s^2
    # from 0.8 would need 0.8 deg; the command steps down, the drives brake at their limit)
    assert u == pytest.approx(v_max) and not acc_lim
    for _ in range(200):
        u, *_ = lim.step(5.0, 269.9)
    assert u == pytest.approx(v_max)
    lim.set_position_limits(-270.0, 270.0, 0.5, reaction_s=0.0)   # no reaction time: 1.5 dt
    t = 1.5 * DT
    v0 = math.sqrt((0.2 * t) ** 2 + 2 * 0.2 * 0.1) - 0.2 * t
    assert lim.step(5.0, 269.9)[0] == pytest.approx(min(v0, v_max + 0.008))
    # away from the limit: unrestricted; at or past it: nothing toward it
    lim.reset(0.0)
    assert lim.step(-5.0, 269.99)[0] == pytest.approx(-0.008)
    lim.reset(0.0)
    assert lim.step(5.0, 270.0)[0] == 0.0 and lim.position_limited
    lim.reset(0.0)
    assert lim.step(5.0, 270.5)[0] == 0.0
    lim.reset(0.0)
    assert lim.step(-5.0, -270.2)[0] == 0.0


@pytest.mark.parametrize("frac, t_r", [(1.0, 0.0), (0.9, 0.0), (1.0, 0.1), (0.5, 0.1)])
def test_braking_onto_a_soft_limit_keeps_the_acceleration_limit_and_the_limit(frac, t_r):
    """Audit (helper-59, low): the continuous stopping distance, held a tick after the encoder
    sample, braked at up to 0.6 deg/s^2 against 0.4 in the last ticks and stopped 0.06 mdeg past
    the soft limit with braking 1 and reaction 0 (accepted values)."""
    from antenna_pointing.core.controller import PIAxisController
    c = PIAxisController(DT, kp=0.6, ki=0.06, cpp=True, feedforward=True)
    c.limiter.set_position_limits(-270.0, 10.0, frac, t_r)
    y, prev, amax, ymax = 0.0, 0.0, 0.0, -1e9
    for _ in range(3000):
        u, _ = c.step(20.0, 0.0, y)
        amax, prev = max(amax, abs(u - prev) / DT), u
        y += DT * u
        ymax = max(ymax, y)
    assert amax <= 0.4 * (1 + 1e-9) and ymax <= 10.0 + 1e-9, (amax, ymax)


def test_envelope_off_without_limits_or_encoder_or_fraction():
    for setup in (dict(), dict(lo=-1.0, hi=1.0, approach_fraction=0.0)):
        lim = RateAccelLimiter(0.8, 0.4, DT)
        if setup:
            lim.set_position_limits(**setup)
        lim.reset(0.8)
        assert lim.step(5.0, 0.999)[0] == pytest.approx(0.8)
    lim = RateAccelLimiter(0.8, 0.4, DT)
    lim.set_position_limits(-1.0, 1.0)
    lim.reset(0.8)
    assert lim.step(5.0)[0] == pytest.approx(0.8)       # no encoder given: Fig. 3.7 only


@pytest.mark.parametrize('lo, hi, frac, t_r', [
    (1.0, 1.0, 0.5, 0.1), (math.nan, 1.0, 0.5, 0.1), (0.0, 1.0, 1.5, 0.1), (0.0, 1.0, -0.1, 0.1),
    (0.0, 1.0, math.nan, 0.1), (0.0, 1.0, 0.5, -1.0), (0.0, 1.0, 0.5, math.inf)])
def test_bad_position_limits_rejected(lo, hi, frac, t_r):
    lim = RateAccelLimiter(0.8, 0.4, DT)
    assert RateAccelLimiter.check_position_limits(lo, hi, frac, t_r)
    with pytest.raises(ValueError):
        lim.set_position_limits(lo, hi, frac, t_r)


@pytest.mark.parametrize('kind', ['pi', 'lqg', 'hinf'])
def test_slew_onto_the_soft_limits_stops_at_them(kind):
    """The node's controllers (params/dsn34m.yaml) slewing the 34-m plant onto the cable-wrap
    and zenith limits: without braking the position loop overshoots past them (PI 8 mdeg,
    H-inf 23 mdeg); with it the encoder stays within 0.1 mdeg of them (PI 0.08 mdeg: the PI with
    CPP, the LQG and the H-inf take no velocity-loop lag in the reaction time, review
    helper-173, F1; 0.008 mdeg with it)."""
    v = dict(node_values(), controller_type=kind)
    past = {}
    for frac in (0.0, 0.5):
        bank = ControllerBank(DT, v, lambda a: design_model_builtin('dsn34m', a, DT))
        plant = VelocityLoopPlant(PlantConfig(), az_deg=265.0, el_deg=85.0)
        s = plant.step(0.0, 0.0, 0.0)
        bank.reset(s.az_deg, s.el_deg)
        bank.set_position_limits('az', -270.0, 270.0, frac)
        bank.set_position_limits('el', 0.0, 90.0, frac)
        top = np.array([-1e9, -1e9])
        for _ in range(int(30.0 / DT)):
            u_az, u_el, _ = bank.step(270.0, 90.0, 0.0, 0.0, s.az_deg, s.el_deg)
            s = plant.step(u_az, u_el, DT)
            top = np.maximum(top, (s.az_deg, s.el_deg))
        past[frac] = 1e3 * (top - (270.0, 90.0))
        assert abs(s.az_deg - 270.0) < 1e-3 and abs(s.el_deg - 90.0) < 1e-3   # arrived
    assert past[0.0].max() > 5.0, past           # the overshoot the braking removes
    assert past[0.5].max() < 0.1, past


def test_type_switch_keeps_the_soft_limits():
    v = node_values()
    bank = ControllerBank(DT, v, lambda a: design_model_builtin('dsn34m', a, DT))
    bank.set_position_limits('az', -10.0, 10.0, 0.5)
    new = dict(v, controller_type='lqg')
    reason, staged = bank.validate(new, {'controller_type': 'lqg'})
    assert reason is None
    bank.apply(new, {'controller_type': 'lqg'}, staged)
    lim = bank.axes['az'].limiter
    assert (lim.pos_min_deg, lim.pos_max_deg, lim.approach_fraction, lim.reaction_s) == \
        (-10.0, 10.0, 0.5, 0.1)


# -- the plant's final limit switches ------------------------------------------------------------
def test_final_limit_switch_brakes_into_the_limit_and_lets_out():
    """A full-rate command into the AZ upper switch (271 deg): the drive brakes at the
    acceleration limit once the axis reaches it (0.8 deg/s -> 0.8 deg of stopping distance at
    0.4 deg/s^2), a command out of it passes and clears the switch; EL the same at its lower
    switch."""
    plant = VelocityLoopPlant(PlantConfig(), az_deg=270.0, el_deg=0.0)
    s = plant.step(0.0, 0.0, 0.0)
    assert (s.az_final_limit, s.el_final_limit) == (0, 0)
    top, bottom, tripped_at = -1e9, 1e9, None
    for k in range(int(20.0 / DT)):
        s = plant.step(0.8, -0.8, DT)
        top, bottom = max(top, s.az_deg), min(bottom, s.el_deg)
        if s.az_final_limit and tripped_at is None:
            tripped_at = k
    assert s.az_final_limit == 1 and s.el_final_limit == -1
    assert 271.0 < top < 271.0 + 0.8 ** 2 / (2 * 0.4) + 0.05, top     # stopped by the brake
    assert -1.0 - 0.8 ** 2 / (2 * 0.4) - 0.05 < bottom < -1.0, bottom
    assert abs(s.az_rate_deg_s) < 1e-3 and plant.applied_rate_cmd_deg_s() == (0.0, 0.0)
    # still commanded into it: nothing moves; out of it: the drive follows and the switch clears
    for _ in range(int(5.0 / DT)):
        s = plant.step(0.8, -0.8, DT)
    assert s.az_deg <= top + 1e-3 and s.el_deg >= bottom - 1e-3
    for _ in range(int(10.0 / DT)):
        s = plant.step(-0.2, 0.2, DT)
    assert s.az_final_limit == 0 and s.az_deg < 271.0
    assert s.el_final_limit == 0 and s.el_deg > -1.0


@pytest.mark.parametrize('kind', ['pi', 'lqg', 'hinf'])
def test_final_limit_switch_stops_a_controller_with_wrong_soft_limits(kind):
    """The backup the switch is for: a position controller whose soft limits were set past the
    cable wrap (az_max_deg 300) slews to 290; the plant stops the antenna within the braking
    distance of its 271-deg switch (0.81 deg past it), and the next command inside the wrap
    brings it back."""
    v = dict(node_values(), controller_type=kind)
    bank = ControllerBank(DT, v, lambda a: design_model_builtin('dsn34m', a, DT))
    plant = VelocityLoopPlant(PlantConfig(), az_deg=265.0, el_deg=45.0)
    s = plant.step(0.0, 0.0, 0.0)
    bank.reset(s.az_deg, s.el_deg)
    bank.set_position_limits('az', -300.0, 300.0, 0.5)
    top, n = -1e9, int(40.0 / DT)
    in_switch = []
    for k in range(n):
        bank.set_final_limits(s.az_final_limit, s.el_final_limit)   # as position_controller
        u_az, u_el, (st, _) = bank.step(290.0, 45.0, 0.0, 0.0, s.az_deg, s.el_deg)
        s = plant.step(u_az, u_el, DT)
        top = max(top, s.az_deg)
        if k >= n // 2:
            in_switch.append(s.az_final_limit)
    # the PI arrives at the full 0.8 deg/s: 0.8 deg to stop at 0.4 deg/s^2, detected within a tick
    assert s.az_final_limit == 1 and 271.0 <= top < 271.0 + 0.8 ** 2 / 0.8 + 0.8 * DT + 0.01, top
    # the controller commands nothing into the switch, does not integrate the 19-deg error the
    # switch holds, and its CPP waits at the encoder
    c = bank.axes['az']
    assert u_az <= 0.0                      # nothing into the switch
    # held there for the last 20 s: the integrator relaxed the output to the switch's zero rate
    # (a frozen one kept the slew's -0.056 deg/s: the H-inf backed out, the switch cleared, it
    # drove back in, and hunted in and out every ~10 s)
    assert set(in_switch) == {1} and abs(st.velocity_command_unlimited_deg_s) < 0.005, \
        (set(in_switch), st.velocity_command_unlimited_deg_s)
    assert abs(c.ei) < 0.5 and abs(c.preprocessor.rp_deg - s.az_deg) < 0.02   # PI was -18 deg s
    # back inside the wrap it settles as after a fresh 6.8-deg slew (PI 0.16 mdeg at 30 s;
    # before, integrator and CPP had first to unwind for ~20 s: 49 s to 2 mdeg; LQG / H-inf
    # ~25 s with 18-38 mdeg of overshoot)
    for _ in range(int(30.0 / DT)):
        bank.set_final_limits(s.az_final_limit, s.el_final_limit)
        u_az, u_el, _ = bank.step(265.0, 45.0, 0.0, 0.0, s.az_deg, s.el_deg)
        s = plant.step(u_az, u_el, DT)
    assert s.az_final_limit == 0 and abs(s.az_deg - 265.0) < 0.5e-3, s.az_deg


@pytest.mark.parametrize('model, stop_deg', [('rigid', 0.25), ('dsn34m', 2.64)])
def test_single_loop_brake_stops_the_axis(model, stop_deg):
    """Without the velocity loop (Ch. 10) a zero drive command is zero torque: the axis used to
    coast on through a command timeout and through a final limit switch. The brake is a rate
    feedback on the drive command (rigid tau 0.5 s, 34-m 5 s): from 0.5 deg/s the axis stops
    (limiters off, as for the book's single-loop analysis)."""
    cfg = PlantConfig(model=model, velocity_loop=False, limits_enabled=False)
    plant = VelocityLoopPlant(cfg, az_deg=0.0, el_deg=45.0)
    s = plant.step(0.0, 0.0, 0.0)
    while s.az_rate_deg_s < 0.5:
        s = plant.step(0.4, 0.0, DT)
    x0 = s.az_deg
    for _ in range(int(60.0 / DT)):
        s = plant.step(0.0, 0.0, DT, brake=True)
    assert abs(s.az_rate_deg_s) < 1e-3
    assert s.az_deg - x0 == pytest.approx(stop_deg, abs=0.02)
    # into the final limit switch at 0.5 deg/s, the drive commanded on: stopped past it by
    # about the same distance, and held there
    plant = VelocityLoopPlant(cfg, az_deg=270.0, el_deg=45.0)
    s = plant.step(0.0, 0.0, 0.0)
    while s.az_rate_deg_s < 0.5:
        s = plant.step(0.4, 0.0, DT)
    while not s.az_final_limit:                  # zero torque: coasting at 0.5 deg/s
        s = plant.step(0.0, 0.0, DT)
    for _ in range(int(60.0 / DT)):
        s = plant.step(0.4, 0.0, DT)
    assert s.az_final_limit == 1 and abs(s.az_rate_deg_s) < 1e-3
    assert s.az_deg < 271.0 + stop_deg + 0.05, s.az_deg


# -- single-loop control (Ch. 10): the soft limits on the preprocessed command ------------------
SINGLE_LOOP = dict(controller_type='pid', single_loop=True, cpp=True, feedforward=False,
                   pid_kp=10.0, pid_ki=6.0, pid_kd=5.0, pid_tau_s=0.01,
                   pid_d_on_measurement=False)


def _single_loop_slew(values: dict, az0: float, az_cmd: float, el0: float, el_cmd: float,
                      T: float = 60.0):
    """The bank slewing the rigid single-loop plant (limits on) from (az0, el0) toward the
    commands; returns (peak az, lowest el, peak |rate|, final sample, plant)."""
    bank = ControllerBank(DT, values, lambda a: design_model_builtin('rigid', a, DT,
                                                                     single_loop=True))
    plant = VelocityLoopPlant(PlantConfig(model='rigid', velocity_loop=False),
                              az_deg=az0, el_deg=el0)
    s = plant.step(0.0, 0.0, 0.0)
    bank.reset(s.az_deg, s.el_deg)
    bank.set_position_limits('az', -270.0, 270.0, 0.5)
    bank.set_position_limits('el', 0.0, 90.0, 0.5)
    top, bottom, rate = -1e9, 1e9, 0.0
    for _ in range(int(T / DT)):
        bank.set_final_limits(s.az_final_limit, s.el_final_limit)
        u_az, u_el, _ = bank.step(az_cmd, el_cmd, 0.0, 0.0, s.az_deg, s.el_deg)
        if values['single_loop']:                                   # the torque clip
            assert abs(u_az) <= 0.4 + 1e-12 and abs(u_el) <= 0.4 + 1e-12
        s = plant.step(u_az, u_el, DT)
        top, bottom = max(top, s.az_deg), min(bottom, s.el_deg)
        rate = max(rate, abs(s.az_rate_deg_s), abs(s.el_rate_deg_s))
    return top, bottom, rate, s, plant


def test_single_loop_pid_stops_at_the_soft_limits():
    """params/rigid_single_loop.yaml's PID slewing the rigid antenna without its velocity loop
    10 deg onto the AZ upper and the EL lower soft limit, with commands beyond them (the node
    clamps them; here unclamped, so the braking alone holds them): it stops at the limits
    within 1 mdeg and within the rated 0.8 deg/s (+ one tick of acceleration, the rate
    estimate's lag: test_single_loop_pid_gains_keep_the_limits), with no overspeed trip. Before, the
    limiter bounded the torque as if it were a rate: the same gains ran 3.9 deg past the AZ
    limit into the final limit switch (the plant's overspeed trip held them to 1 deg/s)."""
    v = dict(node_values('params/rigid.yaml'), **SINGLE_LOOP)
    top, bottom, rate, s, plant = _single_loop_slew(v, 260.0, 275.0, 10.0, -5.0)
    assert top - 270.0 < 1e-3 and bottom > -1e-3, (top, bottom)
    assert abs(s.az_deg - 270.0) < 1e-3 and abs(s.el_deg) < 1e-3     # arrived
    # (the torque is bounded from the axis's state now: audit helper-160, F1)
    assert rate <= 0.8 + 0.4 * DT and plant.overspeed_trips == 0, rate
    assert (s.az_final_limit, s.el_final_limit) == (0, 0)
    # the velocity-loop PID (single_loop false: the output limited as a rate) on the same plant
    old = dict(v, single_loop=False)
    top, _, rate, s, plant = _single_loop_slew(old, 260.0, 275.0, 45.0, 45.0)
    assert top - 270.0 > 1.0 and plant.overspeed_trips > 0, top     # what single_loop mends
    assert rate < 0.8 * plant.OVERSPEED_FACTOR + 0.05, rate          # the plant's backstop


def test_single_loop_plant_clips_the_torque_and_trips_on_overspeed():
    """Without the velocity loop (limits on) a drive command of 5 is clipped to the torque of
    the rated 0.4 deg/s^2; above 1.25 x 0.8 deg/s the overspeed trip brakes the axis until it
    is below 0.8 deg/s, then lets the command act again: the rate stays near 1 deg/s."""
    plant = VelocityLoopPlant(PlantConfig(model='rigid', velocity_loop=False), az_deg=0.0)
    s = plant.step(0.0, 0.0, 0.0)
    s = plant.step(5.0, 0.0, 1.0)
    assert s.az_rate_deg_s == pytest.approx(0.4, rel=1e-6)            # 0.4 deg/s^2 for 1 s
    peak = 0.0
    for _ in range(int(20.0 / DT)):
        s = plant.step(5.0, 0.0, DT)
        peak = max(peak, s.az_rate_deg_s)
    assert plant.overspeed_trips >= 2
    assert 1.0 <= peak < 1.0 + 0.4 * DT + 1e-9, peak
    assert s.az_rate_deg_s > 0.75


def test_single_loop_refusals():
    """single_loop runs the PID only (a PI cannot stabilize J s^2, eq 10.6), with the CPP on,
    no feedforward and the derivative on the error; its stability guard checks the antenna
    without the velocity loop: Table 10.1's single-loop gains, for a 1-kHz loop, are refused
    at the 50-Hz servo."""
    from antenna_pointing.core.pid import TABLE_10_1
    v = dict(node_values('params/rigid.yaml'), **SINGLE_LOOP)
    factory = lambda a: design_model_builtin('rigid', a, DT, single_loop=True)   # noqa: E731
    for kind in ('pi', 'lqg', 'hinf'):
        with pytest.raises(ValueError, match='cannot run single-loop'):
            ControllerBank(DT, dict(v, controller_type=kind), factory)
    bank = ControllerBank(DT, v, factory)
    for change, match in (({'controller_type': 'pi'}, 'cannot run single-loop'),
                          ({'cpp': False}, 'needs cpp true'),
                          ({'feedforward': True}, 'needs feedforward false'),
                          ({'pid_d_on_measurement': True}, 'needs d_on_measurement false')):
        reason, _ = bank.validate(dict(v, **change), change)
        assert reason and match in reason, (change, reason)
    g = TABLE_10_1['without_velocity_loop']
    t10 = {'pid_kp': g['kp'], 'pid_ki': g['ki'], 'pid_kd': g['kd'], 'kaw': 0.1}
    reason, _ = bank.validate(dict(v, **t10), t10)
    assert reason and 'do not stabilize' in reason
    # a PI gain change is not judged on the single-loop model (no PI runs there)
    assert bank.validate(dict(v, kp=2.5), {'kp': 2.5})[0] is None
    with pytest.raises(ValueError, match='no single-loop form'):
        design_model_builtin('lmt50m', 'az', DT, single_loop=True)


def test_limiter_blocked_by_a_final_limit_switch():
    lim = RateAccelLimiter(0.8, 0.4, DT)
    for side in (1, -1):
        lim.blocked = side
        lim.reset(0.0)
        assert lim.step(5.0 * side)[0] == 0.0 and lim.position_limited     # into it: nothing
        assert lim.step(-5.0 * side)[0] == pytest.approx(-0.008 * side)     # out of it: passes
    lim.blocked = 0
    lim.reset(0.0)
    assert lim.step(5.0)[0] == pytest.approx(0.008) and not lim.position_limited


def test_final_limits_off_and_bad_values_refused():
    plant = VelocityLoopPlant(PlantConfig(final_limits_enabled=False), az_deg=270.9)
    for _ in range(int(3.0 / DT)):
        s = plant.step(0.5, 0.0, DT)
    assert s.az_deg > 271.5 and s.az_final_limit == 0          # no switch: drives on
    plant.set_params(final_limits_enabled=True)
    assert plant.step(0.5, 0.0, DT).az_final_limit == 1
    for bad, word in (({'az_final_limit_min_deg': 280.0}, 'must be below'),
                      ({'el_final_limit_max_deg': math.nan}, 'finite'),
                      ({'final_limits_enabled': 1}, 'bool')):
        reason = plant.validate(bad)
        assert reason and word in reason, (bad, reason)
    with pytest.raises(ValueError, match='must be below'):
        VelocityLoopPlant(PlantConfig(el_final_limit_min_deg=91.0))


# -- stability guard ----------------------------------------------------------------------------
def test_loop_radius_gives_the_critical_gain_of_fig_7_7():
    """The PI loop around the 13-state design model: kp 0.6 stable, kp 1.6 unstable (Fig. 7.7),
    the critical gain 1.31-1.32 as on the full plant (test_models: 1.31 / 1.32)."""
    for axis in ('az', 'el'):
        m = design_model_builtin('dsn34m', axis, DT)
        assert loop_spectral_radius(m, 0.6, 0.06) < 1.0
        assert loop_spectral_radius(m, 1.6, 0.0) > 1.002
        assert loop_spectral_radius(m, 1.30, 0.0) <= 1.0 + 1e-9
        assert loop_spectral_radius(m, 1.34, 0.0) > 1.0


def test_loop_radius_equals_a_simulation_of_the_pid_loop():
    """The closed-loop matrix is the loop PIDAxisController runs: an unlimited PID around the
    design model decays / grows at the predicted rate."""
    from antenna_pointing.core.pid import PIDAxisController
    m = design_model_builtin('rigid', 'az', DT)
    for kp, ki, kd, tau in ((2.2, 1.4, 0.3, 0.05), (40.0, 5.0, 0.0, 0.01)):
        rho = loop_spectral_radius(m, kp, ki, kd, tau)
        ctl = PIDAxisController(DT, kp=kp, ki=ki, kd=kd, tau_s=tau, rate_limit_deg_s=math.inf,
                                accel_limit_deg_s2=math.inf)
        x = np.zeros(m.A.shape[0])
        x[0] = 1e-3
        ys = []
        for _ in range(3000):
            y = float((m.C @ x)[0])
            u, _ = ctl.step(0.0, 0.0, y)
            x = m.A @ x + m.B[:, 0] * u
            ys.append(abs(y))
        rate = (max(ys[2500:]) / max(ys[2000:2500])) ** (1 / 500)
        assert rate == pytest.approx(rho, abs=2e-3), (kp, rho, rate)


def test_bank_refuses_unstable_pi_and_pid_gains_with_reason():
    v = node_values()
    bank = ControllerBank(DT, v, lambda a: design_model_builtin('dsn34m', a, DT))
    reason, _ = bank.validate(dict(v, kp=1.6), {'kp': 1.6})
    assert reason and 'do not stabilize' in reason and 'Fig. 7.7' in reason
    # the Table 10.1 PID (rigid antenna) vibrates the flexible 34-m: the switch is refused
    t10_1 = dict(v, controller_type='pid', pid_kp=2.2, pid_ki=1.4, pid_kd=0.0)
    reason, _ = bank.validate(t10_1, {'controller_type': 'pid'})
    assert reason and 'pid_kp 2.2' in reason
    # ... unless the guard is off (e.g. to watch Fig. 7.7's vibrations)
    off = dict(v, kp=1.6, stability_guard=False)
    assert bank.validate(off, {'kp': 1.6, 'stability_guard': False})[0] is None
    # a stable PID is taken
    ok = dict(v, controller_type='pid', pid_kp=0.5, pid_ki=0.05)
    assert bank.validate(ok, {'controller_type': 'pid', 'pid_kp': 0.5, 'pid_ki': 0.05})[0] is None
    with pytest.raises(ValueError, match='do not stabilize'):
        ControllerBank(DT, dict(v, kp=1.6), lambda a: design_model_builtin('dsn34m', a, DT))


# (every file in params/: a list of five left a sixth unchecked, review helper-196, 2)
@pytest.mark.parametrize('params_file', sorted(
    str(p.relative_to(Path(__file__).resolve().parents[1]))
    for p in (Path(__file__).resolve().parents[1] / 'params').glob('*.yaml')))
def test_params_files_pass_the_stability_guard(params_file):
    v = node_values(params_file)
    dt = 1.0 / v['servo_rate_hz']
    bank = ControllerBank(dt, v, lambda a: design_model_builtin(v['design_model'], a, dt,
                                                                single_loop=v['single_loop']))
    if v['single_loop']:         # no PI runs single-loop (eq 10.6)
        assert 'do not stabilize' in bank.stability_reason('pi', v)
    else:
        assert bank.stability_reason('pi', v) is None
    if params_file != 'params/lmt50m.yaml':     # its PID is the LP one, for lmt50m_ll.yaml
        assert bank.stability_reason('pid', v) is None
    else:
        assert 'do not stabilize' in bank.stability_reason('pid', v)


# -- wind stow with stale data ------------------------------------------------------------------
def test_stow_is_not_released_on_stale_wind_data():
    s = WindStow(StowParams(stow_speed_m_s=20.0, release_speed_m_s=15.0, release_hold_s=10.0))
    assert s.update(0.0, 25.0) == STOW
    s.update(1.0, 5.0)                  # calm from t = 1 s ...
    for t in np.arange(2.0, 30.0, 1.0):
        assert s.update(t, None) == STOW    # ... but then no data: not released
    assert 'no fresh wind data' in s.reason
    assert s.update(30.0, 5.0) == STOW      # the calm period starts again with fresh data
    for t in np.arange(31.0, 40.0, 1.0):    # (observed: samples 1 s apart, a tenth of it)
        assert s.update(t, 5.0) == STOW
    assert s.update(40.0, 5.0) == NORMAL
    assert s.update(41.0, None) == NORMAL   # no data does not stow either


# -- audit helper-160 F1: the single-loop torque bounded from the axis's state ----------------
@pytest.mark.parametrize('gains', [dict(kp=0.75, ki=0.125, kd=1.5), dict(kp=3.0, ki=1.0, kd=3.0),
                                   dict(kp=10.0, ki=6.0, kd=5.0)])
@pytest.mark.parametrize('r_deg', [20.0, 9.5])
def test_single_loop_pid_gains_keep_the_limits(gains, r_deg):
    """Single-loop PIDs the stability guard accepts (a triple real pole at -0.5 and -1 rad/s
    for J = 1, and the LP PID 10/6/5) slewing the rigid antenna onto a soft limit at 9.5 deg,
    CPP on, feedforward off: the antenna stops within 1 mdeg of the limit (README) and keeps
    the rate limit. The tolerance, one tick of the acceleration limit (0.008 deg/s, 1 %): the
    rate estimate corrects toward the encoder's one-tick difference, the mean rate of the
    tick, which lags the rate at its end by a dt / 2 while the axis accelerates. Before (the
    envelope on the preprocessed command only) the slower PID ran 214 mdeg past the limit at
    0.951 deg/s, and the LP PID at 0.874 deg/s (audit helper-160, F1)."""
    m = design_model_builtin('rigid', 'az', DT, single_loop=True)
    A, B, C = np.array(m.A), np.array(m.B).ravel(), np.array(m.C).ravel()
    assert loop_spectral_radius(m, gains['kp'], gains['ki'], gains['kd'], 0.01) < 1.0
    from antenna_pointing.core.pid import PIDAxisController
    c = PIDAxisController(DT, **gains, tau_s=0.01, kaw=min(2.0, 1.9 / (DT * gains['ki'])),
                          single_loop=True, cpp=True, feedforward=False)
    c.limiter.set_position_limits(-100.0, 9.5, 0.5, 0.1)
    x, ys = np.zeros(len(B)), [0.0]
    for _ in range(int(60.0 / DT)):
        u, _ = c.step(r_deg, 0.0, ys[-1])
        assert abs(u) <= 0.4 + 1e-12                     # the torque clip
        x = A @ x + B * u
        ys.append(float(C @ x))
    ys = np.array(ys)
    rate = np.abs(np.diff(ys)).max() / DT
    assert ys.max() - 9.5 <= 1e-3, ys.max()
    assert abs(ys[-1] - 9.5) < 1e-3                    # arrived
    assert rate <= 0.8 + 0.4 * DT, rate


# -- audit helper-160 F2: the braking envelope covers the velocity loop's lag -----------------
@pytest.mark.parametrize('changes', [
    dict(cpp=False),
    dict(controller_type='pid', pid_kp=0.6, pid_ki=0.06, pid_kd=0.05),
    dict(controller_type='pid', pid_kp=0.6, pid_ki=0.06, pid_kd=0.05,
         pid_d_on_measurement=True)], ids=['pi-cpp-false', 'pid', 'pid-d-on-measurement'])
def test_slew_onto_the_soft_limits_stops_at_them_whatever_the_controller(changes):
    """Accepted settings whose output rides the braking envelope down to zero (a PI without
    CPP, a PID on the 34-m): the envelope's reaction time includes the velocity loop's lag
    (two periods of the design model's fundamental, 1.03-1.09 s), and the encoder stays
    within 0.15 mdeg of the limits. With the 0.13-s reaction alone they ran 0.6-4.8 mdeg past
    them (audit helper-160, F2)."""
    from antenna_pointing.core.switching import velocity_loop_lag_s
    v = dict(node_values(), **changes)
    bank = ControllerBank(DT, v, lambda a: design_model_builtin('dsn34m', a, DT))
    plant = VelocityLoopPlant(PlantConfig(), az_deg=265.0, el_deg=85.0)
    s = plant.step(0.0, 0.0, 0.0)
    bank.reset(s.az_deg, s.el_deg)
    bank.set_position_limits('az', -270.0, 270.0, 0.5)
    bank.set_position_limits('el', 0.0, 90.0, 0.5)
    for a in ('az', 'el'):
        lag = velocity_loop_lag_s(bank.model(a))
        assert 1.0 < lag < 1.2 and bank.axes[a].limiter.lag_s == lag
    top = np.array([-1e9, -1e9])
    for _ in range(int(30.0 / DT)):
        u_az, u_el, _ = bank.step(270.0, 90.0, 0.0, 0.0, s.az_deg, s.el_deg)
        s = plant.step(u_az, u_el, DT)
        top = np.maximum(top, (s.az_deg, s.el_deg))
    past = 1e3 * (top - (270.0, 90.0))
    assert abs(s.az_deg - 270.0) < 1e-3 and abs(s.el_deg - 90.0) < 1e-3   # arrived
    assert past.max() < 0.15, past


# -- review helper-173 F1: the lag only where the command rides the envelope ---------------------
def _track_turning_near_el_min(v: dict, v_t: float, delta: float, a_t: float):
    """The 34-m plant tracking an EL target that descends at ``v_t`` toward the soft limit
    ``el_min`` 0 and turns round ``delta`` deg above it with acceleration ``a_t`` (a parabola),
    with the node's braking (``soft_limit_braking``, ``soft_limit_reaction_s``): the largest
    |encoder - target| from 40 s on (mdeg) and the bank."""
    bank = ControllerBank(DT, v, lambda a: design_model_builtin('dsn34m', a, DT))
    t_b = v_t / a_t
    t_turn = t_b + 60.0

    def target(t):
        tau = t - t_turn
        if abs(tau) < t_b:
            return delta + 0.5 * a_t * tau * tau, a_t * tau
        return delta + 0.5 * a_t * t_b * t_b + v_t * (abs(tau) - t_b), math.copysign(v_t, tau)

    plant = VelocityLoopPlant(PlantConfig(), az_deg=10.0, el_deg=target(0.0)[0])
    s = plant.step(0.0, 0.0, 0.0)
    bank.reset(s.az_deg, s.el_deg)
    for a, (lo, hi) in (('az', (-270.0, 270.0)), ('el', (0.0, 90.0))):
        bank.set_position_limits(a, lo, hi, v['soft_limit_braking'], v['soft_limit_reaction_s'])
    err = 0.0
    for i in range(int((t_turn + 40.0) / DT)):
        r, r_rate = target(i * DT)
        u_az, u_el, _ = bank.step(10.0, r, 0.0, r_rate, s.az_deg, s.el_deg)
        s = plant.step(u_az, u_el, DT)
        if i * DT > 40.0:
            err = max(err, abs(s.el_deg - target((i + 1) * DT)[0]))
    return 1e3 * err, bank


def test_tracking_a_turn_near_a_soft_limit_is_not_cut_for_the_shipped_pi():
    """params/dsn34m.yaml (PI + CPP) tracking a target at 0.3 deg/s that turns round 0.02 deg
    above EL 0 at 0.2 deg/s^2 (a fast pass turning near a limit): the braking takes no
    velocity-loop lag for it (PI + CPP ran 0.08 mdeg past the limit without one), and the
    error stays what the plain 0.13-s reaction gives (6.6 mdeg measured; bound 10 mdeg). With
    the 1.09-s lag of the PI without CPP and the PID it was 113 mdeg: the envelope is a
    position loop of gain 1/t_r near the limit (review helper-173, F1)."""
    v = node_values()
    assert v['controller_type'] == 'pi' and v['cpp']
    err, bank = _track_turning_near_el_min(v, 0.3, 0.02, 0.2)
    assert err < 10.0, err
    assert bank.axes['el'].limiter.lag_s == 0.0


def test_the_braking_lag_follows_type_and_cpp_switches():
    """The velocity-loop lag goes with the configurations that ride the envelope down to zero
    (PID with or without CPP, PI without CPP) and leaves the others (PI + CPP, LQG, H-inf),
    through runtime switches of controller_type and cpp as well (review helper-173, F1)."""
    from antenna_pointing.core.switching import velocity_loop_lag_s
    v = node_values()
    bank = ControllerBank(DT, v, lambda a: design_model_builtin('dsn34m', a, DT))
    for a in ('az', 'el'):
        bank.set_position_limits(a, -270.0 if a == 'az' else 0.0, 270.0 if a == 'az' else 90.0)
    lag = {a: velocity_loop_lag_s(bank.model(a)) for a in ('az', 'el')}
    assert 1.0 < min(lag.values()) and max(lag.values()) < 1.2

    def lags():
        return {a: bank.axes[a].limiter.lag_s for a in ('az', 'el')}

    assert lags() == {'az': 0.0, 'el': 0.0}                     # the shipped PI + CPP
    steps = [(dict(cpp=False), lag), (dict(cpp=True), None),
             (dict(controller_type='pid', pid_kp=0.6, pid_ki=0.06, pid_kd=0.05), lag),
             (dict(cpp=False), lag), (dict(controller_type='lqg'), None),
             (dict(controller_type='pi'), lag),                  # (cpp still false)
             (dict(controller_type='hinf', cpp=True), None), (dict(controller_type='pi'), None)]
    for changes, want in steps:
        new = dict(bank._values, **changes)
        reason, staged = bank.validate(new, changes)
        assert reason is None, reason
        bank.apply(new, changes, staged)
        assert lags() == (want or {'az': 0.0, 'el': 0.0}), (changes, lags())
    # a soft-limit / reaction change recomputes it for the controller running
    bank.apply(dict(bank._values, cpp=False), {'cpp': False}, None)
    bank.set_position_limits('el', 0.0, 85.0, 0.5, 0.2)
    assert bank.axes['el'].limiter.lag_s == lag['el']


@pytest.mark.parametrize('change', [dict(cpp=False), dict(controller_type='pid')])
def test_the_braking_lag_model_is_made_in_validate_not_in_the_tick(change):
    """Review-B F1: with stability_guard false the shipped PI + CPP makes no design model at
    the start; the first change that takes the braking lag (cpp false, controller_type pid)
    built it inside apply, in a servo tick (276 ms on the 34-m), and a model factory that
    raised (a bad design_model_file) had validate accept the change and apply refuse it at
    the tick (an apply fault). Now validate (the parameter thread) makes it, apply only reads
    the lags, and a model that cannot be made is a refusal with its reason."""
    from antenna_pointing.core.switching import velocity_loop_lag_s
    v = dict(node_values(), stability_guard=False)
    assert v['controller_type'] == 'pi' and v['cpp']
    calls = []

    def counting(a):
        calls.append(a)
        return design_model_builtin('dsn34m', a, DT)

    bank = ControllerBank(DT, v, counting)
    for a in ('az', 'el'):
        bank.set_position_limits(a, -270.0 if a == 'az' else 0.0, 270.0 if a == 'az' else 90.0)
    assert calls == []                                          # none needed yet
    new = dict(bank._values, **change)
    reason, staged = bank.validate(new, change)
    assert reason is None, reason
    assert sorted(calls) == ['az', 'el']                        # made here, once each
    made = len(calls)
    bank.apply(new, change, staged)
    assert len(calls) == made                                   # not in the tick
    want = {a: velocity_loop_lag_s(design_model_builtin('dsn34m', a, DT)) for a in ('az', 'el')}
    assert {a: bank.axes[a].limiter.lag_s for a in ('az', 'el')} == want
    assert min(want.values()) > 1.0

    def bad(a):
        raise ValueError('no such file x.npz')

    bank = ControllerBank(DT, v, bad)
    for a in ('az', 'el'):
        bank.set_position_limits(a, -270.0 if a == 'az' else 0.0, 270.0 if a == 'az' else 90.0)
    new = dict(bank._values, **change)
    reason, staged = bank.validate(new, change)
    assert reason and 'no such file x.npz' in reason and 'braking' in reason, reason
    assert bank.axes['az'].limiter.lag_s == 0.0 and bank._values['cpp']
    # the PI + CPP needs no model: its changes still go through
    reason, _ = bank.validate(dict(bank._values, cpp_ko=0.8), {'cpp_ko': 0.8})
    assert reason is None, reason


# -- review helper-173 F2: the lag from the lightly damped modes of A, capped --------------------
def _with_pair(m, f_hz: float, zeta: float):
    """Design model ``m`` with a (discrete) modal pair of ``f_hz`` and damping ``zeta`` added
    after its modes, as an identified file model may hold."""
    import dataclasses
    w = 2.0 * math.pi * f_hz
    z = np.exp(complex(-zeta * w, w * math.sqrt(1.0 - zeta ** 2)) * m.dt_s)
    n = m.A.shape[0]
    A = np.zeros((n + 2, n + 2))
    A[:n, :n] = m.A
    A[n:, n:] = [[z.real, z.imag], [-z.imag, z.real]]
    return dataclasses.replace(m, A=A, B=np.vstack([m.B, [[0.0], [0.01]]]),
                               C=np.hstack([m.C, [[1.0, 0.0]]]),
                               mode_sizes=m.mode_sizes + (2,),
                               mode_freqs_hz=m.mode_freqs_hz + (f_hz,))


def test_the_braking_lag_counts_lightly_damped_modes_of_a_and_is_capped():
    """The lag is two periods of the lowest pole pair of A with zeta < 0.1 (the built-in
    fundamentals have 0.017-0.048, the velocity loop's own pairs 0.71-0.91), at most 2 s.
    Before, a file model's 0.05-Hz pair (however damped) gave 40 s, the braking from 0.8
    deg/s starting 33 deg before the limit, and a model not in modal form (no mode_sizes) 0
    (review helper-173, F2)."""
    import dataclasses
    from antenna_pointing.core.switching import (BRAKING_LAG_MAX_S, BRAKING_LAG_PERIODS,
                                                 velocity_loop_lag_s)
    m = design_model_builtin('dsn34m', 'az', DT)
    base = velocity_loop_lag_s(m)
    assert base == pytest.approx(BRAKING_LAG_PERIODS / m.mode_freqs_hz[0], rel=1e-3)
    # a lightly damped 0.05-Hz pair: capped (40 s uncapped)
    assert velocity_loop_lag_s(_with_pair(m, 0.05, 0.02)) == BRAKING_LAG_MAX_S
    lim = RateAccelLimiter(0.8, 0.4, DT)
    lim.set_position_limits(-270.0, 270.0, 0.5, 0.1)
    lim.lag_s = BRAKING_LAG_MAX_S
    assert lim._envelope(4.0) >= 0.8        # braking from 0.8 deg/s starts within 4 deg
    # a well-damped one is no mode the braking rings: the fundamental's lag stays
    assert velocity_loop_lag_s(_with_pair(m, 0.05, 0.5)) == pytest.approx(base)
    # a model not in modal form (a similarity transform, no mode_sizes): the same lag
    T = np.random.default_rng(1).normal(size=m.A.shape) + 3.0 * np.eye(m.A.shape[0])
    Ti = np.linalg.inv(T)
    raw = dataclasses.replace(m, A=T @ m.A @ Ti, B=T @ m.B, C=m.C @ Ti, n_rigid=None,
                              mode_sizes=None, mode_freqs_hz=None)
    assert velocity_loop_lag_s(raw) == pytest.approx(base, rel=1e-6)
    # a continuous model: its poles as they are
    A_c = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -(2 * math.pi * 2.0) ** 2,
                                                      -2 * 0.03 * 2 * math.pi * 2.0]])
    cont = dataclasses.replace(m, A=A_c, B=np.array([[1.0], [0.0], [1.0]]),
                               C=np.array([[1.0, 1.0, 0.0]]), dt_s=0.0, n_rigid=None,
                               mode_sizes=None, mode_freqs_hz=None)
    assert velocity_loop_lag_s(cont) == pytest.approx(BRAKING_LAG_PERIODS / 2.0)
    assert velocity_loop_lag_s(design_model_builtin('rigid', 'az', DT)) == 0.0
