"""PID position controller (book eq 10.2, Ch. 10.1, Table 10.1; Ch. 8.5.5 LP system).

``K(s) = kp + ki/s + kd s/(tau s + 1)`` -- the PID of eq 10.2 with the derivative filtered by a
first-order lag of time constant ``tau_s`` (``tau_s = 0``: pure backward difference).  With the
velocity loop the output is the velocity command (Fig. 10.1a); without it (single-loop control,
Fig. 10.1b, ``PlantConfig(velocity_loop=False)``) the output drives the torque command directly
-- the PI alone cannot stabilize the ``J s^2`` plant (eq 10.6, Routh-Hurwitz), the derivative
term can (eq 10.7: ``J s^3 + kd s^2 + kp s + ki``, stable for positive gains with
``kd kp > J ki``; the book's "stable for kd > 0" leaves out that condition: kd 0.1, kp 1, ki 1
on J = 1 diverges; the node's stability guard refuses such gains).

Per tick (``dt = dt_s``; the same command preprocessor, limiters and anti-windup as
:class:`~antenna_pointing.core.controller.PIAxisController`)::

    rp, rp_rate = CPP(r)            if cpp else  (r, r_rate)          eq 11.1-11.7
    e   = rp - y
    x   = -y if d_on_measurement else e                                derivative input
    d_f = (tau d_f + (x - x_prev)) / (tau + dt)                        filtered dx/dt
    uo  = kp e + ki ei + kd d_f  (+ rp_rate if feedforward)            eq 10.2, Ch. 7.5
    u   = accel_limit(rate_limit(uo))                                  Fig. 3.7
    ei += dt (e - kaw (uo - u))     if antiwindup else  dt e           eq 11.8

(backward-Euler discretization of ``kd s/(tau s + 1)``).  ``d_on_measurement=True`` puts the
derivative on the encoder only (``-kd s y``, no derivative kick on command steps): the closed loop
is then ``(kp s + ki)/(J s^3 + kd s^2 + kp s + ki)`` instead of eq 10.7.  This is what makes the
book's Fig. 10.2a / 10.3a results (3.5 s settling and 0.6 Hz bandwidth for BOTH rigid loops)
consistent with the Table 10.1 gains: with the derivative on the error, the ``kd s^2`` zero of
eq 10.7 gives the loop without velocity feedback a 21 Hz bandwidth and a 0.02 s settling time.  :meth:`PIDAxisController.set_params`
is bumpless: the filtered derivative ``d_f`` is stored without ``kd``, a change of
``d_on_measurement`` starts it at the new signal's derivative (``-rate`` on the encoder, 0 on
the error), and after a gain change the integral is re-solved so that the unlimited output for
the last inputs is unchanged. A hand-over (:func:`~antenna_pointing.core.switching.handover`)
starts ``d_f`` the same way.

Single-loop mode (``single_loop=True``, the plant's ``velocity_loop`` false): the output is the
drive (torque) command, so nothing in the drive limits the antenna's rate. The rate, the
acceleration and the soft limits are then carried by the preprocessed command, which the PID follows
(eq 11.1-11.7 with the soft-limit braking envelope of
:meth:`~antenna_pointing.core.controller.RateAccelLimiter.envelope_bounds` on ``rp``, from
``rp``'s distance to the limits): the CPP must be on, and the feedforward (a rate added to a
velocity command, Ch. 7.5) and ``d_on_measurement`` (the CPP leaves no step to kick the
derivative; on the encoder alone the PID lags the braking command past the limit) off. The preprocessed command alone did not hold them for gains that track it loosely (a triple
pole at -0.5 rad/s: 214 mdeg past a soft limit, 19 % over the rate limit; audit helper-160, F1),
so the torque is also bounded from the axis's own state, its rate estimate
(:func:`~antenna_pointing.core.controller.observe_rate`): one tick of it may not take the rate
beyond the rate limit or the braking envelope of the encoder position
(:meth:`~antenna_pointing.core.controller.RateAccelLimiter.drive_bounds`). The output, a torque, is clipped to ``+-accel_limit_deg_s2``
(the torque of the rated acceleration of the unit-inertia Ch. 10 models, as the plant clips its
drive command without the velocity loop; no slew limit:
:attr:`RateAccelLimiter.drive_command`). Before, the rate limits and the envelope acted on that
torque as if it were a rate, and the single-loop PID ran 2-50 deg past a soft limit
(``test_single_loop_pid_stops_at_the_soft_limits``).

Gains of Table 10.1 (rigid antenna, ``J = 1``): :data:`TABLE_10_1`.  ROS parameter names of the
position controller node for this type: :data:`NODE_PARAMS` (``pid_kp``, ``pid_ki``, ``pid_kd``,
``pid_tau_s``).
"""

