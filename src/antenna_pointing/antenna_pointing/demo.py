"""`make demo`: the pointing loop as separate ROS 2 processes on the 34-m antenna.

Starts velocity_loop_plant, position_controller and trajectory_predict (each its own process, with
params/dsn34m.yaml), watches /servo_state and /encoder through ROS like `ros2 topic echo`, prints a
live status line, and after --duration seconds (or Ctrl-C) prints a summary (rms and peak servo
error per axis, achieved loop rate, messages dropped), writes a PNG of command, position and servo
error, records the loop topics to artifacts/demo.mcap (ROS 2 MCAP, `antenna-pointing report` /
Foxglove / ros2 bag; --no-record to skip) and stops every process cleanly.

The default loop has every capability that landed: the 34-m plant with its uneven azimuth track
(Ch. 13) and the TLC table built for it (tlc_lookup), friction, backlash and a 15 % torque bias
in both axes' two-motor drives (Ch. 11.2-11.3; --linear-drives to leave them out), 16 km/h wind
with gusts (Ch. 5), conscan
closing the RF beam loop (Ch. 12) and a real target: the radio galaxy M82 (3C 231), circumpolar
at Goldstone, tracked from where it is when the demo starts (the antenna starts on source).
`--lockstep` (`make demo LOCKSTEP=1`) runs the same loop in lock-step sim time: the plant starts
last, publishes /clock, and --duration counts sim seconds. In real time the servo pair (plant,
controller) runs SCHED_FIFO and the other four nodes at nice 5, as on a station computer and as
`make bench` measures (--normal-scheduling: all at nice 0).

Run it through scripts/isolated (the Makefile does) so DDS stays on this machine; run directly
it forces localhost discovery itself (:func:`keep_ros_local`, README "Network").
"""
from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

NODES = ('velocity_loop_plant', 'position_controller', 'wind_disturbance', 'rf_sensor',
         'tlc_lookup', 'trajectory_predict')
#: The demo's real target: M82 (3C 231), J2000, circumpolar at Goldstone (EL 15-56 deg).
TARGET = {'name': 'M82', 'ra_deg': 148.96969, 'dec_deg': 69.67938}
LOCKSTEP_EPOCH_S = 1767225600.0      # the plant's default lockstep_epoch_s


def build_tlc_table(path: Path) -> str:
    """The TLC table of the plant's track (its default track_seed), built as a station would:
    from a simulated full-azimuth slew of the inclinometers (Ch. 13.4)."""
    from antenna_pointing.core import tlc
    from antenna_pointing.core.track import TrackModel
    from antenna_pointing.nodes import velocity_loop_plant as vp
    v = {sp.name: sp.default for sp in vp.PARAMS + vp.TRACK_PARAMS}
    rec = TrackModel(vp.track_config(v)).simulate_slew()
    built = tlc.build_table(rec['az_deg'], rec['x_mdeg'], rec['y_mdeg'], source='demo slew')
    built.table.to_file(str(path))
    return str(path)


def target_start(epoch) -> tuple[float, float]:
    """Where the target is at `epoch` (the wrap the trajectory node will choose)."""
    from antenna_pointing.nodes import trajectory_predict as tp
    v = {sp.name: sp.default for sp in tp.PARAMS}
    v.update(profile='celestial', ra_deg=TARGET['ra_deg'], dec_deg=TARGET['dec_deg'])
    profile, _ = tp.build_profile(v, epoch, None)
    s = profile.sample(0.0)
    return s.az_deg, s.el_deg


#: The demo's drive nonlinearities (Ch. 11.2-11.3) on both axes: the 34-m friction of the
#: square-wave test (+-1 A per motor, Fig. 11.22) in the gearboxes (Fig. 11.21d), backlash at each
#: gearbox and the 15 % torque bias that keeps one motor engaged (Fig. 11.24).
DRIVE_EFFECTS = {'drive_axes': 'both', 'friction_enabled': True, 'friction_location': 'motors',
                 'backlash_enabled': True, 'torque_bias_pct': 15.0}


