"""Shared plumbing of the thin rclpy adapters: parameters with descriptors, input checks, diagnostics.

Style after ros2/demos `demo_nodes_py`: every parameter is declared with a descriptor (range and
description); an on-set callback validates a change (type, range, NaN, and the core object's own
`validate`) and either rejects it with a reason, leaving the old value, or queues it; the node
applies queued changes at its next tick, so a change never lands in the middle of a control step.
"""
from __future__ import annotations

import collections
import math
import os
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

import rclpy
import rclpy.executors
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from antenna_pointing.core.wrap import clamped_cos_el


#: the words YAML 1.1 reads as booleans: `ros2 param set /rf_sensor mode off` and
#: `-p mode:=off` deliver a bool False, not the string 'off'
YAML_BOOL_WORDS = {False: ('off', 'no', 'false', 'n'), True: ('on', 'yes', 'true', 'y')}


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter: default (its type is the parameter's type), description and range."""

    name: str
    default: Any
    description: str
    min: float | None = None
    max: float | None = None
    choices: tuple = ()
    read_only: bool = False
    #: setting it acts even at the value it has (ident_mode restarts a test, table_file and
    #: predicts_file load their file again): a refusal of such a set stands, not taken for a
    #: no-op (:meth:`ParameterBridge._on_set`)
    acts_when_set: bool = False

    def bool_alias(self, value: Any) -> str | None:
        """The choice a YAML-parsed bool stands for (False -> 'off' ...), for a string
        parameter with such a choice; else None."""
        if not isinstance(value, bool) or not isinstance(self.default, str):
            return None
        for word in YAML_BOOL_WORDS[value]:
            if word in self.choices:
                return word
        return None

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(name=self.name, description=self.description,
                                read_only=self.read_only)
        # a string choice YAML reads as a bool: the parameter takes the bool too (and the
        # bridge sets it back to the string), else `ros2 param set ... mode off` is refused
        # with a type error and `-p mode:=off` stops the node at start
        d.dynamic_typing = self.bool_alias(False) is not None or self.bool_alias(True) is not None
        constraints = []
        if isinstance(self.default, (bool, list)):
            pass
        elif isinstance(self.default, int) and (self.min is not None or self.max is not None):
            d.integer_range = [IntegerRange(
                from_value=int(self.min if self.min is not None else -2**62),
                to_value=int(self.max if self.max is not None else 2**62), step=0)]
        elif isinstance(self.default, float) and (self.min is not None or self.max is not None):
            d.floating_point_range = [FloatingPointRange(
                from_value=float(self.min if self.min is not None else -1e300),
                to_value=float(self.max if self.max is not None else 1e300), step=0.0)]
        if self.choices:
            constraints.append('one of: ' + ', '.join(str(c) for c in self.choices))
        if isinstance(self.default, list) and (self.min is not None or self.max is not None):
            constraints.append(f'entries in [{self.min}, {self.max}]')
        if isinstance(self.default, float):
            constraints.append('finite')
        d.additional_constraints = '; '.join(constraints)
        return d


def _plain_value(spec: ParamSpec, value: Any) -> Any:
    """rclpy hands arrays over as array.array and ints where a float was declared (and a
    YAML-parsed bool where a choice like 'off' was meant: :meth:`ParamSpec.bool_alias`)."""
    alias = spec.bool_alias(value)
    if alias is not None:
        return alias
    if isinstance(spec.default, list) and not isinstance(value, (str, bytes)) \
            and hasattr(value, '__iter__'):
        return [float(x) for x in value]
    if isinstance(spec.default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def _same_value(a: Any, b: Any) -> bool:
    """Whether two plain parameter values (:func:`_plain_value`) are the same value of the
    same type (True is not 1, nor 1.0)."""
    return type(a) is type(b) and a == b


def check_value(spec: ParamSpec, value: Any) -> str | None:
    """Reason why `value` is not acceptable for `spec`, or None.

    rclpy enforces the declared type and the descriptor ranges too; this repeats them so that the
    reason is ours and so that NaN (which no range comparison rejects) is refused.
    """
    if isinstance(spec.default, bool):
        if not isinstance(value, bool):
            return f'{spec.name} must be a bool (got {value!r})'
        return None
    if isinstance(spec.default, list):
        if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
            return f'{spec.name} must be a list of numbers (got {value!r})'
        for x in value:
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                return f'{spec.name} must hold finite numbers (got {list(value)!r})'
            if spec.min is not None and x < spec.min:
                return f'{spec.name} entries must be >= {spec.min} (got {x})'
            if spec.max is not None and x > spec.max:
                return f'{spec.name} entries must be <= {spec.max} (got {x})'
        return None
    if isinstance(spec.default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f'{spec.name} must be a number (got {value!r})'
        if not math.isfinite(value):
            return f'{spec.name} must be finite (got {value!r})'
    if isinstance(spec.default, int) and not isinstance(spec.default, bool):
        if isinstance(value, bool) or not isinstance(value, int):
            return f'{spec.name} must be an integer (got {value!r})'
    if isinstance(spec.default, str) and not isinstance(value, str):
        return f'{spec.name} must be a string (got {value!r})'
    if spec.min is not None and value < spec.min:
        return f'{spec.name} must be >= {spec.min} (got {value})'
    if spec.max is not None and value > spec.max:
        return f'{spec.name} must be <= {spec.max} (got {value})'
    if spec.choices and value not in spec.choices:
        return f'{spec.name} must be one of {list(spec.choices)} (got {value!r})'
    return None


class StartupError(RuntimeError):
    """A parameter file or override that the node cannot start with (reported, exit code 2)."""


#: why ``use_sim_time`` must follow ``lockstep`` (refused otherwise, at start and at runtime)
SIM_TIME_REASON = ('use_sim_time {value} with lockstep {lockstep}: sim time is for lock-step runs '
                   '(lockstep:=true sets it); without lock-step the watchdogs (the hold on a '
                   'missing command stream, zero rate on a missing encoder, the plant\'s brake) '
                   'and /diagnostics would wait on a /clock that nothing publishes')


def sim_time_reason(value: Any, lockstep: bool, at_start: bool = False) -> str | None:
    """Why ``use_sim_time`` = ``value`` cannot be set on a node with ``lockstep``, else None
    (``at_start``: a lock-step node switches to sim time itself, after its parameters)."""
    if bool(value) != bool(lockstep) and not (at_start and lockstep):
        return SIM_TIME_REASON.format(value=str(bool(value)).lower(),
                                      lockstep=str(bool(lockstep)).lower())
    return None


def guard_sim_time(node: Node, lockstep: bool) -> None:
    """Refuse ``use_sim_time`` changes on ``node`` (a node without a ParameterBridge, e.g. a
    servo companion node) that do not match ``lockstep``; a start-time override is checked by
    the main node's ParameterBridge."""
    def on_set(params):
        for p in params:
            if p.name == 'use_sim_time':
                reason = sim_time_reason(p.value, lockstep)
                if reason:
                    node.get_logger().warning(f'parameter change rejected: {reason}')
                    return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)
    node.add_on_set_parameters_callback(on_set)


class ParameterBridge:
    """Declares `specs` on `node`, validates changes, and queues accepted ones for the next tick.

    `validator(candidate: dict, changes: dict) -> str | None` is the core object's check of the
    full candidate parameter set (e.g. ki above the critical 0.25 kp**2 of eq 7.10).
    """

    def __init__(self, node: Node, specs: Iterable[ParamSpec],
                 validator: Callable[[dict, dict], str | None] | None = None):
        self._node = node
        self.specs = {s.name: s for s in specs}
        self._validator = validator
        self._lock = threading.Lock()
        self._pending: dict[str, Any] = {}
        self._retype: dict[str, str] = {}     # accepted bools to store as their choice string
        self.rejected = 0
        #: the number of the accepted request that last changed each parameter (1, 2, ...):
        #: which of two changes pending for the same tick came later (wind_disturbance's two
        #: speed parameters)
        self.change_seq: dict[str, int] = {}
        self._requests = 0
        #: False while a service sets a parameter on its own behalf (tlc_lookup ~/load_table):
        #: its refusal is counted as a refused request, not as a rejected parameter as well
        self.counting_rejections = True
        #: False while the node retries a change on its own behalf (trajectory_predict's
        #: sun_resume, every sun_resume_check_s): its refusal is not logged as a WARN
        #: "parameter change rejected" (its own log and /diagnostics say it)
        self.logging_refusals = True
        self.values: dict[str, Any] = {}
        # an integer for a float parameter (`ros2 param set ... rate_limit_deg_s 1`,
        # `-p servo_rate_hz:=100`, `command_timeout_s: 1` in a params file) was refused by
        # rclpy's type check, and at start it ended the node (audit helper-66): taken as the
        # float it means, in the overrides before the declaration and in a pre-set callback
        overrides = getattr(node, '_parameter_overrides', None)
        if isinstance(overrides, dict):
            for name, p in list(overrides.items()):
                q = self._as_float(p)
                if q is not p:
                    overrides[name] = q
        if hasattr(node, 'add_pre_set_parameters_callback'):
            node.add_pre_set_parameters_callback(
                lambda params: [self._as_float(p) for p in params])
        for spec in self.specs.values():
            try:
                p = node.declare_parameter(spec.name, spec.default, spec.descriptor())
            except Exception as exc:  # wrong type or out of range in a params file / override
                raise StartupError(f'parameter {spec.name}: {exc}') from exc
            value = _plain_value(spec, p.value)
            reason = check_value(spec, value)
            if reason:
                raise StartupError(f'parameter {reason}')
            self.values[spec.name] = value
            if value != p.value or type(value) is not type(p.value):
                if isinstance(value, str):    # -p mode:=off: stored as the string it means
                    node.set_parameters([Parameter(spec.name, Parameter.Type.STRING, value)])
        if 'lockstep' in self.values:     # every node of the suite: sim time only in lock-step
            reason = sim_time_reason(node.get_parameter('use_sim_time').value,
                                     self.values['lockstep'], at_start=True)
            if reason:
                raise StartupError(reason)
        if validator is not None:
            reason = validator(dict(self.values), dict(self.values))
            if reason:
                raise StartupError(f'parameters rejected: {reason}')
        node.add_on_set_parameters_callback(self._on_set)
        self._count_refusals_before_the_callback(node)
        # a params file or -p override naming a parameter this node does not declare (a typo,
        # `kpp: 1.6`, `controller_typ: lqg`) is ignored by ROS without a word: said at start
        # and on /diagnostics (`unknown_parameters`)
        overrides = getattr(node, '_parameter_overrides', None) or {}
        declared = set(getattr(node, '_parameters', {}) or {}) | set(self.specs)
        self.unknown_overrides = sorted(n for n in overrides if n not in declared)
        if self.unknown_overrides:
            node.get_logger().warning(
                'parameters given but not declared by this node, ignored (a typo?): '
                + ', '.join(self.unknown_overrides))

    def _count_refusals_before_the_callback(self, node: Node) -> None:
        """rclpy refuses a value outside its descriptor (range, type, read-only) before the
        on-set callback sees it: those refusals were missing from `rejected_parameters` and
        from the log (3 of 6 in a wind_disturbance run, 8 of 15 in a plant run: audits
        helper-113, -115). The parameter services set through ``set_parameters_atomically``;
        a refusal there that the callback did not make is counted and logged here."""
        self._callback = threading.local()
        original = node.set_parameters_atomically

        def counted(parameter_list):
            self._callback.rejected = False
            try:
                result = original(parameter_list)
            except Exception as exc:      # ParameterNotDeclaredException: refused, re-raised
                self._count_refusal(str(exc))
                raise
            if not result.successful and not self._callback.rejected:
                self._count_refusal(result.reason)
            return result
        node.set_parameters_atomically = counted

    def _count_refusal(self, reason: str) -> None:
        if self.counting_rejections:
            self.rejected += 1
        if self.logging_refusals:
            self._node.get_logger().warning(f'parameter change rejected: {reason}')
        else:
            self._node.get_logger().debug(f'parameter change rejected: {reason}')

    def _as_float(self, p: Parameter) -> Parameter:
        """``p`` as a DOUBLE (DOUBLE_ARRAY) parameter when it is an integer (integer array)
        given for a float (float list) parameter of this node; else ``p`` itself."""
        spec = self.specs.get(p.name)
        if spec is None or isinstance(spec.default, bool):
            return p
        if isinstance(spec.default, float) and p.type_ == Parameter.Type.INTEGER:
            return Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
        if (isinstance(spec.default, list) and spec.default
                and all(isinstance(x, float) for x in spec.default)
                and p.type_ == Parameter.Type.INTEGER_ARRAY):
            return Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(x) for x in p.value])
        return p

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        changes: dict[str, Any] = {}
        for p in params:
            if p.name == 'use_sim_time' and 'lockstep' in self.values:
                reason = sim_time_reason(p.value, self.values['lockstep'])
                if reason:
                    return self._reject(reason)
            spec = self.specs.get(p.name)
            if spec is None:
                continue  # e.g. use_sim_time: not ours
            value = _plain_value(spec, p.value)
            reason = check_value(spec, value)
            if reason:
                return self._reject(reason)
            if isinstance(value, str) and not isinstance(p.value, str):
                self._retype[p.name] = value
            elif self._retype.get(p.name) == value and isinstance(p.value, str):
                del self._retype[p.name]      # the string itself, set back by take_pending
                continue
            else:
                # a later value of the same parameter: the bool's string is not set back
                # over it (`mode off` as a bool, then `mode scan`: the node ran scan and the
                # parameter read 'off'; audit helper-66)
                self._retype.pop(p.name, None)
            changes[p.name] = value
        if not changes:
            return SetParametersResult(successful=True)
        with self._lock:
            candidate = dict(self.values)
            candidate.update(self._pending)
            candidate.update(changes)
        if self._validator is not None:
            reason = self._validate(candidate, changes)
            if reason:
                # a parameter set to the value in force is no change: `ros2 param load` of
                # the node's own `ros2 param dump` was refused where a validator refuses the
                # parameter itself (tlc_lookup table_file '' at its default, wind_disturbance
                # output_rate_hz in lock-step: audit helper-174, F3). The parameters at their
                # values are left out and the rest is validated as usual (the candidate is the
                # same: a different value is judged as before); where nothing is left, the
                # request is accepted as a no-op. Only after a refusal (an accepted one is
                # queued as before), and not for a parameter whose setting acts at its value
                # (ParamSpec.acts_when_set: a refused restart of a test stays refused).
                # Read-only parameters are refused by rclpy before this callback, whatever
                # the value (as ROS 2 does for a read_only descriptor)
                with self._lock:
                    unchanged = {k for k, x in changes.items() if k in self.values
                                 and not self.specs[k].acts_when_set
                                 and _same_value(x, self.values[k])}
                if not unchanged:
                    return self._reject(reason)
                changes = {k: x for k, x in changes.items() if k not in unchanged}
                if changes:
                    reason = self._validate(candidate, changes)
                    if reason:
                        return self._reject(reason)
                self._node.get_logger().info(
                    f'{", ".join(sorted(unchanged))} set to the value in force: no change')
                if not changes:
                    return SetParametersResult(successful=True)
        with self._lock:
            self._pending.update(changes)
            self.values.update(changes)
            self._requests += 1
            for k in changes:
                self.change_seq[k] = self._requests
        return SetParametersResult(successful=True)

    def _validate(self, candidate: dict, changes: dict) -> str | None:
        try:
            return self._validator(candidate, changes)
        except Exception as exc:  # noqa: BLE001 -- a bad value is refused, never a crash
            return f'{", ".join(changes)}: {type(exc).__name__}: {exc}'

    def _reject(self, reason: str) -> SetParametersResult:
        callback = getattr(self, '_callback', None)
        if callback is not None:
            callback.rejected = True
        self._count_refusal(reason)
        return SetParametersResult(successful=False, reason=reason)

    def is_pending(self, name: str) -> bool:
        """Whether a change of ``name`` was accepted and the node has not taken it yet
        (:meth:`take_pending`): e.g. for a validator, a request that acts at the next tick."""
        with self._lock:
            return name in self._pending

    def take_pending(self) -> dict[str, Any]:
        """Accepted changes since the last call (applied by the node at its tick). A bool
        accepted for a choice string (``mode off``) is stored back as that string here."""
        with self._lock:
            pending, self._pending = self._pending, {}
            retype = dict(self._retype)
        for name, value in retype.items():
            self._node.set_parameters([Parameter(name, Parameter.Type.STRING, value)])
        return pending


