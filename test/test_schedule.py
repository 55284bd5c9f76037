"""AZ gain schedule of the model-based controllers by elevation (core.schedule, ControllerBank).

The 34-m AZ structure changes with elevation (Ch. 3.2.4); the default H-inf designed on the
45-deg model does not stabilize the elevation-dependent plant above 75 deg EL
(test_lqg.test_the_spectral_radius_over_elevations_shows_the_one_elevation_design). These tests
run the bank on that plant, the same objects position_controller steps.
"""
from __future__ import annotations

import numpy as np
import pytest

from antenna_pointing.core import schedule
from antenna_pointing.core.model_prep import design_model_builtin
from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant
from antenna_pointing.core.switching import (ControllerBank, ElevationModels, design_in_worker,
                                             gain_report)

DT = 0.02


def test_design_elevations_are_band_centres():
    assert schedule.schedule_elevations(0.0) == []
    assert schedule.schedule_elevations(30.0) == pytest.approx([15.0, 45.0, 75.0])
    assert schedule.schedule_elevations(40.0) == pytest.approx([15.0, 45.0, 75.0])  # <= 40 wide
    assert schedule.schedule_elevations(90.0) == pytest.approx([45.0])
    assert len(schedule.schedule_elevations(5.0)) == 18
    for bad in (3.0, -1.0, float('nan')):
        with pytest.raises(ValueError, match='az_schedule_step_deg'):
            schedule.schedule_elevations(bad)


def test_band_index_keeps_the_design_within_the_hysteresis():
    els = schedule.schedule_elevations(30.0)
    assert [schedule.schedule_index(els, e) for e in (-5.0, 0.0, 29.9, 30.0, 59.0, 61.0, 95.0)] \
        == [0, 0, 0, 1, 1, 2, 2]
    # parked on the 60-deg edge: the design in use stays within 1 deg beyond it, either way
    assert schedule.schedule_index(els, 60.9, current=1, hysteresis_deg=1.0) == 1
    assert schedule.schedule_index(els, 61.1, current=1, hysteresis_deg=1.0) == 2
    assert schedule.schedule_index(els, 59.1, current=2, hysteresis_deg=1.0) == 2
    assert schedule.schedule_index(els, 58.9, current=2, hysteresis_deg=1.0) == 1
    assert schedule.schedule_index(els, float('nan'), current=2) == 2
    assert schedule.check_elevations(els, 2, 1.0) == pytest.approx([59.0, 75.0, 90.0])


def _values(**kw):
    from antenna_pointing.nodes import position_controller as pc
    v = {s.name: s.default for s in pc.ALL_PARAMS}
    v.update(kw)
    return v


_EM: list = []


def _elevation_models():
    """One ElevationModels for the module's banks (its models and loops cached, as in a node)."""
    if not _EM:
        _EM.append(ElevationModels('dsn34m', DT))
    return _EM[0]


def _bank(**kw):
    return ControllerBank(DT, _values(**kw), lambda a: design_model_builtin('dsn34m', a, DT),
                          elevation_models=_elevation_models)


@pytest.fixture(scope='module')
def hinf_bank_30():
    return _bank(controller_type='hinf', az_schedule_step_deg=30.0)


def _track(bank, el0, el_rate, seconds, az_rate=0.01):
    """The bank around the elevation-dependent 34-m plant, tracking an AZ ramp and an EL ramp
    from el0 (deg/s): AZ servo error [mdeg], AZ velocity command and the AZ design elevation
    per tick."""
    plant = VelocityLoopPlant(PlantConfig(az_elevation_dependent=True), az_deg=10.0, el_deg=el0)
    s = plant.step(0.0, 0.0, 0.0)
    bank.reset(s.az_deg, s.el_deg)
    n = int(round(seconds / DT))
    err, u, design_el = np.empty(n), np.empty(n), []
    for k in range(n):
        t = k * DT
        u_az, u_el, st = bank.step(10.0 + az_rate * t, el0 + el_rate * t, az_rate, el_rate,
                                   s.az_deg, s.el_deg)
        err[k], u[k] = st[0].servo_error_mdeg, u_az
        design_el.append(bank.schedule_el_deg)
        s = plant.step(u_az, u_el, DT)
    return err, u, design_el


def test_the_schedule_stabilizes_the_hinf_at_high_elevation(hinf_bank_30):
    """At 85 deg EL the 45-deg H-inf design vibrates with growing amplitude (|z| 1.002); the
    schedule's 75-deg design holds the AZ servo error of a 0.01 deg/s ramp at micro-degrees."""
    err1, _, design1 = _track(_bank(controller_type='hinf'), 85.0, 0.0, 60.0)
    err2, _, design2 = _track(hinf_bank_30, 85.0, 0.0, 60.0)
    assert design1[-1] is None and design2[-1] == pytest.approx(75.0)
    late1 = float(np.sqrt(np.mean(err1[-500:] ** 2)))
    early1 = float(np.sqrt(np.mean(err1[500:1000] ** 2)))
    late2 = float(np.max(np.abs(err2[-500:])))
    print(f'AZ servo error at 85 deg EL: one design rms {early1:.3f} -> {late1:.3f} mdeg; '
          f'scheduled max {late2:.5f} mdeg')
    assert late1 > 3.0 * early1 and late1 > 0.5          # growing vibration
    assert late2 < 0.01