def demo_overrides(out: Path, lockstep: bool, station_scheduling: bool = True,
                   drive_effects: bool = True) -> dict[str, list[str]]:
    """Per-node `-p name:=value` arguments of the demo loop (on top of the params file).

    In real time the servo pair (plant, controller) runs SCHED_FIFO and the four other nodes at
    nice 5, as `make bench` measures it (without the privilege: a warning, normal scheduling).
    ``drive_effects``: the plant's friction, backlash and torque bias (:data:`DRIVE_EFFECTS`)."""
    import datetime as dt
    epoch = (dt.datetime(1970, 1, 1) + dt.timedelta(seconds=LOCKSTEP_EPOCH_S) if lockstep
             else dt.datetime.now(dt.timezone.utc).replace(tzinfo=None)
             + dt.timedelta(seconds=10.0))
    az, el = target_start(epoch)
    table = build_tlc_table(out / 'tlc_table.csv')
    def p(**kw):
        return [x for k, v in kw.items()
                for x in ('-p', f'{k}:={str(v).lower() if isinstance(v, bool) else v}')]
    extra = {
        'velocity_loop_plant': p(track_enabled='true', initial_az_deg=f'{az:.6f}',
                                 initial_el_deg=f'{el:.6f}',
                                 **(DRIVE_EFFECTS if drive_effects else {})),
        'tlc_lookup': p(table_file=table),
        'trajectory_predict': p(profile='celestial', target_name=TARGET['name'],
                                ra_deg=TARGET['ra_deg'], dec_deg=TARGET['dec_deg']),
    }
    if station_scheduling and not lockstep:
        from antenna_pointing.bench import station_overrides
        for node, args in station_overrides(NODES).items():
            extra[node] = extra.get(node, []) + args
    if lockstep:
        for node in NODES:
            extra.setdefault(node, [])
            extra[node] += p(lockstep='true')
        extra['velocity_loop_plant'] += p(lockstep_wait_for='velocity_command,wind_disturbance')
        extra['position_controller'] += p(
            lockstep_wait_for='pointing_command,rf_sensor,tlc_lookup,wind_disturbance')
        extra['rf_sensor'] += p(lockstep_wait_for='pointing_command,tlc_lookup')
    return extra


def default_params_file() -> Path | None:
    here = Path(__file__).resolve()
    for cand in (Path.cwd() / 'params' / 'dsn34m.yaml',
                 here.parents[1] / 'params' / 'dsn34m.yaml'):    # the package's symlink
        if cand.exists():
            return cand
    try:
        from ament_index_python.packages import get_package_share_directory
        cand = Path(get_package_share_directory('antenna_pointing')) / 'params' / 'dsn34m.yaml'
        return cand if cand.exists() else None
    except Exception:
        return None


#: Variables that can point DDS discovery off this machine (peers, a vendor profile naming
#: peers or interfaces, a Fast DDS discovery server or the environment file that can name
#: one: ROS_AUTOMATIC_DISCOVERY_RANGE does not override those; review helper-171 F1 sent
#: discovery to 10.99.99.99:11811 with it LOCALHOST): removed, as scripts/isolated does.
#: ROS2_EASY_MODE: Fast DDS 3.x's discovery server at an address (review-B, F7).
OFF_MACHINE_VARS = ('ROS_STATIC_PEERS', 'CYCLONEDDS_URI', 'FASTRTPS_DEFAULT_PROFILES_FILE',
                    'FASTDDS_DEFAULT_PROFILES_FILE', 'ROS_DISCOVERY_SERVER', 'ROS_SUPER_CLIENT',
                    'FASTDDS_ENVIRONMENT_FILE', 'ROS2_EASY_MODE')
#: The middleware the venv ships and whose settings are handled here (review-B, F5: another
#: one, from a sourced /opt/ros, has its own peer settings, and rmw_zenoh ignores the range)
RMW = 'rmw_fastrtps_cpp'
#: The Fast DDS profile the tools' processes and the nodes they start run with: UDP on the
#: loopback interface only, and shared memory (review-B, F4: LOCALHOST discovery alone leaves
#: the participants' receive sockets bound to 0.0.0.0, where a remote participant unicasting
#: to this host is answered; with it they are bound to 127.0.0.1). Written to a file of this
#: process (:func:`local_profile_file`) and named by both profile variables (2.x, 3.x).
LOCAL_PROFILE_XML = """<?xml version="1.0" encoding="UTF-8" ?>
<!-- antenna_pointing: DDS on this machine only (UDP on loopback, shared memory) -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>antenna_pointing_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>antenna_pointing_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="antenna_pointing_localhost" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>antenna_pointing_udp_loopback</transport_id>
          <transport_id>antenna_pointing_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
"""
PROFILE_VARS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
_PROFILE_PREFIX = 'antenna_pointing_dds_'


def _is_local_profile(path: str | None) -> bool:
    """Whether ``path`` holds :data:`LOCAL_PROFILE_XML` and only its owner (this user or root)
    can change it: a file of :func:`local_profile_file` or the repository's
    scripts/dds_localhost.xml that scripts/isolated names."""
    import stat
    if not path or not os.path.isabs(path) or os.path.realpath(path) != os.path.normpath(path):
        return False                # (relative, or through a symlink anywhere on the path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
    except OSError:
        return False
    try:                            # (checked and read on the same descriptor: review-C, 6)
        st = os.fstat(fd)
        if (not stat.S_ISREG(st.st_mode) or st.st_uid not in (os.getuid(), 0)
                or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)):
            return False
        with os.fdopen(os.dup(fd), 'rb') as f:
            return f.read(len(LOCAL_PROFILE_XML) + 2) == LOCAL_PROFILE_XML.encode()
    except OSError:
        return False
    finally:
        os.close(fd)


