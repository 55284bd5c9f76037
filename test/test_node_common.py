"""Plumbing shared by the nodes that needs no ROS graph: latency statistics, thread scheduling."""
from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import textwrap

import pytest

from antenna_pointing.nodes.common import LatencyStats


def test_latency_stats_quantiles_match_sorted_samples_to_one_bin():
    rng = random.Random(1)
    xs = [rng.expovariate(1 / 3e-3) for _ in range(30_000)] + [0.9]   # one beyond the range
    st = LatencyStats()
    for x in xs:
        st.add(x)
    st.add(float('nan'))                                                # ignored
    xs.sort()
    p50, p99 = st.quantiles_s(0.5, 0.99)
    true50, true99 = xs[int(0.5 * len(xs)) - 1], xs[int(0.99 * len(xs)) - 1]
    assert true50 <= p50 <= true50 + 2 * LatencyStats.BIN_S
    assert true99 <= p99 <= true99 + 2 * LatencyStats.BIN_S
    s = st.summary()
    assert s['latency_samples'] == len(xs)
    assert float(s['latency_max_ms']) == pytest.approx(900.0)          # exact, not binned
    st.reset()
    assert st.summary() == {'latency_samples': 0}
    st.add(1e-3)
    assert float(st.summary()['latency_p99_ms']) == pytest.approx(1.0)


SCHED_PROBE = textwrap.dedent('''
    import json, os, threading, time
    from antenna_pointing.nodes.common import ThreadScheduling

    class Log:
        def warning(self, m): pass
        def info(self, m): pass

    class FakeNode:
        def get_logger(self): return Log()

    stop = threading.Event()
    threading.Thread(target=stop.wait, daemon=True).start()      # a thread started before
    s = ThreadScheduling(FakeNode(), {'realtime_priority': int(os.environ['PRIO']),
                                      'nice': int(os.environ['NICE'])})
    built = (os.sched_getscheduler(0), os.getpriority(os.PRIO_PROCESS, 0))   # node being built
    s.apply()                                                    # run_node, once it is built
    threading.Thread(target=stop.wait, daemon=True).start()      # ... and one after
    s.refresh()                                                  # (the diagnostics tick)
    tids = [int(t) for t in os.listdir('/proc/self/task')]
    pid = os.fork()
    if pid == 0:
        os._exit(10 + os.sched_getscheduler(0))
    child = os.waitpid(pid, 0)[1] >> 8
    print(json.dumps({'status': s.status, 'n': len(tids), 'child_policy': child - 10,
                      'while_built': built,
                      'policy': [os.sched_getscheduler(t) for t in tids],
                      'nice': [os.getpriority(os.PRIO_PROCESS, t) for t in tids]}))
    stop.set()
''')


