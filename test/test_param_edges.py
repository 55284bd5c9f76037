"""Boundary-value audit (2026-12-15): runtime parameters set to an edge of their declared range
(min, max, a choice) -- each accepted by its descriptor and by the node's validator -- that make
a node publish NaN or drive the antenna past a limit. Each test fails on the code as audited
and states the behaviour the rule asks for ("bad values are rejected with a reason and the old
value stays; a node never crashes on input and never drives past a limit"): either the value is
refused, or the node stays finite and inside its limits with it.

Core-level where the faulty logic lives in the core (the objects the node builds, driven the
way the node drives them); ROS-level (through ros_harness, `integration`) where it lives in
the node.
"""
from __future__ import annotations

import math
import time

import pytest

from antenna_pointing.core.model_prep import design_model_builtin
from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant
from antenna_pointing.core.switching import ControllerBank

from ros_harness import wait_until

integration = pytest.mark.integration


def _controller_values(**overrides) -> dict:
    from antenna_pointing.nodes import position_controller as pc
    v = {s.name: s.default for s in pc.ALL_PARAMS}
    v.update(overrides)
    return v


def _bank(values: dict) -> ControllerBank:
    """The position_controller's ControllerBank (designs in-process) with its soft limits."""
    dt = 1.0 / values['servo_rate_hz']
    bank = ControllerBank(dt, values,
                          lambda axis: design_model_builtin(values['design_model'], axis, dt))
    for a in ('az', 'el'):
        bank.set_position_limits(a, values[a + '_min_deg'], values[a + '_max_deg'],
                                 values['soft_limit_braking'], values['soft_limit_reaction_s'])
    return bank


def _set(bank: ControllerBank, values: dict, changes: dict) -> str | None:
    """What the node does with a runtime change of a controller parameter: bank.validate on
    the candidate set (in the parameter thread), then bank.apply at the next tick. Returns the
    refusal reason (None: accepted and applied); `values` is updated when accepted."""
    candidate = dict(values, **changes)
    reason, staged = bank.validate(candidate, changes)
    if reason is None:
        values.update(changes)
        bank.apply(values, changes, staged)
    return reason


class _ServoLoop:
    """position_controller tick (soft-limit clamp of the reference, the plant's final-limit
    flags, bank.step) closed around the core plant with its defaults."""

    def __init__(self, bank: ControllerBank, values: dict, az_deg: float, el_deg: float):
        self.bank, self.v = bank, values
        self.plant = VelocityLoopPlant(PlantConfig(), az_deg=az_deg, el_deg=el_deg)
        self.s = self.plant.step(0.0, 0.0, 0.0)
        bank.reset(self.s.az_deg, self.s.el_deg)
        self.dt = 1.0 / values['servo_rate_hz']
        self.outputs: list[tuple[float, float]] = []
        self.max_az = self.max_el = -math.inf

    def run(self, r_az: float, r_el: float, seconds: float) -> None:
        v = self.v
        for _ in range(int(round(seconds / self.dt))):
            ra = min(max(r_az, v['az_min_deg']), v['az_max_deg'])
            re = min(max(r_el, v['el_min_deg']), v['el_max_deg'])
            self.bank.set_final_limits(self.s.az_final_limit, self.s.el_final_limit)
            u_az, u_el, _ = self.bank.step(ra, re, 0.0, 0.0, self.s.az_deg, self.s.el_deg)
            self.outputs.append((u_az, u_el))
            if not (math.isfinite(u_az) and math.isfinite(u_el)):
                return                      # what the node would publish: NaN
            self.s = self.plant.step(u_az, u_el, self.dt)
            self.max_az = max(self.max_az, self.s.az_deg)
            self.max_el = max(self.max_el, self.s.el_deg)