from __future__ import annotations

from .controller import (AxisServoState, DEFAULT_DT_S, PIAxisController, _check_gain,
                         bad_inputs, brake_on_bad_inputs, bumpless_target, cpp_switched_on,
                         held_at_final_limit, observe_rate,
                         note_offset, solve_handover_integral)

__all__ = ["PIDAxisController", "TABLE_10_1", "NODE_PARAMS", "PID_KEYS", "LP_PID",
           "single_loop_reason"]

#: Table 10.1: controller gains of the rigid antenna (J = 1 N m s^2/rad).
TABLE_10_1 = {
    "with_velocity_loop": dict(ko=10.0, kd=0.0, kp=2.2, ki=1.4),
    "without_velocity_loop": dict(ko=0.0, kd=130.0, kp=300.0, ki=240.0),
}
#: PID of the LP configuration of the LMT (Ch. 8.5.5): kp 10, ki 6, kd 5.
LP_PID = dict(kp=10.0, ki=6.0, kd=5.0)
#: Constructor keys of the PID proper (the shared CPP / limiter / anti-windup keys come on top).
PID_KEYS = ("kp", "ki", "kd", "tau_s", "d_on_measurement", "single_loop")

#: Node parameters (name, default, description, min, max) of the ``pid`` controller type.
NODE_PARAMS = (
    ("pid_kp", 2.2, "PID proportional gain (eq 10.2; Table 10.1 with velocity loop: 2.2)",
     0.0, 1.0e4),
    ("pid_ki", 1.4, "PID integral gain, 1/s^2 with the velocity loop (eq 10.2; Table 10.1: "
     "1.4)", 0.0, 1.0e4),
    ("pid_kd", 0.0, "PID derivative gain, dimensionless with the velocity loop (eq 10.2; "
     "Table 10.1: 0 with, 130 without the velocity loop)", 0.0, 1.0e4),
    ("pid_tau_s", 0.01, "time constant of the derivative filter kd s/(tau s + 1), s "
     "(0 = plain backward difference)", 0.0, 10.0),
    ("pid_d_on_measurement", False, "derivative on the encoder only (no derivative kick); "
     "the Fig. 10.2 results need it", None, None),
)


def single_loop_reason(p: dict) -> str | None:
    """Why the PID parameter set ``p`` cannot run single-loop (module doc), else None."""
    if not p.get("single_loop", False):
        return None
    if not p["cpp"]:
        return ("single_loop needs cpp true: without the velocity loop the output is the drive "
                "torque, and only the preprocessed command (eq 11.1-11.7, with the soft-limit "
                "braking on it) bounds the antenna's rate and keeps it inside the soft limits")
    if p["d_on_measurement"]:
        return ("single_loop needs d_on_measurement false: the preprocessed command has no step "
                "to kick the derivative, and on the encoder alone the PID lags the braking "
                "command past the soft limit (0.14 deg at kp 10, ki 6, kd 5)")
    if p["feedforward"]:
        return ("single_loop needs feedforward false: the feedforward adds the command rate to "
                "a velocity command (Ch. 7.5); without the velocity loop the output is the "
                "drive torque")
    return None


