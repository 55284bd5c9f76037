"""Start antenna_pointing nodes as separate processes and talk to them through ROS only.

What a user does with `ros2 run`, `ros2 topic echo` and `ros2 param set`, done from a test: each
node runs its own `main(["<node>", "--ros-args", ...])` in a process of its own (forked from a
forkserver that has the node modules imported, or as `python -m antenna_pointing.nodes.<node>
--ros-args ...`: see TEST_SPAWN); the test's own rclpy node subscribes to topics and calls the
nodes' parameter services (`/<node>/set_parameters`, rcl_interfaces/srv/SetParameters, the
service `ros2 param set` calls).

Every process runs with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS_DOMAIN_ID of its own
test (the whole run is inside a private network namespace when root: see scripts/isolated).
"""
from __future__ import annotations

import faulthandler
import itertools
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy

from antenna_pointing.bench import SERVO_PAIR, STATION_PRIORITY
from antenna_pointing.demo import force_local_discovery
from antenna_pointing.nodes.common import make_executor

# the network rule also for a pytest run outside scripts/isolated: this process's probe
# participants and every node started inherit LOCALHOST discovery without peers, profiles or
# a discovery server (review helper-175 F4: a SUBNET range and ROS_DISCOVERY_SERVER passed)
_OVERRIDDEN = force_local_discovery(os.environ)
if _OVERRIDDEN:
    print(f'ros_harness: DDS kept on this machine: overridden {", ".join(_OVERRIDDEN)}',
          file=sys.stderr)

_COUNTER = itertools.count()
_BASE = os.getpid() % 50
#: pytest-xdist worker index (gw0, gw1, ...): each worker draws its domains from its own range
_WORKER = int(os.environ.get('PYTEST_XDIST_WORKER', 'gw0').lstrip('gw') or 0)


def next_domain_id() -> int:
    """A ROS_DOMAIN_ID for the next loop of this test run: 101..200 when tests run one at a
    time; with xdist workers, worker k draws from its own 25 ids (101 + 25 k ...), so that two
    loops running at once never share a domain."""
    n = next(_COUNTER)
    if 'PYTEST_XDIST_WORKER' not in os.environ:
        return 101 + (_BASE + n) % 100
    return 101 + 25 * (_WORKER % 4) + (_BASE + n) % 25


#: how the node processes start. 'fork' (the default): forked from a forkserver of this test
#: worker that has imported the six node modules once (multiprocessing's forkserver); each node
#: then runs its own ``main(argv)`` in a process of its own with the loop's environment, as
#: below. A `python -m` start spends 1.5-3.6 CPU-s importing rclpy, numpy, scipy and
#: python-control before it creates its node: with ~110 node starts that was a third of the
#: integration suite's CPU, and each test waited that long for its loop. 'exec': every node is
#: started as `python -m antenna_pointing.nodes.<node> --ros-args ...` (what `ros2 run` runs);
#: the tests of bad start-up arguments always start that way.
TEST_SPAWN = os.environ.get('ANTENNA_TEST_SPAWN', 'fork')
NODE_MODULES = tuple(f'antenna_pointing.nodes.{n}' for n in (
    'position_controller', 'velocity_loop_plant', 'trajectory_predict', 'wind_disturbance',
    'rf_sensor', 'tlc_lookup'))
_FORKSERVER = None


def _forkserver():
    """This worker's forkserver context, the node modules preloaded (started at first use)."""
    global _FORKSERVER
    if _FORKSERVER is None:
        import multiprocessing
        from multiprocessing import forkserver
        ctx = multiprocessing.get_context('forkserver')
        # the node modules, this module, and last the start-up work every node would repeat
        ctx.set_forkserver_preload(list(NODE_MODULES) + [__name__, 'forkserver_warm'])
        # Python 3.11's forkserver imports its preload modules before it takes the parent's
        # sys.path (only the forked children take it), and it drops an ImportError silently:
        # this directory (on sys.path by pytest, not on PYTHONPATH) reaches it through the
        # environment it starts with
        here = str(Path(__file__).resolve().parent)
        old = os.environ.get('PYTHONPATH')
        os.environ['PYTHONPATH'] = here + (os.pathsep + old if old else '')
        try:
            forkserver.ensure_running()
        finally:
            if old is None:
                del os.environ['PYTHONPATH']
            else:
                os.environ['PYTHONPATH'] = old
        _FORKSERVER = ctx
    return _FORKSERVER


