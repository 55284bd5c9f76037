"""`make demo` pieces that need no ROS: the node arguments and the drive summary."""
from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from antenna_pointing import demo

ISOLATED = Path(__file__).resolve().parents[1] / "scripts" / "isolated"


def _args(extra, node):
    a = extra[node]
    return {a[i + 1].split(':=')[0]: a[i + 1].split(':=')[1] for i in range(0, len(a), 2)
            if a[i] == '-p'}


def test_demo_loop_has_the_drives_unless_linear(tmp_path):
    on = _args(demo.demo_overrides(tmp_path, lockstep=True, drive_effects=True),
               'velocity_loop_plant')
    assert on['friction_enabled'] == on['backlash_enabled'] == 'true'       # ROS booleans
    assert on['friction_location'] == 'motors' and on['drive_axes'] == 'both'
    assert float(on['torque_bias_pct']) == 15.0
    off = _args(demo.demo_overrides(tmp_path, lockstep=True, drive_effects=False),
                'velocity_loop_plant')
    assert not set(demo.DRIVE_EFFECTS) & set(off)
    assert off['track_enabled'] == 'true'


def test_drive_summary(capsys):
    rows = [{'az': ((1.2, 0.2), False, 'moving'), 'el': ((1.0, 0.0), False, 'stuck')},
            {'az': ((1.0, 0.4), True, 'stuck'), 'el': ((1.0, 0.2), False, 'stuck')}]
    demo.summarize_drives(rows)
    out = capsys.readouterr().out.splitlines()
    assert out[0] == ('  drives AZ (after acquisition): mean motor currents +1.10 / +0.30 A, '
                      'both gears in the gap 50.0 % of the time, friction stuck 50.0 %')
    assert out[1].startswith('  drives EL') and 'stuck 100.0 %' in out[1]
    demo.summarize_drives([])
    assert 'linear' in capsys.readouterr().out


def _forced(env: dict) -> dict:
    """``env`` without what force_local_discovery always sets, after checking it: the
    middleware and the loopback-only profile named by both profile variables (review-B F4, F5)."""
    assert env.pop('RMW_IMPLEMENTATION') == demo.RMW
    prof = env.pop('FASTRTPS_DEFAULT_PROFILES_FILE')
    assert env.pop('FASTDDS_DEFAULT_PROFILES_FILE') == prof
    assert Path(prof).read_text() == demo.LOCAL_PROFILE_XML
    return env