def local_profile_file() -> str:
    """A file holding :data:`LOCAL_PROFILE_XML`, private to this process (mkstemp, mode 0600),
    removed when it exits; its children (the nodes, pytest workers) inherit its name and use
    it, as long as this process runs."""
    import atexit
    import tempfile
    fd, path = tempfile.mkstemp(prefix=_PROFILE_PREFIX, suffix='.xml')
    with os.fdopen(fd, 'w') as f:
        f.write(LOCAL_PROFILE_XML)
    path = os.path.realpath(path)       # (a temp folder behind a symlink: _is_local_profile)

    def _remove(p=path):
        try:
            os.unlink(p)
        except OSError:
            pass
    atexit.register(_remove)
    return path
#: Profile files Fast DDS loads from the working directory, whatever the environment says
#: (2.x: the first; 3.x: the second). The tool refuses to run its own participants or start
#: nodes in a directory holding one (review helper-171 F1).
CWD_PROFILE_FILES = ('DEFAULT_FASTRTPS_PROFILES.xml', 'DEFAULT_FASTDDS_PROFILES.xml')


def cwd_profile_reason(cwd: Path | None = None) -> str | None:
    """Why this directory must not run a DDS participant of the tools: a Fast DDS default
    profile file in it (it can name peers or a discovery server off this machine), or None."""
    cwd = Path.cwd() if cwd is None else Path(cwd)
    found = [n for n in CWD_PROFILE_FILES if (cwd / n).exists()]
    if not found:
        return None
    return (f'{", ".join(found)} in the working directory {cwd}: Fast DDS loads it whatever '
            'the environment says, and it can send discovery off this machine; run from '
            'another directory')


def force_local_discovery(environ) -> list[str]:
    """``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and ``RMW_IMPLEMENTATION`` (:data:`RMW`)
    forced, :data:`OFF_MACHINE_VARS` removed from `environ` and the profile variables pointed
    at the loopback-only profile (:data:`LOCAL_PROFILE_XML`); returns what was overridden
    (``NAME=value``), empty when nothing was (an empty value is replaced without a note). The project's network rule is absolute: a shell
    with a usual ROS setup (SUBNET, static peers, a Cyclone profile) put a bare `python -m
    antenna_pointing.demo` / `.bench` and all six nodes on the subnet, where setdefault kept
    the user's values (audit helper-161, L2)."""
    changed = []
    rng = environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    if rng not in (None, '', 'LOCALHOST'):
        changed.append(f'ROS_AUTOMATIC_DISCOVERY_RANGE={rng}')
    environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    rmw = environ.get('RMW_IMPLEMENTATION')
    if rmw not in (None, '', RMW):
        changed.append(f'RMW_IMPLEMENTATION={rmw}')
    environ['RMW_IMPLEMENTATION'] = RMW
    ours = environ.get(PROFILE_VARS[0])
    ours = ours if _is_local_profile(ours) else None   # (an earlier call's, or a parent's)
    for var in OFF_MACHINE_VARS:
        val = environ.pop(var, None)
        if val and not (var in PROFILE_VARS and val == ours):
            changed.append(f'{var}={val}')
    ours = ours or local_profile_file()
    for var in PROFILE_VARS:
        environ[var] = ours
    return changed


def _say_overridden(changed: list[str]) -> None:
    if changed:
        print(f'antenna_pointing: DDS kept on this machine: overridden {", ".join(changed)} '
              f'(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, RMW_IMPLEMENTATION={RMW}, the peer '
              'variables unset, a loopback-only Fast DDS profile)',
              file=sys.stderr)


def keep_ros_local(environ=os.environ) -> None:
    """The network rule for a tool that runs a loop of its own (the demo, the bench): DDS
    discovery on this machine, ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` forced and the
    variables that can name peers elsewhere (:data:`OFF_MACHINE_VARS`) removed, with one line
    on stderr naming what was overridden (:func:`force_local_discovery`; audit helper-161, L2:
    a user's SUBNET and ROS_STATIC_PEERS were kept), and a ``ROS_DOMAIN_ID`` of its own (5-94,
    as scripts/isolated picks; a user's is kept: with localhost discovery the domain is local),
    in this process's environment, so that its own participants (the demo's monitor and
    recorder, the bench's monitors) and every node it starts have both. Before, only the
    nodes' environment had the range, and a bare ``python -m antenna_pointing.bench`` ran in
    domain 0 with its monitor on the subnet."""
    import random
    reason = cwd_profile_reason()
    if reason:
        raise SystemExit(f'error: {reason}')
    _say_overridden(force_local_discovery(environ))
    environ.setdefault('ROS_DOMAIN_ID', str(random.randint(5, 94)))