def _run_forked_node(module: str, argv: list, env: dict, log_path: str) -> None:
    """The forked node process: the loop's environment, stdout and stderr to the node's log,
    then the node's own ``main(argv)`` (its exit code is the process's)."""
    import importlib
    os.environ.clear()
    os.environ.update(env)
    fd = os.open(log_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    for stream in (sys.stdout, sys.stderr):
        stream.reconfigure(line_buffering=True)
    code = importlib.import_module(module).main(argv)
    sys.stdout.flush()
    sys.stderr.flush()
    raise SystemExit(code)


class ForkedNode:
    """A forked node process with the part of the subprocess.Popen interface the tests use
    (pid, poll, wait, send_signal, kill, terminate, returncode)."""

    def __init__(self, proc, args: list):
        self._proc = proc
        self.args = args

    @property
    def pid(self) -> int:
        return self._proc.pid

    @property
    def returncode(self) -> int | None:
        return self._proc.exitcode

    def poll(self) -> int | None:
        return None if self._proc.is_alive() else self._proc.exitcode

    def wait(self, timeout: float | None = None) -> int:
        self._proc.join(timeout)
        if self._proc.exitcode is None:
            raise subprocess.TimeoutExpired(self.args, timeout)
        return self._proc.exitcode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, sig)

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


#: the servo pair runs under station scheduling (bench, demo); ANTENNA_TEST_SCHEDULING=normal
#: runs every node of the tests at normal priority
TEST_SCHEDULING = os.environ.get('ANTENNA_TEST_SCHEDULING', 'station')


@dataclass
class Received:
    msgs: list = field(default_factory=list)
    times: list = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def last(self):
        with self.lock:
            return self.msgs[-1] if self.msgs else None

    def since(self, t0: float) -> list:
        with self.lock:
            return [m for m, t in zip(self.msgs, self.times) if t >= t0]

    def __len__(self):
        return len(self.msgs)


def _executor_keeping_faulthandler(ctx):
    """`make_executor(ctx)`, with the faulthandler left where it is: rclpy's EventsExecutor()
    calls `faulthandler.enable()` on sys.stderr, in a test pytest's capture file (pytest's
    own handler writes to a copy of the real stderr), and a crashed worker's traceback would
    go with that file."""
    if not faulthandler.is_enabled():
        return make_executor(context=ctx)
    enable = faulthandler.enable
    faulthandler.enable = lambda *args, **kwargs: None
    try:
        return make_executor(context=ctx)
    finally:
        faulthandler.enable = enable


#: the shallowest history of a probe subscription (samples): more than a lock-step test's ticks
PROBE_MIN_DEPTH = 20000


