"""Bad input through ROS: dropped, counted on /diagnostics, never a crash; bad params files refused."""
from __future__ import annotations

import math
import subprocess
import sys
import time

import pytest
from antenna_interfaces.msg import EncoderState, PointingCommand, ServoState, VelocityCommand
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from ros_harness import node_status, wait_until

pytestmark = pytest.mark.integration

BAD_VALUES = [math.nan, math.inf, -math.inf, 1e9]


def diag_value(diags, node, key):
    for arr in reversed(diags.msgs):
        for st in arr.status:
            if st.name == node:
                for kv in st.values:
                    if kv.key == key:
                        return kv.value
    return None


def test_plant_drops_bad_velocity_commands(ros_loop):
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    enc = ros_loop.subscribe(EncoderState, '/encoder')
    ros_loop.start('velocity_loop_plant', {'model': 'dsn34m'})
    assert wait_until(lambda: len(enc) > 5, 20.0), ros_loop.log('velocity_loop_plant')
    pub = ros_loop.publisher(VelocityCommand, '/velocity_command')
    assert wait_until(lambda: pub.get_subscription_count() > 0, 10.0)
    for v in BAD_VALUES:
        pub.publish(VelocityCommand(az_rate_deg_s=v, el_rate_deg_s=0.0))
        pub.publish(VelocityCommand(az_rate_deg_s=0.0, el_rate_deg_s=v))
        time.sleep(0.05)
    assert wait_until(
        lambda: diag_value(diags, 'velocity_loop_plant', 'dropped_total') == str(2 * len(BAD_VALUES)),
        5.0), [diag_value(diags, 'velocity_loop_plant', 'dropped_total')]
    m = enc.last()
    assert math.isfinite(m.az_deg) and math.isfinite(m.el_deg)
    assert abs(m.az_rate_deg_s) <= 0.8 + 1e-9 and abs(m.el_rate_deg_s) <= 0.8 + 1e-9
    assert ros_loop.procs['velocity_loop_plant'].poll() is None, 'plant must survive bad input'


def test_controller_drops_bad_commands_and_encoder(ros_loop):
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    servo = ros_loop.subscribe(ServoState, '/servo_state')
    cmds = ros_loop.subscribe(VelocityCommand, '/velocity_command')
    ros_loop.start('position_controller', {})
    pub_cmd = ros_loop.publisher(PointingCommand, '/pointing_command')
    pub_enc = ros_loop.publisher(EncoderState, '/encoder')
    assert wait_until(lambda: pub_enc.get_subscription_count() > 0
                      and pub_cmd.get_subscription_count() > 0, 20.0)
    # the test plays the plant: good encoder samples at ~50 Hz
    for _ in range(20):
        pub_enc.publish(EncoderState(az_deg=1.0, el_deg=45.0))
        time.sleep(0.02)
    bad = 0
    for v in BAD_VALUES:
        pub_cmd.publish(PointingCommand(az_deg=v, el_deg=45.0))
        pub_cmd.publish(PointingCommand(az_deg=1.0, el_deg=45.0, az_rate_deg_s=v))
        pub_enc.publish(EncoderState(az_deg=v, el_deg=45.0))
        bad += 3
        time.sleep(0.02)
    pub_cmd.publish(PointingCommand(az_deg=1.0, el_deg=-120.0))   # below any horizon
    bad += 1
    for _ in range(50):
        pub_enc.publish(EncoderState(az_deg=1.0, el_deg=45.0))
        time.sleep(0.02)
    assert wait_until(lambda: diag_value(diags, 'position_controller', 'dropped_total')
                      == str(bad), 5.0), diag_value(diags, 'position_controller', 'dropped_total')
    assert servo.last().dropped_messages == bad
    assert all(math.isfinite(c.az_rate_deg_s) and abs(c.az_rate_deg_s) <= 0.8 for c in cmds.msgs)
    assert servo.last().mode == 'HOLD'      # no valid command ever arrived
    assert ros_loop.procs['position_controller'].poll() is None