def test_the_tools_keep_their_ros_traffic_local():
    """Audit (helper-72, high): a bare `python -m antenna_pointing.bench` or `.demo` ran in
    domain 0 and its own monitors used the default (subnet) discovery: the tools now set
    LOCALHOST and a domain of their own in their process environment, unless the user did."""
    from antenna_pointing.demo import keep_ros_local
    env = {}
    keep_ros_local(env)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert 5 <= int(env['ROS_DOMAIN_ID']) <= 94
    env = {'ROS_DOMAIN_ID': '42', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    keep_ros_local(env)
    assert _forced(env) == {'ROS_DOMAIN_ID': '42', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}


def test_machine_probes_are_collected_after_their_run():
    """Audit (helper-72, high): `make probe` (300 s) killed every probe at 30 s and reported
    nothing: the probes are waited for their whole run (plus 30 s)."""
    from antenna_pointing.bench import collect_probes

    class Probe:
        def __init__(self):
            self.timeouts = []

        def communicate(self, timeout=None):
            self.timeouts.append(timeout)
            return '{"cpu": 0}\n', None

        def kill(self):
            raise AssertionError('killed')
    probes = [Probe(), Probe()]
    assert collect_probes(probes, 300.0) == [{'cpu': 0}, {'cpu': 0}]
    assert all(p.timeouts[0] > 300.0 for p in probes)


def test_the_bench_stops_its_nodes_when_a_run_ends_early():
    """Audit (helper-72, high): a run that raised (a plant that never offered
    ~/reset_statistics) left the nodes it had started running for good."""
    from antenna_pointing.bench import nodes_stopped_on_error

    class Proc:
        def __init__(self):
            self.signals, self.returncode = [], None

        def send_signal(self, sig):
            self.signals.append(sig)
            self.returncode = -sig

        def wait(self, timeout=None):
            return self.returncode

        def kill(self):
            self.returncode = -9
    procs = {'velocity_loop_plant': Proc(), 'position_controller': Proc()}
    import signal
    import pytest
    with pytest.raises(RuntimeError):
        with nodes_stopped_on_error(procs):
            raise RuntimeError('the plant offers no ~/reset_statistics')
    assert all(p.signals == [signal.SIGINT] for p in procs.values())
    fine = {'velocity_loop_plant': Proc()}
    with nodes_stopped_on_error(fine):
        pass
    assert fine['velocity_loop_plant'].signals == []         # a run that ends well stops its own


def test_the_demo_stops_the_nodes_it_started_and_kills_them_on_a_second_interrupt():
    """Audit (helper-72, high): the demo's nodes run in sessions of their own; a second Ctrl-C
    while they were stopping left the rest running, and a stop before every node was started
    failed on the missing ones."""
    import signal

    class Proc:
        def __init__(self, hangs=False):
            self.signals, self.returncode, self.hangs = [], None, hangs

        def poll(self):
            return self.returncode

        def send_signal(self, sig):
            self.signals.append(sig)
            if not self.hangs:
                self.returncode = -sig

        def wait(self, timeout=None):
            if self.returncode is None:
                raise KeyboardInterrupt             # the user presses Ctrl-C again
            return self.returncode

        def kill(self):
            self.returncode = -9
    procs = {'velocity_loop_plant': Proc(), 'position_controller': Proc(hangs=True)}
    codes = demo.stop_nodes(procs)                 # (four nodes were never started)
    assert codes == {'velocity_loop_plant': -signal.SIGINT, 'position_controller': -9}


def test_a_short_soak_reports_no_memory_growth_and_a_zero_soak_is_refused(monkeypatch, tmp_path):
    """A soak ended before a sample after the 5-min reference: its growth read "+0.00 %" (the
    reference was the last sample), and `--soak 0` crashed in the report. Now n/a, and a
    duration <= 0 is refused by the argument parser."""
    import pytest
    from antenna_pointing import bench
    lp = {'missed_ticks': 0, 'ticks': 10, 'latency': {'p50_ms': 1.0, 'p99_ms': 2.0,
                                                      'max_ms': 3.0}, 'nodes': {}}
    for samples in ([], [(60.0, {'velocity_loop_plant': 50.0})],
                    [(60.0, {'velocity_loop_plant': 50.0}),
                     (300.0, {'velocity_loop_plant': 51.0})]):
        monkeypatch.setattr(bench, 'run_loop', lambda *a, s=samples, **k: (
            k['samples'].extend(s), lp)[1])
        r = bench.soak(120.0, {}, tmp_path)
        assert r['memory_growth_pct'] == {}
        monkeypatch.setattr(bench, 'stall_line', lambda lp: '')
        md = bench.soak_markdown(r, 'test machine')
        assert 'n/a' in md and '+0.00' not in md
    samples = [(300.0, {'velocity_loop_plant': 50.0}), (900.0, {'velocity_loop_plant': 51.0})]
    monkeypatch.setattr(bench, 'run_loop', lambda *a, **k: (k['samples'].extend(samples), lp)[1])
    r = bench.soak(900.0, {}, tmp_path)
    assert r['memory_growth_pct']['velocity_loop_plant'] == pytest.approx(2.0)
    assert '+2.00 %' in bench.soak_markdown(r, 'test machine')
    for argv in (['--soak', '0'], ['--soak', 'nan'], ['--duration', '-5'],
                 ['--lockstep-sim', '-1']):
        with pytest.raises(SystemExit) as exc:
            bench.main(argv)
        assert exc.value.code == 2, argv


def test_the_summary_waits_for_a_report_from_every_node_newer_than_the_run_end():
    """The summary's /diagnostics counts are read after every node reported once more
    (a 20-s lock-step run said "rf_sensor estimates: 0" beside the estimate it had received)."""
    import threading
    import time
    diag_at = {'rf_sensor': time.monotonic() - 5.0, 'tlc_lookup': time.monotonic() - 5.0}

    def report_later():
        time.sleep(0.2)
        diag_at['rf_sensor'] = time.monotonic()
        diag_at['tlc_lookup'] = time.monotonic()
    th = threading.Thread(target=report_later)
    th.start()
    t0 = time.monotonic()
    assert demo.await_fresh_diagnostics(diag_at, timeout_s=5.0)
    assert time.monotonic() - t0 >= 0.2
    th.join()
    # a node that has stopped reporting does not hold the summary past the timeout
    diag_at['rf_sensor'] = time.monotonic() - 5.0
    assert not demo.await_fresh_diagnostics(diag_at, timeout_s=0.1)


def test_the_tools_force_localhost_discovery_and_drop_the_peer_variables(capsys, monkeypatch,
                                                                          tmp_path):
    """Audit helper-161, L2: run directly, keep_ros_local kept a user's SUBNET range,
    ROS_STATIC_PEERS and DDS profile (setdefault), so a usual ROS shell put the demo's or the
    bench's six nodes on the subnet. The range is forced, the four variables removed, one
    stderr line names what was overridden; the user's domain is kept."""
    from antenna_pointing.demo import keep_ros_local
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_STATIC_PEERS': '192.168.1.20',
           'CYCLONEDDS_URI': 'file:///etc/peers.xml',
           'FASTRTPS_DEFAULT_PROFILES_FILE': '/etc/fastrtps.xml',
           'FASTDDS_DEFAULT_PROFILES_FILE': '/etc/fastdds.xml', 'ROS_DOMAIN_ID': '0',
           'HOME': '/root'}
    keep_ros_local(env)
    assert _forced(env) == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DOMAIN_ID': '0',
                            'HOME': '/root'}
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1, err
    for said in ('ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET', 'ROS_STATIC_PEERS=192.168.1.20',
                 'CYCLONEDDS_URI', 'FASTRTPS_DEFAULT_PROFILES_FILE',
                 'FASTDDS_DEFAULT_PROFILES_FILE'):
        assert said in err[0], said
    # nothing overridden: nothing said
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DOMAIN_ID': '7'}
    keep_ros_local(env)
    assert _forced(env) == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DOMAIN_ID': '7'}
    assert capsys.readouterr().err == ''
    # start_nodes forces it too, in the environment of every node it starts
    started = []

    class Popen:
        def __init__(self, cmd, env=None, **kw):
            started.append(env)
    monkeypatch.setattr(demo.subprocess, 'Popen', Popen)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    monkeypatch.setenv('ROS_STATIC_PEERS', '10.0.0.9')
    demo.start_nodes(None, tmp_path, {}, nodes=demo.NODES[:2])
    assert len(started) == 2
    assert all(e['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST' and 'ROS_STATIC_PEERS' not in e
               for e in started)
    assert 'ROS_STATIC_PEERS=10.0.0.9' in capsys.readouterr().err


def _servo_rows(n_hold=5, n_track=200, dt_s=0.02, t0_s=100.0):
    """Synthetic /servo_state rows (t, cmd_az, enc_az, err_az, cmd_el, enc_el, err_el, mode,
    dropped, u_az, u_el): HOLD, then TRACK with an error decaying from 2 mdeg (so a window
    that starts later has a smaller rms)."""
    rows = []
    for i in range(n_hold + n_track):
        t = t0_s + i * dt_s
        k = max(0, i - n_hold)
        e = 2.0 * math.exp(-k / 40.0) + 0.1 * math.sin(0.3 * i)
        rows.append((t, 10.0, 10.0 - e / 1000.0, e, 40.0, 40.0, -0.5 * e,
                     'HOLD' if i < n_hold else 'TRACK', 0, 0.01, 0.0))
    return rows


def test_the_demo_summary_window_starts_at_the_first_track_row(tmp_path, capsys):
    """Audit helper-161, M1: the window started at the newest row of the 0.5-s poll that first
    saw TRACK and ran to the poll that saw the end, so two identical lock-step runs printed
    different rms (0.3268 against 0.3406 mdeg). It now starts at the first TRACK row and ends
    at t_track + duration: the same rows, cut at different polls, give the same summary."""
    rows = _servo_rows()
    t_track = demo.first_track_stamp(rows)
    assert t_track == rows[5][0]                         # the first TRACK row, not a later one
    assert demo.first_track_stamp(rows[:5]) is None
    duration_s = 3.01                   # (the 151st TRACK row at +3.0 s: no tie at the end)
    outs = []
    for polled_up_to in (160, 190, 205):     # the rows received when the poll saw the end
        data = demo.track_window(rows[:polled_up_to], t_track, duration_s)
        assert data[0] is rows[5] and data[-1][0] <= t_track + duration_s
        assert demo.summarize(data, {}, {'velocity_loop_plant': 0}, tmp_path, False,
                              duration_s)
        outs.append(capsys.readouterr().out)
    assert outs[0] == outs[1] == outs[2]
    assert 'summary (3.0 s)' in outs[0] and '(151 servo ticks)' in outs[0]
    # the whole TRACK run: the rms of every TRACK row from the first one
    errs = [r[3] for r in rows[5:156]]
    rms = math.sqrt(sum(e * e for e in errs) / len(errs))
    assert f'servo error AZ: rms {rms:.4f} mdeg' in outs[0]
    assert demo.track_window(rows, None, duration_s) == []


def test_a_failed_demo_names_its_own_log_folder_and_an_interrupt(tmp_path, capsys):
    """Audit helper-161, L3: "(see artifacts/logs)" whatever --out was, and "the loop did not
    track" after a SIGTERM in the start-up."""
    out = tmp_path / 'run2'
    assert not demo.summarize([], {}, {}, out, True, 5.0, log_dir=out / 'logs')
    said = capsys.readouterr().out
    assert f'see {out / "logs"}' in said and 'interrupted' in said
    assert 'did not track' not in said and 'artifacts/logs' not in said
    assert not demo.summarize([], {}, {}, out, False, 5.0)
    said = capsys.readouterr().out
    assert 'the loop did not track' in said and f'see {out / "logs"}' in said


@pytest.mark.parametrize('argv, words', [
    (['--duration', 'nan'], ('--duration', 'finite')),
    (['--duration', '-5'], ('--duration', '> 0')),
    (['--duration', 'inf'], ('--duration', 'finite')),
    (['--duration', '0'], ('--duration', '> 0')),
    (['--params-file', '/nonexistent.yaml'], ('--params-file', 'no such file')),
    (['--out', '{afile}'], ('--out', 'not a directory')),
    (['--out', '/proc/nope'], ('--out',)),
])
def test_the_demo_refuses_bad_arguments_before_any_ros(argv, words, tmp_path, capsys,
                                                       monkeypatch):
    """Audit helper-161, L1: nan, 0, -5 and inf durations, a missing params file started the
    six nodes (20-40 s) and ended in "the loop did not track" or "node(s) exited early"; an
    --out that is a file or cannot be made was a traceback. One `error:` line, exit 2, and no
    ROS (an import of rclpy fails here)."""
    import sys
    afile = tmp_path / 'afile'
    afile.write_text('x')
    argv = [a.format(afile=afile) for a in argv]
    monkeypatch.setitem(sys.modules, 'rclpy', None)       # reaching ROS: ImportError
    with pytest.raises(SystemExit) as exc:
        demo.main(argv + ['--no-record', '--quiet'])
    assert exc.value.code == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if 'error:' in ln]
    assert len(err) == 1 and all(w in err[0] for w in words), err


