"""wind_disturbance: steady wind torques and wind gusts (Ch. 5) at the plant inputs, as a ROS 2 node.

Thin adapter over `core.wind`: a timer at `output_rate_hz` (default 50 Hz) publishes (lock-step:
one message per /encoder tick, the gust filter discretized for the tick period, below)

* the steady wind torques about AZ and EL (eq 5.1-5.10, Table 5.1; `SteadyWind`) for the yaw angle
  `direction_deg - antenna azimuth` and the antenna elevation taken from /encoder (AZ 0 / EL 45
  until the first encoder message), if `steady_enabled`;
* the gusts of `gust_model` (Fig. 5.8; `GustGenerator`), if `gusts_enabled`:
  model 2: axis torques `az_torque_nm`, `el_torque_nm` (added to the steady torques);
  model 3: velocities at the velocity-loop input `az_velocity_deg_s`, `el_velocity_deg_s`
  (eq 5.39-5.40, drive gain `drive_gain_nms_deg`);
  model 1: the dish force `dish_force_n` (eq 5.26-5.27, book force scaling) and its moment
  about each axis, split by the yaw angle (`core.wind.model1_plant_disturbance`): the part that
  rocks the dish in `az_dish_moment_nm`, `el_dish_moment_nm` (front wind: EL, side wind: AZ),
  the rest added to `az_torque_nm`, `el_torque_nm`.

A plant consuming the message adds `az_torque_nm`/`el_torque_nm` to its torque inputs,
`az_velocity_deg_s`/`el_velocity_deg_s` to its velocity inputs and the dish moments to the
structure at the dish (`VelocityLoopPlant.step(..., disturbance=...)` keys of the same names).

Wind speed: `mean_speed_m_s` is the canonical parameter.  `mean_speed_kmh` is a convenience: -1
(default) means unused; setting it to a value >= 0 (at start-up or at runtime, alone or together
with `mean_speed_m_s`) sets `mean_speed_m_s = mean_speed_kmh / 3.6` -- **km/h wins** when both
are given in one request (of two requests before a tick, the later wins).  After
`mean_speed_m_s` is set alone, a used `mean_speed_kmh` is re-synced to it.

Lock-step: the Davenport filter (eq 5.16-5.17) is discretized for its sample period, and in
lock-step one sample is one /encoder tick, whatever `output_rate_hz` says.  The tick period is
measured from the stamps of the first two ticks of a run (their difference over the difference
of their tick numbers, so a dropped sample does not double it) and the filters are
re-discretized for it (`GustGenerator.set_dt`: the gusts continue, no jump); the first tick of a
run is stepped at 1/`output_rate_hz`.  Before, a 1-kHz plant (params/lmt50m.yaml) stepped the
filter of 0.02 s once per 1 ms: the gusts ran 20 times fast in sim time, their energy moved from
0.1-1 Hz into the 1-5 Hz of the structural modes, and /diagnostics said OK (audit helper-115).
/diagnostics reports the period in use (`step_s`) and WARNs when the tick period changed
mid-run (the filter follows it) or lies outside the 1/`output_rate_hz` range (0.001-1 s).

Topics
  sub /encoder            antenna_interfaces/EncoderState     az_deg, el_deg (non-finite dropped)
  pub /wind_disturbance   antenna_interfaces/WindDisturbance  output rate (lock-step: per tick)
  pub /diagnostics        diagnostic_msgs/DiagnosticArray     1 Hz
"""
from __future__ import annotations


from antenna_interfaces.msg import EncoderState, WindDisturbance
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from antenna_pointing.core import wind
from antenna_pointing.core.lockstep import wind_disturbance
from antenna_pointing.nodes.common import diagnostics_timer, servo_timer
from antenna_pointing.nodes.common import (dropped_stale_sample, offer_encoder,
                                           LOCKSTEP_PARAM, SCHEDULING_PARAMS, DiagnosticState,
                                           InputGuard, LockstepGate, ParameterBridge, ParamSpec,
                                           position_reject_reason, publish_diagnostics, run_node,
                                           stamp_to_ns, StartupError, ThreadScheduling,
                                           use_sim_time)

NODE_NAME = 'wind_disturbance'

