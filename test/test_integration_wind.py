"""wind_disturbance as a separate process, checked through ROS only (ros2 topic / param)."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from antenna_interfaces.msg import EncoderState, WindDisturbance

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