def test_encoder_loss_commands_zero_and_reports_error(ros_loop):
    """Default encoder_timeout_s: zero rate and ERROR within 2 servo ticks (40 ms at 50 Hz) of
    the last sample, measured by the controller; seen here within 2 ticks plus delivery."""
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    cmds = ros_loop.subscribe(VelocityCommand, '/velocity_command')
    ros_loop.start('position_controller')
    pub_enc = ros_loop.publisher(EncoderState, '/encoder')
    assert wait_until(lambda: pub_enc.get_subscription_count() > 0, 20.0)
    for _ in range(25):
        pub_enc.publish(EncoderState(az_deg=1.0, el_deg=45.0))
        t_last = time.monotonic()
        time.sleep(0.02)
    time.sleep(0.5)
    assert cmds.last().az_rate_deg_s == 0.0 and cmds.last().el_rate_deg_s == 0.0
    # the first zero-rate command of the watchdog (no encoder_stamp) after the last sample
    with cmds.lock:
        t_zero = next(t for m, t in zip(cmds.msgs, cmds.times)
                      if t > t_last and m.encoder_stamp.sec == 0 and m.encoder_stamp.nanosec == 0)
    assert t_zero - t_last < 0.040 + 0.060, t_zero - t_last    # 2 ticks + delivery allowance

    def error_status():
        for arr in list(diags.msgs):
            for st in arr.status:
                if st.name == 'position_controller' and st.level == DiagnosticStatus.ERROR:
                    return st
        return None
    assert wait_until(lambda: error_status() is not None, 3.0)
    st = error_status()
    kv = {k.key: k.value for k in st.values}
    assert float(kv['encoder_loss_detected_after_ms']) <= 40.0, kv   # within 2 ticks
    with diags.lock:
        t_err = next(t for a, t in zip(diags.msgs, diags.times) if a is not None and any(
            s.name == 'position_controller' and s.level == DiagnosticStatus.ERROR
            for s in a.status))
    assert t_err - t_last < 0.040 + 0.060, t_err - t_last      # at once, not at the 1 Hz report
    # the encoder comes back 0.5 mdeg away: the controller resumes and keeps holding where it
    # held before the loss (no pointing command: HOLD at the first encoder sample, az 1.0)
    servo = ros_loop.subscribe(ServoState, '/servo_state')
    for _ in range(25):
        pub_enc.publish(EncoderState(az_deg=1.0005, el_deg=45.0))
        time.sleep(0.02)
    assert wait_until(lambda: servo.last() is not None and servo.last().mode == 'HOLD', 3.0)
    assert servo.last().az.command_deg == pytest.approx(1.0, abs=1e-9)


