"""tlc_lookup's node logic, in process: the real TlcLookupNode, its parameter and input
callbacks called directly by the test, on a ROS domain of its own."""
from __future__ import annotations

import os

import pytest
from antenna_interfaces.msg import EncoderState, Inclinometers
from rclpy.parameter import Parameter

from ros_harness import InProcessNode

pytestmark = pytest.mark.integration


class Driver:
    """The node, an /encoder tick (the node applies its parameters there) and rows of
    /inclinometers."""

    def __init__(self, closing):
        from antenna_pointing.nodes.tlc_lookup import TlcLookupNode
        d = InProcessNode(TlcLookupNode, 'tlc_lookup', {})
        closing(d)
        self.n = d.node

    def record(self, path: str) -> None:
        assert self.n.set_parameters([Parameter('record_file', value=path)])[0].successful
        e = EncoderState(az_deg=10.0, el_deg=45.0)
        e.header.stamp.sec = 1
        self.n._on_encoder(e)

    def rows(self, k0: int, k1: int) -> None:
        for i in range(k0, k1):
            m = Inclinometers(az_deg=i * 0.1)
            m.header.stamp.sec = i + 1
            self.n._on_inclinometers(m)


def data_rows(path: str) -> int:
    return sum(1 for ln in open(path) if ln.strip() and not ln.startswith(('#', 't_s')))


def test_setting_the_recorded_file_again_keeps_the_recording(closing, tmp_path):
    """Audit (helper-67, medium): record_file set again to the file being recorded (a repeated
    param set, a params-file reload) reopened it for writing at the next tick: 100 rows became
    0, without a word. The recording goes on."""
    d = Driver(closing)
    rec = str(tmp_path / 'slew.csv')
    d.record(rec)
    d.rows(0, 100)
    assert d.n.recorded == 100
    d.record(rec)
    d.rows(100, 110)
    assert d.n.recorded == 110
    d.record('')
    assert data_rows(rec) == 110


def test_setting_the_path_of_a_renamed_recording_opens_a_new_one(closing, tmp_path):
    """Review (helper-68): with the same-path rule, a recording renamed away kept being written
    under its new name when its old path was set again; nothing was created at the path."""
    d = Driver(closing)
    rec = str(tmp_path / 'slew.csv')
    d.record(rec)
    d.rows(0, 20)
    os.rename(rec, rec + '.old')
    d.record(rec)
    d.rows(20, 25)
    d.record('')
    assert data_rows(rec) == 5 and data_rows(rec + '.old') == 20