def all_finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


#: An encoder or command position outside these is not a position but garbage: dropped (deg).
SANE_AZ_DEG = 720.0
SANE_EL_DEG = (-90.0, 180.0)


def position_reject_reason(az_deg: float, el_deg: float) -> str | None:
    """Why an (az, el) position on /encoder or /pointing_command is dropped, or None."""
    if not all_finite(az_deg, el_deg):
        return 'non-finite position'
    if abs(az_deg) > SANE_AZ_DEG or not SANE_EL_DEG[0] <= el_deg <= SANE_EL_DEG[1]:
        return f'position out of range (az {az_deg:g}, el {el_deg:g} deg)'
    return None


#: A commanded rate beyond this is not a trajectory but garbage (deg/s).
SANE_RATE_DEG_S = 100.0


def command_reject_reason(msg) -> str | None:
    """Why a /pointing_command message is dropped (non-finite, position or rate), or None."""
    if not all_finite(msg.az_deg, msg.el_deg, msg.az_rate_deg_s, msg.el_rate_deg_s):
        return 'non-finite value'
    if max(abs(msg.az_rate_deg_s), abs(msg.el_rate_deg_s)) > SANE_RATE_DEG_S:
        return f'rate beyond {SANE_RATE_DEG_S:g} deg/s'
    return position_reject_reason(msg.az_deg, msg.el_deg)


