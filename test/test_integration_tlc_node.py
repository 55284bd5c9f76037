"""tlc_lookup's node logic, in process: the real TlcLookupNode, its parameter and input
callbacks called directly by the test, on a ROS domain of its own."""
from __future__ import annotations

import pytest
from antenna_interfaces.msg import EncoderState, Inclinometers
from rclpy.parameter import Parameter

from ros_harness import InProcessNode

pytestmark = pytest.mark.integration


def test_setting_the_recorded_file_again_keeps_the_recording(closing, tmp_path):
    """Audit (helper-67, medium): record_file set again to the file being recorded (a repeated
    param set, a params-file reload) reopened it for writing at the next tick: 100 rows became
    0, without a word. The recording goes on."""
    from antenna_pointing.nodes.tlc_lookup import TlcLookupNode
    d = InProcessNode(TlcLookupNode, 'tlc_lookup', {})
    closing(d)
    n = d.node
    rec = str(tmp_path / 'slew.csv')

    def tick():
        e = EncoderState(az_deg=10.0, el_deg=45.0)
        e.header.stamp.sec = 1
        n._on_encoder(e)
    assert n.set_parameters([Parameter('record_file', value=rec)])[0].successful
    tick()
    for i in range(100):
        m = Inclinometers(az_deg=i * 0.1)
        m.header.stamp.sec = i + 1
        n._on_inclinometers(m)
    assert n.recorded == 100
    assert n.set_parameters([Parameter('record_file', value=rec)])[0].successful
    tick()
    for i in range(100, 110):
        m = Inclinometers(az_deg=i * 0.1)
        m.header.stamp.sec = i + 1
        n._on_inclinometers(m)
    assert n.recorded == 110
    assert n.set_parameters([Parameter('record_file', value='')])[0].successful
    tick()
    rows = [ln for ln in open(rec) if ln.strip() and not ln.startswith(('#', 't_s'))]
    assert len(rows) == 110
