"""`make bench`: real-time loop latency, jitter, missed ticks, memory; batch speed.

For each servo rate (default 50, 100 and 200 Hz):
  * floor: a bare two-process rclpy echo (ping EncoderState -> pong VelocityCommand), the same
    two hops and message types as the loop, measured in the same run;
  * loop: all six nodes (plant, controller, trajectory, wind, rf_sensor conscan, tlc_lookup) as
    separate processes in real time (default 10 minutes per rate); latency = encoder published
    -> its velocity command received by the plant (measured in the plant), tick jitter, missed
    ticks (encoder samples not answered before the next tick), CPU and peak memory (VmHWM) per
    node.
Then the lock-step speed of the six-node loop (sim seconds per wall second), the batch speed of
the 34-m two-axis loop (plant at 1 kHz internal rate + PI controller, the objects the nodes
step) in simulated seconds per wall second on one core, the controller tick costs, and the gain
recompute after a weight change through the parameter path (`--recompute-only`: that alone).

`--soak S` (`make soak`): one 50 Hz six-node real-time run of S seconds (default 3600) sampling
every node's resident memory each minute: memory growth per node (last sample over the sample
at 5 minutes; aim < 5 %) and missed ticks; artifacts/soak.json and soak.md.

Each loop run has a machine probe beside it (:func:`machine_probe`: one SCHED_FIFO-99 process per
CPU sleeping 1 ms) and reports which missed ticks fall inside a stall of the machine itself;
`--probe S` (`make probe`) runs only the probes, no node.

Results: printed, and written to artifacts/bench.json and artifacts/bench.md (copy into
BENCHMARKS.md with the machine description).
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from antenna_pointing.demo import DRIVE_EFFECTS, keep_ros_local

NODES = ('velocity_loop_plant', 'position_controller', 'trajectory_predict', 'wind_disturbance',
         'rf_sensor', 'tlc_lookup')
SHORT = {'velocity_loop_plant': 'plant', 'position_controller': 'controller',
         'trajectory_predict': 'trajectory', 'wind_disturbance': 'wind', 'rf_sensor': 'rf',
         'tlc_lookup': 'tlc'}


def _percentiles(xs):
    xs = sorted(xs)
    if not xs:
        return {}
    pick = lambda q: xs[min(len(xs) - 1, int(q * (len(xs) - 1) + 0.5))]  # noqa: E731
    return {'p50_ms': 1e3 * pick(0.5), 'p99_ms': 1e3 * pick(0.99), 'max_ms': 1e3 * xs[-1],
            'n': len(xs)}


def make_executor(context=None):
    """The nodes' executor (`nodes.common.make_executor`), imported only where ROS is used."""
    from antenna_pointing.nodes.common import make_executor as _make
    return _make(context)


def spin_until(executor, stop=lambda: False, context=None) -> None:
    """`nodes.common.spin_until`, imported only where ROS is used."""
    from antenna_pointing.nodes.common import spin_until as _spin
    _spin(executor, stop, context)


# -- echo floor ----------------------------------------------------------------------------
def echo_server() -> int:
    import rclpy
    from antenna_interfaces.msg import EncoderState, VelocityCommand
    rclpy.init()
    node = rclpy.create_node('bench_echo_server')
    pub = node.create_publisher(VelocityCommand, 'bench_pong', 10)

    def cb(m):
        out = VelocityCommand()
        out.header.stamp = node.get_clock().now().to_msg()
        out.encoder_stamp = m.header.stamp
        pub.publish(out)
    node.create_subscription(EncoderState, 'bench_ping', cb, 10)
    ex = make_executor()             # the nodes' executor: the floor is theirs
    ex.add_node(node)
    try:
        spin_until(ex)
    except KeyboardInterrupt:
        pass
    rclpy.try_shutdown()
    return 0


def echo_client(rate_hz: float, duration_s: float) -> int:
    import rclpy
    from antenna_interfaces.msg import EncoderState, VelocityCommand
    rclpy.init()
    node = rclpy.create_node('bench_echo_client')
    pub = node.create_publisher(EncoderState, 'bench_ping', 10)
    lat, jitter = [], []
    state = {'last': None, 'sent': 0, 'answered': set(), 'started': None}

    def on_pong(m):
        now = node.get_clock().now().nanoseconds
        sent = m.encoder_stamp.sec * 10**9 + m.encoder_stamp.nanosec
        lat.append((now - sent) * 1e-9)
        state['answered'].add(sent)

    node.create_subscription(VelocityCommand, 'bench_pong', on_pong, 10)
    ex = make_executor()
    ex.add_node(node)
    sent_stamps = []

    def tick():
        now = node.get_clock().now()
        if state['last'] is not None:
            jitter.append(abs((now.nanoseconds - state['last']) * 1e-9 - 1.0 / rate_hz))
        state['last'] = now.nanoseconds
        m = EncoderState()
        m.header.stamp = now.to_msg()
        pub.publish(m)
        sent_stamps.append(now.nanoseconds)
    # wait for the server
    t0 = time.monotonic()
    while pub.get_subscription_count() == 0 and time.monotonic() - t0 < 20:
        ex.spin_once(timeout_sec=0.05)
    time.sleep(0.5)
    node.create_timer(1.0 / rate_hz, tick)
    end = time.monotonic() + duration_s
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
    t_end = time.monotonic() + 0.5
    while time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.01)
    missed = sum(1 for s in sent_stamps[:-1] if s not in state['answered'])
    print(json.dumps({'latency': _percentiles(lat), 'jitter': _percentiles(jitter),
                      'sent': len(sent_stamps), 'missed': missed}))
    rclpy.try_shutdown()
    return 0


def run_echo(rate_hz: float, duration_s: float, env) -> dict:
    srv = subprocess.Popen([sys.executable, '-m', 'antenna_pointing.bench', '_echo_server'],
                           env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out = subprocess.run([sys.executable, '-m', 'antenna_pointing.bench', '_echo_client',
                              str(rate_hz), str(duration_s)], env=env, capture_output=True,
                             text=True, timeout=duration_s + 60)
    finally:
        srv.send_signal(signal.SIGINT)
        try:
            srv.wait(10)
        except subprocess.TimeoutExpired:
            srv.kill()
    line = [ln for ln in out.stdout.splitlines() if ln.startswith('{')]
    if not line:
        raise RuntimeError(f'echo client failed: {out.stderr[-2000:]}')
    return json.loads(line[-1])


# -- machine probe -------------------------------------------------------------------------
PROBE_PERIOD_S = 0.001
PROBE_STALL_S = 0.005
PR_SET_PDEATHSIG = 1                  # <linux/prctl.h>


def probe_late_min_s(period_s: float | None = None) -> float:
    """The lateness from which a probe records a wake-up: PROBE_STALL_S, or less for a servo
    period of `period_s` so that every gap of one servo period or more is recorded. At 200 Hz
    (5 ms) a 5-ms lateness is a 6-ms gap, and the 5-6 ms gaps, a whole period, went unseen by
    `stalls_period` and the missed-in-stall count (audit helper-116). At least one probe period
    (a 2-ms gap), so that a very fast loop does not record every wake-up."""
    if period_s is None or not math.isfinite(period_s):
        return PROBE_STALL_S
    return max(PROBE_PERIOD_S, min(PROBE_STALL_S, period_s - PROBE_PERIOD_S))


def die_with_parent() -> None:
    """Have the kernel SIGKILL this process when its parent ends (Linux prctl
    PR_SET_PDEATHSIG): a bench ended by SIGKILL cannot stop its FIFO-99 probes (audit
    helper-116). Elsewhere nothing; :func:`probe_gaps` also checks its parent."""
    if not sys.platform.startswith('linux'):
        return
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(ctypes.c_int(PR_SET_PDEATHSIG), ctypes.c_ulong(signal.SIGKILL),
                   ctypes.c_ulong(0), ctypes.c_ulong(0), ctypes.c_ulong(0))
    except (OSError, AttributeError):
        pass


def probe_gaps(duration_s: float, late_min_s: float = PROBE_STALL_S,
               parent_pid: int | None = None, mono=time.monotonic, wall=time.time,
               sleep=time.sleep, getppid=os.getppid):
    """The probe's loop: PROBE_PERIOD_S sleeps for `duration_s`; returns ([wall start s, gap s]
    of the wake-ups `late_min_s` or more late, worst lateness s, whether it ran to its end).
    It ends early, within about 0.3 s, when its parent is no longer `parent_pid` (the bench
    is gone: a probe reparented to init ran on at FIFO 99 for its whole duration, audit
    helper-116)."""
    stalls = []
    worst = 0.0
    last = mono()
    end = last + duration_s
    k = 0
    while last < end:
        sleep(PROBE_PERIOD_S)
        now = mono()
        late = now - last - PROBE_PERIOD_S
        if late > worst:
            worst = late
        if late >= late_min_s and len(stalls) < 100000:
            stalls.append([wall() - (now - last), now - last])
        last = now
        k += 1
        if parent_pid is not None and not k % 256 and getppid() != parent_pid:
            return stalls, worst, False
    return stalls, worst, True


def machine_probe(cpu: int, duration_s: float, late_min_s: float = PROBE_STALL_S,
                  parent_pid: int | None = None) -> int:
    """A cyclictest-like probe: one process pinned to `cpu` at SCHED_FIFO 99 (above every node)
    sleeping PROBE_PERIOD_S; prints the wake-ups that came `late_min_s` (PROBE_STALL_S, less
    at a short servo period: :func:`probe_late_min_s`) or more late as [wall start s, gap s].
    Nothing in this VM can hold a FIFO-99 task off its CPU for milliseconds, so such a gap is
    the machine's (the hypervisor ran something else). It dies with its parent, `parent_pid`
    (:func:`die_with_parent`, :func:`probe_gaps`)."""
    import gc
    die_with_parent()
    if parent_pid is not None and os.getppid() != parent_pid:
        return 1                      # the bench ended before the prctl took hold
    try:
        os.sched_setaffinity(0, {cpu})
    except OSError:
        pass
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(99))
        sched = 'SCHED_FIFO 99'
    except OSError as e:
        sched = f'normal ({e.strerror})'
    gc.collect()
    gc.freeze()
    stalls, worst, whole = probe_gaps(duration_s, late_min_s, parent_pid)
    if not whole:
        return 1                      # nobody to report to
    print(json.dumps({'cpu': cpu, 'scheduling': sched, 'max_late_ms': 1e3 * worst,
                      'stall_late_ms': 1e3 * late_min_s, 'stalls': stalls}))
    return 0


