"""Audit helper-174, F3: `ros2 param load` of a node's own `ros2 param dump` sets every
parameter to the value it has; the six nodes, in process (their parameter callbacks called
through ``set_parameters``, no tick run), accept each such set, except the read-only ones,
which rclpy refuses whatever the value (as ROS 2 does for a read_only descriptor)."""
from __future__ import annotations

import importlib

import pytest
from rclpy.parameter import Parameter

from ros_harness import InProcessNode

pytestmark = pytest.mark.integration

NODES = [
    ('velocity_loop_plant', 'VelocityLoopPlantNode', {}),
    ('position_controller', 'PositionControllerNode', {'design_worker_at_start': False}),
    ('trajectory_predict', 'TrajectoryPredictNode', {}),
    ('wind_disturbance', 'WindDisturbanceNode', {}),
    ('wind_disturbance', 'WindDisturbanceNode', {'lockstep': True}),
    ('tlc_lookup', 'TlcLookupNode', {}),
    ('rf_sensor', 'RfSensorNode', {}),
]


def _node(closing, module: str, cls: str, params: dict):
    mod = importlib.import_module(f'antenna_pointing.nodes.{module}')
    d = InProcessNode(getattr(mod, cls), module, params)
    closing(d)
    return d.node, mod


@pytest.mark.parametrize('module, cls, params', NODES,
                         ids=[f'{m}{"-lockstep" if p.get("lockstep") else ""}'
                              for m, _, p in NODES])
def test_every_parameter_set_to_its_value_is_accepted_but_read_only(closing, module, cls,
                                                                   params):
    n, mod = _node(closing, module, cls, params)
    refused, accepted_ro = {}, []
    for spec in mod.ALL_PARAMS:
        before = n.params.values[spec.name]
        res = n.set_parameters([n.get_parameter(spec.name)])[0]
        if spec.read_only:
            if res.successful:
                accepted_ro.append(spec.name)
        elif not res.successful:
            refused[spec.name] = res.reason
        assert n.params.values[spec.name] == before, spec.name
    assert not refused, refused
    assert not accepted_ro, accepted_ro
    # and a whole dump set at once (one atomic request) as well
    dump = [n.get_parameter(s.name) for s in mod.ALL_PARAMS if not s.read_only]
    res = n.set_parameters_atomically(dump)
    assert res.successful, res.reason


def test_a_different_value_is_still_judged(closing):
    """The same-value rule does not let a change through: in lock-step wind_disturbance's
    output_rate_hz cannot change (refused, with the reason, also with a parameter at its
    value in the same request), and tlc_lookup refuses a missing table file."""
    n, _ = _node(closing, 'wind_disturbance', 'WindDisturbanceNode', {'lockstep': True})
    res = n.set_parameters([Parameter('output_rate_hz', value=25.0)])[0]
    assert not res.successful and 'lock-step' in res.reason, res.reason
    res = n.set_parameters_atomically([n.get_parameter('mean_speed_m_s'),
                                       Parameter('output_rate_hz', value=25.0)])
    assert not res.successful and 'lock-step' in res.reason, res.reason
    assert n.params.values['output_rate_hz'] == 50.0


def test_a_missing_table_file_is_still_refused(closing, tmp_path):
    n, _ = _node(closing, 'tlc_lookup', 'TlcLookupNode', {})
    res = n.set_parameters([Parameter('table_file', value=str(tmp_path / 'none.csv'))])[0]
    assert not res.successful and res.reason
    assert n.params.values['table_file'] == ''


def test_a_refused_replan_at_the_same_value_stays_refused(closing, monkeypatch):
    """trajectory_predict's profile keys plan when set (ParamSpec.acts_when_set): set at their
    values while a TLE is tracked they re-plan, and once the TLE is too old the re-plan is
    refused with its reason, not accepted as a no-op while the old plan ran on with the reason
    only in last_error (review-A, 1)."""
    import datetime as dt
    import math

    import erfa

    from antenna_pointing.core.targets import format_tle
    from test_integration_trajectory import _Drive
    t0 = dt.datetime(2026, 6, 1, 16, 0, 0)
    ep = t0 - dt.timedelta(days=2.95)
    j1, j2 = erfa.dtf2d('UTC', ep.year, ep.month, ep.day, ep.hour, ep.minute, ep.second)
    ma = (-127.0 + math.degrees(erfa.gmst82(j1, j2))) % 360.0
    l1, l2 = format_tle(40002, ep, 0.05, 10.0, 0.0002, 0.0, ma, 1.00273791)
    ns = int((t0 - dt.datetime(1970, 1, 1)).total_seconds()) * 10**9
    d = _Drive(closing, {'profile': 'tle', 'tle_line1': l1, 'tle_line2': l2,
                         'track_window_s': 3600.0, 'keyhole_planning': False}, monkeypatch, ns)
    d.encoder(180.0, 48.0)
    m = d.tick(1.0)
    d.encoder(m.az_deg, m.el_deg)
    pair = [Parameter('tle_line1', value=l1), Parameter('tle_line2', value=l2)]
    a0 = d.node.active
    assert d.node.set_parameters_atomically(pair).successful
    d.tick(1.0)
    assert d.node.active is not a0                  # re-planned
    d.t += int(0.1 * 86400e9)                       # 3.05 days from the epoch (max 3)
    m = d.tick(1.0)
    d.encoder(m.az_deg, m.el_deg)
    a1 = d.node.active
    res = d.node.set_parameters_atomically(pair)
    assert not res.successful and 'fresh TLE' in res.reason, res.reason
    for k in ('site_lat_deg', 'max_tle_age_days'):
        res = d.set(**{k: d.node.params.values[k]})[0]
        assert not res.successful and 'fresh TLE' in res.reason, (k, res.reason)
    d.tick(1.0)
    assert d.node.active is a1