def start_nodes(params_file: Path | None, log_dir: Path, extra: dict[str, list[str]],
                nodes=NODES, procs=None):
    env = dict(os.environ)
    # (forced here too, for a caller that did not run keep_ros_local: audit helper-161, L2).
    # The nodes run in the caller's working directory, so that relative paths in a params
    # file resolve as the user wrote them: one holding a Fast DDS default profile file is
    # refused (review helper-171 F1)
    reason = cwd_profile_reason()
    if reason:
        raise SystemExit(f'error: {reason}')
    _say_overridden(force_local_discovery(env))
    env['PYTHONUNBUFFERED'] = '1'
    procs = {} if procs is None else procs
    for node in nodes:
        cmd = [sys.executable, '-m', f'antenna_pointing.nodes.{node}', '--ros-args']
        if params_file:
            cmd += ['--params-file', str(params_file)]
        cmd += extra.get(node, [])
        log = open(log_dir / f'{node}.log', 'wb')
        # own process group: Ctrl-C reaches the demo, which then stops the nodes in order
        procs[node] = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                       start_new_session=True)
    return procs


def _interrupt(signum, frame):
    """SIGTERM / SIGHUP: end the demo as Ctrl-C does (its nodes stopped in order)."""
    raise KeyboardInterrupt


def stop_nodes(procs) -> dict[str, int]:
    """SIGINT to every node started, then wait for each (10 s, then SIGKILL). A second
    Ctrl-C while waiting kills the rest at once: each node runs in a session of its own, and
    an interrupted wait left them running."""
    codes = {}
    names = [n for n in reversed(NODES) if n in procs]
    for node in names:
        if procs[node].poll() is None:
            procs[node].send_signal(signal.SIGINT)
    try:
        for node in names:
            p = procs[node]
            try:
                codes[node] = p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                codes[node] = p.wait(5)
    except KeyboardInterrupt:
        for node in names:
            if procs[node].poll() is None:
                procs[node].kill()
        for node in names:
            codes[node] = procs[node].wait(5)
    return codes


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=60.0,
                    help='seconds to run, finite and > 0 (default 60)')
    ap.add_argument('--params-file', type=Path, default=None)
    ap.add_argument('--out', type=Path, default=Path('artifacts'), help='plot and logs folder')
    ap.add_argument('--quiet', action='store_true', help='no live status line')
    ap.add_argument('--no-record', action='store_true',
                    help='do not record the loop topics to OUT/demo.mcap')
    ap.add_argument('--lockstep', action='store_true',
                    help='lock-step sim time (deterministic, faster than real time); '
                         '--duration in sim seconds')
    ap.add_argument('--normal-scheduling', action='store_true',
                    help='all nodes at normal priority (default in real time: plant and '
                         'controller SCHED_FIFO, the others nice 5)')
    ap.add_argument('--linear-drives', action='store_true',
                    help='no drive friction, backlash or torque bias (default: on, both axes)')
    args = ap.parse_args(argv)
    # before any ROS starts: nan, 0, -5 or inf, a missing params file and an --out that is a
    # file started and stopped all six nodes (20-40 s) and ended in "the loop did not track",
    # "node(s) exited early" or a traceback (audit helper-161, L1)
    why = arguments_error(args)
    if why:
        ap.error(why)
    keep_ros_local()

    import rclpy
    from antenna_pointing.nodes.common import make_executor, spin_until
    from antenna_interfaces.msg import (DriveState, EncoderState, PointingCommand, RfBeamError,
                                        ServoState)
    from diagnostic_msgs.msg import DiagnosticArray

    params_file = args.params_file or default_params_file()
    log_dir = args.out / 'logs'
    log_dir.mkdir(exist_ok=True)
    print(f'antenna_pointing demo: 34-m antenna, {", ".join(NODES)} as separate processes '
          f'(ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}, '
          f'discovery {os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")}); '
          f'params {params_file}')

    rclpy.init()
    node = rclpy.create_node('antenna_demo_monitor')
    rows = []          # (t, cmd_az, enc_az, err_az, cmd_el, enc_el, err_el, mode)
    diag = {}
    lock = threading.Lock()

    def now_of(m) -> float:
        if args.lockstep:       # sim time
            return m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
        return time.monotonic()

    def on_state(m: ServoState):
        with lock:
            rows.append((now_of(m), m.az.command_deg, m.az.encoder_deg,
                         m.az.servo_error_mdeg, m.el.command_deg, m.el.encoder_deg,
                         m.el.servo_error_mdeg, m.mode, m.dropped_messages,
                         m.az.velocity_command_deg_s, m.el.velocity_command_deg_s))

    diag_at = {}       # node name -> time.monotonic() of its last /diagnostics

    def on_diag(a: DiagnosticArray):
        for st in a.status:
            diag[st.name] = {kv.key: kv.value for kv in st.values}
            diag_at[st.name] = time.monotonic()

    offsets = rf_offsets(params_file)
    beam_rows = []     # (t, true EL error, true XEL error) in mdeg: target - RF beam
    rf_rows = []       # (t, measured EL, XEL) in mdeg
    last_cmd = {}

    def on_cmd(m: PointingCommand):
        last_cmd['az'], last_cmd['el'] = m.az_deg, m.el_deg

    def on_enc(m: EncoderState):
        if 'az' not in last_cmd:
            return
        el_err = 1000.0 * (last_cmd['el'] - m.beam_el_deg) + offsets[0]
        xel_err = (1000.0 * (last_cmd['az'] - m.beam_az_deg) * math.cos(math.radians(m.el_deg))
                   + offsets[1])
        with lock:
            beam_rows.append((now_of(m), el_err, xel_err))

    def on_rf(m: RfBeamError):
        if m.valid:
            with lock:
                rf_rows.append((now_of(m), m.el_error_mdeg, m.xel_error_mdeg))

    node.create_subscription(PointingCommand, '/pointing_command', on_cmd, 100)
    node.create_subscription(EncoderState, '/encoder', on_enc, 100)
    node.create_subscription(RfBeamError, '/rf_beam_error', on_rf, 100)
    node.create_subscription(ServoState, '/servo_state', on_state, 100)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 50)
    drive_rows = []    # (t, per axis: (motor currents, both gears in the gap, friction regime))

    def on_drive(m: DriveState):
        with lock:
            drive_rows.append((now_of(m), {ax: (tuple(getattr(m, f'{ax}_motor_current_a')),
                                                all(getattr(m, f'{ax}_in_gap')),
                                                getattr(m, f'{ax}_friction_regime'))
                                           for ax in ('az', 'el') if getattr(m, f'{ax}_active')}))

    node.create_subscription(DriveState, '/drive_state', on_drive, 100)
    recorder = None
    if not args.no_record:
        from antenna_pointing.record import Recorder
        try:
            recorder = Recorder(node, args.out / 'demo.mcap')
            if recorder.note:
                print(f'(recording: {recorder.note})')
        except Exception as exc:   # recording is a convenience, never a failure of the loop
            print(f'(not recording: {exc})')
    ex = make_executor()
    ex.add_node(node)
    spin_stop = threading.Event()
    spin = threading.Thread(target=spin_until, args=(ex, spin_stop.is_set), daemon=True)
    spin.start()

    extra = demo_overrides(args.out, args.lockstep, not args.normal_scheduling,
                           not args.linear_drives)
    t_start = time.monotonic()
    t_track = None
    interrupted = dead_early = False
    cut, fresh = None, True          # (the rows the summary covers; diagnostics up to date)
    procs: dict = {}
    # a node runs in a session of its own (Ctrl-C reaches the demo, which stops the nodes in
    # order): the demo is all that stops them, from the first start on. A Ctrl-C, SIGTERM or
    # hang-up during the start-up wait left them running (audit helper-72)
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _interrupt)
    try:
        if args.lockstep:
            # every node first, the plant (the clock) last: the sim starts when the loop is there
            start_nodes(params_file, log_dir, extra, nodes=NODES[1:], procs=procs)
            while node.count_publishers('/servo_state') < 1 and time.monotonic() - t_start < 30.0:
                time.sleep(0.1)
            time.sleep(1.0)
            # tick 0 waits until the plant has matched every /encoder reader seen by now (the
            # nodes', the recorder's and this monitor's): the recording starts at tick 0
            extra['velocity_loop_plant'] = extra.get('velocity_loop_plant', []) + [
                '-p', f'lockstep_start_subscribers:={node.count_subscribers("/encoder")}']
            start_nodes(params_file, log_dir, extra, nodes=NODES[:1], procs=procs)
        else:
            # the loop first (plant and controller holding), then the trajectory: its profile
            # time starts when the loop can follow it
            start_nodes(params_file, log_dir, extra, nodes=NODES[:-1], procs=procs)
            while not rows and time.monotonic() - t_start < 30.0:
                time.sleep(0.1)
            start_nodes(params_file, log_dir, extra, nodes=NODES[-1:], procs=procs)
        wall_limit = (args.duration + 30.0) if not args.lockstep else 30.0 + 10.0 * args.duration
        while time.monotonic() - t_start < wall_limit:
            time.sleep(0.5)
            dead = [n for n, p in procs.items() if p.poll() is not None]
            if dead:
                print(f'\nnode(s) exited early: {dead}; see {log_dir}')
                dead_early = True
                break
            with lock:
                last = rows[-1] if rows else None
                if t_track is None:
                    # the stamp of the first TRACK row (its receive time in real time), not the
                    # newest row's at this 0.5-s wall-clock poll: the window started at an
                    # arbitrary tick and two identical lock-step runs printed different
                    # numbers (audit helper-161, M1)
                    t_track = first_track_stamp(rows)
            now = last[0] if (args.lockstep and last is not None) else time.monotonic()
            if t_track is not None and now - t_track >= args.duration:
                break
            if last is not None and not args.quiet:
                t = last[0] - (t_track or last[0])
                sys.stdout.write(
                    f'\r t={t:6.1f}s {last[7]:5s} | AZ cmd {last[1]:9.4f} enc {last[2]:9.4f} '
                    f'err {last[3]:8.3f} mdeg | EL cmd {last[4]:8.4f} enc {last[5]:8.4f} '
                    f'err {last[6]:8.3f} mdeg ')
                sys.stdout.flush()
        if not dead_early:
            # the summary covers the run up to here; the nodes report once more before they
            # stop, so its counts are not older than that (in the try: a Ctrl-C in the wait
            # still stops the nodes, review helper-89)
            with lock:
                cut = (len(rows), len(beam_rows), len(rf_rows), len(drive_rows))
            fresh = await_fresh_diagnostics(diag_at)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        codes = stop_nodes(procs)
        rec_counts = recorder.close() if recorder is not None else None
        spin_stop.set()                # the spin thread ends its turn before the executor goes
        spin.join(2.0)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    print()
    with lock:
        if cut is not None:
            del rows[cut[0]:], beam_rows[cut[1]:], rf_rows[cut[2]:], drive_rows[cut[3]:]
        # [t_track, t_track + duration]: the rows up to the poll that saw the end run past it by
        # up to 0.5 s of wall time times the sim speed (audit helper-161, M1)
        data = track_window(rows, t_track, args.duration)
        beams = track_window(beam_rows, t_track, args.duration)
        rfs = list(rf_rows)
    if not fresh:
        print('  (a node did not report on /diagnostics within 1.5 s of the end: its counts '
              'below are from its last report before)')
    ok = summarize(data, diag, codes, args.out, interrupted,
                   0.0 if dead_early else args.duration, log_dir=log_dir)
    summarize_beam(beams, rfs, offsets, diag)
    # as the servo summary's "after acquisition": half the span tracked, at most 10 s (from
    # --duration, a run stopped early had an empty drive window and said "linear")
    span = data[-1][0] - data[0][0] if len(data) > 1 else 0.0
    settle_s = min(10.0, 0.5 * span)
    with lock:
        drives = [r for t, r in track_window(drive_rows, t_track, args.duration)
                  if t >= t_track + settle_s]
    summarize_drives(drives)
    tlc = diag.get('tlc_lookup', {})
    print(f'  target: {TARGET["name"]} (celestial J2000 RA {TARGET["ra_deg"]:g}, Dec '
          f'{TARGET["dec_deg"]:g} deg, DSS-14 site); TLC table {tlc.get("table_file", "-")}: '
          f'{tlc.get("published", 0)} corrections published')
    if recorder is not None:
        # (a write error no longer raises from close(): Recorder.error; the recording is a
        # convenience, never a failure of the loop)
        failed = (f'; WRITE FAILED: {recorder.error.strerror or recorder.error}, the messages '
                  'after it not recorded' if recorder.error is not None else '')
        print(f'  recording: {recorder.path} ({sum(rec_counts.values())} messages{failed}; '
              f'antenna-pointing report {recorder.path})')
        if recorder.fsync_note:
            print(f'  (recording: {recorder.fsync_note})')
    return 0 if ok else 1