def test_the_tools_drop_the_discovery_server_and_refuse_a_profile_in_their_directory(
        capsys, monkeypatch, tmp_path):
    """Review helper-171 F1: Fast DDS sent discovery to a ROS_DISCOVERY_SERVER (or one named
    by FASTDDS_ENVIRONMENT_FILE) with the range LOCALHOST, and reads a default profile file
    from the working directory: the variables are removed, and the demo / bench (their own
    participants and the nodes they start, which keep the user's working directory for the
    relative paths of a params file) and scripts/isolated refuse a directory holding such a
    file."""
    from antenna_pointing.demo import keep_ros_local
    env = {'ROS_DISCOVERY_SERVER': '10.99.99.99:11811', 'ROS_SUPER_CLIENT': 'TRUE',
           'FASTDDS_ENVIRONMENT_FILE': '/etc/fastdds_env.json', 'ROS_DOMAIN_ID': '3',
           'ROS2_EASY_MODE': '10.99.99.98'}
    keep_ros_local(env)
    assert _forced(env) == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DOMAIN_ID': '3'}
    err = capsys.readouterr().err
    assert all(v in err for v in ('ROS_DISCOVERY_SERVER', 'ROS_SUPER_CLIENT',
                                  'FASTDDS_ENVIRONMENT_FILE', 'ROS2_EASY_MODE'))
    started = []

    class Popen:
        def __init__(self, cmd, env=None, cwd=None, **kw):
            started.append((env, cwd))

        def poll(self):
            return None
    with monkeypatch.context() as m:            # (Popen is subprocess's own: run needs it)
        m.setattr(demo.subprocess, 'Popen', Popen)
        m.setenv('ROS_DISCOVERY_SERVER', '10.99.99.99:11811')
        demo.start_nodes(None, tmp_path, {}, nodes=demo.NODES[:1])
    (node_env, cwd), = started
    assert 'ROS_DISCOVERY_SERVER' not in node_env and cwd is None
    for name in demo.CWD_PROFILE_FILES:
        d = tmp_path / name.split('.')[0]
        d.mkdir()
        (d / name).write_text('<profiles/>')
        monkeypatch.chdir(d)
        with pytest.raises(SystemExit, match=name):
            keep_ros_local({})
        with pytest.raises(SystemExit, match=name):
            demo.start_nodes(None, tmp_path, {}, nodes=demo.NODES[:1])
        r = subprocess.run([str(ISOLATED), 'true'], capture_output=True, text=True,
                           cwd=d, env={**os.environ, 'ROS_DISCOVERY_SERVER': '10.9.9.9'})
        assert r.returncode == 2 and name in r.stderr, (r.returncode, r.stderr)
    r = subprocess.run([str(ISOLATED), 'sh', '-c', 'echo "[$ROS_DISCOVERY_SERVER]"'],
                       capture_output=True, text=True, cwd=tmp_path,
                       env={**os.environ, 'ROS_DISCOVERY_SERVER': '10.9.9.9'})
    assert r.returncode == 0 and r.stdout.strip() == '[]', (r.stdout, r.stderr)