def test_stalled_controller_is_no_encoder_loss(ros_loop):
    """A controller that itself stalls (SIGSTOP for 90 ms while the encoder keeps coming) wakes
    with its watchdog timer overdue and the samples waiting: it answers them and reports no
    encoder loss and no zero-rate command (where the executor runs the overdue timer first, the
    watchdog judges only a quarter period after waking). The test plays the encoder at 100 Hz with
    an 80-ms encoder timeout, so that its own hiccups on a loaded machine (a 30-ms one once gave a
    true loss report here with a 30-ms timeout, and CI once reported a loss 0.5 s before the end
    with a 60-ms one) stay below it while the 90-ms stall is beyond it (longer, it overflows the
    10-sample encoder queue and the oldest samples are lost in DDS)."""
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    cmds = ros_loop.subscribe(VelocityCommand, '/velocity_command')
    pub_enc = ros_loop.publisher(EncoderState, '/encoder')
    timeout_ms = 80.0
    # the premise is an encoder that keeps coming: where a loss was reported and the machine
    # itself had frozen the test's stream for most of the timeout (this VM stalls its CPUs for
    # 20-100 ms now and then; CI once had a 96-ms gap), the loss is true, and the run is made
    # again with a fresh controller, up to three times
    for _attempt in range(3):
        if _attempt:
            ros_loop.stop('position_controller')
        t_start = time.monotonic()
        proc = ros_loop.start('position_controller', {'encoder_timeout_s': timeout_ms / 1e3})
        assert wait_until(lambda: pub_enc.get_subscription_count() > 0
                          and ros_loop.node.count_publishers('/velocity_command') > 0, 20.0)
        sent, t_end, gap_ms, raised, woken = _play_stalled_encoder(ros_loop, pub_enc, proc)
        time.sleep(1.5)
        with diags.lock:
            errors = [t for a, t in zip(diags.msgs, diags.times) if t_start < t < t_end and any(
                s.name == 'position_controller' and s.level == DiagnosticStatus.ERROR
                for s in a.status)]
            why = [s.message for a, t in zip(diags.msgs, diags.times) if t_start < t < t_end
                   for s in a.status if s.name == 'position_controller'
                   and s.level == DiagnosticStatus.ERROR]
        if not errors or (gap_ms < 0.85 * timeout_ms
                          and not _handed_over_late(ros_loop.log('position_controller'), woken,
                                                    timeout_ms / 1e3)):
            break
    # the watchdog woke late (the stall happened and was seen); whether it then had to defer
    # depends on the executor's order (the SingleThreadedExecutor runs the overdue timer before
    # the waiting samples, the EventsExecutor runs them in the order they came)
    assert diag_value(diags, 'position_controller', 'watchdog_stalls') not in (None, '0'), \
        'the stall was not seen by the watchdog'
    with cmds.lock:
        zero = [t for m, t in zip(cmds.msgs, cmds.times) if t_start < t < t_end
                and m.encoder_stamp.sec == 0 and m.encoder_stamp.nanosec == 0]
        answered = {(m.encoder_stamp.sec, m.encoder_stamp.nanosec) for m in cmds.msgs}
    assert not errors, (f'ERROR reported {t_end - errors[0]:.3f} s before the stream ended: '
                        f'{why[0]} (the test\'s longest gap between two samples {gap_ms:.0f} '
                        f'ms, SCHED_FIFO {raised}); ' + ros_loop.log('position_controller')[-1500:])
    assert not zero, f'{len(zero)} watchdog zero-rate commands while the encoder was coming'
    # from k = 50 on (the first samples meet a controller still starting up), every one, the
    # samples that waited out the stall too
    # (the long stall's samples beyond the reader's queue are lost in DDS, not in the node)
    unanswered = [k for k, st in enumerate(sent) if 50 <= k < 300 and st not in answered]
    assert not unanswered, unanswered


def _handed_over_late(log: str, woken: list, timeout_s: float, within_s: float = 0.01
                      ) -> bool:
    """Whether each loss the controller reported during the stream came after its whole
    deferral (a timeout after the SIGCONT before it: the watchdog judged when it should) and
    ended within `within_s` (the samples were in DDS, not lost, and handed over late). Three
    loops at once on the 2-CPU machine run six SCHED_FIFO servo processes; the DDS receive
    thread of the woken controller is not one of them, and once it was starved for the whole
    80-ms deferral: the ERROR came 1.7 ms before the samples. The run is then made again, as
    for a stall of the test's own stream; a watchdog judging early (the defect this test is
    for) reports its loss within the deferral, and fails. `woken`: wall times of the SIGCONTs
    and, last, of the stream's end."""
    import re
    stamps = {k: [float(t) for t in re.findall(
        r'\[(?:ERROR|INFO)\] \[([0-9.]+)\] \[position_controller\]: ' + text, log)]
        for k, text in (('lost', 'no encoder sample'), ('back', 'encoder back'))}
    *conts, end = woken
    lost = [t for t in stamps['lost'] if t < end]
    def after_deferral(t):
        last = max((c for c in conts if c <= t), default=None)
        return last is not None and t - last >= 0.9 * timeout_s
    return bool(lost) and all(after_deferral(t) and any(0.0 <= b - t < within_s
                                                        for b in stamps['back'])
                              for t in lost)