class PIDAxisController(PIAxisController):
    """Discrete PID position controller with feedforward, CPP, anti-windup and limiters.

    Same interface as :class:`~antenna_pointing.core.controller.PIAxisController`
    (``step(r_deg, r_rate_deg_s, y_deg) -> (u, AxisServoState)``, ``reset``, ``validate``,
    bumpless ``set_params``, ``params``); see the module doc for the control law.  Parameters:
    ``kp``, ``ki``, ``kd`` (>= 0), ``tau_s`` (derivative filter, >= 0), ``d_on_measurement``
    (bool) and the shared ``kaw``,
    ``feedforward``, ``antiwindup``, ``cpp``, ``cpp_ko``, ``cpp_kv``, ``cpp_beta``,
    ``cpp_accel_fraction``, ``rate_limit_deg_s``, ``accel_limit_deg_s2``.  There is no
    ``ki_guard``: eq 7.10 is a property of the PI around an integrator, not of the PID (the
    Table 10.1 gains violate it and are stable).

    Defaults: the Table 10.1 gains with the velocity loop (kp 2.2, ki 1.4, kd 0), ``tau_s`` 0.01.
    """

    PARAMS = ("kp", "ki", "kd", "tau_s", "d_on_measurement", "single_loop", "kaw", "feedforward", "antiwindup", "cpp", "cpp_ko",
              "cpp_kv", "cpp_beta", "cpp_accel_fraction", "rate_limit_deg_s",
              "accel_limit_deg_s2")
    _BOOLS = ("feedforward", "antiwindup", "cpp", "ki_guard", "d_on_measurement", "single_loop")
    _GAINS = ("kp", "ki", "kd", "tau_s", "kaw", "cpp_ko", "cpp_kv", "cpp_beta")

    def __init__(self, dt_s: float = DEFAULT_DT_S, kp: float = 2.2, ki: float = 1.4,
                 kd: float = 0.0, tau_s: float = 0.01, d_on_measurement: bool = False,
                 single_loop: bool = False, kaw: float = 2.0,
                 feedforward: bool = False, antiwindup: bool = True, cpp: bool = False,
                 cpp_ko: float = 0.88, cpp_kv: float = 5.0, cpp_beta: float = 20.0,
                 cpp_accel_fraction: float = 0.9, rate_limit_deg_s: float = 0.8,
                 accel_limit_deg_s2: float = 0.4, y0_deg: float = 0.0):
        # the PI constructor validates through our _validate_full and sets every PARAMS key
        self.kd, self.tau_s, self.d_on_measurement, self.single_loop = 0.0, 0.0, False, False
        self._pid_init = dict(kd=kd, tau_s=tau_s, d_on_measurement=d_on_measurement,
                              single_loop=single_loop)
        super().__init__(dt_s, kp=kp, ki=ki, kaw=kaw, feedforward=feedforward,
                         antiwindup=antiwindup, cpp=cpp, cpp_ko=cpp_ko, cpp_kv=cpp_kv,
                         cpp_beta=cpp_beta, cpp_accel_fraction=cpp_accel_fraction,
                         rate_limit_deg_s=rate_limit_deg_s,
                         accel_limit_deg_s2=accel_limit_deg_s2, ki_guard=False, y0_deg=y0_deg)
        reason = self._validate_full(self.params() | self._pid_init)
        if reason:
            raise ValueError(reason)
        self.kd, self.tau_s = float(kd), float(tau_s)
        self.d_on_measurement = d_on_measurement
        self.single_loop = single_loop
        self.limiter.drive_command = single_loop
        self._x_prev = self._dsignal(self._last_r, self._last_y)
        del self._pid_init

    # -- parameters ---------------------------------------------------------------------
    def params(self) -> dict:
        return {k: getattr(self, k) for k in self.PARAMS}

    def _validate_full(self, p: dict) -> str | None:
        p = dict(p)
        p.setdefault("ki_guard", False)
        p.setdefault("kd", getattr(self, "kd", 0.0))
        p.setdefault("tau_s", getattr(self, "tau_s", 0.0))
        p.setdefault("d_on_measurement", getattr(self, "d_on_measurement", False))
        p.setdefault("single_loop", getattr(self, "single_loop", False))
        for k in ("kd", "tau_s"):
            reason = _check_gain(k, p[k])
            if reason:
                return reason
        for k in ("d_on_measurement", "single_loop"):
            if not isinstance(p[k], bool):
                return f"{k} must be a bool (got {p[k]!r})"
        reason = single_loop_reason(p)
        if reason:
            return reason
        if p["ki_guard"] is not False:
            return "ki_guard is not a PID parameter (eq 7.10 applies to the PI only)"
        base = {k: v for k, v in p.items()
                if k not in ("kd", "tau_s", "d_on_measurement", "single_loop")}
        reason = super()._validate_full(base)
        if reason:
            return reason
        return None

    def validate(self, changes: dict) -> str | None:
        """None if ``changes`` are valid, else why not; ``single_loop`` is fixed when the
        controller is built (a change turned its output from a rate into a torque, silently:
        audit helper-77, L4)."""
        if ("single_loop" in changes and hasattr(self, "single_loop")
                and changes["single_loop"] != self.single_loop):
            return ("single_loop is set when the controller is built (its output is a rate "
                    "with the velocity loop, a torque without it): build another controller")
        return super().validate(changes)

    def _uo_at_last_inputs(self) -> float:
        if self.cpp:
            ref, ref_rate = self.preprocessor.rp_deg, self.preprocessor.u_deg_s
        else:
            ref, ref_rate = self._last_r, self._last_r_rate
        uo = self.kp * (ref - self._last_y) + self.ki * self.ei + self.kd * self.d_f
        if self.feedforward:
            uo += ref_rate
        return uo

    def set_params(self, **changes) -> None:
        """Apply changes bumplessly (ValueError, state untouched, if invalid).

        If ``kp``, ``ki``, ``kd``, ``feedforward`` or ``cpp`` changed and the new ``ki > 0``,
        the integral is re-solved so that the unlimited output for the last inputs is
        unchanged; ``tau_s`` changes keep the filtered derivative (no jump).  With ``ki = 0``
        the output limiter bounds the transient (as the PI).
        """
        reason = self.validate(changes)
        if reason:
            raise ValueError(reason)
        changes = {k: (v if k in self._BOOLS else float(v)) for k, v in changes.items()}
        uo_before = self._uo_at_last_inputs()
        cpp_was_on = self.cpp
        for k, v in changes.items():
            setattr(self, k, v)
        p = self.params()
        self.limiter.set_params(rate_limit_deg_s=p["rate_limit_deg_s"],
                                accel_limit_deg_s2=p["accel_limit_deg_s2"])
        self.preprocessor.set_params(**self._cpp_kwargs(p))
        if self.cpp and not cpp_was_on:
            cpp_switched_on(self)
        self.limiter.drive_command = self.single_loop
        if "d_on_measurement" in changes or self.cpp != cpp_was_on:
            # restart the difference from the new signal (the cpp switch moves the reference
            # from r to rp or back: a kick of the whole remaining step, uo -65 deg/s at kd
            # 0.5, and the anti-windup moved the integral; audit helper-59)
            ref = self.preprocessor.rp_deg if self.cpp else self._last_r
            self._x_prev = self._dsignal(ref, self._last_y)
        if "d_on_measurement" in changes:
            # the new signal's derivative (-rate on the encoder): the old one's kept gave
            # kd times the rate of output transient, 115 mdeg on a 0.1-deg/s ramp at kd 1
            # (audit helper-77, H1); the integral is re-solved against it below
            self.d_f = self._steady_derivative(self._last_u)
        if any(k in changes for k in ("kp", "ki", "kd", "feedforward", "cpp",
                                      "d_on_measurement")) and self.ki > 0:
            after = self._uo_at_last_inputs()
            target = bumpless_target(self, uo_before, after)
            if target is not None:
                self.ei += (target - after) / self.ki

    # -- state --------------------------------------------------------------------------
    def reset(self, y_deg: float, r_deg: float | None = None) -> None:
        """Hold at ``y_deg`` (as the PI); the derivative filter starts at rest with the
        error of the held command."""
        super().reset(y_deg, r_deg)
        self._y_tick, self._v_est = None, 0.0        # (the bad-input brake: at rest, no reading)
        self.d_f = 0.0
        self._x_prev = self._dsignal(self._last_r, self._last_y)
        self._x_stale = False

    def _steady_derivative(self, rate_deg_s: float) -> float:
        """The filtered derivative ``d_f`` of an axis tracking at ``rate_deg_s`` (the velocity
        command, which the velocity loop follows): ``-rate`` on the encoder
        (``d_on_measurement``), 0 on the error (steady while tracking)."""
        return -float(rate_deg_s) if getattr(self, "d_on_measurement", False) else 0.0

    def _dsignal(self, ref: float, y: float) -> float:
        """Input of the derivative term: the error, or ``-y`` (``d_on_measurement``)."""
        return -y if getattr(self, "d_on_measurement", False) else ref - y

    def handover_from(self, y_deg: float, r_deg: float, r_rate_deg_s: float,
                      u_deg_s: float, cpp_state: tuple | None = None,
                      uo_held: float | None = None) -> None:
        """Take over mid-track with output ``u_deg_s`` (see :func:`core.switching.handover`;
        ``cpp_state``: ``(r_prev, rp, rate)`` of the preprocessor, default a profile from the
        antenna at ``u_deg_s``; ``uo_held``: the outgoing unlimited output when it was held at a
        bound, :func:`core.controller.solve_handover_integral`)."""
        self.reset(y_deg, r_deg)
        self.limiter.reset(u_deg_s)
        if self.cpp:
            c = cpp_state or (r_deg, y_deg, u_deg_s)
            self.preprocessor.restore(c)
        self._last_r, self._last_r_rate, self._last_y = r_deg, r_rate_deg_s, y_deg
        self._last_u = self._last_uo = u_deg_s
        ref = self.preprocessor.rp_deg if self.cpp else r_deg
        self._x_prev = self._dsignal(ref, y_deg)
        # the derivative of the moving axis: at rest (reset), kd u came in unabsorbed with
        # the derivative on the encoder, 115 mdeg on a 0.1-deg/s ramp at kd 1 (audit
        # helper-77, H1). (d_on_measurement is off in single-loop mode, where u is a torque.)
        self.d_f = self._steady_derivative(u_deg_s)
        # the output sent, from the reference the PID will use (held: left held)
        solve_handover_integral(self, u_deg_s, self.ki, uo_held)

    def step(self, r_deg: float, r_rate_deg_s: float, y_deg: float,
             offset_deg: float | None = None) -> tuple[float, AxisServoState]:
        """One servo tick (module doc). Returns ``(u, AxisServoState)``; ``u`` is the limited
        output (velocity command with the velocity loop, drive command without it).
        ``offset_deg``: the pointing correction in ``r_deg``, not fed forward
        (:class:`~antenna_pointing.core.controller.CommandPreprocessor`)."""
        if bad_inputs(r_deg, r_rate_deg_s, y_deg, offset_deg):
            self._x_stale = True
            return brake_on_bad_inputs(self, r_deg, y_deg)
        if self.single_loop:   # the soft limits brake the preprocessed command (module doc)
            lo, hi = self.limiter._with_switches(
                *self.limiter.envelope_bounds(self.preprocessor.rp_deg))
            ref, ref_rate, cpp_limited, gain = self.preprocessor.step(r_deg, lo, hi,
                                                                      offset_deg)
        elif self.cpp:
            ref, ref_rate, cpp_limited, gain = self.preprocessor.step(r_deg,
                                                                      offset_deg=offset_deg)
        else:
            ref, ref_rate, cpp_limited, gain = r_deg, r_rate_deg_s, False, 0.0
        note_offset(self, offset_deg)
        e = ref - y_deg
        dt = self.dt_s
        v_est = None
        if self.single_loop:    # the rate: the drive's state bounds (audit helper-160, F1)
            v_est = observe_rate(self, y_deg)       # and the brake on bad inputs
        x = -y_deg if self.d_on_measurement else e
        if getattr(self, "_x_stale", False):
            # the first good tick after bad ones: the difference restarts here (the whole
            # gap's change in one tick kicked the output, audit helper-77, L2)
            self._x_prev, self._x_stale = x, False
        self.d_f = (self.tau_s * self.d_f + (x - self._x_prev)) / (self.tau_s + dt)
        self._x_prev = x
        uo = self.kp * e + self.ki * self.ei + self.kd * self.d_f
        if self.feedforward:
            uo += ref_rate
        u, rate_lim, acc_lim = self.limiter.step(uo, y_deg, v_est)
        if held_at_final_limit(self, e, r_deg, y_deg, uo):
            pass
        elif self.antiwindup:
            self.ei += dt * (e - self.kaw * (uo - u))                  # eq 11.8
        else:
            self.ei += dt * e
        self._last_r, self._last_r_rate, self._last_y = r_deg, r_rate_deg_s, y_deg
        self._last_uo, self._last_u = uo, u
        self.braked = False             # (brake_on_bad_inputs)
        return u, AxisServoState(r_deg, ref, y_deg, 1000.0 * e, self.ei, u, uo, rate_lim,
                                 acc_lim, cpp_limited, gain)