#: /encoder reader history of the auxiliary nodes (rf_sensor, tlc_lookup: nice 5 below the servo
#: pair): a reliable KEEP_LAST reader drops its oldest sample when the history is full, so this
#: is how long such a node may stall before it loses a sample -- and a bad one it must count on
#: /diagnostics: 100 samples, 2 s at 50 Hz (1.2 s with a second writer at 33 Hz).
AUX_ENCODER_DEPTH = 100


def aux_encoder_qos() -> QoSProfile:
    """Reliable KEEP_LAST :data:`AUX_ENCODER_DEPTH` (the auxiliary nodes' /encoder reader)."""
    return QoSProfile(depth=AUX_ENCODER_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)


def helper_node(name: str) -> Node:
    """A node of the process besides its main one (a servo-timer or publisher node), named
    ``name`` whatever the process' arguments say: `ros2 launch` (launch_ros ``name=``) passes
    ``-r __node:=<name>``, which renames every node of the process, and the helper took the
    main node's name; two nodes of one name answered its parameter requests, and `ros2 param
    get / set` failed at random (audit helper-121). Its own remap wins over the global one;
    topic remaps and the namespace still apply."""
    return Node(name, cli_args=['--ros-args', '-r', f'__node:={name}'])


class InputGuard:
    """Counts and reports dropped input messages; warns at most once per `throttle_s` per topic."""

    def __init__(self, node: Node, throttle_s: float = 2.0):
        self._node = node
        self._throttle_s = throttle_s
        self.dropped: dict[str, int] = {}
        self.refused: dict[str, int] = {}       # service requests answered with a refusal
        self._last_warn: dict[str, float] = {}

    def refuse(self, service: str, reason: str) -> None:
        """Count a refused service request (the caller answers it with `reason`)."""
        self.refused[service] = self.refused.get(service, 0) + 1

    def drop(self, topic: str, reason: str) -> None:
        self.dropped[topic] = self.dropped.get(topic, 0) + 1
        now = time.monotonic()
        if now - self._last_warn.get(topic, -1e9) >= self._throttle_s:
            self._last_warn[topic] = now
            self._node.get_logger().warning(
                f'dropped message on {topic}: {reason} ({self.dropped[topic]} dropped so far)')

    @property
    def total(self) -> int:
        return sum(self.dropped.values())


@dataclass
class DiagnosticState:
    level: int = DiagnosticStatus.OK
    message: str = 'OK'
    values: dict = field(default_factory=dict)


#: a lock-step node that worked no tick for this long (wall s) reports WARN
LOCKSTEP_IDLE_WARN_S = 2.0