def arguments_error(args) -> str | None:
    """Why the demo's arguments cannot run (None if they can): --duration finite and > 0,
    --params-file a readable file, --out a folder that exists or can be made (it is made here,
    with its parents, and its logs/ folder) and can be written (audit helper-161, L1)."""
    from antenna_pointing.cli import check_input_file, check_output_dir, check_positive
    try:
        check_positive('--duration', args.duration)
        if args.params_file is not None:
            check_input_file(args.params_file, '--params-file')
        if not args.out.exists() and not args.out.is_symlink():
            try:
                args.out.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                return f'cannot write --out {str(args.out)!r}: {exc.strerror or exc}'
        check_output_dir(args.out, '--out')
        try:
            (args.out / 'logs').mkdir(exist_ok=True)
        except OSError as exc:
            return f'cannot write --out {str(args.out)!r}: logs/: {exc.strerror or exc}'
    except ValueError as exc:
        return str(exc)
    return None


def first_track_stamp(rows):
    """The stamp of the first /servo_state row in TRACK (None before): where the summary
    window starts (audit helper-161, M1)."""
    return next((r[0] for r in rows if r[7] == 'TRACK'), None)


def track_window(rows, t_track, duration_s: float) -> list:
    """The rows (stamp first) of the summary window, ``t_track <= t <= t_track + duration_s``:
    the same ticks in two identical lock-step runs, whenever the wall-clock poll saw the start
    and the end (audit helper-161, M1). Empty before TRACK."""
    if t_track is None:
        return []
    end = t_track + duration_s
    return [r for r in rows if t_track <= r[0] <= end]