PARAMS = [
    LOCKSTEP_PARAM,
    ParamSpec('mean_speed_m_s', wind.kmh_to_m_s(32.0), 'Mean wind speed v_m (m/s), canonical '
              '(Table 5.2: 32 km/h = 8.89 m/s).', min=0.0, max=100.0),
    ParamSpec('mean_speed_kmh', -1.0, 'Convenience: mean wind speed in km/h; -1 = unused. When set '
              '(>= 0) it sets mean_speed_m_s = value/3.6 (km/h wins if both are set).',
              min=-1.0, max=360.0),
    ParamSpec('direction_deg', 0.0, 'Wind direction (deg, same frame as azimuth); yaw angle = '
              'direction - azimuth (the book, Ch. 5.1.3, gives the difference, not its sign: '
              'the other order flips the steady AZ torque).', min=-360.0, max=360.0),
    ParamSpec('terrain_z_m', 20.0, 'Height of the dish centre above ground z (eq 5.15), m; at '
              'least 10 x terrain_z0_m (the log law; gust intensity alpha <= 0.43).', min=0.01, max=1000.0),
    ParamSpec('terrain_z0_m', 0.15, 'Terrain roughness height z0 (eq 5.15), m (Goldstone 0.1-0.3).',
              min=1e-4, max=100.0),
    ParamSpec('gust_model', 2, 'Gust model (Fig. 5.8): 1 force on the dish, 2 torque at the drives, '
              '3 velocity at the velocity-loop input (eq 5.39-5.40; a plant without its velocity '
              'loop leaves it out, WARN). Model 3 differentiates the gust torque (std ~ v^2 / '
              'sqrt(dt)): velocity_loop_plant drops samples above its 10 deg/s garbage bound, '
              'at 1000 Hz from about 60 m/s (25 % at 100 m/s), at 200 Hz 0.6 % at 100 m/s, at '
              '50 Hz none up to 100 m/s.', min=1, max=3, choices=(1, 2, 3)),
    ParamSpec('steady_enabled', True, 'Publish the steady (mean) wind torques (Ch. 5.1).'),
    ParamSpec('gusts_enabled', True, 'Publish the wind gusts (Ch. 5.2).'),
    ParamSpec('seed', 0, 'Seed of the gust white noise (a change restarts the noise stream).',
              min=0, max=2**31 - 1),
    ParamSpec('drive_gain_nms_deg', wind.KD_34M, 'Model 3: drive gain kd of filter F (eq 5.39-5.40), '
              'N m s/deg (34-m: 1.1e8).', min=1.0, max=1e12),
    ParamSpec('output_rate_hz', 50.0, 'Publication rate; the Davenport filter is discretized for '
              'it (eq 5.17 at 50 Hz): a change rebuilds the gust filters, their states drawn to '
              'continue the gusts reached (no jump). Lock-step: one output per /encoder tick, the '
              'filter discretized for the tick period measured from the stamps (diagnostics '
              'step_s); this rate gives only the first tick of a run (a change is refused). '
              'With gust_model 3 a high rate at a storm speed exceeds velocity_loop_plant\'s '
              '10 deg/s bound (see gust_model).',
              min=1.0, max=1000.0),
]

#: the tick periods the gust filter is built for (s): 1/output_rate_hz of its range
STEP_RANGE_S = (1e-3, 1.0)


def same_period(a_s: float, b_s: float) -> bool:
    """Two sample periods equal up to the rounding of nanosecond stamps (the plant's tick of
    1/300 s is 3333333 ns): a re-discretization for a rounding would draw new filter states."""
    return abs(a_s - b_s) <= max(2e-9, 1e-6 * max(abs(a_s), abs(b_s)))


_GUST_KEYS = {'mean_speed_m_s': 'mean_speed_m_s', 'terrain_z_m': 'z_m', 'terrain_z0_m': 'z0_m',
              'gust_model': 'model', 'seed': 'seed', 'drive_gain_nms_deg': 'kd_nms_deg',
              'direction_deg': 'direction_deg'}


def _effective_speed(values: dict, changes: dict) -> float:
    """mean_speed_m_s after `changes`, with the km/h convenience (km/h wins)."""
    kmh = changes.get('mean_speed_kmh')
    if kmh is not None and kmh >= 0:
        return wind.kmh_to_m_s(kmh)
    return values['mean_speed_m_s']


