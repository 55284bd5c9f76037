"""trajectory_predict through ROS: profiles switched by parameters, predicts files loaded/refused."""
from __future__ import annotations

import time

import pytest
from antenna_interfaces.msg import PointingCommand
from antenna_interfaces.srv import LoadFile

from ros_harness import wait_until

pytestmark = pytest.mark.integration


def test_predicts_file_loaded_and_bad_file_refused(ros_loop, tmp_path):
    good = tmp_path / 'pass.csv'
    good.write_text('time_s,az_deg,el_deg\n' + ''.join(
        f'{t},{10 + 0.01 * t},{30 + 0.005 * t}\n' for t in range(0, 400, 10)))
    bad = tmp_path / 'bad.csv'
    bad.write_text('time_s,az_deg,el_deg\n0,10,30\n10,nan,30\n20,10,30\n30,10,30\n')
    cmds = ros_loop.subscribe(PointingCommand, '/pointing_command')
    ros_loop.start('trajectory_predict', {'profile': 'fixed', 'az_deg': 1.0, 'el_deg': 40.0})
    assert wait_until(lambda: len(cmds) > 5, 20.0), ros_loop.log('trajectory_predict')
    assert cmds.last().az_deg == 1.0 and cmds.last().source == 'fixed'
    # a bad file is refused with its reason; the fixed profile stays
    res = ros_loop.set_params('trajectory_predict', {'predicts_file': str(bad),
                                                     'profile': 'predicts'})
    assert not res[0].successful and 'bad.csv' in res[0].reason, res[0].reason
    time.sleep(0.3)
    assert cmds.last().source == 'fixed' and cmds.last().az_deg == 1.0
    # the service loads a good file and switches to it
    client = ros_loop.node.create_client(LoadFile, '/trajectory_predict/load_predicts')
    assert client.wait_for_service(timeout_sec=10.0)
    fut = client.call_async(LoadFile.Request(path=str(good)))
    assert wait_until(fut.done, 10.0)
    assert fut.result().success, fut.result().message
    assert wait_until(lambda: cmds.last().source == 'predicts', 3.0)
    m = cmds.last()
    assert m.az_deg == pytest.approx(10.0, abs=0.05)
    assert m.az_rate_deg_s == pytest.approx(0.01, rel=1e-3)
    assert m.el_rate_deg_s == pytest.approx(0.005, rel=1e-3)
    fut = client.call_async(LoadFile.Request(path=str(tmp_path / 'missing.csv')))
    assert wait_until(fut.done, 10.0)
    assert not fut.result().success and 'missing.csv' in fut.result().message