def await_fresh_diagnostics(diag_at: dict, timeout_s: float = 1.5) -> bool:
    """Wait (at most ``timeout_s``) until every node seen on /diagnostics has reported once
    more: the summary's counts (rf_sensor's ``estimates``, tlc_lookup's ``published``) are then
    no older than the run's end. They come at 1 Hz of wall time, 4.5 s of sim time in
    lock-step, and a 20-s run said "rf_sensor estimates: 0" beside the last estimate it had
    received. True when every node reported."""
    t0 = time.monotonic()
    while True:
        stale = [n for n, t in list(diag_at.items()) if t < t0]   # (list(): one C call)
        if not stale:
            return True
        if time.monotonic() - t0 >= timeout_s:
            return False
        time.sleep(0.05)


def rf_offsets(params_file) -> tuple[float, float]:
    """The true-target offset (EL, XEL mdeg) the rf_sensor is configured with."""
    try:
        import yaml
        p = yaml.safe_load(open(params_file))['/rf_sensor']['ros__parameters']
        return float(p.get('target_offset_el_mdeg', 0.0)), float(p.get('target_offset_xel_mdeg',
                                                                        0.0))
    except Exception:
        return 0.0, 0.0


def summarize_beam(beams, rfs, offsets, diag) -> None:
    """RF beam pointing: the true error (target - beam) early and late, and the RF estimates."""
    wind = diag.get('wind_disturbance', {})
    if beams:
        t0, t1 = beams[0][0], beams[-1][0]
        def rms(rows):
            if not rows:
                return float('nan'), float('nan')
            return tuple(math.sqrt(sum(r[i] ** 2 for r in rows) / len(rows)) for i in (1, 2))
        first = rms([r for r in beams if r[0] < t0 + 10.0])
        tail = [r for r in beams if r[0] > t1 - 20.0]
        centre = (sum(r[1] for r in tail) / len(tail), sum(r[2] for r in tail) / len(tail))
        print(f'  RF beam pointing error, true target - beam (target offset EL {offsets[0]:g}, '
              f'XEL {offsets[1]:g} mdeg): first 10 s rms EL {first[0]:.3f} / XEL '
              f'{first[1]:.3f} mdeg; scan centre over the last 20 s EL {centre[0]:.3f} / XEL '
              f'{centre[1]:.3f} mdeg (the beam circles it at the scan radius)')
    # the estimates rf_sensor made (its /diagnostics count): /rf_beam_error is valid at every
    # tick after an estimate, so its valid messages counted ticks, not estimates (524 for 1;
    # audit helper-61)
    rf = diag.get('rf_sensor', {})
    made = rf.get('estimates', 'unknown')
    rejected = rf.get('rejected_estimates')
    print(f'  rf_sensor estimates: {made}'
          + (f' ({rejected} rejected)' if rejected not in (None, '0') else '')
          + (f', last EL {rfs[-1][1]:.3f} / XEL {rfs[-1][2]:.3f} mdeg' if rfs else ''))
    if wind:
        print('  wind: ' + ', '.join(f'{k} {v}' for k, v in wind.items()
                                     if k in ('mean_speed_m_s', 'gust_model', 'direction_deg')))


