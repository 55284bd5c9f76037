"""wind_disturbance as a separate process, checked through ROS only (ros2 topic / param)."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from antenna_interfaces.msg import EncoderState, WindDisturbance
from diagnostic_msgs.msg import DiagnosticStatus

from antenna_pointing.core import wind
from ros_harness import wait_until

pytestmark = pytest.mark.integration

NODE = 'wind_disturbance'


def _start(loop, params):
    wd = loop.subscribe(WindDisturbance, '/wind_disturbance')
    loop.start(NODE, params)
    assert wait_until(lambda: len(wd) > 5, 30.0), 'no /wind_disturbance:\n' + loop.log(NODE)[-2000:]
    return wd


def _window(rec, seconds):
    t0 = time.monotonic()
    time.sleep(seconds)
    return rec.since(t0)


def test_publishes_at_rate_with_fields(ros_loop):
    wd = _start(ros_loop, {'gust_model': 2, 'mean_speed_m_s': 10.0, 'direction_deg': 90.0})
    w = _window(wd, 2.0)
    assert 80 <= len(w) <= 120, f'expected ~50 Hz, got {len(w)} in 2 s'
    m = w[-1]
    assert m.gust_model == 2 and m.mean_speed_m_s == pytest.approx(10.0)
    assert m.direction_deg == pytest.approx(90.0)
    assert all(x.az_velocity_deg_s == 0.0 and x.dish_force_n == 0.0 for x in w)
    assert np.std([x.el_torque_nm for x in w]) > 0          # gusts present
    assert all(math.isfinite(x.az_torque_nm) for x in w)


def test_speed_change_scales_torque(ros_loop):
    # steady torque only: deterministic, proportional to v^2 (eq 5.2-5.3)
    wd = _start(ros_loop, {'gusts_enabled': False, 'mean_speed_m_s': 5.0,
                           'direction_deg': 100.0})
    enc = ros_loop.publisher(EncoderState, '/encoder')
    msg = EncoderState(az_deg=0.0, el_deg=10.0)
    for _ in range(20):
        enc.publish(msg)
        time.sleep(0.02)
    time.sleep(0.3)
    t5 = wd.last().az_torque_nm
    expected = 0.5 * 1.29 * 25.0 * 30874 * wind.az_torque_coefficient(100.0, 10.0)  # eq 5.2
    assert t5 == pytest.approx(expected, rel=1e-9)
    res = ros_loop.set_params(NODE, {'mean_speed_m_s': 10.0})
    assert res[0].successful, res[0].reason
    time.sleep(0.5)
    assert wd.last().az_torque_nm == pytest.approx(4.0 * t5, rel=1e-6)
    assert wd.last().mean_speed_m_s == pytest.approx(10.0)
    # km/h convenience sets the canonical m/s parameter
    res = ros_loop.set_params(NODE, {'mean_speed_kmh': 72.0})
    assert res[0].successful, res[0].reason
    assert wait_until(lambda: abs(wd.last().mean_speed_m_s - 20.0) < 1e-9, 3.0)
    assert ros_loop.get_params(NODE, ['mean_speed_m_s'])['mean_speed_m_s'] == pytest.approx(20.0)
    time.sleep(0.3)
    assert wd.last().az_torque_nm == pytest.approx(16.0 * t5, rel=1e-6)
    # a non-finite encoder is dropped (the torque stays)
    enc.publish(EncoderState(az_deg=math.nan, el_deg=10.0))
    time.sleep(0.3)
    assert wd.last().az_torque_nm == pytest.approx(16.0 * t5, rel=1e-6)


def test_gust_amplitude_follows_speed(ros_loop):
    wd = _start(ros_loop, {'steady_enabled': False, 'gust_model': 3, 'mean_speed_m_s': 5.0,
                           'seed': 3})
    a = np.std([m.el_velocity_deg_s for m in _window(wd, 3.0)])
    res = ros_loop.set_params(NODE, {'mean_speed_m_s': 15.0})
    assert res[0].successful
    time.sleep(0.3)
    b = np.std([m.el_velocity_deg_s for m in _window(wd, 3.0)])
    assert a > 0 and 4.0 < b / a < 20.0                   # x9 expected (v^2); statistical
    assert all(m.az_torque_nm == 0.0 for m in wd.since(time.monotonic() - 1.0))


def test_bad_params_rejected_with_reason(ros_loop):
    wd = _start(ros_loop, {'mean_speed_m_s': 8.0})
    bad = [({'mean_speed_m_s': -1.0}, 'mean_speed_m_s'),
           ({'mean_speed_m_s': math.nan}, 'mean_speed_m_s'),
           ({'terrain_z0_m': 30.0}, 'z'),
           ({'gust_model': 4}, 'gust_model'),
           ({'mean_speed_kmh': -0.5}, 'mean_speed_kmh'),
           ({'output_rate_hz': 0.5}, 'output_rate_hz')]
    for values, word in bad:
        res = ros_loop.set_params(NODE, values)
        assert not res[0].successful, values
        assert res[0].reason and word in res[0].reason, (values, res[0].reason)
    got = ros_loop.get_params(NODE, ['mean_speed_m_s', 'terrain_z0_m', 'gust_model',
                                     'output_rate_hz'])
    assert got == {'mean_speed_m_s': 8.0, 'terrain_z0_m': 0.15, 'gust_model': 2,
                   'output_rate_hz': 50.0}
    n = len(wd)
    time.sleep(1.0)
    assert len(wd) - n > 30, 'must keep publishing after rejected changes'
    # the output rate is a runtime parameter: 50 -> 20 Hz
    res = ros_loop.set_params(NODE, {'output_rate_hz': 20.0})
    assert res[0].successful, res[0].reason
    time.sleep(0.5)
    w = _window(wd, 2.0)
    assert 30 <= len(w) <= 50, f'expected ~20 Hz, got {len(w)} in 2 s'
    assert np.std([x.el_torque_nm for x in w]) > 0          # gusts still present


def test_bad_startup_parameter_exits_with_reason(ros_loop):
    proc = ros_loop.start(NODE, {'terrain_z_m': 0.1, 'terrain_z0_m': 0.2})
    assert proc.wait(30) == 2
    assert 'z0_m' in ros_loop.log(NODE)


def test_lockstep_gusts_start_over_with_a_restarted_plant(closing):
    """Lock-step audit L2: a plant started again (here at a later epoch) was answered as the
    next tick, and the gust series went on: the new run met other gusts than a new run does.
    The series starts over from its seed now. In process, the /encoder callback called
    directly."""
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header
    from ros_harness import InProcessNode
    from antenna_pointing.nodes.wind_disturbance import WindDisturbanceNode
    d = InProcessNode(WindDisturbanceNode, NODE, {'lockstep': True, 'mean_speed_kmh': 32.0})
    closing(d)
    node, out = d.node, []
    node.pub.publish = out.append

    def run(epoch_ns, n):
        n0 = len(out)
        for k in range(n):
            t = epoch_ns + k * 20_000_000
            node._on_encoder(EncoderState(header=Header(stamp=Time(sec=t // 10**9,
                                                                   nanosec=t % 10**9)),
                                          tick=k, az_deg=0.0, el_deg=45.0))
        return [(m.az_torque_nm, m.el_torque_nm) for m in out[n0:]]
    first = run(1_767_225_600 * 10**9, 40)
    again = run(1_767_225_700 * 10**9, 40)
    assert node.gate.restarts == 1 and len(again) == 40
    assert np.std([a for a, _ in first]) > 0.0
    assert again == first


def _lockstep_node(closing, params):
    from ros_harness import InProcessNode
    from antenna_pointing.nodes.wind_disturbance import WindDisturbanceNode
    d = InProcessNode(WindDisturbanceNode, NODE, {'lockstep': True, **params})
    closing(d)
    node, out, diags = d.node, [], []
    node.pub.publish = out.append
    node.pub_diag.publish = diags.append
    from rosgraph_msgs.msg import Clock
    node.create_publisher(Clock, '/clock', 1)   # one /clock publisher, as with the plant
    return node, out, diags


def _ticks(node, epoch_ns, period_ns, n, tick0=0):
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header
    for k in range(n):
        t = epoch_ns + k * period_ns
        node._on_encoder(EncoderState(header=Header(stamp=Time(sec=t // 10**9,
                                                               nanosec=t % 10**9)),
                                      tick=tick0 + k, az_deg=10.0, el_deg=45.0))


def _status(node, diags):
    node._diagnostics()
    st = diags[-1].status[0]
    return st, {kv.key: kv.value for kv in st.values}


def _lag1(x):
    x = np.asarray(x) - np.mean(x)
    return float(x[1:] @ x[:-1] / (x @ x))


EPOCH_NS = 1_767_225_600 * 10**9


def test_lockstep_gusts_are_discretized_for_the_encoder_tick_period(closing):
    """Audit helper-115 (F1): in lock-step one gust step is one /encoder tick, but the filter
    was discretized for 1/output_rate_hz (0.02 s by default): under a 1-kHz plant
    (params/lmt50m.yaml) the gusts ran 20 times fast in sim time (model-3 velocity std 0.17
    of the model's at 1 ms) while /diagnostics said OK. The node measures the tick period and
    re-discretizes: its series has the std and lag-1 autocorrelation of the core's
    GustGenerator at 0.001 s (the velocity of eq 5.40, dominated by the white-noise term, is
    within 0.3 % between seeds over 10 s), and /diagnostics reports step_s 0.001."""
    n = 10_000
    node, out, diags = _lockstep_node(closing, {'gust_model': 3, 'seed': 3})
    assert node.params.values['output_rate_hz'] == 50.0         # the default, not the servo
    _ticks(node, EPOCH_NS, 1_000_000, n)
    assert len(out) == n
    ref = wind.GustGenerator(model=3, dt_s=0.001, seed=3,
                             mean_speed_m_s=node.params.values['mean_speed_m_s'])
    r = ref.series(n)
    for axis in ('az', 'el'):
        got = np.array([getattr(m, f'{axis}_velocity_deg_s') for m in out])
        want = r[f'{axis}_velocity_deg_s']
        assert got.std() == pytest.approx(want.std(), rel=0.03), axis
        assert _lag1(got) == pytest.approx(_lag1(want), abs=0.02), axis
    st, kv = _status(node, diags)
    assert st.level == DiagnosticStatus.OK, st.message
    assert kv['step_s'] == '0.001' and kv['encoder_period_s'] == '0.001'
    assert node.gusts.dt_s == pytest.approx(0.001)
    # a runtime output_rate_hz change is still refused, for a reason that is true (it said
    # 'set the servo rate instead': the node never reads the servo rate)
    from rclpy.parameter import Parameter
    res = node.set_parameters([Parameter('output_rate_hz', value=1000.0)])[0]
    assert not res.successful
    assert 'servo rate' not in res.reason and 'tick period' in res.reason, res.reason


def test_lockstep_torque_gusts_at_1ms_and_a_restart_reproduces_them(closing):
    """Model 2 under 1-ms ticks: the gust torque's one-tick increments (the filter's
    white-noise term at that period) have the std of the core's generator at 0.001 s (at the
    0.02-s filter they were 3.4 times larger); a restarted plant (a later epoch) meets the
    same gusts again, bit for bit, although the filters were re-discretized in the first run;
    a tick period that changes mid-run is followed and WARNed."""
    n = 4000
    node, out, diags = _lockstep_node(closing, {'gust_model': 2, 'steady_enabled': False})
    _ticks(node, EPOCH_NS, 1_000_000, n)
    first = [(m.az_torque_nm, m.el_torque_nm) for m in out]
    ref = wind.GustGenerator(model=2, dt_s=0.001, seed=0,
                             mean_speed_m_s=node.params.values['mean_speed_m_s']).series(n)
    got = np.array([e for _, e in first])
    assert np.diff(got).std() == pytest.approx(np.diff(ref['el_torque_nm']).std(), rel=0.05)
    n0 = len(out)
    _ticks(node, EPOCH_NS + 100 * 10**9, 1_000_000, n)
    again = [(m.az_torque_nm, m.el_torque_nm) for m in out[n0:]]
    assert node.gate.restarts == 1
    assert again == first
    st, kv = _status(node, diags)
    assert st.level == DiagnosticStatus.OK and kv['step_s'] == '0.001', (st.message, kv)
    # the plant's ticks become 2 ms (another plant, a changed rate): followed and reported
    _ticks(node, EPOCH_NS + 100 * 10**9 + n * 1_000_000, 2_000_000, 10, tick0=n)
    st, kv = _status(node, diags)
    assert st.level == DiagnosticStatus.WARN and 'changed mid-run' in st.message, st.message
    assert kv['step_s'] == '0.002' and kv['encoder_period_changes'] == '1'
    assert node.gusts.dt_s == pytest.approx(0.002)