class RosLoop:
    """A test's ROS domain: node processes plus a probe node spinning in a thread."""

    def __init__(self, log_dir: Path, domain_id: int | None = None):
        self.domain_id = next_domain_id() if domain_id is None else domain_id
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ)
        self.env['ROS_DOMAIN_ID'] = str(self.domain_id)
        force_local_discovery(self.env)     # (os.environ is already: a caller's change too)
        self.env['PYTHONUNBUFFERED'] = '1'
        self.procs: dict[str, subprocess.Popen] = {}
        self.subscriptions: dict[str, int] = {}     # topic -> subscriptions of this probe
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=self.domain_id)
        # Two probe nodes. `node` (clients, publishers, services a test calls) spins on the
        # SingleThreadedExecutor: a test creates and destroys clients from its own thread while
        # this one spins, and that executor rebuilds its wait set at every turn (with the
        # EventsExecutor a parameter answer was once lost). `topics_node` holds the topic
        # subscriptions of `subscribe()` and spins on the nodes' executor (rclpy's
        # EventsExecutor, `nodes.common.make_executor`): dispatched from C++, a message costs
        # it a fifth of what the SingleThreadedExecutor's wait-set rebuild costs (a real-time
        # loop's four 50-Hz topics: 12 % of a core -> 5 %, more in a lock-step loop); a message
        # that arrives before the executor has taken up a new subscription waits in the
        # subscription's history. Neither node offers parameter services: nothing asks them.
        self.node = rclpy.create_node(f'test_probe_{os.getpid()}', context=self.ctx,
                                      start_parameter_services=False)
        self.topics_node = rclpy.create_node(f'test_probe_{os.getpid()}_topics', context=self.ctx,
                                             start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.topics_executor = _executor_keeping_faulthandler(self.ctx)
        self.topics_executor.add_node(self.topics_node)
        self._stop_spin = threading.Event()
        self._spins = [threading.Thread(target=self._spin_forever, args=(ex,), daemon=True)
                       for ex in (self.executor, self.topics_executor)]
        for t in self._spins:
            t.start()

    def _spin_forever(self, executor):
        try:
            while not self._stop_spin.is_set() and self.ctx.ok():
                executor.spin_once(timeout_sec=0.05)
        except Exception:  # context shut down under us
            pass

    # -- processes --------------------------------------------------------------------------
    def start(self, node: str, params: dict[str, Any] | None = None,
              params_file: str | None = None, extra_args: list[str] | None = None,
              spawn: str | None = None) -> subprocess.Popen | ForkedNode:
        """Start ``node`` in a process of its own with ``params`` (``-p k:=v``), a
        ``params_file`` and ``extra_args`` after ``--ros-args``; ``spawn`` 'fork' or 'exec'
        (default :data:`TEST_SPAWN`)."""
        spawn = spawn or TEST_SPAWN
        params = dict(params or {})
        if (node in SERVO_PAIR and TEST_SCHEDULING == 'station' and not params.get('lockstep')
                and 'realtime_priority' not in params and not params_file):
            # as a station and `make demo` run them: the servo pair SCHED_FIFO, so that another
            # test's node start-ups (imports, a few CPU-seconds each) do not stall this loop;
            # where SCHED_FIFO is refused the node says so and runs normally. Lock-step loops
            # run flat out and stay at normal priority (they would starve the rest).
            params['realtime_priority'] = STATION_PRIORITY
        if (node == 'position_controller' and not params_file
                and 'design_worker_at_start' not in params
                and params.get('controller_type', 'pi') in ('pi', 'pid')):
            # a PI/PID loop starts its design worker at the first design (a test that switches
            # to lqg/hinf at runtime and times it asks for the warm worker): the worker's start,
            # ~3 CPU-seconds per controller, was a tenth of the integration suite's CPU
            params['design_worker_at_start'] = False
        cmd = [sys.executable, '-m', f'antenna_pointing.nodes.{node}', '--ros-args']
        if params_file:
            cmd += ['--params-file', str(params_file)]
        for k, v in params.items():
            if isinstance(v, bool):
                v = 'true' if v else 'false'
            cmd += ['-p', f'{k}:={v}']
        cmd += extra_args or []
        log_path = self.log_dir / f'{node}.log'
        if spawn == 'fork':
            argv = [node] + cmd[3:]
            mp = _forkserver().Process(target=_run_forked_node, name=node, daemon=False,
                                       args=(f'antenna_pointing.nodes.{node}', argv,
                                             self.env, str(log_path)))
            mp.start()
            proc = ForkedNode(mp, cmd)
        else:
            log = open(log_path, 'ab')
            proc = subprocess.Popen(cmd, env=self.env, stdout=log, stderr=subprocess.STDOUT)
        self.procs[node] = proc
        return proc

    def stop(self, node: str, timeout: float = 10.0) -> int | None:
        proc = self.procs.pop(node, None)
        if proc is None:
            return None
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
        return proc.returncode

    def log(self, node: str) -> str:
        p = self.log_dir / f'{node}.log'
        return p.read_text(errors='replace') if p.exists() else ''

    def close(self) -> dict[str, int | None]:
        """Stop every node: SIGINT to all at once, then wait (each exits on its own)."""
        procs, self.procs = dict(self.procs), {}
        for proc in procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 10.0
        for proc in procs.values():
            try:
                proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
        codes = {name: proc.returncode for name, proc in procs.items()}
        # the spin thread ends its turn first: an executor shut down (and a context torn down)
        # under a spin in progress ended standalone scripts with "terminate called without an
        # active exception"
        self._stop_spin.set()
        for t in self._spins:
            t.join(2.0)
        for ex in (self.executor, self.topics_executor):
            ex.shutdown()
        self.node.destroy_node()
        self.topics_node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
        return codes

    # -- topics -----------------------------------------------------------------------------
    def subscribe(self, msg_type, topic: str, reliable: bool = True,
                  depth: int = 100) -> Received:
        """Every message of `topic` from now on, in `Received` (kept in order, with the time
        each came). The subscription's history is at least :data:`PROBE_MIN_DEPTH` samples
        whatever `depth` says: a lock-step loop runs ~10x real time (500 samples/s a topic)
        and waits for no probe, and a probe that fell 1000 samples behind on a loaded machine
        lost the run's first samples from a 1000-deep history (one CI run). (A reliable
        writer does not wait for a KEEP_LAST reader: the reader drops its oldest samples.)"""
        depth = max(depth, PROBE_MIN_DEPTH)
        self.subscriptions[topic] = self.subscriptions.get(topic, 0) + 1
        rec = Received()

        def cb(msg):
            with rec.lock:
                rec.msgs.append(msg)
                rec.times.append(time.monotonic())
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE if reliable
                         else ReliabilityPolicy.BEST_EFFORT)
        self.topics_node.create_subscription(msg_type, topic, cb, qos)
        return rec

    def publisher(self, msg_type, topic: str):
        # history 100: a reliable writer drops its oldest unacknowledged sample when full, and
        # a test's bad input must reach a stalled (nice 5) node to be counted there
        return self.node.create_publisher(msg_type, topic, 100)

    # -- parameters, the way `ros2 param set` does it ---------------------------------------
    def _call(self, srv_type, name: str, request, timeout: float):
        """Call the service `name` once and return its response (TimeoutError if it does not
        come)."""
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise TimeoutError(f'{name} not available')
            fut = client.call_async(request)
            if not wait_until(fut.done, timeout):
                raise TimeoutError(f'{name} did not answer')
            return fut.result()
        finally:
            self.node.destroy_client(client)

    @staticmethod
    def _param_msgs(values: dict[str, Any]) -> list:
        return [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]

    def set_params(self, node: str, values: dict[str, Any], timeout: float = 10.0):
        """`~/set_parameters` (what `ros2 param set` calls): one result per value."""
        req = SetParameters.Request(parameters=self._param_msgs(values))
        return self._call(SetParameters, f'/{node}/set_parameters', req, timeout).results

    def set_params_atomically(self, node: str, values: dict[str, Any], timeout: float = 10.0):
        """`~/set_parameters_atomically`: all values checked together, all or none applied."""
        from rcl_interfaces.srv import SetParametersAtomically
        req = SetParametersAtomically.Request(parameters=self._param_msgs(values))
        return self._call(SetParametersAtomically, f'/{node}/set_parameters_atomically', req,
                          timeout).result

    def get_params(self, node: str, names: list[str], timeout: float = 10.0) -> dict[str, Any]:
        res = self._call(GetParameters, f'/{node}/get_parameters',
                         GetParameters.Request(names=names), timeout)
        return {n: Parameter.from_parameter_msg(ParameterMsg(name=n, value=v)).value
                for n, v in zip(names, res.values)}


