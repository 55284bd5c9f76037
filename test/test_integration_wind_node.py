"""wind_disturbance's node logic, in process: the real WindDisturbanceNode, its parameter
callbacks and tick called directly by the test, on a ROS domain of its own."""
from __future__ import annotations

import pytest
from rclpy.parameter import Parameter

from ros_harness import InProcessNode

pytestmark = pytest.mark.integration


def test_of_two_speed_requests_before_a_tick_the_later_wins(closing):
    """Audit (helper-67, medium): mean_speed_kmh 72 then mean_speed_m_s 5 before a tick: the
    later, accepted m/s request was discarded and the node ran at 20 m/s (with a tick between
    them it ran at 5). In one atomic request km/h still wins, as documented."""
    from antenna_pointing.nodes.wind_disturbance import WindDisturbanceNode
    d = InProcessNode(WindDisturbanceNode, 'wind_disturbance', {})
    closing(d)
    n = d.node
    assert n.set_parameters([Parameter('mean_speed_kmh', value=72.0)])[0].successful
    assert n.set_parameters([Parameter('mean_speed_m_s', value=5.0)])[0].successful
    n._tick()
    n._tick()
    assert n.steady.mean_speed_m_s == pytest.approx(5.0)
    assert n.gusts.mean_speed_m_s == pytest.approx(5.0)
    assert n.get_parameter('mean_speed_kmh').value == pytest.approx(18.0)
    r = n.set_parameters_atomically([Parameter('mean_speed_m_s', value=3.0),
                                     Parameter('mean_speed_kmh', value=36.0)])
    assert r.successful
    n._tick()
    n._tick()
    assert n.steady.mean_speed_m_s == pytest.approx(10.0)