def summarize_drives(rows) -> None:
    """The two-motor drives (/drive_state samples after acquisition: at start the bias winds the
    motors up against each other): mean motor currents (the torque bias shows as two different
    means), time with both gears in the backlash gap, time the friction held."""
    for ax in ('az', 'el'):
        xs = [r[ax] for r in rows if ax in r]
        if not xs:
            continue
        n = len(xs)
        i1 = sum(x[0][0] for x in xs) / n
        i2 = sum(x[0][1] for x in xs) / n
        gap = sum(x[1] for x in xs) / n
        stuck = sum(x[2] == 'stuck' for x in xs) / n
        print(f'  drives {ax.upper()} (after acquisition): mean motor currents {i1:+.2f} / '
              f'{i2:+.2f} A, both gears in the gap {100 * gap:.1f} % of the time, friction '
              f'stuck {100 * stuck:.1f} %')
    if not rows:
        print('  drives: linear (no /drive_state)')


def summarize(data, diag, codes, out: Path, interrupted: bool,
              duration_s: float = 0.0, log_dir: Path | None = None) -> bool:
    if len(data) < 2:
        # the run's own log folder (it said artifacts/logs whatever --out was), and a Ctrl-C
        # or SIGTERM in the start-up is no failure of the loop (audit helper-161, L3)
        why = ('interrupted before the loop tracked' if interrupted
               else 'the loop did not track')
        print(f'no servo data in TRACK: {why} (see {log_dir or out / "logs"})')
        print('exit codes:', codes)
        return False
    t0 = data[0][0]
    t = [r[0] - t0 for r in data]
    span = t[-1] - t[0]
    rate = (len(data) - 1) / span if span > 0 else float('nan')

    def stats(col, t_from=0.0):
        xs = [r[col] for r, tr in zip(data, t) if tr >= t_from] or [float('nan')]
        return math.sqrt(sum(x * x for x in xs) / len(xs)), max(abs(x) for x in xs)
    rms_az, pk_az = stats(3)
    rms_el, pk_el = stats(6)
    settle = min(10.0, 0.5 * span)
    trms_az, tpk_az = stats(3, settle)
    trms_el, tpk_el = stats(6, settle)
    dropped = data[-1][8]
    plant_dropped = diag.get('velocity_loop_plant', {}).get('dropped_total', '0')
    lat = diag.get('velocity_loop_plant', {})
    print(f'summary ({span:.1f} s{" , interrupted" if interrupted else ""}):')
    if not interrupted and duration_s and span < 0.95 * duration_s:
        # the wall-clock limit counts from before the nodes start: a slow start-up ate into
        # the run (audit helper-72)
        print(f'  (tracked {span:.1f} s of the {duration_s:g} s asked: the run reached its '
              'wall-clock limit first)')
    print(f'  servo error AZ: rms {rms_az:.4f} mdeg, peak {pk_az:.4f} mdeg')
    print(f'  servo error EL: rms {rms_el:.4f} mdeg, peak {pk_el:.4f} mdeg')
    print(f'  after acquisition (t >= {settle:.0f} s): AZ rms {trms_az:.4f} / peak '
          f'{tpk_az:.4f} mdeg, EL rms {trms_el:.4f} / peak {tpk_el:.4f} mdeg')
    print(f'  loop rate achieved: {rate:.2f} Hz ({len(data)} servo ticks)')
    if 'sim_speed_x_real_time' in lat:
        print(f'  lock-step: {lat["sim_speed_x_real_time"]} x real time, sim time '
              f'{lat.get("sim_time_s")} s, tick round trip p50 '
              f'{lat.get("tick_round_trip_p50_ms")} ms, re-sent ticks {lat.get("lockstep_resends")}')
    if 'latency_p50_ms' in lat:
        print(f'  loop latency encoder->plant since the plant started (holding and '
              f'acquisition included): p50 {lat["latency_p50_ms"]} ms, '
              f'p99 {lat["latency_p99_ms"]} ms, max {lat["latency_max_ms"]} ms')
    print(f'  messages dropped: controller {dropped}, plant {plant_dropped}')
    print(f'  node exit codes: {codes}')
    png = out / 'demo.png'
    try:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(3, 2, figsize=(12, 8), sharex=True)
        for j, (name, c0) in enumerate((('AZ', 1), ('EL', 4))):
            ax[0, j].plot(t, [r[c0] for r in data], label='command')
            ax[0, j].plot(t, [r[c0 + 1] for r in data], '--', label='encoder')
            ax[0, j].set_ylabel(f'{name} position, deg')
            ax[0, j].legend()
            ax[1, j].plot(t, [r[9 + j] for r in data])
            ax[1, j].set_ylabel(f'{name} velocity command, deg/s')
            ax[2, j].plot(t, [r[c0 + 2] for r in data])
            ax[2, j].set_ylabel(f'{name} servo error, mdeg')
            ax[2, j].set_xlabel('time, s')
            for a in ax[:, j]:
                a.grid(True, alpha=0.3)
        fig.suptitle('antenna_pointing demo: 34-m antenna, PI + feedforward + CPP')
        fig.tight_layout()
        fig.savefig(png, dpi=90)
        print(f'  plot: {png}')
    except Exception as exc:  # plotting is a convenience, never a failure of the loop
        print(f'  (no plot: {exc})')
    return all(c == 0 for c in codes.values())


if __name__ == '__main__':
    raise SystemExit(main())