# -- (1) position_controller: a model-based weight at its edge -> NaN velocity commands ---------
@pytest.mark.parametrize('kind, model, changes', [
    ('lqg', 'dsn34m', {'lqg_q_i': 1e9}),                             # the range's max
    ('hinf', 'dsn34m', {'hinf_q_i': 1e9}),                           # the range's max
    ('hinf', 'dsn34m', {'hinf_r': 1e-9}),                            # the range's min
    ('lqg', 'dsn34m', {'lqg_el_separate': True, 'lqg_el_q_i': 1e9}),  # the EL weight's max
    ('pid', 'rigid', {'kaw': 1000.0}),                               # the range's max
])
def test_weight_or_gain_at_its_edge_never_gives_nan(kind, model, changes):
    """lqg_q_i 1e9 (H-inf: hinf_q_i 1e9, hinf_r 1e-9) designs fine (both Riccati solutions
    stable, spectral radius < 1) and is accepted, but gives an integral gain ki ~ 8000 (hinf_r:
    ~290): while the limiter saturates (a slew), the anti-windup integrator of eq 11.8,
    ``ei += dt (e - kaw (uo - u))`` with ``uo ~ ki ei``, multiplies ei by 1 - dt kaw ki ~ -320
    every tick (stable only for dt kaw ki < 2): it overflows within about 2.5 s and the
    velocity command becomes NaN for good (core/lqg.py ModelBasedAxisController.step). The node
    publishes it on /velocity_command (the plant drops it and brakes; the axis never recovers).
    The same with the PID (design_model rigid, its default pid_ki 1.4) and kaw 1000: dt kaw ki
    = 28 (core/pid.py). The value must be refused with the reason, or the controller stay
    finite."""
    values = _controller_values(controller_type=kind, design_model=model)
    bank = _bank(values)
    loop = _ServoLoop(bank, values, az_deg=10.0, el_deg=45.0)
    loop.run(10.0, 45.0, 0.5)
    reason = None
    for k, x in changes.items():                   # one request each, as `ros2 param set`
        reason = _set(bank, values, {k: x})
        if reason:
            break
    if reason is not None:
        # refused with the reason: eq 11.8's anti-windup bound, not any refusal (review
        # helper-191, A2: every case is refused today, so the reason is what is checked)
        assert 'eq 11.8' in reason and 'dt*kaw*ki' in reason, reason
        return
    loop.run(40.0, 75.0, 10.0)                      # a 30-deg slew: the limiter saturates
    bad = [i for i, u in enumerate(loop.outputs) if not all(map(math.isfinite, u))]
    assert not bad, (f'{changes} accepted, then a non-finite velocity command at servo tick '
                     f'{bad[0]} (the slew began at tick 25): {loop.outputs[bad[0]]}')


# -- (2) position_controller: accel_limit_deg_s2 at its min while slewing -----------------------
def test_controller_accel_limit_at_its_min_never_passes_the_soft_limit():
    """accel_limit_deg_s2 1e-6 (the range's min) set while the antenna slews toward the
    azimuth soft limit at 0.8 deg/s: RateAccelLimiter.step clamps the rate toward the limit to
    the braking envelope and then applies the acceleration limit to that clamp
    (core/controller.py, RateAccelLimiter.step), so the output can fall by only 2e-8 deg/s per
    tick: the controller cannot brake at all, runs through its soft limit (270) and the plant's
    final limit switch (271) stops the antenna at ~271.7 deg. The change must be refused with
    the reason, or the antenna stop at the soft limit."""
    values = _controller_values()
    bank = _bank(values)
    loop = _ServoLoop(bank, values, az_deg=265.0, el_deg=45.0)
    loop.run(300.0, 45.0, 2.0)                      # slewing toward az 270 at 0.8 deg/s
    reason = _set(bank, values, {'accel_limit_deg_s2': 1e-6})
    if reason is not None:          # (refused: with the reason, naming the parameter)
        assert 'accel_limit_deg_s2' in reason, reason
        return
    loop.run(300.0, 45.0, 30.0)
    assert loop.max_az <= values['az_max_deg'] + 0.01, (
        f'accel_limit_deg_s2 1e-6 accepted mid-slew: the antenna ran to az {loop.max_az:.3f} '
        f'deg, past the {values["az_max_deg"]:g}-deg soft limit'
        + (' and into the final limit switch' if loop.s.az_final_limit else ''))