def diagnostics_timer(node: Node, callback: Callable[[], None], period_s: float = 1.0):
    """The 1-Hz /diagnostics timer on the steady clock: in lock-step the node's clock is sim
    time, which stops with the loop, and so did every report (a frozen loop looked OK)."""
    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def servo_timer(node: Node, period_s: float, callback: Callable[[], None], lockstep: bool):
    """A servo-rate or re-plan timer: outside lock-step on the steady clock, in lock-step on
    the node's clock (sim time, /clock). rcl computes a timer's next call on the clock it is
    made on; on the default ROS clock (the system clock in real time) a step back of the
    system clock (an NTP/chrony step, a kernel leap second) silenced every such timer for the
    length of the step: the plant's tick, /pointing_command, the gusts, the encoder watchdog
    (ros2/ros2#1080; audit helper-126, F1). The stamps stay on the ROS clock."""
    if lockstep:
        return node.create_timer(period_s, callback)
    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def clock_publishers(node: Node) -> int | None:
    """The number of /clock publishers a lock-step node sees (None: not in lock-step). One is
    the plant; more is a misconfigured graph that /diagnostics reports as an ERROR."""
    if not getattr(node, 'lockstep', False):
        return None
    try:
        return node.count_publishers('/clock')
    except Exception:           # the node is being destroyed
        return None


#: lock-step ticks worked before a node reports that nothing publishes /clock (discovery of
#: the plant's /clock may come a little after its first /encoder samples)
LOCKSTEP_NO_CLOCK_TICKS = 100


def publish_diagnostics(node: Node, publisher, state: DiagnosticState,
                        guard: InputGuard | None, params: ParameterBridge | None) -> None:
    """One DiagnosticStatus with the node's state, dropped-input and rejected-param counts,
    named as the node is (`node.get_name()`: a node started with `-r __node:=wind_b` says
    wind_b, not its module's default name; review helper-190, 7). The array is stamped with
    the node's ROS clock: in lock-step sim time (0 before the first /clock, unchanged while
    the loop stands), though the reports come at 1 Hz of the steady clock."""
    level, message = state.level, state.message
    gate = getattr(node, 'gate', None)
    idle = gate.idle_s() if isinstance(gate, LockstepGate) else None
    if idle is not None and idle > LOCKSTEP_IDLE_WARN_S:
        # a stopped lock-step loop (a node missing, the plant stopped) is the safe state, but
        # it must be seen: these reports run on the steady clock (diagnostics_timer)
        waiting = ', '.join(gate.waiting_for()) or 'the next /encoder tick'
        if level < DiagnosticStatus.WARN:
            level = DiagnosticStatus.WARN
        message = f'lock-step: no tick worked for {idle:.1f} s (waiting for {waiting}); ' + message
    clocks = clock_publishers(node)
    if (clocks == 0 and isinstance(gate, LockstepGate)
            and gate.ticks > LOCKSTEP_NO_CLOCK_TICKS):
        # /encoder ticks come but nothing publishes /clock: the plant runs without lockstep
        # and waits for no node (audit helper-71)
        level = max(level, DiagnosticStatus.WARN)
        message = ('lock-step: no /clock publisher while /encoder ticks come (the plant runs '
                   'without lockstep:=true): this loop is neither in step nor '
                   'deterministic; ' + message)
    if clocks is not None and clocks > 1:
        # a second /clock (another simulation, a bag played with --clock) makes every node's
        # sim time jump between the two: inputs look stale, ticks look like restarts
        level = DiagnosticStatus.ERROR
        message = (f'lock-step: {clocks} publishers on /clock (only velocity_loop_plant may '
                   'publish it; another simulation, or a bag played with --clock?): sim time '
                   'jumps between them; ' + message)
    st = DiagnosticStatus(level=level, name=node.get_name(), message=message,
                          hardware_id='antenna')
    kv = [KeyValue(key=k, value=str(v)) for k, v in state.values.items()]
    if clocks is not None:
        kv.append(KeyValue(key='clock_publishers', value=str(clocks)))
    if gate is not None and isinstance(gate, LockstepGate):
        kv.append(KeyValue(key='lockstep_restarts', value=str(gate.restarts)))
        kv.append(KeyValue(key='lockstep_stale_samples', value=str(gate.stale_samples)))
        kv.append(KeyValue(key='lockstep_skipped_ticks', value=str(gate.skipped)))
    if guard is not None:
        kv.append(KeyValue(key='dropped_total', value=str(guard.total)))
        for topic, n in sorted(guard.dropped.items()):
            kv.append(KeyValue(key=f'dropped{topic}', value=str(n)))
        kv.append(KeyValue(key='refused_requests_total', value=str(sum(guard.refused.values()))))
        for srv, n in sorted(guard.refused.items()):
            kv.append(KeyValue(key=f'refused{srv}', value=str(n)))
    if params is not None:
        kv.append(KeyValue(key='rejected_parameters', value=str(params.rejected)))
        if getattr(params, 'unknown_overrides', None):
            kv.append(KeyValue(key='unknown_parameters', value=','.join(params.unknown_overrides)))
    if GC_PAUSES._installed:
        kv += [KeyValue(key=k, value=str(v)) for k, v in GC_PAUSES.summary().items()]
    sched = getattr(node, 'scheduling', None)
    if sched is not None:
        sched.refresh()
        kv.append(KeyValue(key='scheduling', value=sched.status))
    st.values = kv
    arr = DiagnosticArray(status=[st])
    arr.header.stamp = node.get_clock().now().to_msg()
    publisher.publish(arr)


class LatencyStats:
    """Loop-latency samples (s) since the start (or `reset`) in a 10-us histogram: adding is O(1)
    and a summary (p50, p99 to 10 us, exact max) costs well under a millisecond, so the servo
    thread that publishes /diagnostics is not held up by sorting a window of samples."""

    BIN_S = 1e-5
    N_BINS = 50_000             # 0.5 s; slower samples count in the last bin (max stays exact)

    def __init__(self):
        import numpy as np
        self._hist = np.zeros(self.N_BINS, dtype=np.int64)
        self.count = 0
        self.max_s = 0.0

    def reset(self) -> None:
        self._hist[:] = 0
        self.count = 0
        self.max_s = 0.0

    def add(self, latency_s: float) -> None:
        if not math.isfinite(latency_s):
            return
        self.count += 1
        self.max_s = max(self.max_s, latency_s)
        self._hist[min(self.N_BINS - 1, max(0, int(latency_s / self.BIN_S)))] += 1

    def quantiles_s(self, *qs: float) -> list[float]:
        """Upper edges of the bins holding the q-quantiles (never below the true quantiles)."""
        import numpy as np
        c = np.cumsum(self._hist)
        return [min(self.max_s, (int(np.searchsorted(c, max(1, math.ceil(q * self.count))))
                                 + 1) * self.BIN_S) for q in qs]

    def summary(self) -> dict:
        if not self.count:
            return {'latency_samples': 0}
        p50, p99 = self.quantiles_s(0.50, 0.99)
        return {'latency_samples': self.count,
                'latency_p50_ms': f'{1e3 * p50:.3f}',
                'latency_p99_ms': f'{1e3 * p99:.3f}',
                'latency_max_ms': f'{1e3 * self.max_s:.3f}'}


