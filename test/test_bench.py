"""`make bench` pieces (audit helper-116): the machine probes end with the bench, the run's
labels and flags (scheduling got, brake events), the argument checks, the probe's threshold."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from antenna_pointing import bench

ROOT = Path(__file__).resolve().parents[1]


def _alive(pid: int) -> bool:
    """`pid` runs (a zombie, ended but not yet reaped by its new parent, does not)."""
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ('Z', 'X')


def _probe_children(pid: int) -> list[int]:
    out = []
    for d in Path('/proc').iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / 'stat').read_text().rsplit(')', 1)[1].split()[1])
            cmd = (d / 'cmdline').read_bytes().split(b'\0')
        except (OSError, IndexError, ValueError):
            continue
        if ppid == pid and b'_probe' in cmd:
            out.append(int(d.name))
    return out


def _await(pred, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


def _kill_left(pids) -> None:
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass


def test_sigterm_to_the_bench_ends_its_machine_probes(tmp_path):
    """Audit helper-116: `make probe` / `make bench` stopped by SIGTERM (what make passes on)
    left its probes, SCHED_FIFO 99 and pinned one per CPU, running for their whole duration,
    reparented to init. Now the bench kills them on its way out."""
    b = subprocess.Popen([sys.executable, '-m', 'antenna_pointing.bench', '--probe', '30',
                          '--out', str(tmp_path)], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, env=dict(os.environ))
    probes = []
    try:
        n_cpu = len(os.sched_getaffinity(0))
        assert _await(lambda: len(_probe_children(b.pid)) == n_cpu, 20.0), 'no probes started'
        probes = _probe_children(b.pid)
        time.sleep(0.3)
        b.send_signal(signal.SIGTERM)
        t0 = time.monotonic()
        assert _await(lambda: not any(_alive(p) for p in probes), 2.0), \
            f'probes {[p for p in probes if _alive(p)]} outlived the bench by 2 s'
        assert time.monotonic() - t0 < 2.0
        b.wait(10)
    finally:
        _kill_left(probes)
        if b.poll() is None:
            b.kill()
            b.wait()


PARENT = textwrap.dedent('''
    import os, sys, time
    from antenna_pointing import bench
    procs = bench.start_probes(30.0, dict(os.environ), period_s=0.02)
    print(' '.join(str(p.pid) for p in procs), flush=True)
    time.sleep(60)
''')


def test_a_probe_ends_by_itself_when_its_parent_is_killed():
    """Audit helper-116: a parent that cannot clean up (SIGKILL, a crash) leaves no FIFO-99
    probe behind either: the probe dies with its parent (PR_SET_PDEATHSIG; its loop checks
    its parent too)."""
    parent = subprocess.Popen([sys.executable, '-c', PARENT], stdout=subprocess.PIPE, text=True,
                              env=dict(os.environ))
    probes = []
    try:
        probes = [int(x) for x in parent.stdout.readline().split()]
        assert probes and all(_alive(p) for p in probes)
        time.sleep(0.5)                            # the probes past their start
        parent.kill()
        parent.wait(5)
        assert _await(lambda: not any(_alive(p) for p in probes), 2.0), \
            f'probes {[p for p in probes if _alive(p)]} outlived their parent by 2 s'
    finally:
        _kill_left(probes)
        if parent.poll() is None:
            parent.kill()
            parent.wait()


class _Proc:
    def __init__(self):
        self.signals, self.returncode = [], None

    def poll(self):
        return self.returncode

    def send_signal(self, sig):
        self.signals.append(sig)
        self.returncode = -sig

    def kill(self):
        self.signals.append(signal.SIGKILL)
        self.returncode = -signal.SIGKILL

    def wait(self, timeout=None):
        return self.returncode

    def communicate(self, timeout=None):
        return '', None


def test_probes_are_killed_when_a_run_ends_early_and_nodes_started_so_far_stopped(monkeypatch,
                                                                                  tmp_path):
    """Audit helper-116: the loop run and `--probe` kill their probes on any exception (the
    SIGTERM / SIGHUP handler raises KeyboardInterrupt); a start of the nodes interrupted half
    way stops the ones already started."""
    probes = []
    with pytest.raises(KeyboardInterrupt):
        with bench.probes_killed_on_error(probes):
            probes += [_Proc(), _Proc()]
            raise KeyboardInterrupt
    assert all(p.signals == [signal.SIGKILL] for p in probes)
    fine = [_Proc()]
    with bench.probes_killed_on_error(fine):
        pass
    assert fine[0].signals == []

    started = []

    def popen(*a, **k):
        if len(started) == 2:
            raise KeyboardInterrupt                 # SIGTERM while starting the third node
        started.append(_Proc())
        return started[-1]
    monkeypatch.setattr(bench.subprocess, 'Popen', popen)
    with pytest.raises(KeyboardInterrupt):
        bench.start_nodes(bench.node_args(50.0), {}, tmp_path, 'x')
    assert len(started) == 2 and all(p.signals == [signal.SIGINT] for p in started)


SIGTERMED = textwrap.dedent('''
    import subprocess, sys, time
    from antenna_pointing import bench
    child = ("import signal, sys, time\\n"
             "def on_int(s, f):\\n"
             "    print('SIGINT', flush=True); sys.exit(0)\\n"
             "signal.signal(signal.SIGINT, on_int)\\n"
             "print('up', flush=True)\\n"
             "time.sleep(60)\\n")
    bench.install_signal_handlers()
    procs = {'velocity_loop_plant': subprocess.Popen([sys.executable, '-c', child],
                                                     stdout=open(sys.argv[1], 'w'))}
    print(procs['velocity_loop_plant'].pid, flush=True)
    with bench.nodes_stopped_on_error(procs):
        time.sleep(60)
''')


def test_sigterm_to_the_bench_stops_its_nodes_with_sigint(tmp_path):
    """SIGTERM to the bench stops its nodes as Ctrl-C does: each node gets SIGINT (its clean
    shutdown), not left running nor killed."""
    out = tmp_path / 'node.txt'
    b = subprocess.Popen([sys.executable, '-c', SIGTERMED, str(out)], stdout=subprocess.PIPE,
                         text=True, env=dict(os.environ))
    node = None
    try:
        node = int(b.stdout.readline())
        assert _await(lambda: out.exists() and 'up' in out.read_text(), 10.0)
        b.send_signal(signal.SIGTERM)
        b.wait(10)
        assert out.read_text().split() == ['up', 'SIGINT']
        assert not _alive(node)
    finally:
        if node:
            _kill_left([node])
        if b.poll() is None:
            b.kill()
            b.wait()


def test_the_probe_records_every_gap_of_one_servo_period():
    """Audit helper-116: the probe recorded a wake-up only from 5 ms late, a 6-ms gap: at 200 Hz
    (5-ms period) gaps of 5-6 ms, a whole servo period, were not seen by `stalls_period` nor by
    the missed-in-stall count. The threshold follows the servo period."""
    assert bench.probe_late_min_s(0.02) == bench.PROBE_STALL_S          # 50 Hz: as before
    assert bench.probe_late_min_s(0.005) == pytest.approx(0.004)        # 200 Hz: 5-ms gaps
    gaps = [0.0011, 0.0052, 0.0011, 0.0065, 0.0011]

    def run(late_min_s, ppids=None):
        t = [100.0]
        seq = iter(gaps)

        def sleep(_):
            t[0] += next(seq, 0.0011)
        return bench.probe_gaps(sum(gaps) - 1e-4, late_min_s, parent_pid=ppids and 1,
                                mono=lambda: t[0], wall=lambda: t[0], sleep=sleep,
                                getppid=ppids or os.getppid)
    stalls, worst, whole = run(bench.probe_late_min_s(0.005))
    assert [round(g, 4) for _, g in stalls] == [0.0052, 0.0065] and whole
    assert worst == pytest.approx(0.0055)
    stalls50, _, _ = run(bench.probe_late_min_s(0.02))
    assert [round(g, 4) for _, g in stalls50] == [0.0065]
    # both gaps are one 5-ms period or more; only one is a wake-up 5 ms late
    s = bench.stall_summary([{'cpu': 0, 'scheduling': 'SCHED_FIFO 99', 'max_late_ms': 5.5,
                              'stalls': stalls}], [], period_s=0.005)
    assert s['probes'][0]['stalls_period'] == 2 and s['probes'][0]['stalls_5ms'] == 1

    class Popen:
        argv = []

        def __init__(self, argv, **kw):
            Popen.argv.append(argv)
    orig = bench.subprocess.Popen
    bench.subprocess.Popen = Popen
    try:
        bench.start_probes(10.0, {}, period_s=0.005)
    finally:
        bench.subprocess.Popen = orig
    assert all(float(a[6]) == pytest.approx(0.004) and int(a[7]) == os.getpid()
               for a in Popen.argv)
    # a probe whose parent is gone stops (within 256 wake-ups) and reports nothing
    gaps[:] = [0.0011] * 1000
    _, _, whole = run(0.004, ppids=lambda: 4242)
    assert not whole


@pytest.mark.parametrize('rates', ['50,abc', '0', '-5', 'nan', 'inf', '50,,100', '0.04', '0.5',
                                   '20', '300', '2000'])
def test_bad_rates_are_refused_like_the_durations(rates, tmp_path, capsys):
    """Audit helper-116: `--rates 50,abc` ended in a traceback, `--rates 0` in a division by
    zero inside the echo client (after the echo server had started). Review helper-120: rates
    the nodes refuse (below 1 Hz, 0.04 rounded to 0.0, 300 Hz: no whole internal steps, 20 Hz:
    below the controller's encoder timeout, above 1000 Hz) started the nodes, and a traceback
    came 72 s later."""
    with pytest.raises(SystemExit) as exc:
        bench.main(['--rates', rates, '--out', str(tmp_path)])
    assert exc.value.code == 2
    assert '--rates' in capsys.readouterr().err


def _result(node_sched, brake_events=0, scheduling='station'):
    nodes = {n: {'VmHWM': 180.0, 'cpu_pct': 5.0} for n in bench.NODES}
    loop = {'rate_hz': 50.0, 'duration_s': 600.0,
            'latency': {'p50_ms': 1.2, 'p99_ms': 2.5, 'max_ms': 40.0},
            'tick_jitter': {'p50_ms': 0.1, 'p99_ms': 0.4, 'max_ms': 3.0},
            'missed_ticks': 3, 'ticks': 30043, 'commands_taken_at_tick': 0,
            'brake_events': brake_events, 'machine_stalls': None, 'scheduling': scheduling,
            'node_scheduling': {n: node_sched if n in bench.SERVO_PAIR else 'nice 5, 20 threads'
                                for n in bench.NODES},
            'gc_pauses': {}, 'steal_pct': 0.0, 'nodes': nodes, 'exit_codes': {},
            'reached_track': True, 'nodes_died': []}
    floor = {'latency': {'p50_ms': 1.0, 'p99_ms': 2.0, 'max_ms': 5.0}}
    return {'machine': 'test', 'runs': [{'rate_hz': 50.0, 'floor': floor, 'loop': loop}],
            'batch': {'x_real_time': 1000.0, 'simulated_s': 120.0, 'wall_s': 0.12}}, loop


def _row(md):
    return [ln for ln in md.splitlines() if ln.startswith('| 50 Hz')][0]


def test_bench_md_labels_the_scheduling_the_servo_pair_got():
    """Audit helper-116: a run whose SCHED_FIFO was refused (no root, CAP_SYS_NICE or rtprio
    limit) read "station" in bench.md, the table BENCHMARKS.md copies."""
    refused = 'normal (refused: PermissionError: [Errno 1] Operation not permitted)'
    res, loop = _result(refused)
    md = bench.markdown(res)
    assert f'station: plant {refused}, controller {refused}' in _row(md)
    assert 'not a measurement of the loop: SCHED_FIFO refused' in md
    soak = bench.soak_markdown({'duration_s': 600.0, 'loop': loop, 'rss_samples': [],
                                'memory_growth_pct': {}}, 'test')
    assert refused in soak and 'SCHED_FIFO refused' in soak
    res, loop = _result('SCHED_FIFO 50, 23 threads')
    md = bench.markdown(res)
    assert '| station: plant SCHED_FIFO 50, controller SCHED_FIFO 50 |' in _row(md)
    assert 'not a measurement' not in md
    res, _ = _result('normal', scheduling='normal')
    md = bench.markdown(res)
    assert '| normal: plant normal, controller normal |' in _row(md)
    assert 'not a measurement' not in md


def test_an_unreported_scheduling_is_not_called_a_refusal():
    """Review helper-120: a servo pair whose /diagnostics never said its scheduling was
    flagged "SCHED_FIFO refused (station: plant ?, controller ?)"."""
    res, loop = _result('SCHED_FIFO 50, 23 threads')
    loop['node_scheduling'] = {'velocity_loop_plant': 'SCHED_FIFO 50'}
    bad = bench.run_defects(loop)
    assert any('not reported' in b for b in bad) and not any('refused' in b for b in bad), bad


def test_probes_are_started_from_the_main_thread_only():
    """Review helper-120: PR_SET_PDEATHSIG follows the starting thread; probes started from a
    worker thread were killed when it ended, the bench alive, and reported nothing."""
    import threading
    err = []

    def worker():
        try:
            bench.start_probes(1.0, dict(os.environ))
        except RuntimeError as exc:
            err.append(str(exc))
    t = threading.Thread(target=worker)
    t.start()
    t.join(10.0)
    assert err and 'main thread' in err[0], err


def test_a_run_with_plant_brake_events_is_flagged():
    """Audit helper-116: once no velocity command came for command_timeout_s the plant brakes
    and counts no missed tick (150 unanswered samples read as 9 misses): the bench reports the
    plant's brake events over the run and flags a run that has any."""
    assert bench.brake_events_of({'brake_events': '3'}) == 3
    assert bench.brake_events_of({}) is None
    res, loop = _result('SCHED_FIFO 50, 23 threads', brake_events=2)
    md = bench.markdown(res)
    assert '| 3 of 30043 | 2 |' in _row(md)
    assert 'not a measurement of the loop: the plant braked 2 time(s)' in md
    soak = bench.soak_markdown({'duration_s': 600.0, 'loop': loop, 'rss_samples': [],
                                'memory_growth_pct': {}}, 'test')
    assert 'plant brake events 2' in soak and 'the plant braked 2 time(s)' in soak
    res, loop = _result('SCHED_FIFO 50, 23 threads', brake_events=0)
    md = bench.markdown(res)
    assert '| 3 of 30043 | 0 |' in _row(md) and 'not a measurement' not in md
    res, loop = _result('SCHED_FIFO 50, 23 threads', brake_events=None)
    assert '| 3 of 30043 | n/a |' in _row(bench.markdown(res))


def test_memory_is_labelled_in_mib_as_the_bench_computes_it():
    """Audit helper-116: the bench reports VmHWM / VmRSS in MiB (kB of /proc / 1024);
    BENCHMARKS.md labelled the same figures MB."""
    assert bench._proc_stats(os.getpid())['VmHWM'] == pytest.approx(
        int(re.search(r'VmHWM:\s+(\d+)', Path('/proc/self/status').read_text())[1]) / 1024.0,
        rel=0.05)
    text = (ROOT / 'BENCHMARKS.md').read_text()
    wrong = re.findall(r"(?:memory|RSS|VmHWM|aim <)[^|\n]{0,80}\bMB\b", text)
    assert not wrong, wrong
    res, _ = _result('SCHED_FIFO 50, 23 threads')
    assert 'peak memory MiB' in bench.markdown(res)


def test_controller_encoder_losses_make_a_run_no_measurement():
    """Audit helper-188, 1: the controller's encoder-watchdog zero commands answer no sample
    and keep the plant from braking, so its missed ticks and brake events both read 0 over an
    outage of the plant -> controller path; the controller's encoder losses over the window
    flag the run."""
    res, loop = _result('SCHED_FIFO 50, 23 threads')
    assert not bench.run_defects(loop)
    loop['encoder_losses'] = 2
    bad = bench.run_defects(loop)
    assert any('lost the encoder 2 time(s)' in b for b in bad), bad
    assert bench.encoder_losses_of({'encoder_losses': '3'}) == 3
    assert bench.encoder_losses_of({}) is None
