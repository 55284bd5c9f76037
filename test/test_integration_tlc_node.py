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


def test_setting_the_path_of_a_renamed_recording_opens_a_new_one(closing, tmp_path):
    """Review (helper-68): with the same-path rule, a recording renamed away kept being written
    under its new name when its old path was set again; nothing was created at the path."""
    import os
    from antenna_pointing.nodes.tlc_lookup import TlcLookupNode
    d = InProcessNode(TlcLookupNode, 'tlc_lookup', {})
    closing(d)
    n = d.node
    rec = str(tmp_path / 'slew.csv')

    def tick():
        e = EncoderState(az_deg=10.0, el_deg=45.0)
        e.header.stamp.sec = 1
        n._on_encoder(e)

    def rows(k0, k1):
        for i in range(k0, k1):
            m = Inclinometers(az_deg=i * 0.1)
            m.header.stamp.sec = i + 1
            n._on_inclinometers(m)
    assert n.set_parameters([Parameter('record_file', value=rec)])[0].successful
    tick()
    rows(0, 20)
    os.rename(rec, rec + '.old')
    assert n.set_parameters([Parameter('record_file', value=rec)])[0].successful
    tick()
    rows(20, 25)
    assert n.set_parameters([Parameter('record_file', value='')])[0].successful
    tick()
    data = [ln for ln in open(rec) if ln.strip() and not ln.startswith(('#', 't_s'))]
    old = [ln for ln in open(rec + '.old') if ln.strip() and not ln.startswith(('#', 't_s'))]
    assert len(data) == 5 and len(old) == 20