def take_pending(subscription, callback: Callable[[Any], None], limit: int = 16) -> int:
    """Run `callback` on the messages already waiting in `subscription`'s queue; their count.

    rclpy's SingleThreadedExecutor runs every ready timer of a node before its ready
    subscriptions (`Executor._wait_for_ready_callbacks`), and the EventsExecutor runs events in
    the order they came, an overdue timer's among them; either way a servo tick that wakes late
    (the process or the machine stalled) could step with the previous command while the answer it
    waits for is already in the queue. A tick takes them first, the way a drive samples its
    latest command. This is what the executor's own take does (`handle.take_message`)."""
    from rclpy.exceptions import InvalidHandle
    n = 0
    try:
        with subscription.handle:
            while n < limit:
                taken = subscription.handle.take_message(subscription.msg_type,
                                                         subscription.raw)
                if taken is None:
                    break
                n += 1
                callback(taken[0])
    except InvalidHandle:          # destroyed at shutdown
        pass
    return n


#: A /pointing_correction source must be allowed at least this many servo periods of silence
#: (correction_timeout_s of position_controller and rf_sensor): tlc_lookup answers /encoder
#: sample k in its own process, so at tick k the freshest correction is that of sample k-1,
#: one period old; at 50 Hz a timeout of 0.01 s (accepted) expired every TLC and RF
#: correction at every tick, silently, and near one period the jitter would make it drop in
#: and out (audit helper-133, F2). Two periods leave a full period of jitter.
CORRECTION_TIMEOUT_MIN_PERIODS = 2.0


def correction_timeout_reason(timeout_s: float, servo_rate_hz: float) -> str | None:
    """Why `correction_timeout_s` cannot run at `servo_rate_hz` (below
    :data:`CORRECTION_TIMEOUT_MIN_PERIODS` servo periods), else None."""
    floor_s = CORRECTION_TIMEOUT_MIN_PERIODS / servo_rate_hz
    if timeout_s < floor_s:
        return (f'correction_timeout_s {timeout_s:g} s is shorter than two servo periods '
                f'({floor_s:g} s at {servo_rate_hz:g} Hz): a correction published at the servo '
                'rate (tlc_lookup, rf_sensor) would expire between its messages')
    return None


#: An input stream that comes on its own timer, not in phase with the servo tick
#: (/pointing_command from trajectory_predict at the servo rate, /wind_disturbance at
#: wind_disturbance's output_rate_hz), must be allowed at least this many servo periods of
#: silence: at a tick its freshest sample is up to one of its periods old, plus the jitter.
#: The position controller's command_timeout_s 0.01 at 50 Hz held it in HOLD for good with
#: commands arriving at 50 Hz, and the plant's wind_timeout_s 0.01 dropped every wind sample
#: without a word (audit helper-174, F2). The wind node's rate is not known here: two servo
#: periods at least, and the descriptors say it must exceed the wind's sample period.
STREAM_TIMEOUT_MIN_PERIODS = 2.0


def stream_timeout_reason(param: str, timeout_s: float, servo_rate_hz: float,
                          stream: str) -> str | None:
    """Why the timeout ``param`` (``timeout_s``) of the input ``stream`` cannot run at
    ``servo_rate_hz`` (below :data:`STREAM_TIMEOUT_MIN_PERIODS` servo periods), else None."""
    floor_s = STREAM_TIMEOUT_MIN_PERIODS / servo_rate_hz
    if timeout_s < floor_s:
        return (f'{param} {timeout_s:g} s is shorter than two servo periods ({floor_s:g} s at '
                f'{servo_rate_hz:g} Hz): {stream} arriving on its own timer would count as '
                'missing between its messages')
    return None


def live_corrections_deg(corrections: dict, now_s: float, el_deg: float,
                         timeout_s: float) -> tuple[float, float]:
    """Sum (az, el) in deg of the /pointing_correction sources in `corrections` (source ->
    (az, el, xel mdeg, receive time)) heard within `timeout_s` of `now_s`; xel becomes az
    through 1/cos(el) (|cos| held at 0.05 or more: no blow-up near the zenith,
    :func:`clamped_cos_el`). Expired sources are
    removed. The position controller's sum, and rf_sensor's of the other sources."""
    d_az = d_el = 0.0
    cos_el = clamped_cos_el(el_deg)
    for src, (az, el, xel, t) in list(corrections.items()):
        if abs(now_s - t) > timeout_s:
            # (ahead of now too: a wall-clock stamp taken in before the first lock-step tick
            # never expired and biased rf_sensor's scan 5 mdeg for a whole run; audit helper-67)
            del corrections[src]
            continue
        d_az += 1e-3 * (az + xel / cos_el)
        d_el += 1e-3 * el
    return d_az, d_el


def feedback_reclassified(old: tuple, new: tuple, eps_mdeg: float = 1e-9) -> bool:
    """Whether a /pointing_correction source moved part of its correction between its
    open-loop part and its feedback part (``feedback_*``) from message ``old`` to ``new``
    (each ``(az, el, xel, fb_az, fb_el, fb_xel)`` mdeg): a feedback part that changed while
    the source's total did not follow it (by less than half). rf_sensor does so when the
    mode changes between a scan (its correction open loop: shaped and fed forward) and the
    monopulse (feedback). Passed by as a change of the feedback part, the total already in the
    preprocessed command was counted twice (a 5-mdeg excursion of the beam for a 5-mdeg
    correction); the position controller shapes that tick instead (``offset_deg`` None,
    :meth:`core.controller.CommandPreprocessor.step`), which leaves the command continuous."""
    for i in range(3):
        d_fb = new[3 + i] - old[3 + i]
        if abs(d_fb) > eps_mdeg and abs(new[i] - old[i]) < 0.5 * abs(d_fb):
            return True
    return False


