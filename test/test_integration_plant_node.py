"""velocity_loop_plant's node logic, in process: the real VelocityLoopPlantNode (its parameter
and command callbacks, its servo tick called directly by the test, its timer not spun), on a
ROS domain of its own. Asserted: the command watchdog runs on the steady clock."""
from __future__ import annotations

import time

import pytest
from antenna_interfaces.msg import VelocityCommand
from rclpy.time import Time

from ros_harness import InProcessNode

pytestmark = pytest.mark.integration


def test_a_system_clock_step_back_does_not_release_the_brake(closing, monkeypatch):
    """Audit (helper-66, high): the missing-command brake was timed on the system clock; a
    step back of the clock while braking released the brake for as long as the step, and the
    plant drove on the last command (0.5 deg/s) with nothing arriving."""
    from antenna_pointing.nodes.velocity_loop_plant import VelocityLoopPlantNode
    d = InProcessNode(VelocityLoopPlantNode, 'velocity_loop_plant', {})
    closing(d)
    n = d.node
    wall = [1_000_000_000_000]                   # the node clock (system time), ns

    class Clock:
        def now(self):
            return Time(nanoseconds=wall[0])
    n.get_clock = lambda: Clock()
    steady = [100.0]
    monkeypatch.setattr(time, 'monotonic', lambda: steady[0])

    def tick(n_ticks):
        for _ in range(n_ticks):
            n._tick()
            wall[0] += 20_000_000
            steady[0] += 0.02
    tick(5)
    n._on_command(VelocityCommand(az_rate_deg_s=0.5, el_rate_deg_s=0.0))
    tick(1)
    assert not n.braking
    tick(int(1.0 / 0.02))                        # no command for 1 s: brakes
    assert n.braking
    tick(int(1.0 / 0.02))                        # braked to rest
    az0 = n.last_sample.az_deg
    wall[0] -= 60 * 10**9                        # the system clock steps back 60 s
    tick(int(2.0 / 0.02))
    assert n.braking                             # still braking on the steady clock
    assert abs(n.last_sample.az_deg - az0) < 0.05, (az0, n.last_sample.az_deg)   # 0.5 deg/s: 1 deg