def test_the_profile_is_reused_and_another_middleware_or_profile_overridden(capsys, tmp_path):
    """Review-B F4/F5: the tools' environment names one loopback-only profile, kept by a later
    call (a node's or a pytest worker's environment inherits it: no note, no new file); a
    user's profile or another middleware (rmw_zenoh ignores the discovery range) is
    overridden and said."""
    env = {}
    demo.force_local_discovery(env)
    prof = env['FASTRTPS_DEFAULT_PROFILES_FILE']
    again = dict(env)
    assert demo.force_local_discovery(again) == [] and again == env
    other = str(tmp_path / 'other_profile.xml')      # (a file of the test's: review-C, 2)
    Path(other).write_text(demo.LOCAL_PROFILE_XML.replace('127.0.0.1', '0.0.0.0'))
    env = {'FASTRTPS_DEFAULT_PROFILES_FILE': other, 'RMW_IMPLEMENTATION': 'rmw_zenoh_cpp'}
    said = demo.force_local_discovery(env)
    assert f'FASTRTPS_DEFAULT_PROFILES_FILE={other}' in said
    assert 'RMW_IMPLEMENTATION=rmw_zenoh_cpp' in said
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] not in (other, prof)
    assert _forced(env) == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}


def test_isolated_names_the_same_loopback_profile_and_middleware():
    """scripts/isolated points both profile variables at scripts/dds_localhost.xml, the text
    of demo.LOCAL_PROFILE_XML (which the tools then keep: no note), forces the middleware and
    unsets ROS2_EASY_MODE (review-B F4, F5, F7)."""
    xml = ISOLATED.parent / 'dds_localhost.xml'
    assert xml.read_text() == demo.LOCAL_PROFILE_XML
    r = subprocess.run([str(ISOLATED), 'sh', '-c', 'echo "$FASTRTPS_DEFAULT_PROFILES_FILE '
                        '$FASTDDS_DEFAULT_PROFILES_FILE $RMW_IMPLEMENTATION [$ROS2_EASY_MODE]"'],
                       capture_output=True, text=True,
                       env={**os.environ, 'ROS2_EASY_MODE': '10.9.9.9',
                            'RMW_IMPLEMENTATION': 'rmw_zenoh_cpp'})
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [str(xml.resolve())] * 2 + ['rmw_fastrtps_cpp', '[]'], r.stdout
    assert 'ROS2_EASY_MODE' in r.stderr and 'rmw_zenoh_cpp' in r.stderr
    env = {'FASTRTPS_DEFAULT_PROFILES_FILE': str(xml.resolve()), 'RMW_IMPLEMENTATION': demo.RMW}
    assert demo.force_local_discovery(env) == []
    assert env['FASTDDS_DEFAULT_PROFILES_FILE'] == str(xml.resolve())