def test_a_band_change_while_tracking_is_bumpless(hinf_bank_30):
    """EL ramp 0.5 deg/s from 50 deg: the AZ design changes 45 -> 75 where the elevation leaves
    the 30-60 band by the hysteresis (61 deg, t = 22 s); the AZ servo error and the velocity
    command do not jump (hand-over as at a type switch)."""
    err, u, design_el = _track(hinf_bank_30, 50.0, 0.5, 26.0, az_rate=0.05)
    changes = [k for k in range(1, len(design_el)) if design_el[k] != design_el[k - 1]]
    assert [design_el[k] for k in changes] == pytest.approx([75.0]), changes
    k = changes[0]
    assert 50.0 + 0.5 * k * DT == pytest.approx(61.0, abs=0.05)
    before = float(np.max(np.abs(err[k - 100:k])))
    after = float(np.max(np.abs(err[k:k + 250])))
    assert after < max(3.0 * before, 0.005), (before, after)
    assert float(np.max(np.abs(np.diff(u[k - 5:k + 5])))) < 1e-4      # 0.4 deg/s^2 x dt = 8e-3


def test_a_design_that_does_not_hold_its_band_is_refused_with_the_reason():
    """One band 0-90 deg (step 90: the 45-deg design everywhere) is the unscheduled H-inf: the
    check on the elevation-dependent loop finds |z| > 1 at 90 deg and refuses it."""
    bank = _bank(controller_type='hinf')
    cand = _values(controller_type='hinf', az_schedule_step_deg=90.0)
    reason, staged = bank.validate(cand, {'az_schedule_step_deg': 90.0})
    assert staged is None and 'does not stabilize its band 0-90 deg' in reason, reason
    assert 'at 90 deg' in reason
    reason, _ = bank.validate(_values(controller_type='hinf', az_schedule_step_deg=3.0),
                              {'az_schedule_step_deg': 3.0})
    assert reason and '>= 5.0' in reason
    assert bank.schedule_el_deg is None        # nothing changed


def test_the_schedule_follows_the_type_and_can_be_left(hinf_bank_30):
    bank = _bank(controller_type='lqg')
    bank.reset(0.0, 20.0)
    cand = _values(controller_type='lqg', az_schedule_step_deg=30.0)
    reason, staged = bank.validate(cand, {'az_schedule_step_deg': 30.0})
    assert reason is None and len(staged[1]['az_schedule']) == 3
    bank.apply(cand, {'az_schedule_step_deg': 30.0}, staged)
    names, values = gain_report(bank.axes['az'], bank.axes['el'])
    assert dict(zip(names, values))['az_design_el_deg'] == 15.0
    # to PI and back: the PI has no schedule; the LQG returns with the design of the elevation
    pi = dict(cand, controller_type='pi')
    bank.apply(pi, {'controller_type': 'pi'}, bank.validate(pi, {'controller_type': 'pi'})[1])
    assert bank.schedule_el_deg is None
    bank.step(0.0, 50.0, 0.0, 0.0, 0.0, 50.0)
    reason, staged = bank.validate(cand, {'controller_type': 'lqg'})
    bank.apply(cand, {'controller_type': 'lqg'}, staged)
    assert bank.schedule_el_deg == 45.0
    # off: the one 45-deg-model design again, through a hand-over (another design model)
    off = dict(cand, az_schedule_step_deg=0.0)
    reason, staged = bank.validate(off, {'az_schedule_step_deg': 0.0})
    bank.apply(off, {'az_schedule_step_deg': 0.0}, staged)
    assert bank.schedule_el_deg is None and bank.axes['az'].design_model is bank.model('az')
    # the worker designs the same schedule as the bank
    _, gains = design_in_worker('hinf', _values(controller_type='hinf', az_schedule_step_deg=30.0),
                                ('dsn34m',), DT)
    assert [el for el, _, _ in gains['az_schedule']] == pytest.approx([15.0, 45.0, 75.0])
    assert np.allclose(gains['az_schedule'][2][2].K, hinf_bank_30._schedule[2][2].K)


def test_a_model_file_or_a_bank_without_elevation_models_has_no_schedule(tmp_path):
    from antenna_pointing.core.model_prep import save_design_model
    with pytest.raises(ValueError, match='AZ design model at each elevation'):
        ControllerBank(DT, _values(controller_type='lqg', az_schedule_step_deg=30.0),
                       lambda a: design_model_builtin('dsn34m', a, DT))
    with pytest.raises(ValueError, match='dsn34m only'):
        ElevationModels('lmt50m', DT)
    paths = [str(save_design_model(design_model_builtin('dsn34m', a, DT), tmp_path / f'{a}.npz'))
             for a in ('az', 'el')]
    with pytest.raises(ValueError, match='a model file holds one'):
        design_in_worker('lqg', _values(controller_type='lqg', az_schedule_step_deg=30.0),
                         ('file', *paths), DT)