def start_probes(duration_s: float, env, period_s: float | None = None) -> list:
    """One :func:`machine_probe` per CPU of this process, for `duration_s`, recording every gap
    of one servo period `period_s` or more (:func:`probe_late_min_s`). Stop them with
    :func:`kill_probes` (or :func:`probes_killed_on_error`) if they are not collected."""
    # their PR_SET_PDEATHSIG follows the thread that starts them: started from a worker
    # thread they were killed when it ended, with the bench alive (review helper-120)
    if threading.current_thread() is not threading.main_thread():
        raise RuntimeError('start_probes: call it from the main thread (the probes die with '
                           'the thread that starts them)')
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else [0]
    late = probe_late_min_s(period_s)
    procs = []
    try:
        for c in cpus:
            procs.append(subprocess.Popen(
                [sys.executable, '-m', 'antenna_pointing.bench', '_probe', str(c),
                 repr(float(duration_s)), repr(late), str(os.getpid())], env=env,
                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True))
    except BaseException:
        kill_probes(procs)
        raise
    return procs


def kill_probes(procs) -> None:
    """SIGKILL the probes still running (they are FIFO 99; their output is not wanted)."""
    for p in procs:
        if p.poll() is None:
            p.kill()
    for p in procs:
        try:
            p.communicate(timeout=5)
        except (subprocess.TimeoutExpired, OSError, ValueError):
            pass


@contextlib.contextmanager
def probes_killed_on_error(procs):
    """The machine probes `procs` (a list, which may be filled inside) killed when the run ends
    early: an exception, Ctrl-C, or SIGTERM / SIGHUP (:func:`install_signal_handlers`). They
    outlived a bench stopped by `make`'s SIGTERM, pinned one per CPU at FIFO 99 for their
    whole duration (audit helper-116)."""
    try:
        yield procs
    except BaseException:
        kill_probes(procs)
        raise