def gust_kwargs(values: dict) -> dict:
    return {core: values[ros] for ros, core in _GUST_KEYS.items()}


def gust_changes(values: dict, changes: dict) -> dict:
    """The GustGenerator keyword changes of accepted parameter `changes` (`values` already
    holds them, mean_speed_m_s the effective speed): only what changed. The core restarts the
    white-noise stream on a `seed` among its changes, and every change used to pass the seed
    again, so a speed or direction sweep replayed the same gusts at each step."""
    return {core: values[ros] for ros, core in _GUST_KEYS.items()
            if ros in changes or (ros == 'mean_speed_m_s' and 'mean_speed_kmh' in changes)}


#: every parameter the node declares (the README tables come from this list)
ALL_PARAMS = PARAMS + SCHEDULING_PARAMS

class WindDisturbanceNode(Node):

    def __init__(self):
        super().__init__(NODE_NAME)
        self.params = ParameterBridge(self, ALL_PARAMS, self._validate)
        self.scheduling = ThreadScheduling(self, self.params.values)
        v = self.params.values
        if v['mean_speed_kmh'] >= 0:       # km/h given at start-up: it wins
            v['mean_speed_m_s'] = wind.kmh_to_m_s(v['mean_speed_kmh'])
            self.set_parameters([Parameter('mean_speed_m_s', value=v['mean_speed_m_s'])])
            self.params.take_pending()
        self.dt_s = 1.0 / v['output_rate_hz']
        try:
            self.steady = wind.SteadyWind(v['direction_deg'], v['mean_speed_m_s'])
            self.gusts = wind.GustGenerator(dt_s=self.dt_s, **gust_kwargs(v))
        except ValueError as exc:
            raise StartupError(str(exc)) from exc
        self.guard = InputGuard(self)
        self.az_deg, self.el_deg = 0.0, 45.0
        self.encoder_seen = False
        self.published = 0
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        self.pub = self.create_publisher(WindDisturbance, 'wind_disturbance', qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        # /encoder arrives at the servo rate and is only read for the yaw angle: a deeper queue,
        # so a stalled executor (a busy machine) drops no sample unseen and unchecked
        self.create_subscription(EncoderState, 'encoder', self._on_encoder,
                                 QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                                            history=HistoryPolicy.KEEP_LAST))
        self.lockstep = v['lockstep']
        if self.lockstep:
            # one gust step per /encoder tick, stamped with it, the filter discretized for the
            # tick period (measured on the first two ticks: _lockstep_period)
            use_sim_time(self)
            self.gate = LockstepGate(())
            self.gate.on_restart = self._lockstep_restart
            self.lock_last_ns = None
            self.lock_last_tick = None
            self.lock_period_s = None       # the tick period of this run (None: not measured)
            self.period_changes = 0         # mid-run changes of the tick period (this run)
            self.period_note = ''           # the last of them, for /diagnostics
            self.timer = None
        else:
            self.timer = servo_timer(self, self.dt_s, self._tick, False)
        diagnostics_timer(self, self._diagnostics)
        self.get_logger().info(
            f'wind {v["mean_speed_m_s"]:.3g} m/s from {v["direction_deg"]:g} deg, gust model '
            f'{v["gust_model"]}, {v["output_rate_hz"]:g} Hz')

    # -- parameters -------------------------------------------------------------------------
    def _validate(self, candidate: dict, changes: dict) -> str | None:
        kmh = candidate['mean_speed_kmh']
        if -1.0 < kmh < 0.0:
            return f'mean_speed_kmh must be -1 (unused) or >= 0 (got {kmh})'
        cand = dict(candidate)
        cand['mean_speed_m_s'] = _effective_speed(candidate, changes)
        if 'output_rate_hz' in changes and getattr(self, 'lockstep', False):
            # (the reason said 'set the servo rate instead', which changes nothing here: the
            # node never reads the servo rate, it measures the tick period: audit helper-115)
            return ('output_rate_hz cannot change in lock-step: one gust step per /encoder '
                    'tick, the filter discretized for the tick period measured from the stamps '
                    f'(diagnostics step_s, now {self.dt_s:g} s); output_rate_hz, read at start, '
                    'only gives the first tick of a run its period')
        if not hasattr(self, 'gusts'):
            # start-up: check the whole set with a throw-away core object
            try:
                wind.GustGenerator(dt_s=1.0 / cand['output_rate_hz'], **gust_kwargs(cand))
            except ValueError as exc:
                return str(exc)
            return None
        return (self.gusts.validate(gust_kwargs(cand))
                or self.steady.validate({'direction_deg': cand['direction_deg'],
                                         'mean_speed_m_s': cand['mean_speed_m_s']}))

    def _apply_params(self) -> None:
        changes = self.params.take_pending()
        if not changes:
            return
        v = self.params.values
        seq = self.params.change_seq
        if ('mean_speed_kmh' in changes and 'mean_speed_m_s' in changes
                and seq.get('mean_speed_m_s', 0) > seq.get('mean_speed_kmh', 0)):
            # two requests before this tick, m/s the later: it wins (km/h wins only when both
            # come in one request; the later m/s request was discarded, and the node ran at
            # the earlier km/h: audit helper-67)
            changes = {k: x for k, x in changes.items() if k != 'mean_speed_kmh'}
        speed = _effective_speed(v, changes)
        kmh_used = 'mean_speed_kmh' in changes and changes['mean_speed_kmh'] >= 0
        v['mean_speed_m_s'] = speed
        if 'output_rate_hz' in changes and self.timer is not None:
            # eq 5.17 is discretized for the sample period: new filters that continue the
            # gusts reached (GustGenerator.set_dt), a new timer
            self.dt_s = 1.0 / v['output_rate_hz']
            self.gusts.set_dt(self.dt_s)
            self.destroy_timer(self.timer)
            self.timer = servo_timer(self, self.dt_s, self._tick, False)
        changed = gust_changes(v, changes)
        if changed:
            self.gusts.set_params(**changed)
        self.steady.set_params(direction_deg=v['direction_deg'], mean_speed_m_s=speed)
        # keep the two speed parameters consistent (outside the on-set callback)
        if kmh_used:
            self.set_parameters([Parameter('mean_speed_m_s', value=speed)])
        elif 'mean_speed_m_s' in changes and v['mean_speed_kmh'] >= 0:
            kmh = wind.m_s_to_kmh(speed)
            if abs(kmh - v['mean_speed_kmh']) > 1e-9 * max(1.0, kmh):
                self.set_parameters([Parameter('mean_speed_kmh', value=kmh)])
        self.get_logger().info(f'applied {changes}')

    # -- inputs -----------------------------------------------------------------------------
    def _on_encoder(self, msg: EncoderState) -> None:
        reason = position_reject_reason(msg.az_deg, msg.el_deg)
        if reason:
            self.guard.drop('/encoder', reason)
            return
        if dropped_stale_sample(self, msg):
            return
        self.az_deg, self.el_deg = msg.az_deg, msg.el_deg
        self.encoder_seen = True
        if self.lockstep:
            t_ns = stamp_to_ns(msg.header.stamp)
            offer_encoder(self, msg,
                          lambda: self._lockstep_tick(t_ns, int(msg.tick), msg.header.stamp),
                          repeat=lambda: self.pub.publish(self.last_msg))

    def _lockstep_restart(self, old_ns: int, new_ns: int) -> None:
        """The plant started over (LockstepGate): the gust series starts over from its seed,
        so a restarted run meets the gusts a new run meets (the series went on, and the first
        period was taken for a change of the servo rate): the filters go back to the first
        tick's period 1/output_rate_hz, and the new run's tick period is measured again."""
        self.get_logger().warning(f'lock-step time went from {old_ns * 1e-9:.3f} to '
                                  f'{new_ns * 1e-9:.3f} s (the plant started over): the gusts '
                                  'start over from their seed')
        self.lock_last_ns = self.lock_last_tick = self.lock_period_s = None
        self.period_changes, self.period_note = 0, ''
        self.dt_s = 1.0 / self.params.values['output_rate_hz']
        self.gusts.reset(dt_s=self.dt_s)

    def _lockstep_tick(self, t_ns: int, tick: int, stamp) -> None:
        if self.lock_last_ns is not None and t_ns > self.lock_last_ns:
            # the period over the ticks between the two samples (a sample dropped for its
            # content, or lost, is not a period of two ticks); without tick numbers, the stamps
            n = tick - self.lock_last_tick if tick > self.lock_last_tick else 1
            self._lockstep_period((t_ns - self.lock_last_ns) * 1e-9 / n)
        self.lock_last_ns, self.lock_last_tick = t_ns, tick
        self._tick(stamp)

    def _lockstep_period(self, period_s: float) -> None:
        """The gust filter's sample period from the /encoder tick period: eq 5.17 is the ZOH of
        eq 5.16 for one sample period, and in lock-step a sample is one tick. Stepping the
        filter of 1/output_rate_hz once per tick scaled sim time by the ratio of the two
        (20 at 1 kHz: audit helper-115). A run's first period sets it; a later change (a
        plant that changed its rate, another plant's ticks) is followed and reported."""
        if self.lock_period_s is not None and same_period(period_s, self.lock_period_s):
            return
        old = self.lock_period_s
        self.lock_period_s = period_s
        if old is not None:
            self.period_changes += 1
            self.period_note = (f'the /encoder tick period changed mid-run from {old:g} to '
                                f'{period_s:g} s (the gust filter follows it)')
            self.get_logger().warning(f'lock-step: {self.period_note}')
        if not same_period(period_s, self.dt_s):
            if old is None:
                self.get_logger().info(
                    f'lock-step: /encoder tick period {period_s:g} s: the gust filter is '
                    f'discretized for it (1/output_rate_hz = {self.dt_s:g} s gave the first '
                    'tick only)')
            self.gusts.set_dt(period_s)
            self.dt_s = period_s

    # -- output -----------------------------------------------------------------------------
    def _tick(self, stamp=None) -> None:
        self._apply_params()
        v = self.params.values
        msg = WindDisturbance()
        msg.header.stamp = self.get_clock().now().to_msg() if stamp is None else stamp
        msg.header.frame_id = 'antenna'
        msg.mean_speed_m_s = float(v['mean_speed_m_s'])
        msg.direction_deg = float(v['direction_deg'])
        msg.gust_model = int(v['gust_model'])
        w = wind_disturbance(self.steady, self.gusts, self.az_deg, self.el_deg,
                             v['steady_enabled'], v['gusts_enabled'])
        msg.az_velocity_deg_s, msg.el_velocity_deg_s = w['az_velocity_deg_s'], \
            w['el_velocity_deg_s']
        msg.dish_force_n = w['dish_force_n']
        msg.az_dish_moment_nm, msg.el_dish_moment_nm = w['az_dish_moment_nm'], \
            w['el_dish_moment_nm']
        msg.az_torque_nm, msg.el_torque_nm = w['az_torque_nm'], w['el_torque_nm']
        self.pub.publish(msg)
        self.last_msg = msg
        self.published += 1

    def _diagnostics(self) -> None:
        v = self.params.values
        level = DiagnosticStatus.OK if self.encoder_seen else DiagnosticStatus.WARN
        message = ('publishing' if self.encoder_seen else
                   'publishing; no /encoder yet (yaw from AZ 0, EL 45)')
        # the gust filter's sample period (lock-step: the /encoder tick period once measured)
        values = {'published': self.published, 'mean_speed_m_s': v['mean_speed_m_s'],
                  'gust_model': v['gust_model'], 'alpha': f'{self.gusts.alpha:.4f}',
                  'step_s': f'{self.dt_s:g}'}
        if self.lockstep:
            values['encoder_period_s'] = ('nan' if self.lock_period_s is None  # (not yet)
                                          else f'{self.lock_period_s:g}')
            values['encoder_period_changes'] = self.period_changes
            warn = []
            if self.period_changes:
                warn.append(f'lock-step: {self.period_note}')
            lo, hi = STEP_RANGE_S
            if self.lock_period_s is not None and \
                    not (lo - 1e-12 <= self.lock_period_s <= hi + 1e-12):
                warn.append(f'lock-step: /encoder tick period {self.lock_period_s:g} s outside '
                            f'{lo:g}-{hi:g} s (the range of 1/output_rate_hz): the gust filter '
                            'is used at a period it is not checked for')
            if warn:
                level = max(level, DiagnosticStatus.WARN)
                message = '; '.join(warn + [message])
        st = DiagnosticState(level, message, values)
        publish_diagnostics(self, self.pub_diag, st, self.guard, self.params)

def main(args=None) -> int:
    return run_node(WindDisturbanceNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