def _play_stalled_encoder(ros_loop, pub_enc, proc):
    """The encoder at 100 Hz for 5 s with the controller stopped (SIGSTOP) for 90 ms at
    k = 100 and 1.5 s at k = 300 (after it, DDS took ~6 ms to hand over the waiting samples,
    and a watchdog judging a quarter period after waking reported a false loss). Returns
    (sent stamps, end time, the longest gap between two samples ms, SCHED_FIFO raised, wall
    times of the SIGCONTs and of the end)."""
    import os
    import signal
    n, stalls = 500, {100: 109, 300: 450}
    sent, sent_at, woken = [], [], []
    cont_at = None
    # the test's encoder above the controller's SCHED_FIFO 50 where permitted: catching up
    # after the 1.5-s stall, the controller (and the other test worker) once starved this
    # thread past a 60-ms timeout, a true loss (CI: ERROR 0.5 s before the end)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(60))
        raised = True
    except OSError:
        raised = False
    try:
        for k in range(n):
            m = EncoderState(az_deg=1.0, el_deg=45.0, tick=k)
            m.header.stamp = ros_loop.node.get_clock().now().to_msg()
            sent.append((m.header.stamp.sec, m.header.stamp.nanosec))
            sent_at.append(time.monotonic())
            pub_enc.publish(m)
            if k in stalls:
                os.kill(proc.pid, signal.SIGSTOP)
                cont_at = stalls[k]
            if k == cont_at:
                os.kill(proc.pid, signal.SIGCONT)
                woken.append(time.time())
            time.sleep(0.01)
    finally:
        if raised:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    t_end = time.monotonic()          # the encoder stops here: a real loss follows
    woken.append(time.time())
    gap_ms = 1e3 * max(b - a for a, b in zip(sent_at, sent_at[1:]))
    return sent, t_end, gap_ms, raised, woken


@pytest.mark.parametrize('content, expect', [
    ('/position_controller:\n  ros__parameters:\n    kp: [1, 2\n', 'cannot start'),
    ('/position_controller:\n  ros__parameters:\n    kp: -1.0\n', 'kp'),
    ('/position_controller:\n  ros__parameters:\n    kp: "fast"\n', 'kp'),
    ('/position_controller:\n  ros__parameters:\n    kp: 0.6\n    ki: 0.5\n', '7.10'),
])
def test_malformed_params_file_clear_error(tmp_path, ros_loop, content, expect):
    f = tmp_path / 'bad.yaml'
    f.write_text(content)
    proc = subprocess.run([sys.executable, '-m', 'antenna_pointing.nodes.position_controller',
                           '--ros-args', '--params-file', str(f)], env=ros_loop.env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert 'error: cannot start' in proc.stderr and expect in proc.stderr, proc.stderr


def test_a_params_file_with_an_undeclared_name_is_reported(tmp_path, ros_loop):
    """A typo in a params file (`kpp`, `controller_typ`): ROS ignores it without a word; the
    node logs it at start and lists it on /diagnostics (`unknown_parameters`)."""
    f = tmp_path / 'typo.yaml'
    f.write_text('/position_controller:\n  ros__parameters:\n    kpp: 1.6\n'
                 '    controller_typ: lqg\n')
    diags = ros_loop.subscribe(DiagnosticArray, '/diagnostics')
    ros_loop.start('position_controller', {'design_worker_at_start': False},
                   params_file=str(f))

    def unknown():
        st = node_status(diags, 'position_controller')
        return None if st is None else {kv.key: kv.value for kv in st.values}.get(
            'unknown_parameters')
    assert wait_until(lambda: unknown() is not None, 30.0), ros_loop.log('position_controller')
    assert unknown() == 'controller_typ,kpp'
    assert 'not declared by this node' in ros_loop.log('position_controller')