class InProcessNode:
    """One node class of the suite built in this process (its parameter callbacks and input
    callbacks called directly by a test), on a ROS domain of its own; `close()` ends it."""

    def __init__(self, node_cls, name: str, params: dict, ros_args: tuple[str, ...] = ()):
        args = [name, '--ros-args', *ros_args]
        for k, v in params.items():
            v = ('true' if v else 'false') if isinstance(v, bool) else v
            args += ['-p', f'{k}:={v}']
        rclpy.init(args=args, domain_id=next_domain_id())
        self.node = node_cls()

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown()


def wait_until(predicate: Callable[[], bool], timeout: float, period: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period)
    return bool(predicate())


def node_status(diags: Received, node: str):
    """The latest /diagnostics status of `node` among the received arrays (None if none)."""
    with diags.lock:
        arrays = list(diags.msgs)
    for arr in reversed(arrays):
        for st in arr.status:
            if st.name == node:
                return st
    return None


def sim_s(msg) -> float:
    """A message's header stamp in seconds (in lock-step: sim time)."""
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def stamped_between(rec: Received, t_from: float, t_to: float) -> list:
    """Messages of `rec` stamped in [t_from, t_to) s (lock-step windows in sim time)."""
    with rec.lock:
        return [m for m in rec.msgs if t_from <= sim_s(m) < t_to]


def start_lockstep_loop(loop: 'RosLoop', nodes: dict[str, dict], plant: dict,
                        timeout: float = 30.0, already_started: tuple[str, ...] = ()) -> None:
    """Start `nodes` (name -> params) with lockstep:=true, then the plant (the clock) once the
    probe hears the controller. The plant holds tick 0 until it has matched every /encoder
    subscription seen by then (`lockstep_start_subscribers`: the nodes' and the test's), so the
    test sees the loop from tick 0 however slowly discovery goes. `already_started`: lock-step
    nodes the test started itself (to call their services first); their /encoder subscriptions
    are waited for too."""
    for name, params in nodes.items():
        loop.start(name, {'lockstep': True, **params})
    if 'position_controller' in nodes:
        assert wait_until(lambda: loop.node.count_publishers('/servo_state') >= 1, timeout)
    # every node started reads /encoder in lock-step, and so do the probe's own subscriptions:
    # the count waits for all of them first. A count taken while one node was not discovered
    # yet (a loaded machine) let the plant start before it matched the probe, and the test
    # lost the run's first 9-18 sim seconds (two CI runs)
    expected = len(nodes) + len(already_started) + loop.subscriptions.get('/encoder', 0)
    wait_until(lambda: loop.node.count_subscribers('/encoder') >= expected, timeout)
    n_subs = stable_count(lambda: loop.node.count_subscribers('/encoder'), timeout)
    loop.start('velocity_loop_plant', {'lockstep': True, 'lockstep_start_subscribers': n_subs,
                                       **plant})


def stable_count(count: Callable[[], int], timeout: float, hold_s: float = 0.5) -> int:
    """`count()` once it has not changed for `hold_s` (discovery settled), or at `timeout`."""
    t_end = time.monotonic() + timeout
    last, since = count(), time.monotonic()
    while time.monotonic() < t_end:
        time.sleep(0.05)
        n = count()
        if n != last:
            last, since = n, time.monotonic()
        elif time.monotonic() - since >= hold_s:
            break
    return last