def test_an_antiwindup_change_is_checked_against_every_band(hinf_bank_30):
    """eq 11.8 with each band's k_i (12.46 / 12.57 / 12.67 for the default H-inf): kaw 7.93
    holds the 45-deg design but not the 75-deg one. It was accepted at 50 deg EL and the
    servo tick raised at 61 deg (review of 2026-12-23); now refused with the band named."""
    bank = _bank(controller_type='hinf', az_schedule_step_deg=30.0)
    bank.reset(0.0, 50.0)
    cand = _values(controller_type='hinf', az_schedule_step_deg=30.0, kaw=7.93)
    reason, _ = bank.validate(cand, {'kaw': 7.93})
    assert reason and 'AZ at 75 deg EL' in reason and 'anti-windup' in reason, reason
    # a fault at the tick all the same (a kaw put in behind validate's back): the design in
    # use stays, the fault is reported, no tick raises
    bank._values['kaw'] = 7.93
    for k in range(700):
        el = 50.0 + 0.02 * k
        bank.step(0.0, el, 0.0, 0.0, 0.0, el)
    assert bank.schedule_el_deg == 45.0 and 'could not go in' in bank.schedule_fault


def test_a_redesign_in_the_worker_swaps_the_gains_bumplessly():
    """The worker's designs come back as copies of the design models: each redesign put a new
    AZ controller in by hand-over (an EL-only weight change moved the AZ servo error by
    0.49 mdeg, review of 2026-12-23). Same matrices: the running controller swaps its gains."""
    import pickle
    bank = ControllerBank(DT, _values(controller_type='lqg', az_schedule_step_deg=30.0),
                          lambda a: design_model_builtin('dsn34m', a, DT),
                          lambda k, v: pickle.loads(pickle.dumps(
                              design_in_worker(k, v, ('dsn34m',), DT))),
                          elevation_models=_elevation_models)
    bank.reset(0.0, 50.0)
    az_before = bank.axes['az']
    cand = _values(controller_type='lqg', az_schedule_step_deg=30.0, lqg_el_separate=True,
                   lqg_el_q_p=30.0)
    reason, staged = bank.validate(cand, {'lqg_el_separate': True, 'lqg_el_q_p': 30.0})
    assert reason is None and staged[1]['az_schedule'][1][1] is not bank._schedule[1][1]
    bank.apply(cand, {'lqg_el_separate': True, 'lqg_el_q_p': 30.0}, staged)
    assert bank.axes['az'] is az_before and bank.schedule_el_deg == 45.0


def test_a_reading_that_is_not_finite_keeps_the_band():
    bank = _bank(controller_type='hinf', az_schedule_step_deg=30.0)
    bank.reset(0.0, 80.0)
    assert bank.schedule_el_deg == 75.0
    with pytest.raises(ValueError):           # picked the 15-deg design before; now refused
        bank.reset(0.0, float('nan'))         # (a NaN position poisoned the controllers)
    assert bank.schedule_el_deg == 75.0
    bank.step(0.0, 80.0, 0.0, 0.0, 0.0, float('nan'))
    assert bank.schedule_el_deg == 75.0


def test_a_type_toggled_away_and_back_between_ticks_installs_nothing_unchecked():
    """Audit (helper-55): validate checked only each request's own keys against the applied
    type, apply installed them all at the next tick. Running hinf, 'pi' then 'kaw 30' then
    'hinf' were each accepted and 'kaw 30' raised in the servo tick (the node ended); running
    lqg, 'pi', 'lqg_q_i 30', 'lqg' left q_i 3 running while the parameter said 30."""
    from antenna_pointing.core.model_prep import design_model_builtin

    def requests(applied, seq):
        bank = ControllerBank(DT, applied, lambda a: design_model_builtin('dsn34m', a, DT))
        bank.reset(10.0, 40.0)
        pending, staged, reasons = {}, None, []
        for changes in seq:
            cand = {**applied, **pending, **changes}
            reason, st = bank.validate(cand, changes)
            reasons.append(reason)
            if reason is None:
                pending.update(changes)
                staged = st
        bank.apply({**applied, **pending}, pending, staged)
        return bank, reasons
    bank, reasons = requests(_values(controller_type='hinf'),
                             ({'controller_type': 'pi'}, {'kaw': 30.0},
                              {'controller_type': 'hinf'}))
    assert reasons[:2] == [None, None] and 'anti-windup loop is unstable' in reasons[2]
    assert bank.kind == 'pi'            # (what was accepted: pi with kaw 30, checked as pi)
    bank, reasons = requests(_values(controller_type='lqg'),
                             ({'controller_type': 'pi'}, {'lqg_q_i': 30.0},
                              {'controller_type': 'lqg'}))
    assert reasons == [None, None, None] and bank.kind == 'lqg'
    assert bank.axes['az'].params()['q_i'] == 30.0