def stamp_to_s(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def stamp_reason(stamp_s: float, now_s: float, window_s: float) -> str | None:
    """Why a message stamped ``stamp_s`` is not plausible at ``now_s`` (the node's clock; in
    lock-step the current tick), else None: a zero stamp (no time at all: ``ros2 topic pub``
    without a header; stamp it, e.g. ``'{header: {stamp: now}, ...}'``), or a stamp more than
    ``window_s`` from now (a replayed, wall-clock-stamped or clock-skewed stream). ``now_s``
    <= 0: the clock is not known yet (sim time before the first /clock), only the zero stamp is
    judged. Each such message is dropped and counted (InputGuard)."""
    if stamp_s == 0.0:
        return 'zero header.stamp (stamp the message with its time, e.g. header: {stamp: now})'
    if now_s > 0.0 and abs(stamp_s - now_s) > window_s:
        return (f'stamped {stamp_s - now_s:+.3f} s from now, beyond the +-{window_s:g} s the '
                'node accepts')
    return None


def stow_elevation(v: dict) -> float:
    """The elevation a stow goes to: ``stow_el_deg`` held to ``el_min_deg..el_max_deg`` of the
    parameter values ``v`` (trajectory_predict's track limits, position_controller's soft
    limits). A stow, the safety action, is never refused for its elevation: refused when the
    STOW was asked for (audit helper-61), or refused as a parameter, which made a consistent
    batch depend on its order (ROS sets parameters one at a time) and a params file that
    lowers el_max_deg alone fail to start (reviews helper-62, -64). The nodes warn on
    /diagnostics while the two differ."""
    return min(max(float(v['stow_el_deg']), float(v['el_min_deg'])), float(v['el_max_deg']))


def stamp_to_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


# -- process scheduling -----------------------------------------------------------------------

SCHEDULING_PARAMS = [
    ParamSpec('realtime_priority', 0, 'SCHED_FIFO priority of every thread of the node (its DDS '
              'threads too), for the servo processes of a station (plant, controller); 0 = '
              'normal scheduling. Needs root, CAP_SYS_NICE or an rtprio limit; refused: a '
              'warning, normal scheduling, diagnostics `scheduling`. Child processes (the '
              'design worker) start with normal scheduling.', min=0, max=99, read_only=True),
    ParamSpec('nice', 0, 'Nice value of every thread of the node under normal scheduling, e.g. '
              '5 for the auxiliary nodes so that plant and controller get a core first '
              '(negative values need privileges).', min=-20, max=19, read_only=True),
]


class ThreadScheduling:
    """Applies `realtime_priority` / `nice` to every thread of this process.

    Linux schedules threads, not processes, and the DDS middleware starts its own threads (some
    after discovery): `refresh()` (called with each diagnostics publication) applies the policy
    to threads that appeared since. SCHED_RESET_ON_FORK keeps child processes out of SCHED_FIFO.

    The policy is applied by `apply()` once the node is built (`run_node` calls it before the
    first spin; else the first `refresh()` does): building a node (models, discretization, a
    design worker's start) is seconds of computation, which under SCHED_FIFO would keep every
    other thread of equal or lower priority off that CPU meanwhile, another loop's servo threads
    included.
    """

    def __init__(self, node: Node, values: dict):
        self.priority = int(values.get('realtime_priority', 0))
        self.nice = int(values.get('nice', 0))
        self._logger = node.get_logger()
        self._done: set[int] = set()
        self.error: str | None = None
        self.applied = False

    def apply(self) -> None:
        """Apply the policy to every thread now (once; later threads by `refresh()`)."""
        if self.applied:
            return
        self.applied = True
        self.refresh()
        if self.error:
            self._logger.warning(f'scheduling not applied ({self.error}): normal scheduling')
        elif self.priority or self.nice:
            self._logger.info(f'scheduling: {self.status}')

    @property
    def status(self) -> str:
        if self.error:
            return f'normal (refused: {self.error})'
        if self.priority:
            return f'SCHED_FIFO {self.priority}, {len(self._done)} threads'
        if self.nice:
            return f'nice {self.nice}, {len(self._done)} threads'
        return 'normal'

    def refresh(self) -> None:
        if not self.applied:
            self.apply()
            return
        if self.error or not (self.priority or self.nice):
            return
        import os
        try:
            tids = [int(t) for t in os.listdir('/proc/self/task')]
        except OSError as exc:
            self.error = str(exc)
            return
        for tid in tids:
            if tid in self._done:
                continue
            try:
                if self.priority:
                    os.sched_setscheduler(tid, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK,
                                          os.sched_param(self.priority))
                else:
                    os.setpriority(os.PRIO_PROCESS, tid, self.nice)
            except ProcessLookupError:
                continue                      # the thread ended meanwhile
            except (OSError, AttributeError) as exc:
                self.error = f'{type(exc).__name__}: {exc}'
                return
            self._done.add(tid)
        self._done.intersection_update(tids)


# -- lock-step simulation ---------------------------------------------------------------------

LOCKSTEP_PARAM = ParamSpec(
    'lockstep', False, 'Lock-step simulation (read-only, set at start): the plant publishes '
    '/clock and advances one servo tick only after the awaited answers to the current tick '
    'arrived; every node uses sim time and works on each /encoder tick with the inputs stamped '
    'for that tick, so the loop is deterministic and runs as fast as DDS allows.',
    read_only=True)


def lockstep_wait_param(default: str, vocabulary: str) -> ParamSpec:
    return ParamSpec('lockstep_wait_for', default, 'Lock-step only (read-only): comma-separated '
                     f'inputs this node waits for, stamped with the current tick ({vocabulary}; none: '
                     'nothing).',
                     read_only=True)


def parse_wait_for(text: str, allowed: Iterable[str]) -> tuple[str, ...]:
    """The streams of a `lockstep_wait_for` value ('none': nothing); an unknown name is a
    StartupError."""
    names = tuple(x.strip() for x in text.split(',') if x.strip() and x.strip() != 'none')
    bad = [x for x in names if x not in tuple(allowed)]
    if bad:
        raise StartupError(f'lockstep_wait_for: unknown input(s) {bad} '
                           f'(valid: {", ".join(allowed)})')
    return names


def use_sim_time(*nodes: Node) -> None:
    """Switch nodes to the /clock time source (what `use_sim_time:=true` does)."""
    for n in nodes:
        n.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, True)])


#: the reason a node gives for a stale lock-step /encoder sample (LockstepGate.stale)
STALE_SAMPLE_REASON = ('older than the last lock-step tick worked and not a restarted plant\'s '
                       'tick 0 (a replayed, duplicated or reordered sample)')


def dropped_stale_sample(node, msg) -> bool:
    """True, and the /encoder sample ``msg`` dropped and counted on the node's guard, when the
    node is in lock-step and the sample is stale (:meth:`LockstepGate.stale`): the check every
    lock-step node makes before offering a sample to its gate."""
    if not node.lockstep or not node.gate.stale(stamp_to_ns(msg.header.stamp), msg.tick == 0):
        return False
    node.guard.drop('/encoder', STALE_SAMPLE_REASON)
    return True


def offer_encoder(node, msg, work: Callable[[], None],
                  repeat: Callable[[], None] | None = None) -> bool:
    """Offer the lock-step /encoder sample ``msg`` to ``node.gate`` with its stamp, its tick
    number and its contents (:meth:`LockstepGate.offer`): what every lock-step node does with
    a sample it did not drop."""
    return node.gate.offer(stamp_to_ns(msg.header.stamp), work, repeat, tick=int(msg.tick),
                           sample=encoder_sample_key(msg))