# -- (3) velocity_loop_plant: accel_limit_deg_s2 at its min defeats the final limit switch ------
def test_plant_accel_limit_at_its_min_still_stops_at_the_final_limit():
    """The plant's accel_limit_deg_s2 1e-6 (the range's min), set while the axis moves at 0.8
    deg/s: the final limit switch brakes "to zero rate through the acceleration limiter"
    (core/plant.py VelocityLoopPlant.step -> _advance_axis), which now allows 1e-6 deg/s^2:
    the axis runs on through the switch at ~0.8 deg/s (8 deg past it after 10 s, and on). With
    the default 0.4 deg/s^2 it stops 0.8 deg past the switch. The change must be refused, or
    the switch still stop the axis close to it."""
    from antenna_pointing.nodes import velocity_loop_plant as vp
    v = {s.name: s.default for s in vp.ALL_PARAMS}
    plant = VelocityLoopPlant(vp.plant_config(v), az_deg=265.0, el_deg=45.0)
    for _ in range(150):                            # 3 s at 0.8 deg/s toward az 271
        plant.step(0.8, 0.0, 0.02)
    v['accel_limit_deg_s2'] = 1e-6
    reason = plant.validate({k: v[k] for k in vp.PLANT_KEYS})   # the node's _validate
    if reason is not None:          # (refused: with the reason, naming the parameter)
        assert 'accel' in reason, reason
        return
    plant.set_params(accel_limit_deg_s2=1e-6)       # the node's _apply_params at the tick
    max_az = -math.inf
    for _ in range(500):                            # 10 s, the command kept (into the switch)
        s = plant.step(0.8, 0.0, 0.02)
        max_az = max(max_az, s.az_deg)
    limit = v['az_final_limit_max_deg']
    assert max_az <= limit + 1.0, (
        f'accel_limit_deg_s2 1e-6 accepted: the axis ran through its final limit switch at '
        f'{limit:g} deg to {max_az:.2f} deg (switch flag {s.az_final_limit}, rate '
        f'{s.az_rate_deg_s:.3f} deg/s)')


# -- (4) position_controller: the dither is added after the soft-limit braking ------------------
@integration
@pytest.mark.parametrize('dither', [{'dither_enabled': True, 'dither_amplitude_deg_s': 10.0}])
def test_dither_never_drives_past_the_soft_limit(ros_loop, dither):
    """position_controller adds the dither (dither_enabled true; dither_amplitude_deg_s up to
    its max 10) to the azimuth velocity command after the limiter (_servo_tick,
    ``u_az += self.dither.step(now_s)``), so past the soft-limit braking envelope and the
    controller's own rate limit: tracking a command beyond the 270-deg azimuth soft limit
    (clamped to 270), the antenna runs past it -- 77 mdeg with the defaults, 0.85 deg (into the
    plant's 271-deg final limit switch region) with amplitude 10 (core reproduction). Now the
    dither fades near a soft limit so that the command +- its amplitude stays inside the
    braking envelope (clipping it would rectify it into a drift away from the limit); the
    largest amplitude is the test (0.18 deg/s fades the same way)."""
    from antenna_interfaces.msg import EncoderState, PointingCommand
    enc = ros_loop.subscribe(EncoderState, '/encoder')
    ros_loop.start('velocity_loop_plant', {'initial_az_deg': 268.0})
    ros_loop.start('position_controller', dither)
    pub_cmd = ros_loop.publisher(PointingCommand, '/pointing_command')
    assert wait_until(lambda: pub_cmd.get_subscription_count() > 0 and len(enc) > 0, 30.0), \
        ros_loop.log('position_controller')[-2000:]
    t_end = time.monotonic() + 8.0            # 2.5 s to the limit at 0.8 deg/s, then held
    while time.monotonic() < t_end:
        cmd = PointingCommand(az_deg=300.0, el_deg=45.0, mode='TRACK')
        cmd.header.stamp = ros_loop.node.get_clock().now().to_msg()
        pub_cmd.publish(cmd)
        time.sleep(0.02)
    az = [m.az_deg for m in list(enc.msgs)]
    assert max(az) > 269.9, f'the antenna never reached the soft limit (max az {max(az):.3f})'
    assert max(az) <= 270.01, (f'{dither}: the antenna ran to az {max(az):.4f} deg, past the '
                               '270-deg soft limit')