def test_a_symlinked_isolated_finds_its_profile_and_a_symlinked_profile_is_not_taken(tmp_path):
    """Review-C 1 and 6: scripts/isolated started through a symlink looked for the profile
    beside the link and, not finding it, ran without one, silently; a profile named through a
    symlink is not taken for the tools' own (it is checked and read on one descriptor)."""
    link = tmp_path / 'isolated'
    link.symlink_to(ISOLATED)
    r = subprocess.run([str(link), 'sh', '-c', 'echo "$FASTRTPS_DEFAULT_PROFILES_FILE"'],
                       capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == str(
        ISOLATED.resolve().parent / 'dds_localhost.xml'), (r.stdout, r.stderr)
    real = tmp_path / 'real.xml'
    real.write_text(demo.LOCAL_PROFILE_XML)
    (tmp_path / 'via_link.xml').symlink_to(real)
    assert demo._is_local_profile(str(real))
    assert not demo._is_local_profile(str(tmp_path / 'via_link.xml'))
    assert not demo._is_local_profile('real.xml')                       # relative
    env = {'FASTRTPS_DEFAULT_PROFILES_FILE': str(tmp_path / 'via_link.xml')}
    assert any(x.startswith('FASTRTPS_DEFAULT_PROFILES_FILE=')
               for x in demo.force_local_discovery(env))
    assert demo._is_local_profile(env['FASTRTPS_DEFAULT_PROFILES_FILE'])


def _udp_binds(pid: int) -> list[tuple[str, int]]:
    """The (address, port) of every IPv4 UDP socket of process ``pid`` (/proc/net/udp)."""
    inodes = set()
    for fd in Path(f'/proc/{pid}/fd').iterdir():
        try:
            link = os.readlink(fd)
        except OSError:
            continue
        if link.startswith('socket:['):
            inodes.add(link[8:-1])
    out = []
    for line in Path(f'/proc/{pid}/net/udp').read_text().splitlines()[1:]:
        f = line.split()
        if f[9] in inodes:
            addr, port = f[1].split(':')
            ip = '.'.join(str(int(addr[i:i + 2], 16)) for i in (6, 4, 2, 0))
            out.append((ip, int(port, 16)))
    return out


@pytest.mark.integration
def test_the_tools_participants_listen_on_loopback_only():
    """Review-B F4: with LOCALHOST discovery alone a participant's receive sockets were bound
    to 0.0.0.0 (a remote participant unicasting to this host was answered where no private
    network namespace is). Under the tools' profile every socket that Fast DDS binds to a
    port of its own (the RTPS ports, 7400 + 250 d + ...) is bound to 127.0.0.1; what is left on
    0.0.0.0 has a port the kernel gave it from the ephemeral range (a send socket)."""
    env = dict(os.environ)
    demo.force_local_discovery(env)
    env['ROS_DOMAIN_ID'] = str(60 + os.getpid() % 30)
    code = ('import rclpy, sys, time\nrclpy.init()\nn = rclpy.create_node("bind_probe")\n'
            'print("ready", flush=True)\nsys.stdin.readline()\n')
    p = subprocess.Popen([sys.executable, '-c', code], env=env, stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == 'ready'
        time.sleep(0.5)
        binds = _udp_binds(p.pid)
    finally:
        p.communicate('\n', timeout=20)
    lo, hi = (int(x) for x in Path('/proc/sys/net/ipv4/ip_local_port_range').read_text().split())
    d = int(env['ROS_DOMAIN_ID'])
    rtps = [b for b in binds if 7400 + 250 * d <= b[1] < 7400 + 250 * (d + 1)]
    assert rtps and all(ip == '127.0.0.1' for ip, _ in rtps), binds
    assert all(ip == '127.0.0.1' or lo <= port <= hi for ip, port in binds), binds