def encoder_sample_key(msg) -> tuple:
    """What a re-sent /encoder sample repeats exactly: its tick and readings (a NaN as the
    string 'nan', which equals itself: a NaN rate made every re-send differ, review
    helper-79, L3)."""
    vals = (msg.az_deg, msg.el_deg, msg.az_rate_deg_s, msg.el_rate_deg_s, msg.beam_az_deg,
            msg.beam_el_deg)
    return (int(msg.tick),) + tuple(v if v == v else 'nan' for v in vals)


#: stamps per stream the gate remembers for a restart (LockstepGate._seen_ns)
SEEN_STAMPS = 8


class LockstepGate:
    """The work of one tick waits until every awaited input stream delivered that tick.

    ``offer(t_ns, work)`` queues the work of the tick stamped ``t_ns`` (an /encoder sample);
    ``arrived(stream, t_ns)`` records that ``stream`` delivered its message stamped ``t_ns``.
    The work runs (once, in the callback that completes the set) as soon as every stream has
    reached ``t_ns``; a tick already done (a re-sent sample) is not worked again, its outputs
    are re-published (``repeat``).  Pure Python, no ROS.

    Restart: a sample at the plant's tick 0 (``tick``) after the gate worked a later tick, or
    stamped otherwise than the tick 0 it worked, or with other contents (``sample``) than it,
    means the plant started over: a restarted plant begins again at its epoch, which may be the
    old one, a later one (``lockstep_epoch_s`` set anew) or an earlier one. A tick older than
    the last one done that is not a tick 0 is stale (:meth:`stale`: the node drops it before
    offering it); without the tick number, an older stamp alone is taken for a restart. The
    one case no sample tells apart: a plant restarted right after its tick 0 with the same
    epoch and the same first sample; then the re-published answer is the one a new run gets.
    The gate then starts over from that tick (:attr:`restarts`; ``on_restart(old_ns, new_ns)``
    lets the node forget inputs stamped after it) instead of ignoring every tick for good:
    before, one restart froze the loop. An input that arrived for the new tick before the
    sample that revealed the restart still counts.
    """

    def __init__(self, streams: Iterable[str]):
        self.latest_ns = {s: -1 for s in streams}
        # the stamps each stream delivered since the last tick worked (a few: at a restart the
        # newest of them up to the new tick counts; with the last one alone, an old run's
        # duplicate that came after the new run's input made the gate forget that input:
        # audit helper-71, M5). Kept from before that tick, the old run's own tick-0 input
        # counted for the new run's tick 0 at the same epoch (review helper-75)
        self._seen_ns = {s: collections.deque(maxlen=SEEN_STAMPS) for s in streams}
        self.pending: tuple[int, Callable[[], None], int | None, Any] | None = None
        self.done_ns = -1
        self.done_tick: int | None = None      # the plant's tick number of the tick done
        self._done_sample: Any = None          # and its sample (a re-send carries the same)
        self.ticks = 0
        self.restarts = 0
        self.stale_samples = 0
        #: ticks never worked: pending when a newer one was offered (an input that did not
        #: come in time, then the next /encoder tick; audit helper-71, M3)
        self.skipped = 0
        self.on_restart: Callable[[int, int], None] | None = None
        #: time.monotonic() of the last tick worked (None: none yet): /diagnostics reports a
        #: loop that stopped
        self.last_work_s: float | None = None
        #: time.monotonic() of the first tick offered: before the first tick is worked the
        #: idle time counts from it (a loop frozen at tick 0, waiting for a node that never
        #: came, was reported as the controller's 'no pointing command': review helper-100)
        self._first_offer_s: float | None = None

    def stale(self, t_ns: int, first_tick: bool) -> bool:
        """True (and counted, :attr:`stale_samples`) for an /encoder sample older than the
        last tick done that is not a plant's first tick (``first_tick``: EncoderState.tick 0):
        a replayed, duplicated or reordered sample, or another plant's, which the node drops.
        Only a restarted plant begins again at tick 0 (and re-sends it until it is answered):
        before, any older sample was taken for a restart, and every node started over and
        worked an old tick again (audit helper-71)."""
        if t_ns < self.done_ns and not first_tick:
            self.stale_samples += 1
            return True
        return False

    def ahead_reason(self, t_ns: int, seen_ns: int, period_ns: int) -> str | None:
        """Why an input stamped ``t_ns`` cannot be the answer to a tick of this loop when the
        newest /encoder tick seen is ``seen_ns``, else None: stamped more than one period ahead
        of it. An input answers the tick it is stamped for, which its node saw on /encoder
        first; one tick ahead happens (a faster node's answer to the next tick), two never in
        a healthy loop. The gate counts an input as arrived for every tick up to its stamp:
        one stamped five ticks ahead let four ticks run without their own inputs, on its
        values (audit helper-71)."""
        # (seen_ns 0: no /encoder tick yet; an input that came first was '8.8e10 ticks
        # ahead', and tick 0 waited for the plant's re-send: review helper-100)
        if seen_ns > 0 and period_ns > 0 and t_ns > seen_ns + 1.5 * period_ns:
            return (f'stamped {(t_ns - seen_ns) / period_ns:.1f} ticks ahead of the newest '
                    '/encoder tick (at most one: a lock-step input answers a tick it saw)')
        return None

    def restarted(self, t_ns: int, tick: int | None = None, sample: Any = None) -> bool:
        """True if the sample stamped ``t_ns`` (the plant's ``tick``, its contents ``sample``)
        shows that the plant started over (class docstring): a plant restarted at the same or
        a later epoch sent a tick 0 that was taken for a re-send or for the next tick (lock-step
        audit, L1 and L2); without ``tick``, an older stamp alone."""
        if t_ns < self.done_ns:
            return True
        if tick != 0 or self.done_tick is None:
            return False
        return (self.done_tick != 0 or t_ns != self.done_ns
                or (sample is not None and sample != self._done_sample))

    def offer(self, t_ns: int, work: Callable[[], None],
              repeat: Callable[[], None] | None = None, tick: int | None = None,
              sample: Any = None) -> bool:
        """``repeat``: what to do for a re-sent tick already done (re-publish its outputs, so
        a node that joined late and missed them still gets them). ``tick``: the plant's tick
        number of the sample, ``sample``: its contents (any value compared with ``==``), which
        tell a restarted plant from a re-sent tick (:meth:`restarted`)."""
        if self.restarted(t_ns, tick, sample):
            old = self.done_ns
            self.restarts += 1
            self.done_ns = -1
            self.done_tick = self._done_sample = None
            self.pending = None
            for s, seen in self._seen_ns.items():
                self.latest_ns[s] = max((x for x in seen if x <= t_ns), default=-1)
            if self.on_restart is not None:
                self.on_restart(old, t_ns)
        if t_ns <= self.done_ns:
            if t_ns == self.done_ns and repeat is not None:
                repeat()
            return False
        if self.pending is not None and self.pending[0] < t_ns:
            self.skipped += 1
        if self._first_offer_s is None:
            self._first_offer_s = time.monotonic()
        self.pending = (t_ns, work, tick, sample)
        return self.poll()

    def arrived(self, stream: str, t_ns: int) -> bool:
        if stream in self.latest_ns:
            self._seen_ns[stream].append(t_ns)
            if t_ns > self.latest_ns[stream]:
                self.latest_ns[stream] = t_ns
        return self.poll()

    def idle_s(self) -> float | None:
        """Wall seconds since the last tick worked; before the first, since the first tick
        was offered (None before that)."""
        since = self.last_work_s if self.last_work_s is not None else self._first_offer_s
        return None if since is None else time.monotonic() - since

    def waiting_for(self) -> list[str]:
        if self.pending is None:
            return []
        return [s for s, t in self.latest_ns.items() if t < self.pending[0]]

    def poll(self) -> bool:
        if self.pending is None or self.waiting_for():
            return False
        t_ns, work, self.done_tick, self._done_sample = self.pending
        self.pending = None
        self.done_ns = t_ns
        for seen in self._seen_ns.values():
            seen.clear()
        self.ticks += 1
        self.last_work_s = time.monotonic()
        work()
        return True