def _probe(prio: int, nice: int) -> dict:
    import json
    env = dict(os.environ, PRIO=str(prio), NICE=str(nice))
    out = subprocess.run([sys.executable, '-c', SCHED_PROBE], env=env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_nice_applies_to_every_thread_including_later_ones():
    r = _probe(0, 4)
    assert r['n'] >= 3
    assert r['status'] == f'nice 4, {r["n"]} threads'
    assert r['nice'] == [4] * r['n']
    assert r['while_built'][1] == 0              # applied once built (run_node), not before


def test_realtime_priority_every_thread_fifo_children_normal_or_reported():
    r = _probe(7, 0)
    if r['status'].startswith('SCHED_FIFO'):
        assert r['status'] == f'SCHED_FIFO 7, {r["n"]} threads'
        assert all(p & ~os.SCHED_RESET_ON_FORK == os.SCHED_FIFO for p in r['policy'])
        assert r['child_policy'] == os.SCHED_OTHER            # the design worker: normal
        assert r['while_built'][0] == os.SCHED_OTHER          # building the node: normal
    else:                                                      # no privilege: said, not applied
        assert r['status'].startswith('normal (refused: PermissionError')
        assert set(r['policy']) == {os.SCHED_OTHER}


def test_default_scheduling_touches_nothing():
    r = _probe(0, 0)
    assert r['status'] == 'normal'
    assert set(r['policy']) == {os.SCHED_OTHER}


TAKE_PROBE = textwrap.dedent('''
    import json, time
    import rclpy
    from std_msgs.msg import Int32
    from antenna_pointing.nodes.common import take_pending
    rclpy.init()
    node = rclpy.create_node('take_probe')
    got = []
    sub = node.create_subscription(Int32, 'take_probe', lambda m: got.append(m.data), 10)
    pub = node.create_publisher(Int32, 'take_probe', 10)
    t0 = time.monotonic()
    while pub.get_subscription_count() == 0 and time.monotonic() - t0 < 10:
        time.sleep(0.01)
    for i in range(3):
        pub.publish(Int32(data=i))
    time.sleep(0.5)                                   # delivered, but no executor has run
    n = take_pending(sub, lambda m: got.append(m.data))
    again = take_pending(sub, lambda m: got.append(m.data))
    print(json.dumps({'n': n, 'again': again, 'got': got}))
    node.destroy_node()
    rclpy.shutdown()
''')


def test_take_pending_runs_the_waiting_messages_in_order():
    """What a late plant tick does before it steps (the executor would run the timer first)."""
    out = subprocess.run([sys.executable, '-c', TAKE_PROBE], capture_output=True, text=True,
                         timeout=60, env=dict(os.environ))
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r == {'n': 3, 'again': 0, 'got': [0, 1, 2]}


def test_stall_summary_counts_misses_inside_machine_stalls(tmp_path):
    from antenna_pointing.bench import missed_tick_times, stall_summary
    log = tmp_path / 'plant.log'
    log.write_text(
        '[WARN] [1000.500000000] [velocity_loop_plant]: missed tick 7: no answer to the encoder '
        'sample of 20.3 ms ago\n'
        '[INFO] [1001.000000000] [velocity_loop_plant]: something else\n'
        '[WARN] [1002.000000000] [velocity_loop_plant]: missed tick 9: no answer to the encoder '
        'sample of 41.0 ms ago\n'
        '[WARN] [999.000000000] [velocity_loop_plant]: missed tick 1: no answer to the encoder '
        'sample of 20.0 ms ago\n')
    misses = missed_tick_times(log, since_wall_s=1000.0)
    assert misses == [(1000.5, 20.3), (1002.0, 41.0)]
    probes = [{'cpu': 0, 'scheduling': 'SCHED_FIFO 99', 'max_late_ms': 30.0,
               'stalls': [[1000.47, 0.03], [1500.0, 0.006]]},
              {'cpu': 1, 'scheduling': 'SCHED_FIFO 99', 'max_late_ms': 4.0, 'stalls': []}]
    s = stall_summary(probes, misses, period_s=0.02)
    assert s['missed_logged'] == 2
    assert s['missed_in_machine_stall'] == 1          # the first lies in cpu 0's 30-ms stall
    assert [p['stalls_5ms'] for p in s['probes']] == [2, 0]
    assert [p['stalls_period'] for p in s['probes']] == [1, 0]


def test_gc_pauses_counts_collections_and_the_longest_pause():
    import gc
    from antenna_pointing.nodes.common import GcPauses
    p = GcPauses()
    p.install()
    try:
        junk = [[] for _ in range(200_000)]         # something for a full pass to traverse
        gc.collect()
        del junk
        s = p.summary()
        assert int(s['gc_collections'].split('/')[2]) >= 1
        assert float(s['gc_max_pause_ms']) > 0.0
    finally:
        gc.callbacks.remove(p._callback)


def test_probe_markdown_lists_the_long_gaps():
    from antenna_pointing.bench import probe_markdown
    md = probe_markdown([{'cpu': 0, 'scheduling': 'SCHED_FIFO 99', 'max_late_ms': 41.0,
                          'stalls': [[100.0, 0.042], [200.0, 0.006]]}], 250.0, 'test VM')
    row = [ln for ln in md.splitlines() if ln.startswith('| 0 |')][0]
    assert row == '| 0 | SCHED_FIFO 99 | 2 | 1 | 41.0 | 100.00: 42.0 |'


BOOL_WORD_PROBE = textwrap.dedent('''
    import json
    import rclpy
    from rclpy.parameter import Parameter
    from antenna_pointing.nodes.common import ParameterBridge, ParamSpec
    rclpy.init()
    spec = ParamSpec('mode', 'off', 'RF sensing', choices=('off', 'monopulse'))
    # -p mode:=off: the YAML parser hands the node a bool False
    node = rclpy.create_node('bool_word_probe',
                             parameter_overrides=[Parameter('mode', Parameter.Type.BOOL, False)])
    bridge = ParameterBridge(node, [spec])
    out = {'start': bridge.values['mode'], 'start_param': node.get_parameter('mode').value}
    ok = node.set_parameters([Parameter('mode', Parameter.Type.STRING, 'monopulse')])[0]
    bridge.take_pending()
    # ros2 param set /rf_sensor mode off: again a bool
    off = node.set_parameters([Parameter('mode', Parameter.Type.BOOL, False)])[0]
    out.update(set_ok=ok.successful, off_ok=off.successful, off_value=bridge.values['mode'],
               pending=bridge.take_pending(), after=node.get_parameter('mode').value,
               again=bridge.take_pending())
    yes = node.set_parameters([Parameter('mode', Parameter.Type.BOOL, True)])[0]
    out.update(true_refused=not yes.successful, true_reason=yes.reason)
    # off as a bool, then monopulse, in one tick: the parameter must read what the node runs
    node.set_parameters([Parameter('mode', Parameter.Type.BOOL, False)])
    node.set_parameters([Parameter('mode', Parameter.Type.STRING, 'monopulse')])
    out.update(last=bridge.take_pending(), last_param=node.get_parameter('mode').value,
               last_value=bridge.values['mode'])
    print(json.dumps(out))
    node.destroy_node()
    rclpy.shutdown()
''')


def test_choice_words_yaml_reads_as_bools_are_accepted():
    """`ros2 param set /rf_sensor mode off` and `-p mode:=off` deliver a bool False (YAML
    1.1 reads off as false): the node refused the first with a type error and stopped at the
    second. A string parameter with such a choice takes the bool as that choice and stores it
    back as the string; a bool with no such choice (True here) is still refused."""
    out = subprocess.run([sys.executable, '-c', BOOL_WORD_PROBE], capture_output=True,
                         text=True, timeout=60, env=dict(os.environ))
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r['start'] == 'off' and r['start_param'] == 'off', r
    assert r['set_ok'] and r['off_ok'] and r['off_value'] == 'off', r
    assert r['pending'] == {'mode': 'off'} and r['after'] == 'off' and r['again'] == {}, r
    assert r['true_refused'] and 'must be a string' in r['true_reason'], r
    # (audit helper-66: the node ran monopulse and the parameter read 'off')
    assert r['last'] == {'mode': 'monopulse'} and r['last_param'] == 'monopulse', r
    assert r['last_value'] == 'monopulse', r


def test_a_part_moved_between_open_loop_and_feedback_is_told_from_a_feedback_change():
    """rf_sensor switching conscan -> monopulse: its 5-mdeg correction, open loop in the scan,
    becomes the feedback part; the total stays. A monopulse step of the correction moves both."""
    from antenna_pointing.nodes.common import feedback_reclassified
    scan = (0.0, 5.0, -3.0, 0.0, 0.0, 0.0)
    mono = (0.0, 5.0, -3.0, 0.0, 5.0, -3.0)
    assert feedback_reclassified(scan, mono) and feedback_reclassified(mono, scan)
    step = (0.0, 5.1, -3.0, 0.0, 5.1, -3.0)
    assert not feedback_reclassified(mono, step)
    assert not feedback_reclassified(scan, (0.0, 6.0, -3.0, 0.0, 0.0, 0.0))   # a scan update
    assert not feedback_reclassified(mono, mono)