# -- (5) position_controller: an open-loop white-noise test runs past the soft limit ------------
@integration
def test_open_loop_ident_at_max_offset_stops_at_the_soft_limit(ros_loop):
    """ident_mode open_loop with ident_offset_deg_s 0.5 (the range's max): the tested axis'
    velocity command is offset + noise, clipped to the rate limit only
    (position_controller._servo_tick, IDENT branch) -- not through the soft-limit braking
    envelope -- and WhiteNoiseTest.update (core/ident.py) ends the test only once the encoder is
    at the limit, so the axis arrives at 0.5 deg/s and stops ~0.3 deg past it (EL 90.32; at
    -0.5 deg/s on the way down, EL -0.32, below the horizon limit)."""
    from antenna_interfaces.msg import EncoderState
    enc = ros_loop.subscribe(EncoderState, '/encoder')
    ros_loop.start('velocity_loop_plant', {'initial_el_deg': 89.0})
    ros_loop.start('position_controller', {'ident_mode': 'open_loop', 'ident_axis': 'el',
                                           'ident_el_deg': 89.0, 'ident_offset_deg_s': 0.5})
    assert wait_until(lambda: len(enc) > 0, 30.0), ros_loop.log('velocity_loop_plant')[-2000:]
    # 2 s settling, ~2 s at 0.5 deg/s to EL 90, then the stop
    assert wait_until(lambda: max(m.el_deg for m in list(enc.msgs)) > 89.9, 40.0), \
        ros_loop.log('position_controller')[-2000:]
    time.sleep(3.0)
    el = max(m.el_deg for m in list(enc.msgs))
    assert el <= 90.01, f'the white-noise test ran the antenna to EL {el:.4f} deg, past 90'


# -- the last guard: a non-finite output is never sent -------------------------------------------
def test_non_finite_controller_output_is_replaced_by_zero_rate():
    """position_controller._guard_output (the last word on every velocity command): a
    non-finite output (a controller that diverged, which the eq 11.8 rule now refuses up
    front) becomes zero rate, the axis controllers restart at the encoder (finite again at the
    next tick), and the count is on /diagnostics; a finite one inside the limits passes."""
    import types
    from antenna_pointing.nodes.position_controller import PositionControllerNode
    values = _controller_values()
    bank = _bank(values)
    bank.reset(10.0, 45.0)
    logged = []
    node = types.SimpleNamespace(
        bank=bank, nonfinite_outputs=0, nonfinite_at_s=None, _now_s=lambda: 5.0,
        get_logger=lambda: types.SimpleNamespace(error=logged.append))
    guard = PositionControllerNode._guard_output
    assert guard(node, 0.3, -0.2, 10.0, 45.0) == (0.3, -0.2)
    bank.axes['az'].ei = math.nan                   # a diverged integrator
    u_az, u_el, _ = bank.step(10.0, 45.0, 0.0, 0.0, 10.0, 45.0)
    assert math.isnan(u_az)
    assert guard(node, u_az, u_el, 10.0, 45.0) == (0.0, 0.0)
    assert node.nonfinite_outputs == 1 and node.nonfinite_at_s == 5.0 and logged
    u_az, u_el, _ = bank.step(10.0, 45.0, 0.0, 0.0, 10.0, 45.0)
    assert math.isfinite(u_az) and math.isfinite(u_el)