def freeze_startup_objects() -> None:
    """Move everything made at start-up (modules, models, the node) out of the garbage
    collector's reach (`gc.freeze`): a full collection then scans only the objects made since,
    microseconds instead of the ~100 ms a full pass over a node's ~130 000 start-up objects
    takes, which stalled the servo loop for five ticks a few times per 10 minutes (BENCHMARKS.md).
    """
    import gc
    gc.collect()
    gc.freeze()
    GC_PAUSES.install()


class GcPauses:
    """Pauses of Python's garbage collector in this process (`gc.callbacks`): collections per
    generation, the longest pause and the number over 5 ms, for `/diagnostics`."""

    SLOW_S = 0.005

    def __init__(self):
        self.collections = [0, 0, 0]
        self.max_s = 0.0
        self.slow = 0
        self._t0 = 0.0
        self._installed = False

    def _callback(self, phase: str, info: dict) -> None:
        if phase == 'start':
            self._t0 = time.perf_counter()
            return
        dt = time.perf_counter() - self._t0
        self.collections[min(int(info.get('generation', 0)), 2)] += 1
        if dt > self.max_s:
            self.max_s = dt
        if dt > self.SLOW_S:
            self.slow += 1

    def install(self) -> None:
        import gc
        if not self._installed:
            gc.callbacks.append(self._callback)
            self._installed = True

    def summary(self) -> dict:
        return {'gc_collections': '/'.join(map(str, self.collections)),
                'gc_max_pause_ms': f'{1e3 * self.max_s:.2f}', 'gc_pauses_over_5ms': self.slow}


#: The process's collector pauses (installed by :func:`freeze_startup_objects`).
GC_PAUSES = GcPauses()


#: Environment variable choosing the executor of every node and tool: ``events`` (default where
#: this rclpy has it) or ``single``.
EXECUTOR_ENV = 'ANTENNA_POINTING_EXECUTOR'


def make_executor(context=None):
    """The executor a node of this suite spins on: rclpy's EventsExecutor where this rclpy has
    it (``rclpy.experimental``, Jazzy 7.1.4 and newer), else the SingleThreadedExecutor.

    The events executor dispatches from C++; the SingleThreadedExecutor rebuilds its wait set in
    Python at every wake-up. `make bench`, six nodes at 50 Hz (BENCHMARKS.md): CPU of the six
    nodes 57 -> 28 % of a core (controller 24.0 -> 9.6 %), loop latency p99 2.18 -> 1.41 ms,
    lock-step 3.9x -> 7.5x real time; tick jitter p99 0.45 -> 1.6 ms (its timers are run from a
    C++ timer thread through the event queue).
    ``ANTENNA_POINTING_EXECUTOR=single`` selects the SingleThreadedExecutor. Spin it with
    `spin_until` or `spin_once`, never `spin()` (see `spin_until`)."""
    choice = os.environ.get(EXECUTOR_ENV, 'events').strip().lower()
    if choice not in ('events', 'single'):
        raise ValueError(f'{EXECUTOR_ENV}={choice!r}: use events or single')
    if choice == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:       # an rclpy older than 7.1.4
            pass
        else:
            return EventsExecutor(context=context)
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


def spin_until(executor, stop: Callable[[], bool] = lambda: False, context=None) -> None:
    """Spin `executor` in 0.1-s turns until `stop()` or its context is shut down.

    Never `executor.spin()`: the EventsExecutor of rclpy 7.1.6 (the PyPI Jazzy wheel) busy-waits
    in `spin()` (a whole core, measured) and does not return when the context shuts down;
    `spin_once(timeout_sec)` waits properly."""
    ctx = context if context is not None else rclpy.get_default_context()
    try:
        while not stop() and ctx.ok():
            executor.spin_once(timeout_sec=0.1)
    except Exception:
        if ctx.ok() and not stop():
            raise                  # a fault, not the context or executor shut down under us


def run_node(node_factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """Spin a node until SIGINT/SIGTERM; a bad parameter file ends it with a clear message, code 2.

    rclpy's own signal handler shuts the context down from inside the signal, which can land in
    the middle of a message take; here the signal only sets a flag, the executor finishes its
    current callback, and the node is destroyed and the context shut down in order.
    The executors are `make_executor()`'s (rclpy's EventsExecutor where it exists).
    A node with a ``servo_node`` attribute has its servo entities there: that node is spun in
    the main thread, the node itself (parameters) by a second executor in a
    background thread, so a slow parameter callback never delays a servo callback.
    """
    import signal
    from rclpy.signals import SignalHandlerOptions
    args = sys.argv if args is None else args
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # e.g. a malformed --params-file: rcl cannot parse it
        print(f'error: cannot start: {exc}', file=sys.stderr)
        return 2
    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = None
    try:
        executor = make_executor()
    except ValueError as exc:
        print(f'error: cannot start: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    side_executor = None
    side_thread = None
    try:
        # before the node exists: the ~100 ms collection must not land between a subscribed
        # node's ticks (it tripped the controller's 30 ms encoder watchdog after a restart)
        freeze_startup_objects()
        node = node_factory()
        sched = getattr(node, 'scheduling', None)
        if sched is not None:
            sched.apply()        # built at normal priority: now the servo phase's policy
        servo = getattr(node, 'servo_node', None)
        if servo is not None:
            executor.add_node(servo)
            side_executor = make_executor()
            side_executor.add_node(node)

            side_thread = threading.Thread(target=spin_until, args=(side_executor, stop.is_set),
                                           daemon=True)
            side_thread.start()
        else:
            executor.add_node(node)
        spin_until(executor, stop.is_set)
    except StartupError as exc:
        print(f'error: cannot start: {exc}', file=sys.stderr)
        return 2
    finally:
        stop.set()
        if side_thread is not None:
            side_thread.join(2.0)
            side_executor.shutdown()
        executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
