"""Lock-step gate (nodes.common.LockstepGate) and the white-noise test sequencer (core.ident)."""
from __future__ import annotations

import numpy as np
import pytest

from antenna_pointing.core.ident import WhiteNoiseParams, WhiteNoiseTest


def test_gate_runs_the_tick_once_when_every_stream_is_in():
    from antenna_pointing.nodes.common import LockstepGate
    done = []
    g = LockstepGate(('pointing_command', 'rf_sensor'))
    assert not g.offer(100, lambda: done.append(100))
    assert g.waiting_for() == ['pointing_command', 'rf_sensor']
    assert not g.arrived('pointing_command', 100)
    assert g.waiting_for() == ['rf_sensor']
    assert g.arrived('rf_sensor', 100) and done == [100]
    assert not g.offer(100, lambda: done.append('again'))     # a re-sent tick: not worked again
    assert not g.offer(100, lambda: done.append('again'), repeat=lambda: done.append('re-pub'))
    assert done == [100, 're-pub']                              # ... its outputs re-published
    done.remove('re-pub')
    g.arrived('pointing_command', 200)
    g.arrived('rf_sensor', 200)                                 # inputs first, then the tick
    assert g.offer(200, lambda: done.append(200)) and done == [100, 200]
    assert g.ticks == 2


def test_gate_without_streams_only_dedupes():
    from antenna_pointing.nodes.common import LockstepGate, StartupError, parse_wait_for
    done = []
    g = LockstepGate(())
    assert g.offer(1, lambda: done.append(1)) and not g.offer(1, lambda: done.append(2))
    assert done == [1]
    assert parse_wait_for('none', ('a',)) == ()
    assert parse_wait_for(' a, b ', ('a', 'b')) == ('a', 'b')
    with pytest.raises(StartupError, match='unknown'):
        parse_wait_for('a,c', ('a', 'b'))


def test_white_noise_sequencer_positions_runs_and_ends():
    p = WhiteNoiseParams(mode='open_loop', axis='el', amplitude_deg_s=0.01,
                         offset_deg_s=0.008, rate_hz=30.0, duration_s=10.0, el_deg=45.0,
                         seed=1)
    wn = WhiteNoiseTest(p, 0.0, 10.0, 44.0)
    assert wn.update(0.0, 10.0, 44.0) == 'POSITIONING'
    assert wn.reference(0.0, 10.0, 44.0) == (10.0, 45.0, 0.0, 0.0)
    assert wn.excitation(0.0) == 0.0
    t = 1.0
    while wn.update(t, 10.0, 45.0) == 'POSITIONING':
        t += 0.02
    assert wn.phase == 'RUNNING' and 2.0 <= t <= 3.1
    t_run = t
    u = []
    while wn.update(t, 10.0, 45.0) == 'RUNNING':
        r_az, r_el, v_az, v_el = wn.reference(t, 10.0, 45.0)
        assert (r_az, r_el, v_el) == (10.0, 45.0, 0.0)          # open loop: no error seen
        u.append(wn.excitation(t))
        t += 0.02
    assert wn.phase == 'DONE' and abs(t - t_run - 10.0) < 0.05
    u = np.array(u)
    assert abs(u.mean() - 0.008) < 0.003 and 0.006 < u.std() < 0.014
    # drawn at 30 Hz and held: at 50 Hz sampling some consecutive samples repeat
    assert 0 < np.sum(np.diff(u) == 0) < len(u) / 2
    # the same seed gives the same test
    wn2 = WhiteNoiseTest(p, 0.0, 10.0, 45.0)
    t = 0.0
    while wn2.update(t, 10.0, 45.0) != 'RUNNING':
        t += 0.02
    assert wn2.excitation(t) == pytest.approx(u[0])


def test_white_noise_closed_loop_ramps_and_stops_at_a_soft_limit():
    p = WhiteNoiseParams(mode='closed_loop', axis='az', offset_deg_s=0.5, duration_s=100.0,
                         settle_s=0.0)
    wn = WhiteNoiseTest(p, 0.0, 269.0, 45.0)
    assert wn.update(0.0, 269.0, 45.0) == 'RUNNING'
    r_az, _, v_az, _ = wn.reference(2.0, 269.0, 45.0)
    assert r_az == pytest.approx(270.0) and v_az == 0.5
    assert wn.update(2.0, 270.5, 45.0, (-270.0, 270.0, 0.0, 90.0)) == 'DONE'
    assert 'soft limit' in wn.reason


def test_white_noise_params_refused_with_reason():
    assert 'axis' in WhiteNoiseParams(axis='x').validate()
    assert 'rate_hz' in WhiteNoiseParams(rate_hz=0.0).validate()
    with pytest.raises(ValueError, match='el_deg'):
        WhiteNoiseTest(WhiteNoiseParams(el_deg=95.0), 0.0, 0.0, 45.0)


def test_reference_run_tracks_a_ramp_and_the_wind_helper():
    """core.lockstep: the in-process loop of the lock-step nodes (ROS-free)."""
    from antenna_pointing.core import wind as wind_core
    from antenna_pointing.core.lockstep import reference_run, wind_disturbance
    from antenna_pointing.core.model_prep import design_model_34m
    from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant
    from antenna_pointing.core.switching import ControllerBank
    from antenna_pointing.core.trajectory import make_profile
    from antenna_pointing.nodes import position_controller as pc
    values = {s.name: s.default for s in pc.CONTROLLER_PARAMS + pc.NODE_PARAMS
              + pc.MODEL_BASED_PARAMS}
    bank = ControllerBank(0.02, values, lambda axis: design_model_34m(axis, 0.02))
    plant = VelocityLoopPlant(PlantConfig(model='dsn34m'), az_deg=0.0, el_deg=45.0)
    profile = make_profile('ramp', az_rate_deg_s=0.02, el_rate_deg_s=0.0, az_base_deg=0.0,
                           el_base_deg=45.0)
    rec = reference_run(1500, 0.02, plant, bank, profile)
    assert rec['t_s'][-1] == pytest.approx(1499 * 0.02)
    late = np.abs(rec['servo_error_az_mdeg'][-250:])
    assert late.max() < 0.5                       # the ramp is tracked (feedforward + PI)
    steady = wind_core.SteadyWind(0.0, 5.0)
    gusts = wind_core.GustGenerator(dt_s=0.02, model=2, mean_speed_m_s=5.0, seed=1)
    w_off = wind_disturbance(steady, gusts, 0.0, 45.0, steady_enabled=False,
                             gusts_enabled=False)
    assert w_off['az_torque_nm'] == 0.0 and w_off['el_torque_nm'] == 0.0
    w_on = wind_disturbance(steady, gusts, 0.0, 45.0)
    assert set(w_on) >= {'az_torque_nm', 'el_torque_nm', 'az_velocity_deg_s',
                         'el_velocity_deg_s', 'dish_force_n'}
    assert w_on['el_torque_nm'] != 0.0


def test_gate_idle_counts_from_the_first_offer_before_any_tick_is_worked():
    """Review helper-100: a loop frozen at tick 0 (an awaited node never came) had no idle
    time, so no 'no tick worked' warning; the controller said 'no pointing command'."""
    import time
    from antenna_pointing.nodes.common import LockstepGate
    gate = LockstepGate(['wind_disturbance'])
    assert gate.idle_s() is None
    gate.offer(0, lambda: None)
    time.sleep(0.01)
    assert gate.idle_s() >= 0.01 and gate.waiting_for() == ['wind_disturbance']