def collect_probes(procs, duration_s: float = 0.0) -> list[dict]:
    """The probes' results: each prints its JSON when its `duration_s` run ends (a probe
    still running 30 s after that is killed). Collected right after the start (`--probe`)
    they were killed at 30 s, and a 300-s `make probe` reported nothing."""
    out = []
    deadline = time.monotonic() + duration_s + 30.0
    for p in procs:
        try:
            text, _ = p.communicate(timeout=max(1.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            text, _ = p.communicate()
        lines = [ln for ln in (text or '').splitlines() if ln.startswith('{')]
        if lines:
            out.append(json.loads(lines[-1]))
    return out


def _stalls_5ms(p: dict) -> int:
    """A probe's wake-ups PROBE_STALL_S or more late (it may have recorded smaller ones)."""
    return sum(1 for _, g in p['stalls'] if g - PROBE_PERIOD_S >= PROBE_STALL_S - 1e-9)


def missed_tick_times(log: Path, since_wall_s: float) -> list[tuple[float, float]]:
    """(wall time s, answer awaited ms) of the plant's `missed tick` warnings after `since`."""
    import re
    pat = re.compile(r'\[(\d+\.\d+)\] \[velocity_loop_plant\]: missed tick \d+: no answer to '
                     r'the encoder sample of ([\d.]+) ms ago')
    out = []
    try:
        for m in pat.finditer(log.read_text(errors='replace')):
            t = float(m.group(1))
            if t >= since_wall_s:
                out.append((t, float(m.group(2))))
    except OSError:
        pass
    return out


def stall_summary(probes: list[dict], misses: list[tuple[float, float]],
                  period_s: float) -> dict:
    """Machine stalls seen by the probes beside the plant's missed ticks: how many misses fall
    in a stall of any CPU. A miss at tick time t awaited the sample of `waited` before; it is the
    stall's when a stall overlaps [t - waited - period, t]: the awaited window itself, or the
    tick before it, which a stall made late so that the on-grid tick followed it closely (the
    `1.6 ms ago` misses)."""
    stalls = [(s0, s0 + g) for p in probes for s0, g in p['stalls']]
    in_stall = sum(1 for t, waited_ms in misses
                   if any(a < t and b > t - 1e-3 * waited_ms - period_s for a, b in stalls))
    return {'probes': [{'cpu': p['cpu'], 'scheduling': p['scheduling'],
                        'max_late_ms': p['max_late_ms'],
                        'stalls_5ms': _stalls_5ms(p),
                        'stalls_period': sum(1 for _, g in p['stalls'] if g >= period_s)}
                       for p in probes],
            'missed_logged': len(misses), 'missed_in_machine_stall': in_stall,
            'missed_ticks_wall_s': [[t, w] for t, w in misses],
            'stalls_over_period_wall_s': sorted([[p['cpu'], s0, g] for p in probes
                                                 for s0, g in p['stalls'] if g >= period_s],
                                                key=lambda x: x[1])}


# -- real-time loop ------------------------------------------------------------------------
def _proc_stats(pid: int) -> dict:
    st = {}
    try:
        for ln in Path(f'/proc/{pid}/status').read_text().splitlines():
            if ln.startswith(('VmHWM', 'VmRSS')):
                k, v = ln.split(':')
                st[k] = int(v.split()[0]) / 1024.0      # MiB (the kB of /proc are KiB)
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        ticks = os.sysconf('SC_CLK_TCK')
        st['cpu_s'] = (int(fields[11]) + int(fields[12])) / ticks
    except (OSError, IndexError, ValueError):
        pass
    return st


#: `--scheduling station`: the servo pair (plant, controller) SCHED_FIFO, the auxiliary nodes
#: niced, as a station computer would run them (README "Real time"); `normal`: all at nice 0.
STATION_PRIORITY = 50
AUX_NICE = 5
SERVO_PAIR = ('velocity_loop_plant', 'position_controller')


def station_overrides(nodes) -> dict[str, list[str]]:
    """`-p` arguments of station scheduling for `nodes` (bench and demo)."""
    return {n: ['-p', f'realtime_priority:={STATION_PRIORITY}'] if n in SERVO_PAIR
            else ['-p', f'nice:={AUX_NICE}'] for n in nodes}


def cpu_times() -> dict:
    """Machine-wide CPU steal time (s) from /proc/stat: time the hypervisor gave this VM's CPUs
    to someone else (a busy host, not this loop)."""
    try:
        f = [int(x) for x in Path('/proc/stat').read_text().splitlines()[0].split()[1:]]
    except (OSError, ValueError, IndexError):
        return {}
    return {'steal_s': (f[7] if len(f) > 7 else 0) / os.sysconf('SC_CLK_TCK')}


def servo_rate_reason(rate_hz: float) -> str | None:
    """Why the nodes, at their defaults, refuse the servo rate ``rate_hz``, else None: the
    plant's servo_rate_hz range, its whole internal steps per tick (internal_rate_hz), its
    command timeout and the controller's encoder timeout (1.25 servo periods at least)."""
    from antenna_pointing.nodes import position_controller as pc
    from antenna_pointing.nodes import velocity_loop_plant as vlp
    plant = {s.name: s.default for s in vlp.ALL_PARAMS}
    spec = next(s for s in vlp.ALL_PARAMS if s.name == 'servo_rate_hz')
    if not spec.min <= rate_hz <= spec.max:
        return f'the plant takes servo_rate_hz {spec.min:g}-{spec.max:g} Hz'
    steps = plant['internal_rate_hz'] / rate_hz
    if abs(steps - round(steps)) > 1e-9 * steps:
        return (f'not a whole divisor of the plant\'s internal_rate_hz '
                f'{plant["internal_rate_hz"]:g}')
    reason = vlp.command_timeout_reason({**plant, 'servo_rate_hz': rate_hz})
    if reason:
        return reason
    timeout = next(s.default for s in pc.NODE_PARAMS if s.name == 'encoder_timeout_s')
    if timeout < 1.25 / rate_hz:
        return (f'the controller\'s encoder_timeout_s {timeout:g} s is shorter than 1.25 servo '
                'periods')
    return None


def node_args(rate_hz: float, lockstep: bool = False,
              scheduling: str = 'station') -> dict[str, list[str]]:
    """`--ros-args` of the six nodes at `rate_hz` (every node at the servo rate)."""
    rate = repr(float(rate_hz))      # (not rounded: 0.04 went out as 0.0)
    p = lambda **kw: [x for k, v in kw.items() for x in ('-p', f'{k}:={v}')]  # noqa: E731
    args = {
        'velocity_loop_plant': p(servo_rate_hz=rate, model='dsn34m', track_enabled='true'),
        'position_controller': p(servo_rate_hz=rate),
        'trajectory_predict': p(publish_rate_hz=rate, profile='sine', sine_az_amplitude_deg=2.0,
                                sine_period_s=120.0),
        'wind_disturbance': p(output_rate_hz=rate, mean_speed_kmh=16.0),
        'rf_sensor': p(servo_rate_hz=rate, mode='conscan', closed_loop='true',
                       scan_period_s=20.0),
        'tlc_lookup': [],
    }
    if scheduling == 'station':
        for n, extra in station_overrides(args).items():
            args[n] += extra
    if lockstep:
        for n in args:
            args[n] += p(lockstep='true')
        args['velocity_loop_plant'] += p(lockstep_wait_for='velocity_command,wind_disturbance')
        args['position_controller'] += p(lockstep_wait_for='pointing_command,rf_sensor,'
                                                           'tlc_lookup,wind_disturbance')
        args['rf_sensor'] += p(lockstep_wait_for='pointing_command,tlc_lookup')
    return args


def start_nodes(args, env, log_dir: Path, tag: str, order=NODES) -> dict:
    procs = {}
    # a SIGTERM (KeyboardInterrupt) between two starts stops the ones already started: the
    # caller's nodes_stopped_on_error has no `procs` yet (audit helper-116)
    with nodes_stopped_on_error(procs):
        for n in order:
            with open(log_dir / f'bench_{n}_{tag}.log', 'wb') as log:
                procs[n] = subprocess.Popen([sys.executable, '-m', f'antenna_pointing.nodes.{n}',
                                             '--ros-args'] + args[n], env=env, stdout=log,
                                            stderr=subprocess.STDOUT)
    return procs


def stop_nodes(procs) -> dict:
    for p in procs.values():
        p.send_signal(signal.SIGINT)
    codes = {}
    for n, p in procs.items():
        try:
            codes[n] = p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            codes[n] = p.wait(5)
    return codes


@contextlib.contextmanager
def nodes_stopped_on_error(procs):
    """The bench's nodes stopped when a run ends early (an exception, Ctrl-C, SIGTERM): a
    plant that failed to start raised out of the run and left the other five running for
    good, the servo pair at SCHED_FIFO 50 (audit helper-72)."""
    try:
        yield
    except BaseException:
        stop_nodes(procs)
        raise


def _interrupt(signum, frame):
    """SIGTERM / SIGHUP: end the bench as Ctrl-C does (its nodes stopped, its probes killed)."""
    raise KeyboardInterrupt


def install_signal_handlers() -> None:
    """SIGTERM and SIGHUP (`make` passes SIGTERM on, `timeout`, a closed terminal) end the bench
    as Ctrl-C does: a KeyboardInterrupt in the main thread, which stops the nodes
    (:func:`nodes_stopped_on_error`, SIGINT) and kills the probes
    (:func:`probes_killed_on_error`)."""
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _interrupt)


def diag_count(diag: dict, key: str) -> int | None:
    """A node's count ``key`` from its /diagnostics values, None when it did not report it."""
    try:
        return int(diag[key])
    except (KeyError, TypeError, ValueError):
        return None


def brake_events_of(plant_diag: dict) -> int | None:
    """The plant's `brake_events` (/diagnostics), None when it did not report them."""
    return diag_count(plant_diag, 'brake_events')


def encoder_losses_of(controller_diag: dict) -> int | None:
    """The controller's `encoder_losses` (/diagnostics), None when it did not report them."""
    return diag_count(controller_diag, 'encoder_losses')


def run_loop(rate_hz: float, duration_s: float, env, log_dir: Path,
             samples: list | None = None, scheduling: str = 'station') -> dict:
    """The six-node loop in real time; `samples`: append (t, {node: VmRSS MiB}) each minute.

    The plant's statistics are reset (`~/reset_statistics`) once the loop tracks, so start-up
    (imports, the controller's first design) is not in the figures."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from std_srvs.srv import Trigger
    from antenna_interfaces.msg import ServoState
    tag = f'{int(rate_hz)}_{scheduling}'
    procs = start_nodes(node_args(rate_hz, scheduling=scheduling), env, log_dir, tag)
    probes: list = []                # killed on any early end (audit helper-116)
    with nodes_stopped_on_error(procs), probes_killed_on_error(probes):   # probes first
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        node = rclpy.create_node('bench_monitor', context=ctx)
        diag, modes = {}, []
        node.create_subscription(DiagnosticArray, '/diagnostics', lambda a: diag.update(
            {s.name: {kv.key: kv.value for kv in s.values} for s in a.status}), 50)
        node.create_subscription(ServoState, '/servo_state', lambda m: modes.append(m.mode), 100)
        ex = make_executor(context=ctx)
        ex.add_node(node)
        stop = threading.Event()
        th = threading.Thread(target=spin_until, args=(ex, stop.is_set, ctx), daemon=True)
        th.start()
        t0 = time.monotonic()
        while not (modes and modes[-1] == 'TRACK') and time.monotonic() - t0 < 60:
            time.sleep(0.1)
        tracked = bool(modes) and modes[-1] == 'TRACK'
        time.sleep(2.0)
        # the brake count below needs the plant's first /diagnostics (at 1 Hz: in the first
        # run it had not always come by now, and the run's brake events read n/a)
        t_diag = time.monotonic()
        while ((brake_events_of(diag.get('velocity_loop_plant', {})) is None
                or encoder_losses_of(diag.get('position_controller', {})) is None)
               and time.monotonic() - t_diag < 5.0):   # (and the controller's: review-D 3)
            time.sleep(0.05)
        reset = node.create_client(Trigger, '/velocity_loop_plant/reset_statistics')
        if not reset.wait_for_service(timeout_sec=10.0):
            raise RuntimeError('the plant offers no ~/reset_statistics')
        fut = reset.call_async(Trigger.Request())
        t_wait = time.monotonic()
        while not fut.done() and time.monotonic() - t_wait < 10.0:
            time.sleep(0.01)
        if not (fut.done() and fut.result().success):
            raise RuntimeError('statistics reset failed')
        # the plant's brake events are not reset with its statistics: counted from its last
        # report before the reset (up to a second before it, so a brake there counts too)
        brake0 = brake_events_of(diag.get('velocity_loop_plant', {}))
        # the controller's encoder-watchdog zero commands (no encoder sample within its
        # encoder_timeout_s) answer no sample and keep the plant from braking, so the plant
        # counts neither a miss nor a brake for them (audit helper-188, 1): its encoder losses
        # over the window say so
        losses0 = encoder_losses_of(diag.get('position_controller', {}))
        cpu0 = {n: _proc_stats(p.pid).get('cpu_s', 0.0) for n, p in procs.items()}
        machine0 = cpu_times()
        wall_run = time.time()
        probes += start_probes(duration_s + 1.2, env, period_s=1.0 / rate_hz)
        t_run = time.monotonic()
        while time.monotonic() - t_run < duration_s:
            if samples is not None:
                samples.append((time.monotonic() - t_run,
                                {n: _proc_stats(p.pid).get('VmRSS', float('nan'))
                                 for n, p in procs.items()}))
            time.sleep(min(60.0, max(0.0, duration_s - (time.monotonic() - t_run))))
        time.sleep(1.2)   # one more diagnostics period
        if samples is not None:         # the end itself (the loop's last was at t - 60 s:
            samples.append((time.monotonic() - t_run,       # audit helper-188, 3)
                            {n: _proc_stats(p.pid).get('VmRSS', float('nan'))
                             for n, p in procs.items()}))
        plant = dict(diag.get('velocity_loop_plant', {}))
        controller = dict(diag.get('position_controller', {}))
        machine1 = cpu_times()
        steal_pct = (100.0 * (machine1['steal_s'] - machine0['steal_s'])
                     / ((duration_s + 1.2) * (os.cpu_count() or 1))) if machine0 else float('nan')
        sched = {n: diag.get(n, {}).get('scheduling', '?') for n in procs}
        gc_keys = ('gc_collections', 'gc_max_pause_ms', 'gc_pauses_over_5ms')
        gc_pauses = {n: {k: diag.get(n, {}).get(k, '?') for k in gc_keys} for n in procs}
        stats = {n: _proc_stats(p.pid) for n, p in procs.items()}
        for n in procs:
            stats[n]['cpu_pct'] = (100.0 * (stats[n].get('cpu_s', 0.0) - cpu0[n])
                                   / (duration_s + 1.2))
        # a node that exited during the run: its figures are not of a loop (a dead controller
        # leaves a braking plant, which counts no missed ticks; audit helper-72)
        died = sorted(n for n, p in procs.items() if p.poll() is not None)
        codes = stop_nodes(procs)
        probed = collect_probes(probes)
    stalls = stall_summary(probed,
                           missed_tick_times(log_dir / f'bench_velocity_loop_plant_{tag}.log',
                                             wall_run), 1.0 / rate_hz)
    brake1 = brake_events_of(plant)
    losses1 = encoder_losses_of(controller)
    stop.set()
    th.join(2)
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    f = lambda d, k: float(d.get(k, 'nan'))  # noqa: E731
    return {
        'rate_hz': rate_hz, 'duration_s': duration_s,
        'latency': {'p50_ms': f(plant, 'latency_p50_ms'), 'p99_ms': f(plant, 'latency_p99_ms'),
                    'max_ms': f(plant, 'latency_max_ms')},
        'tick_jitter': {'p50_ms': f(plant, 'tick_jitter_p50_ms'),
                        'p99_ms': f(plant, 'tick_jitter_p99_ms'),
                        'max_ms': f(plant, 'tick_jitter_max_ms')},
        'missed_ticks': int(plant.get('missed_ticks', -1)),
        'ticks': int(plant.get('statistics_ticks', 0)),
        'brake_events': None if brake0 is None or brake1 is None else brake1 - brake0,
        'encoder_losses': None if losses0 is None or losses1 is None else losses1 - losses0,
        'commands_taken_at_tick': int(plant.get('commands_taken_at_tick', -1)),
        'machine_stalls': stalls,
        'scheduling': scheduling, 'node_scheduling': sched, 'gc_pauses': gc_pauses,
        'steal_pct': steal_pct,
        'nodes': stats, 'exit_codes': codes,
        'reached_track': tracked, 'nodes_died': died,
    }


def run_lockstep(sim_s: float, env, log_dir: Path, rate_hz: float = 50.0) -> dict:
    """The six-node loop in lock-step for `sim_s` sim seconds: sim s per wall s, round trip."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    args = node_args(rate_hz, lockstep=True, scheduling='normal')   # every node is in the chain
    procs = start_nodes(args, env, log_dir, 'lockstep', order=NODES[1:])
    with nodes_stopped_on_error(procs):
        time.sleep(8.0)                          # the nodes up before the clock starts
        procs.update(start_nodes(args, env, log_dir, 'lockstep', order=NODES[:1]))
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        node = rclpy.create_node('bench_lockstep_monitor', context=ctx)
        diag = {}
        node.create_subscription(DiagnosticArray, '/diagnostics', lambda a: diag.update(
            {s.name: {kv.key: kv.value for kv in s.values} for s in a.status}), 50)
        ex = make_executor(context=ctx)
        ex.add_node(node)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 30.0 * sim_s:
            ex.spin_once(timeout_sec=0.1)
            d = diag.get('velocity_loop_plant', {})
            if float(d.get('sim_time_s', 0.0)) >= sim_s:
                break
        d = dict(diag.get('velocity_loop_plant', {}))
        codes = stop_nodes(procs)
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    f = lambda k: float(d.get(k, 'nan'))  # noqa: E731
    return {'rate_hz': rate_hz, 'sim_s': f('sim_time_s'),
            'x_real_time': f('sim_speed_x_real_time'),
            'round_trip_p50_ms': f('tick_round_trip_p50_ms'),
            'round_trip_p99_ms': f('tick_round_trip_p99_ms'),
            'resends': int(d.get('lockstep_resends', -1)), 'exit_codes': codes}


#: the soak's memory reference: the RSS sample at 5 minutes
SOAK_REF_S = 300.0


def soak(duration_s: float, env, out: Path, scheduling: str = 'station') -> dict:
    samples: list = []
    loop = run_loop(50.0, duration_s, env, out, samples=samples, scheduling=scheduling)
    # growth from the sample at 5 min (start-up allocations done) to the last; a soak with
    # no sample after the 5-min one has no growth to report (it read "+0.00 %")
    i_ref = next((i for i, (t, _) in enumerate(samples) if t >= SOAK_REF_S), None)
    growth = {}
    if i_ref is not None and i_ref < len(samples) - 1:
        ref, last = samples[i_ref][1], samples[-1][1]
        growth = {n: 100.0 * (last[n] - ref[n]) / ref[n] for n in NODES
                  if n in last and n in ref and ref[n] > 0}
    return {'duration_s': duration_s, 'loop': loop, 'rss_samples': samples,
            'memory_growth_pct': growth}


def servo_scheduling(lp: dict) -> str:
    """A run's scheduling as asked (`--scheduling`) and as the servo pair got it (their
    /diagnostics `scheduling`): bench.md said "station" for a run whose SCHED_FIFO had been
    refused (no root, CAP_SYS_NICE or rtprio limit: the nodes ran at normal priority), and that
    table is what BENCHMARKS.md copies (audit helper-116)."""
    import re
    asked = lp.get('scheduling', 'normal')
    got = lp.get('node_scheduling')
    if not got:
        return f'{asked} (the nodes\' scheduling not reported)'
    cell = lambda v: re.sub(r', \d+ threads$', '', str(v)).replace('|', '/')  # noqa: E731
    return f'{asked}: ' + ', '.join(f'{SHORT[n]} {cell(got.get(n, "?"))}' for n in SERVO_PAIR)


def brake_text(lp: dict) -> str:
    be = lp.get('brake_events')
    return 'n/a' if be is None else f'{be}'


def run_defects(lp: dict) -> list[str]:
    """Why a loop run is not a measurement of the loop (empty: it is one)."""
    bad = ([f'node(s) exited during the run: {", ".join(lp["nodes_died"])}']
           if lp.get('nodes_died') else [])
    if lp.get('reached_track') is False:
        bad.append('the loop never reached TRACK')
    got = lp.get('node_scheduling')
    if lp.get('scheduling') == 'station' and got:
        said = [str(got.get(n, '?')) for n in SERVO_PAIR]
        if '?' in said:     # (an unreported scheduling read as a refusal: review helper-120)
            bad.append(f'the servo pair\'s scheduling not reported ({servo_scheduling(lp)})')
        elif any(not x.startswith('SCHED_FIFO') for x in said):
            bad.append(f'SCHED_FIFO refused ({servo_scheduling(lp)})')
    # once no command has come for command_timeout_s the plant brakes and counts no missed
    # tick, so a controller or DDS outage longer than that reads as a handful of misses
    # (audit helper-116: 150 unanswered samples counted 9): its brake events say so
    if lp.get('brake_events'):
        bad.append(f'the plant braked {lp["brake_events"]} time(s) for want of velocity '
                   'commands (its missed ticks leave out the samples unanswered while braking)')
    if lp.get('encoder_losses'):
        bad.append(f'the controller lost the encoder {lp["encoder_losses"]} time(s) (its '
                   'watchdog zero commands answer no sample: the plant counts those samples '
                   'neither as missed nor as braked)')
    return bad


def soak_markdown(r: dict, machine: str) -> str:
    lp = r['loop']
    lines = [f'Machine: {machine}', '',
             f'Soak ({r["duration_s"]:g} s, 50 Hz, six nodes, real time, scheduling '
             f'{servo_scheduling(lp)}): missed ticks '
             f'{lp["missed_ticks"]} of {lp["ticks"]}; plant brake events {brake_text(lp)}; '
             f'loop latency p50 / p99 / max '
             f'{lp["latency"]["p50_ms"]:.3f} / {lp["latency"]["p99_ms"]:.3f} / '
             f'{lp["latency"]["max_ms"]:.3f} ms; CPU steal {lp.get("steal_pct", float("nan")):.1f} %.',
             '', stall_line(lp), '',
             '| node | RSS at 5 min (MiB) | RSS at end (MiB) | growth | peak (VmHWM, MiB) | CPU % |',
             '|---|---|---|---|---|---|']
    bad = run_defects(lp)
    if bad:
        lines[2:2] = [f'**The soak is not a measurement of the loop: {"; ".join(bad)}** (logs in '
                      'the output folder).', '']
    samples = r['rss_samples']
    ref = next((m for t, m in samples if t >= SOAK_REF_S), {})
    last = samples[-1][1] if samples else {}
    for n in NODES:
        st = lp['nodes'].get(n, {})
        g = r['memory_growth_pct'].get(n)
        growth = f'{g:+.2f} %' if g is not None else 'n/a (no sample after 5 min)'
        lines.append(f'| {n} | {ref.get(n, float("nan")):.1f} | {last.get(n, float("nan")):.1f} '
                     f'| {growth} '
                     f'| {st.get("VmHWM", float("nan")):.0f} | {st.get("cpu_pct", float("nan")):.1f} |')
    return '\n'.join(lines) + '\n'


# -- batch ---------------------------------------------------------------------------------
def batch_speed(sim_s: float = 120.0) -> dict:
    from antenna_pointing.core.controller import PositionController
    from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant
    from antenna_pointing.core.trajectory import Sine
    dt = 0.02
    plant = VelocityLoopPlant(PlantConfig(model='dsn34m', internal_rate_hz=1000.0))
    ctl = PositionController(dt, kp=0.6, ki=0.06, feedforward=True, cpp=True)
    traj = Sine(az_amplitude_deg=2.0, el_amplitude_deg=1.0, period_s=120.0)
    s = plant.step(0.0, 0.0, dt)
    n = int(sim_s / dt)
    t_wall = time.perf_counter()
    for k in range(n):
        c = traj.sample(k * dt)
        u_az, u_el, _ = ctl.step_sample(c, s.az_deg, s.el_deg)
        s = plant.step(u_az, u_el, dt)
    wall = time.perf_counter() - t_wall
    return {'simulated_s': sim_s, 'wall_s': wall, 'x_real_time': sim_s / wall,
            'internal_rate_hz': 1000.0}


def controller_costs(n_ticks: int = 20000) -> dict:
    """Per-tick cost (us, p50/p99) of the PI, LQG (14 states) and H-inf axis controllers, and the
    time to recompute gains after a weight change (Ch. 8-9)."""
    import numpy as np
    from antenna_pointing.core.controller import PIAxisController
    from antenna_pointing.core.hinf import HinfAxisController, design_hinf
    from antenna_pointing.core.lqg import LQGAxisController, design_lqg
    from antenna_pointing.core.model_prep import design_model_34m
    t = time.perf_counter()
    model = design_model_34m('az', 0.02)
    model_s = time.perf_counter() - t
    ctls = {'pi': PIAxisController(0.02, kp=0.6, ki=0.06, feedforward=True, cpp=True),
            'lqg': LQGAxisController(0.02, model, feedforward=True, cpp=True),
            'hinf': HinfAxisController(0.02, model, feedforward=True, cpp=True)}
    out = {'design_model_build_ms': 1e3 * model_s,
           'lqg_states': int(model.A.shape[0]) + 1}
    for name, c in ctls.items():
        dts = np.empty(n_ticks)
        y = 0.0
        for k in range(n_ticks):
            r = 0.01 * k * 0.02
            t0 = time.perf_counter()
            u, _ = c.step(r, 0.01, y)
            dts[k] = time.perf_counter() - t0
            y += u * 0.02
        out[f'{name}_tick_us_p50'] = float(1e6 * np.percentile(dts, 50))
        out[f'{name}_tick_us_p99'] = float(1e6 * np.percentile(dts, 99))
    for name, fn, kw in (('lqg', design_lqg, dict(q_i=3.0, q_p=20.0, q_f=(5.0,))),
                         ('hinf', design_hinf, dict(q_i=300.0, q_p=1000.0, q_f=(5.0,)))):
        reps = []
        for _ in range(5):
            t0 = time.perf_counter()
            fn(model, **kw)
            reps.append(time.perf_counter() - t0)
        out[f'{name}_recompute_ms_median'] = 1e3 * sorted(reps)[len(reps) // 2]
    out.update(schedule_costs())
    out.update(route_costs())
    return out


def schedule_costs(reps: int = 3) -> dict:
    """The AZ gain schedule of 30-deg bands (three designs, each checked at three elevations
    of the full elevation-dependent loop, core.schedule): the first design (its models and
    loops built) and a weight change after it (cached), ms, for the LQG and the H-inf; as the
    design worker makes them."""
    from antenna_pointing.core.switching import ElevationModels, design_az_schedule
    from antenna_pointing.nodes.position_controller import ALL_PARAMS
    values = {p.name: p.default for p in ALL_PARAMS}
    values['az_schedule_step_deg'] = 30.0
    em = ElevationModels('dsn34m', 0.02)
    out = {}
    for kind in ('lqg', 'hinf'):
        t0 = time.perf_counter()
        design_az_schedule(kind, values, em)
        out[f'{kind}_schedule_first_ms'] = 1e3 * (time.perf_counter() - t0)
        times = []
        for k in range(reps):
            v = dict(values, **{f'{kind}_q_p': values[f'{kind}_q_p'] * (1.1 + 0.1 * k)})
            t0 = time.perf_counter()
            design_az_schedule(kind, v, em)
            times.append(time.perf_counter() - t0)
        out[f'{kind}_schedule_change_ms_median'] = 1e3 * sorted(times)[len(times) // 2]
    return out


def route_costs(reps: int = 5) -> dict:
    """Sun-avoiding SLEW planning (trajectory_predict.slew_path_plan, in process): a 60-deg
    slew across the Sun routed over it, and a 500-deg azimuth slew (two passes of the Sun's
    azimuth); the median of ``reps``, ms."""
    import datetime as dt
    from antenna_pointing.core.targets import BodySource
    from antenna_pointing.nodes import trajectory_predict as tp
    v = {p.name: p.default for p in tp.ALL_PARAMS}
    v['sun_avoidance_deg'] = 5.0
    utc = dt.datetime(2026, 12, 23, 20, 0, 0)
    saz, sel = (float(x[0]) for x in BodySource('sun', tp.site_from(v), utc).position([0.0]))
    c = math.cos(math.radians(sel))
    out = {}
    for name, start, end in (('routed', (saz - 30.0 / c, sel), (saz + 30.0 / c, sel)),
                             ('long', (-250.0, sel + 3.0), (250.0, sel - 3.0))):
        times = []
        for _ in range(reps):
            t0 = time.perf_counter()
            try:
                plan = tp.slew_path_plan(v, utc, start, end)
            except ValueError:
                plan = None
            times.append(time.perf_counter() - t0)
        out[f'route_{name}_ms'] = 1e3 * sorted(times)[len(times) // 2]
        out[f'route_{name}_name'] = 'refused' if plan is None else plan.name
    # the move-off search's worst case (sun_clear_hold): from inside the zone, the Sun heading
    # for the antenna in a limit box, no slew to a clear point coming no closer than the
    # antenna is, so every candidate's slew is planned (the whole SUN_ROUTE_TRIES budget, each
    # with every route) for the relaxed choice, on a 12-h window (the review helper-163 F1
    # geometry; "nothing clear" planned 1 slew since review helper-152, F3)
    w = dict(v, site_lat_deg=0.0, site_lon_deg=0.0, sun_avoidance_deg=8.0,
             track_window_s=43200.0, az_wrap_min_deg=63.2, az_wrap_max_deg=120.2,
             el_min_deg=56.3, el_max_deg=90.0)
    utc = dt.datetime(2026, 3, 21, 10, 59, 0)
    held = tuple(float(x[0]) for x in
                 BodySource('sun', tp.site_from(w), utc).position([1379.0]))
    plan, slews = tp.slew_path_plan, [0]

    def counted(*a, **k):
        slews[0] += 1
        return plan(*a, **k)
    tp.slew_path_plan = counted
    try:
        t0 = time.perf_counter()
        tp.sun_clear_hold(w, utc, held, (0.0, 0.0), *held)
        out['sun_clear_hold_worst_ms'] = 1e3 * (time.perf_counter() - t0)
    finally:
        tp.slew_path_plan = plan
    out['sun_clear_hold_worst_slews'] = slews[0]
    return out


def route_line(c: dict) -> str:
    return (f'Sun-avoiding SLEW planning (in process): a 60-deg slew across the Sun '
            f'{c["route_routed_ms"]:.0f} ms ({c["route_routed_name"]}); a 500-deg azimuth slew '
            f'{c["route_long_ms"]:.0f} ms ({c["route_long_name"]}); the Sun move-off '
            f'search at its worst (from inside the zone, no slew to a clear point coming no '
            f'closer: the relaxed choice, 12-h window, '
            f'{c.get("sun_clear_hold_worst_slews", "?")} slews planned) '
            f'{c.get("sun_clear_hold_worst_ms", float("nan")):.0f} ms.')


def schedule_line(c: dict) -> str:
    return (f'AZ gain schedule (30-deg bands: three designs, each checked at three elevations of '
            f'the full loop; in process, as the design worker runs it): LQG first '
            f'{c["lqg_schedule_first_ms"]:.0f} ms (the AZ models of the three elevations '
            f'built), after a weight change {c["lqg_schedule_change_ms_median"]:.0f} ms; '
            f'H-inf {c["hinf_schedule_first_ms"]:.0f} / '
            f'{c["hinf_schedule_change_ms_median"]:.0f} ms.')


RECOMPUTE_STEPS = (('lqg', 'lqg_q_p', (20.0, 30.0)), ('hinf', 'hinf_q_p', (1000.0, 1100.0)))


def recompute_client(reps: int) -> int:
    """Subprocess mode `_recompute_client`: a weight change the way `ros2 param set` makes it.

    Against a running position_controller (plant and trajectory beside it), for each
    model-based type (switched to first): ``reps`` changes of its q_p, alternating between two
    values; per change the time from the SetParameters request to its answer (the node
    validates by designing, in its design worker, before it answers) and to the first
    /servo_state whose reported gains carry the new value (applied at the next tick), and the
    longest gap between /servo_state stamps around the change (the control path keeps
    ticking while the worker designs). Prints JSON."""
    import rclpy
    from antenna_interfaces.msg import ServoState
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    rclpy.init()
    node = rclpy.create_node('bench_recompute_client')
    seen = []                                     # (monotonic, stamp s, type, gains dict)

    def on_state(m):
        seen.append((time.monotonic(), m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec,
                     m.controller_type, dict(zip(m.gain_names, m.gain_values))))
    node.create_subscription(ServoState, '/servo_state', on_state, 100)
    client = node.create_client(SetParameters, '/position_controller/set_parameters')
    ex = make_executor()
    ex.add_node(node)

    def spin_until(pred, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.005)
            if pred():
                return True
        return False

    def set_param(name, value):
        req = SetParameters.Request()
        req.parameters = [Parameter(name, value=value).to_parameter_msg()]
        t0 = time.monotonic()
        fut = client.call_async(req)
        if not spin_until(fut.done, 30.0):
            raise TimeoutError(f'set {name}: no answer')
        ok = all(r.successful for r in fut.result().results)
        return t0, time.monotonic(), ok

    out = {}
    if not (spin_until(lambda: len(seen) > 50, 60.0) and client.wait_for_service(10.0)):
        print(json.dumps({'error': 'position_controller not running'}))
        return 1
    for kind, name, values in RECOMPUTE_STEPS:
        _, _, ok = set_param('controller_type', kind)
        if not (ok and spin_until(lambda: seen[-1][2] == kind, 10.0)):
            out[kind] = {'error': f'switch to {kind} refused or not applied'}
            continue
        spin_until(lambda: False, 1.0)
        answer, applied, gap = [], [], []
        for i in range(reps):
            v = values[i % 2 == 0]
            n0 = len(seen)
            t0, t_ans, ok = set_param(name, v)
            if not ok:
                out[kind] = {'error': f'{name} = {v} refused'}
                break
            got = spin_until(lambda: any(abs(g.get('q_p', math.nan) - v) < 1e-9
                                         for _, _, _, g in seen[n0:]), 10.0)
            if not got:
                out[kind] = {'error': f'{name} = {v} never reported'}
                break
            t_app = next(t for t, _, _, g in seen[n0:] if abs(g.get('q_p', math.nan) - v) < 1e-9)
            spin_until(lambda: False, 0.3)
            stamps = [st for t, st, _, _ in seen[n0 - 1:] if t <= t_app + 0.3]
            answer.append(1e3 * (t_ans - t0))
            applied.append(1e3 * (t_app - t0))
            gap.append(1e3 * max(b - a for a, b in zip(stamps, stamps[1:])))
        else:
            out[kind] = {'answer_ms': _percentiles([x / 1e3 for x in answer]),
                         'applied_ms': _percentiles([x / 1e3 for x in applied]),
                         'max_tick_gap_ms': max(gap), 'reps': reps}
    print(json.dumps(out))
    rclpy.try_shutdown()
    return 0


def recompute_via_ros(env, log_dir: Path, reps: int = 20) -> dict:
    """Plant, controller and trajectory at 50 Hz (normal scheduling) and
    :func:`recompute_client` against them."""
    args = node_args(50.0, scheduling='normal')
    procs = start_nodes(args, env, log_dir, 'recompute', order=NODES[:3])
    try:
        r = subprocess.run([sys.executable, '-m', 'antenna_pointing.bench', '_recompute_client',
                            str(reps)], env=env, capture_output=True, text=True, timeout=600)
    finally:
        codes = stop_nodes(procs)
    try:
        res = json.loads(r.stdout.strip().splitlines()[-1])
    except (IndexError, ValueError):
        res = {'error': f'client output: {r.stdout[-500:]} {r.stderr[-500:]}'}
    res['exit_codes'] = codes
    return res


def recompute_line(r: dict) -> str:
    parts = []
    for kind, label in (('lqg', 'LQG'), ('hinf', 'H-inf')):
        k = r.get(kind, {})
        if 'answer_ms' not in k:
            parts.append(f'{label}: {k.get("error", "not measured")}')
            continue
        parts.append(f'{label} answer {k["answer_ms"]["p50_ms"]:.1f} / {k["answer_ms"]["max_ms"]:.1f} '
                     f'ms, in service {k["applied_ms"]["p50_ms"]:.1f} / {k["applied_ms"]["max_ms"]:.1f}'
                     f' ms, longest /servo_state gap {k["max_tick_gap_ms"]:.1f} ms')
    n = r.get('lqg', {}).get('reps', r.get('hinf', {}).get('reps', 0))
    return ('Gain recompute through the parameter path (`ros2 param set` of q_p on a running '
            f'position_controller at 50 Hz, {n} changes per type, p50 / max from the request): '
            + '; '.join(parts) + '.')


def probe_markdown(probes: list[dict], duration_s: float, machine: str) -> str:
    """`--probe`: the machine's own stalls, no node running."""
    lines = [f'Machine: {machine}', '',
             f'Machine probes only ({duration_s:g} s, no node running, 1 ms sleeps):', '',
             '| CPU | scheduling | wake-ups >= 5 ms late | gaps >= 20 ms | worst lateness (ms) '
             '| gaps >= 10 ms (start, wall s: ms) |', '|---|---|---|---|---|---|']
    for p in probes:
        big = ', '.join(f'{s0:.2f}: {1e3 * g:.1f}' for s0, g in p['stalls'] if g >= 0.010)
        lines.append(f'| {p["cpu"]} | {p["scheduling"]} | {_stalls_5ms(p)} '
                     f'| {sum(1 for _, g in p["stalls"] if g >= 0.020)} '
                     f'| {p["max_late_ms"]:.1f} | {big or "-"} |')
    return '\n'.join(lines) + '\n'


def stall_line(lp: dict) -> str:
    """The machine probes of one run beside its missed ticks (markdown)."""
    ms = lp.get('machine_stalls')
    if not ms or not ms['probes']:
        return f'{lp["rate_hz"]:g} Hz: no machine probe.'
    per = lambda k: ' / '.join(f'{p[k]}' for p in ms['probes'])  # noqa: E731
    worst = ' / '.join(f'{p["max_late_ms"]:.1f}' for p in ms['probes'])
    return (f'{lp["rate_hz"]:g} Hz {lp.get("scheduling", "normal")}: machine probes '
            f'({ms["probes"][0]["scheduling"]}, one per CPU, 1 ms sleeps): wake-ups >= 5 ms late '
            f'{per("stalls_5ms")}, >= one servo period {per("stalls_period")}, worst '
            f'{worst} ms; missed ticks inside a machine stall {ms["missed_in_machine_stall"]} of '
            f'{ms["missed_logged"]} logged; commands taken by a late tick '
            f'{lp.get("commands_taken_at_tick", -1)}.' + gc_text(lp))


def gc_text(lp: dict) -> str:
    g = lp.get('gc_pauses')
    if not g:
        return ''
    return (' Garbage collector, since each node\'s start, start-up included (collections gen '
            '0/1/2, longest pause ms, pauses > 5 ms): '
            + '; '.join(f'{SHORT[n]} {v["gc_collections"]}, {v["gc_max_pause_ms"]}, '
                        f'{v["gc_pauses_over_5ms"]}' for n, v in g.items()) + '.')


#: Plant configurations of :func:`plant_costs`: linear; the azimuth two-motor drive with friction
#: at the drive point, backlash and 15 % bias; both axes as in `make demo` (demo.DRIVE_EFFECTS:
#: friction in the gearboxes).
PLANT_CASES = {
    'linear': {},
    'az_drive_point': dict(friction_enabled=True, backlash_enabled=True, torque_bias_pct=15.0),
    'both_motors_demo': dict(DRIVE_EFFECTS),
}


def plant_costs(n_ticks: int = 3000, dt: float = 0.02) -> dict:
    """Per-tick cost (us, p50/p99) of the 34-m plant at 1 kHz internal rate for
    :data:`PLANT_CASES` (Ch. 11.2-11.3 drives on the sample-by-sample path)."""
    import numpy as np
    from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant
    out = {'servo_dt_s': dt}
    for name, kw in PLANT_CASES.items():
        p = VelocityLoopPlant(PlantConfig(**kw))
        for _ in range(50):
            p.step(0.01, 0.005, dt)
        dts = np.empty(n_ticks)
        for k in range(n_ticks):
            t0 = time.perf_counter()
            p.step(0.01 * math.sin(0.01 * k), 0.005, dt)
            dts[k] = time.perf_counter() - t0
        out[f'{name}_tick_us_p50'] = float(1e6 * np.percentile(dts, 50))
        out[f'{name}_tick_us_p99'] = float(1e6 * np.percentile(dts, 99))
    return out


def plant_line(c: dict) -> str:
    ms = 1e3 * c['servo_dt_s']
    return (f'Plant tick cost (34-m, two axes, 1 kHz internal rate, one {ms:g}-ms '
            f'servo tick, us p50 / p99): linear {c["linear_tick_us_p50"]:.0f} / '
            f'{c["linear_tick_us_p99"]:.0f}; azimuth two-motor drive with friction at the drive '
            f'point, backlash and 15 % bias {c["az_drive_point_tick_us_p50"]:.0f} / '
            f'{c["az_drive_point_tick_us_p99"]:.0f}; both axes with friction in the gearboxes '
            f'(the `make demo` drives) {c["both_motors_demo_tick_us_p50"]:.0f} / '
            f'{c["both_motors_demo_tick_us_p99"]:.0f}.')


def scan_costs(period_s: float = 3600.0, n_push: int = 20000, dt: float = 0.02) -> dict:
    """Per-sample cost (us) of the sliding-window scan estimator (Ch. 12.3.2) with a
    ``period_s`` window updated at every sample (the worst case rf_sensor can be set to), once
    the window is full; and the window's memory."""
    from antenna_pointing.core import rf
    pat = rf.ScanPattern('conscan', 1.55, period_s)
    est = rf.ScanEstimator(pat, dt, sliding=True, update_s=dt)
    n = est.samples_per_period
    for i in range(n):
        est.push(i * dt, 1.0)
    dts = []
    for i in range(n, n + n_push):
        t0 = time.perf_counter()
        est.push(i * dt, 1.0)
        dts.append(time.perf_counter() - t0)
    dts.sort()
    return {'period_s': period_s, 'window_samples': n,
            'push_us_p50': 1e6 * dts[len(dts) // 2], 'push_us_p99': 1e6 * dts[int(0.99 * len(dts))],
            'window_mb': est._ring.nbytes / 1e6}


def scan_line(c: dict) -> str:
    return (f'Sliding scan estimator, a {c["period_s"]:g}-s window ({c["window_samples"]} '
            f'samples) updated at every 20-ms sample: {c["push_us_p50"]:.0f} / '
            f'{c["push_us_p99"]:.0f} us p50 / p99 per sample (estimate included), window '
            f'{c["window_mb"]:.1f} MB.')


def okid_costs(cases=((30.0, 3600.0), (50.0, 3600.0))) -> dict:
    """Wall time and peak traced memory of OKID (eq 3.13's Markov parameters, core.ident) on
    one-hour records, longer than its 128-MiB least-squares budget holds at once: the
    equations are reduced block by block (``okid_markov``)."""
    import tracemalloc
    import numpy as np
    from scipy.signal import lfilter
    from antenna_pointing.core import ident
    out = {'budget_mib': ident.MAX_OKID_LSQ_BYTES / 2**20, 'cases': []}
    for rate_hz, dur_s in cases:
        n = int(rate_hz * dur_s)
        p = ident.okid_observer_order(rate_hz, 40)
        rng = np.random.default_rng(0)
        u = rng.standard_normal(n)
        v = lfilter([0.0, 0.1, 0.05], [1.0, -1.8, 0.9], u) + 0.05 * rng.standard_normal(n)
        tracemalloc.start()
        t0 = time.perf_counter()
        ident.okid_markov(u, v, 2 * p + 2, p=p)
        wall = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        out['cases'].append({'rate_hz': rate_hz, 'samples': n, 'p': p, 'wall_s': wall,
                             'peak_mib': peak / 2**20,
                             'full_lsq_mib': ident.okid_lsq_bytes(n - p, p) / 2**20})
    return out


def okid_line(c: dict) -> str:
    parts = [f'{k["rate_hz"]:g} Hz, {k["samples"]} samples, p = {k["p"]}: {k["wall_s"]:.1f} s, '
             f'traced peak {k["peak_mib"]:.0f} MiB (tracemalloc: numpy\'s QR copy is not '
             f'seen, the process rises about 1.5x that; the whole regressor: '
             f'{k["full_lsq_mib"]:.0f} MiB, '
             f'twice that with the least-squares copy)'
             for k in c['cases']]
    return (f'OKID on a one-hour white-noise record, one BLAS thread, least-squares budget '
            f'{c["budget_mib"]:.0f} MiB (block QR, a block of half the budget at a time): '
            + '; '.join(parts) + '.')


def markdown(res: dict) -> str:
    lines = [f'Machine: {res["machine"]}', '',
             '| servo rate | scheduling | echo floor p50 / p99 / max (ms) | loop latency p50 / p99 / max (ms) '
             '| p99 / floor p99 | tick jitter p99 (ms) | missed ticks | plant brake events '
             '| CPU steal | peak memory MiB '
             f'({" / ".join(SHORT[n] for n in NODES)}) | CPU % '
             f'({" / ".join(SHORT[n] for n in NODES)}) |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    nan = float('nan')
    for r in res['runs']:
        lp = r['loop']['latency']
        # an echo floor that got no answer has no percentiles: nan, not a KeyError that lost
        # the whole bench's results (audit helper-72)
        fl = {k: r['floor']['latency'].get(k, nan) for k in ('p50_ms', 'p99_ms', 'max_ms')}
        mem = ' / '.join(f'{r["loop"]["nodes"][n].get("VmHWM", float("nan")):.0f}' for n in NODES)
        cpu = ' / '.join(f'{r["loop"]["nodes"][n].get("cpu_pct", float("nan")):.1f}' for n in NODES)
        lines.append(
            f'| {r["rate_hz"]:g} Hz | {servo_scheduling(r["loop"])} '
            f'| {fl["p50_ms"]:.3f} / {fl["p99_ms"]:.3f} / {fl["max_ms"]:.3f} '
            f'| {lp["p50_ms"]:.3f} / {lp["p99_ms"]:.3f} / {lp["max_ms"]:.3f} '
            f'| {lp["p99_ms"] / fl["p99_ms"]:.2f} | {r["loop"]["tick_jitter"]["p99_ms"]:.3f} '
            f'| {r["loop"]["missed_ticks"]} of {r["loop"]["ticks"]} | {brake_text(r["loop"])} '
            f'| {r["loop"].get("steal_pct", float("nan")):.1f} % | {mem} | {cpu} |')
    for r in res['runs']:
        lines += ['', stall_line(r['loop'])]
        bad = run_defects(r['loop'])
        if bad:
            lines += [f'**The {r["rate_hz"]:g}-Hz run is not a measurement of the loop: '
                      f'{"; ".join(bad)}** (logs in the output folder).']
    ls = res.get('lockstep')
    if ls:
        lines += ['', f'Lock-step, six nodes at {ls["rate_hz"]:g} Hz: {ls["x_real_time"]:.2f}x real '
                  f'time over {ls["sim_s"]:.0f} sim s; tick round trip p50 / p99 '
                  f'{ls["round_trip_p50_ms"]:.2f} / {ls["round_trip_p99_ms"]:.2f} ms; re-sent '
                  f'ticks {ls["resends"]}.']
    b = res['batch']
    lines += ['', f'Batch 34-m two-axis loop (1 kHz internal rate, PI + FF + CPP): '
              f'{b["x_real_time"]:.0f}x real time ({b["simulated_s"]:g} s simulated in '
              f'{b["wall_s"]:.2f} s wall, one process).']
    c = res.get('controllers')
    if c:
        lines += ['', f'Controller tick cost (one axis, us p50 / p99): PI {c["pi_tick_us_p50"]:.1f} / '
                  f'{c["pi_tick_us_p99"]:.1f}, LQG ({c["lqg_states"]} states) '
                  f'{c["lqg_tick_us_p50"]:.1f} / {c["lqg_tick_us_p99"]:.1f}, H-inf '
                  f'{c["hinf_tick_us_p50"]:.1f} / {c["hinf_tick_us_p99"]:.1f}. Gain recompute '
                  f'after a weight change: LQG {c["lqg_recompute_ms_median"]:.1f} ms, H-inf '
                  f'{c["hinf_recompute_ms_median"]:.1f} ms (the design call alone, in '
                  f'process); design model build {c["design_model_build_ms"]:.0f} ms.']
        if 'lqg_schedule_first_ms' in c:
            lines += ['', schedule_line(c)]
        if 'route_routed_ms' in c:
            lines += ['', route_line(c)]
    if res.get('recompute'):
        lines += ['', recompute_line(res['recompute'])]
    if res.get('plant'):
        lines += ['', plant_line(res['plant'])]
    if res.get('scan'):
        lines += ['', scan_line(res['scan'])]
    if res.get('okid'):
        lines += ['', okid_line(res['okid'])]
    return '\n'.join(lines) + '\n'


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == '_echo_server':
        return echo_server()
    if argv and argv[0] == '_echo_client':
        return echo_client(float(argv[1]), float(argv[2]))
    if argv and argv[0] == '_probe':
        return machine_probe(int(argv[1]), float(argv[2]),
                             float(argv[3]) if len(argv) > 3 else PROBE_STALL_S,
                             int(argv[4]) if len(argv) > 4 else None)
    if argv and argv[0] == '_recompute_client':
        return recompute_client(int(argv[1]))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--rates', default='50,100,200', help='servo rates, Hz (comma separated)')
    ap.add_argument('--duration', type=float, default=600.0, help='loop run per rate, s')
    ap.add_argument('--lockstep-sim', type=float, default=60.0,
                    help='sim seconds of the lock-step speed run (0: skip)')
    ap.add_argument('--soak', type=float, default=None, metavar='S',
                    help='only the soak: one 50 Hz run of S s with memory sampled each minute')
    ap.add_argument('--echo-duration', type=float, default=30.0, help='echo floor per rate, s')
    ap.add_argument('--probe', type=float, default=None, metavar='S',
                    help='only the machine probes, no node: S s of SCHED_FIFO-99 1-ms sleeps '
                         'per CPU (the stalls of the machine itself); artifacts/probe.json')
    ap.add_argument('--scheduling', default='station',
                    help='comma-separated: station (plant and controller SCHED_FIFO '
                         f'{STATION_PRIORITY}, the others nice {AUX_NICE}) and/or normal '
                         '(all nice 0); each rate runs once per entry')
    ap.add_argument('--recompute-only', action='store_true',
                    help='only the gain recompute through the parameter path (three nodes, '
                         'about a minute)')
    ap.add_argument('--plant-only', action='store_true',
                    help='only the plant tick, scan estimator, gain schedule, SLEW route and '
                    'OKID costs (in process, no node; about half a minute)')
    ap.add_argument('--out', type=Path, default=Path('artifacts'))
    args = ap.parse_args(argv)
    for flag, val in (('--soak', args.soak), ('--duration', args.duration),
                      ('--echo-duration', args.echo_duration), ('--probe', args.probe)):
        if val is not None and not (math.isfinite(val) and val > 0.0):
            ap.error(f'{flag}: a duration in seconds > 0 (got {val:g})')
    if not (math.isfinite(args.lockstep_sim) and args.lockstep_sim >= 0.0):
        ap.error(f'--lockstep-sim: seconds >= 0 (0 skips it; got {args.lockstep_sim:g})')
    # like the durations: `50,abc` was a traceback, `0` a division by zero in the echo client
    # (reported as "echo client failed") after the echo server had started (audit helper-116)
    rates = []
    for x in (x.strip() for x in args.rates.split(',')):
        try:
            rate = float(x)
        except ValueError:
            rate = math.nan
        if not (math.isfinite(rate) and rate > 0.0):
            ap.error(f'--rates: comma-separated servo rates in Hz > 0 (got {x!r} in '
                     f'{args.rates!r})')
        why = servo_rate_reason(rate)
        if why:     # (0.5, 300, 2000 Hz started the nodes and ended in a traceback 72 s
            ap.error(f'--rates: {rate:g} Hz: {why}')     # later: review helper-120)
        rates.append(rate)
    schedulings = [x.strip() for x in args.scheduling.split(',') if x.strip()]
    if not schedulings or any(x not in ('station', 'normal') for x in schedulings):
        ap.error(f'--scheduling: station and/or normal (got {args.scheduling!r})')
    args.out.mkdir(parents=True, exist_ok=True)
    keep_ros_local()                 # this process's monitors and every node it starts
    install_signal_handlers()
    env = dict(os.environ)
    machine = (f'{platform.node() or "host"}: {platform.processor() or platform.machine()}, '
               f'{os.cpu_count()} cores, Python {platform.python_version()}, {platform.system()} '
               f'{platform.release()}')
    try:
        cpu = [ln.split(':', 1)[1].strip() for ln in Path('/proc/cpuinfo').read_text().splitlines()
               if ln.startswith('model name')][0]
        machine = f'{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, ' \
                  f'Linux {platform.release()}'
    except (OSError, IndexError):
        pass
    if args.plant_only:
        print(f'Machine: {machine}\n\n{plant_line(plant_costs())}\n\n{scan_line(scan_costs())}'
              f'\n\n{schedule_line(schedule_costs())}\n\n{route_line(route_costs())}'
              f'\n\n{okid_line(okid_costs())}')
        return 0
    if args.recompute_only:
        print(f'Machine: {machine}\n\n{recompute_line(recompute_via_ros(env, args.out))}')
        return 0
    if args.probe is not None:
        print(f'[bench] machine probes only, {args.probe:g} s ...', flush=True)
        started: list = []
        with probes_killed_on_error(started):
            started += start_probes(args.probe, env)
            probes = collect_probes(started, args.probe)
        (args.out / 'probe.json').write_text(json.dumps(probes, indent=1))
        print(probe_markdown(probes, args.probe, machine))
        return 0
    if args.soak is not None:
        print(f'[bench] soak: six nodes at 50 Hz for {args.soak:g} s ...', flush=True)
        r = soak(args.soak, env, args.out, scheduling=schedulings[0])
        (args.out / 'soak.json').write_text(json.dumps(r, indent=1))
        md = soak_markdown(r, machine)
        (args.out / 'soak.md').write_text(md)
        print(md)
        return 0
    res = {'machine': machine, 'runs': []}
    for rate in rates:
        print(f'[bench] echo floor at {rate:g} Hz for {args.echo_duration:g} s ...', flush=True)
        floor = run_echo(rate, args.echo_duration, env)
        for sched in schedulings:
            print(f'[bench] loop at {rate:g} Hz ({sched} scheduling) for {args.duration:g} s ...',
                  flush=True)
            loop = run_loop(rate, args.duration, env, args.out, scheduling=sched)
            res['runs'].append({'rate_hz': rate, 'floor': floor, 'loop': loop})
            # kept as it comes: a failure in a later phase lost every loop run (audit helper-72)
            (args.out / 'bench.json').write_text(json.dumps(res, indent=1))
    if args.lockstep_sim > 0:
        print(f'[bench] lock-step speed, {args.lockstep_sim:g} sim s ...', flush=True)
        res['lockstep'] = run_lockstep(args.lockstep_sim, env, args.out)
    print('[bench] batch speed ...', flush=True)
    res['batch'] = batch_speed()
    print('[bench] controller tick cost and gain recompute ...', flush=True)
    res['controllers'] = controller_costs()
    print('[bench] gain recompute through the parameter path ...', flush=True)
    res['recompute'] = recompute_via_ros(env, args.out)
    print('[bench] plant tick cost ...', flush=True)
    res['plant'] = plant_costs()
    res['scan'] = scan_costs()
    res['okid'] = okid_costs()
    (args.out / 'bench.json').write_text(json.dumps(res, indent=1))
    md = markdown(res)
    (args.out / 'bench.md').write_text(md)
    print(md)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
