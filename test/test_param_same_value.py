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