# -- start-up edges of the plant -----------------------------------------------------------------
def test_plant_command_timeout_shorter_than_a_tick_and_the_dither_nyquist():
    """command_timeout_s 0.01 (its min) is shorter than the 0.02-s servo period: every command
    would count as missing and the plant brake at every tick; it is now refused with the
    reason, at start and at runtime. internal_rate_hz 50 (its min) with the default 30-Hz
    dither_frequency_hz (above its 25-Hz Nyquist frequency) starts with the dither off and
    is refused with the reason once the dither is on (at start or by `ros2 param set
    dither_enabled true`): the reason names the parameter to lower, and a lower one starts."""
    from antenna_pointing.core.plant import PlantConfig
    from antenna_pointing.nodes import velocity_loop_plant as vp
    v = {s.name: s.default for s in vp.ALL_PARAMS}
    assert vp.command_timeout_reason(v) is None
    reason = vp.command_timeout_reason(dict(v, command_timeout_s=0.01))
    assert reason and 'brake at every tick' in reason
    assert vp.command_timeout_reason(dict(v, command_timeout_s=0.025)) is None
    p = VelocityLoopPlant(vp.plant_config(dict(v, internal_rate_hz=50.0)))   # dither off
    with pytest.raises(ValueError, match='dither_frequency_hz must be below half the internal'):
        VelocityLoopPlant(vp.plant_config(dict(v, internal_rate_hz=50.0, dither_enabled=True)))
    reason = p.validate({'dither_enabled': True})
    assert reason and 'dither_frequency_hz must be below half the internal' in reason
    VelocityLoopPlant(vp.plant_config(dict(v, internal_rate_hz=50.0, dither_enabled=True,
                                           dither_frequency_hz=20.0)))
    assert isinstance(vp.plant_config(v), PlantConfig)


def test_plant_wind_timeout_under_two_servo_periods_is_refused():
    """Audit helper-174, F2: wind_timeout_s 0.01 (its min) was accepted, and /wind_disturbance
    (on the wind node's own timer, 50 Hz) was older than it at every tick: the plant dropped
    every sample and simulated no wind, without a word. Refused below two servo periods with
    the reason (the node's validator, at start and when set); two periods are taken."""
    from antenna_pointing.nodes import velocity_loop_plant as vp
    v = {s.name: s.default for s in vp.ALL_PARAMS}
    assert vp.wind_timeout_reason(v) is None
    for bad in (0.01, 0.039):
        reason = vp.wind_timeout_reason(dict(v, wind_timeout_s=bad))
        assert reason and 'two servo periods' in reason and 'wind_timeout_s' in reason
    assert vp.wind_timeout_reason(dict(v, wind_timeout_s=0.04)) is None
    # at 1000 Hz two periods are 2 ms
    assert vp.wind_timeout_reason(dict(v, servo_rate_hz=1000.0, wind_timeout_s=0.01)) is None


# -- cpp_ko at its min ---------------------------------------------------------------------------
@pytest.mark.parametrize('kind, model', [('pi', 'dsn34m'), ('lqg', 'dsn34m')])
def test_cpp_ko_zero_is_refused(kind, model):
    """cpp_ko 0 (its min): the CPP gain ko + kv exp(-beta |e|) (eq 11.7) goes to 0 for a large
    error, so alpha = 1 - dt k -> 1 (eq 11.6) and the preprocessed command stalled short of a
    10-deg step (the antenna far from its target, no error reported). Refused with the reason,
    for the preprocessor itself and through the node's validation, whichever type is active."""
    from antenna_pointing.core.controller import CommandPreprocessor
    with pytest.raises(ValueError, match='stalls short of a large step'):
        CommandPreprocessor(0.02, ko=0.0)
    values = _controller_values(controller_type=kind, design_model=model)
    bank = _bank(values)
    reason = _set(bank, values, {'cpp_ko': 0.0})
    assert reason and 'cpp_ko' in reason and 'stalls' in reason
    assert values['cpp_ko'] == 0.88
    assert _set(bank, values, {'cpp_ko': 0.5}) is None


@pytest.mark.parametrize('kind, model', [('pi', 'dsn34m'), ('lqg', 'dsn34m')])
def test_the_cpp_gain_refusal_says_linear_stability_only(kind, model):
    """dt (cpp_ko + cpp_kv) >= 2 is refused as eq 11.6's linear stability, not as "a stable
    CPP": the accepted cpp_ko 2 overshoots a 10-deg slew by 0.5 deg (audit helper-160, F3;
    the no-overshoot bound is warned about on /diagnostics)."""
    values = _controller_values(controller_type=kind, design_model=model)
    bank = _bank(values)
    reason = _set(bank, values, {'cpp_ko': 60.0, 'cpp_kv': 50.0})
    assert reason and 'linearly stable' in reason and 'a stable CPP' not in reason, reason
    assert _set(bank, values, {'cpp_ko': 2.0}) is None       # allowed: the book's high gain
