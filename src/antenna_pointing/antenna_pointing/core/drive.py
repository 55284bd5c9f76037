"""Nonlinear drive effects: dry friction, backlash, two-motor torque bias, dither (book Ch. 11.2-11.3).

The linear velocity loop of :mod:`antenna_pointing.core.models` (Fig. 2.8-2.9) lumps the two
motors of an axis into one and has neither friction nor backlash.  Those effects are not linear,
so they are simulated here by a *nonlinear drive/structure simulation* of one axis, stepped
sample by sample at the plant's internal rate; :class:`antenna_pointing.core.plant.VelocityLoopPlant`
uses it for the axes listed in ``PlantConfig.drive_axes`` only when a nonlinear effect (or the
plant-side dither) is enabled, and keeps its exact closed-form linear path otherwise.

Model (Fig. 11.21: velocity loop, drive with two motors and the torque-share circuit, motor and
gearbox with friction and backlash)
---------------------------------------------------------------------------------------------
:func:`two_motor_axis_model` builds, with python-control, the continuous linear part: the drive
of Fig. 2.8 with Table 2.1 values (as in :func:`models.velocity_loop_from`) but with the two
motors kept separate::

    u [deg/s] -> command amplifier -> v1                                  (common command)
    er_k = v1 - kt wm_k;  v2_k = kr tau2/(1+tau3 s) er_k + kr/(s(1+tau3 s)) (er_1+er_2)/2
                          (rate-loop PI of Fig. 2.8 split: proportional part per motor,
                           one common integrator, so the sum is the lumped PI exactly)
    ei_k = v2_k + vbias_k - kc io_k  ->  current loop k -> armature k -> io_k     k = 1, 2
    Jm dwm_k/dt = km io_k - Tg_k/N
    Tg_k = kg (thm_k/N - Np th_drive) + Tcorr_k                           (gearbox k)
    T_axis = Np (Tg_1 + Tg_2) + T_disturbance + T_friction                (at the pinions/wheels)
    structure (eq 2.14-2.32) driven by T_axis -> th_drive, w_drive, encoder, beam

With ``Tcorr = vbias = T_friction = 0`` it is exactly the linear model of Fig. 2.9 (the two
identical motors move together; checked in ``test/test_drive.py``).  The nonlinear elements
enter as the inputs ``Tcorr_k``, ``vbias_k`` and ``T_friction``, computed at each internal step
from the state and held over the step (zero-order hold, ZOH discretization eq 2.34 of the
linear part at the internal step):

* backlash, eq 11.21: the gearbox torque is the dead zone ``k(db - b sign(db))`` outside
  ``|db| <= b`` and 0 inside, ``db = thm/N - Np th_drive`` measured at the gearbox output
  (the "second gear"); it is obtained as the linear spring plus
  ``Tcorr = -kg clip(db, -b, b)``, so the (stiff) spring itself is integrated exactly and only
  the gap correction is held over a step;
* torque bias, Fig. 11.20-11.21b: the mean current command ``i_c = (v2_1 + v2_2)/(2 kc)``
  (the per-motor proportional rate feedback damps the motors' differential mode against
  their gearbox springs; one common integrator, as the single rate filter of Fig. 11.21b,
  leaves no undetermined static torque split; normalized
  ``a = i_c/i_max``, i.e. axis torque / max axis torque) is split into
  ``i_1,2 = i_max (a +- beta f(a))`` with ``f(a) = max(0, 1 - |a|/a_fade)``: the bias
  ``beta`` (fraction of the maximum motor torque) is largest at zero load and fades out at
  the load ``a_fade`` (:func:`torque_bias_profile`); implemented as the bias voltages
  ``vbias_k = kc (i_k - i_c)`` at the current-loop summing junctions;
* dry friction, eq 11.9-11.14 (Fig. 11.13-11.14): a torque ``T`` about the axis at the drive
  point (the wheels of the Green Bank Telescope, the pinions of the 34-m antenna), depending
  on the drive-point ("wheel") velocity ``v``.  ``|v| > v_t``: ``T = -Tc sign(v)`` (Coulomb,
  ``Tc = mu r F``, eq 11.10); ``|v| <= v_t``: the torque that stops the wheel at the next
  sample is computed from the discrete model, eq 11.13-11.14,
  ``T_stuck = -C_d (A_d x + B_dr r) / (C_d B_df)`` (``r`` = all other held inputs), the applied
  torque is ``T_d = -T_stuck`` and ``T = -min(|T_d|, Ts) sign(T_d)`` with ``Ts = alpha Tc``
  (eq 11.11).  Within the band and below stiction the wheel is thus held exactly at rest.
  That is ``friction_location = "drive_point"`` (Fig. 11.14, the Green Bank wheels).  With
  ``"motors"`` the friction sits in each gearbox on the motor shaft, as in the book's 34-m
  backlash model (Fig. 11.21d: "depends on the motor torque and motor speed"): inputs
  ``T_fric_m1, T_fric_m2``, the same law per motor with ``Tc/(2 N Np)``, ``Ts/(2 N Np)`` and the
  threshold ``v_t N Np`` on the motor rate, and the stuck torques of eq 11.14 solved jointly
  for the two motors (they couple through the gearboxes and the structure), a motor that needs
  more than its stiction breaking away (:func:`_motor_friction`).  In steady motion the axis
  sees the same friction either way; the difference is where it loads the drive: at the
  motors, the gears carry almost no torque at constant velocity, so without a torque bias they
  float in their backlash gaps.
* dither, eq 11.15 (:class:`Dither`): ``d(t) = d_o sin(2 pi t / t_o)`` added to the
  velocity input of the drives at the internal rate (Ch. 11.2.3: "injected just ahead of the
  non-linearity ... the velocity command at the telescope azimuth drives").

Stiffness / step size: the drive's fastest dynamics (current loops ~40 Hz, tau3, tau5 ~ 2 ms) and
the gearbox modes (a few Hz) are integrated exactly by the ZOH matrices; only the nonlinear
corrections are explicit (one internal step, 1 ms at 1 kHz), which is ample for these
frequencies (``omega dt < 0.3``).  A higher internal rate (``internal_rate_hz``) sub-steps further.

Per-motor currents ``io_k`` [A] and torques ``km io_k`` [N m], the gearbox torques, the
friction torque and regime, and the backlash state are reported by
:meth:`NonlinearAxis.drive_state`.  The currents are not limited (the current loops are
linear), so they are judged against two ratings instead (audit helper-132, F2; helper-145, R1):
``i_max = T_max / km`` (5.05 A, the book's 308/61 of Ch. 11.3.2) is the *continuous* (thermal)
rating, compared with the rms current over a 60-s window (:data:`CURRENT_RMS_WINDOW_S`; the
motors heat over minutes) by the plant; a *peak* rating, :func:`rated_peak_motor_current_a`,
bounds each step's |current|.  The book gives no peak current; this model's assumption is the
current its own drive needs at the rated acceleration (:data:`RATED_ACCEL_DEG_S2`, 0.4 deg/s^2,
"the drive capability ... applied to prevent overheating of the motors", Ch. 11.1.1) plus the
34-m friction, with a margin: in this model that acceleration takes 11.4 A (AZ) per motor
steadily, more than i_max, so an instantaneous comparison with i_max called every slew and
every 1.5-mdeg re-point an overload.  A stiction above the two motors' axis torque
``2 T_max N Np`` is reported by :func:`friction_overload_reason`.

Default values (34-m antenna, Ch. 11.3.2 test): the book's "1 A motor current <-> 61 motor
torque <-> 9.1e5 axis torque" fixes the motor-to-axis ratio (14918, our ``N_total``); in this
model 1 A is ``km = 1.787 N m`` per motor, so the friction seen as ``+-1 A`` per motor in Fig. 11.22
is ``Tc = 2 * 1.787 * 14920 = 5.33e4 N m`` about the axis, obtained from eq 11.10 with
``mu = 0.0015`` (hard steel, 0.0012-0.002), ``r = 9 m`` (lever arm of the friction forces
about the axis, ~ azimuth track radius) and ``F = 3.95e6 N`` (~400 t on the track).  The
maximum motor torque "308" (book units) against "61 per A" gives ``i_max = 5.05 A``, i.e.
``max_motor_torque_nm = 9.02``.  The backlash gap (not given) is 0.003 deg at the gearbox output:
``2 k b = 178 N m`` < the torque difference of a 15 % bias at the gearbox outputs (each motor
+-15 %, Fig. 11.20: ``2*0.15*9.02*354 = 958 N m``), as Ch. 11.3.1's "the torque bias Delta T
should be greater than 2kb" requires.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
import functools
import math

import numpy as np
from scipy.linalg import null_space
import control as ct

from . import models

__all__ = [
    "coulomb_torque_nm",
    "max_axis_torque_nm",
    "friction_overload_reason",
    "stiction_torque_nm",
    "friction_torque_nm",
    "stuck_torque_nm",
    "backlash_torque_nm",
    "torque_bias_profile",
    "backlash_bias_rule",
    "Dither",
    "DriveEffects",
    "validate_effects",
    "two_motor_axis_model",
    "NonlinearAxis",
    "steady_motion_state",
    "DEFAULT_MAX_MOTOR_TORQUE_NM",
    "RATED_ACCEL_DEG_S2",
    "PEAK_CURRENT_MARGIN",
    "CURRENT_RMS_WINDOW_S",
    "rated_peak_motor_current_a",
]

DEG = math.pi / 180.0
#: i_max * km = (308/61 A) * 1.787 N m/A (Ch. 11.3.2; see the module docstring).
DEFAULT_MAX_MOTOR_TORQUE_NM = 308.0 / 61.0 * models.DSN34M_DRIVE.km
#: the 34-m drives' rated acceleration, deg/s^2 (Ch. 11.1.1: "the acceleration limit thus
#: expresses the drive capability ... applied to prevent overheating of the motors. For the
#: 34-m antenna ... 0.4 deg/s^2"): a constant of the model, not the plant's accel_limit_deg_s2
RATED_ACCEL_DEG_S2 = 0.4
#: the margin of the peak current rating over the model's rated-acceleration current (the
#: model's assumption: the book gives no peak current)
PEAK_CURRENT_MARGIN = 1.2
#: the window of the rms current judged against the continuous rating i_max, s of plant time
#: (the motors heat over minutes; they start cold: the window is the full 60 s from the start)
CURRENT_RMS_WINDOW_S = 60.0


# --------------------------------------------------------------------------------------------
# Friction (eq 11.9-11.14)
# --------------------------------------------------------------------------------------------
def coulomb_torque_nm(mu: float, radius_m: float, normal_force_n: float) -> float:
    """Coulomb friction torque ``Tc = mu r F`` (eq 11.10)."""
    return float(mu) * float(radius_m) * float(normal_force_n)


def stiction_torque_nm(tc_nm: float, alpha: float) -> float:
    """Stiction (breakaway) torque ``Ts = alpha Tc`` (eq 11.11, alpha = 1.2-1.3)."""
    return float(alpha) * float(tc_nm)


def _sign(x: float) -> float:
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


def friction_torque_nm(v: float, applied_torque_nm: float, tc_nm: float, ts_nm: float,
                       v_threshold: float) -> float:
    """Dry friction torque of eq 11.9 (Fig. 11.13).

    ``|v| > v_t``: ``-Tc sign(v)``; ``|v| <= v_t``: ``-min(|T_d|, Ts) sign(T_d)`` with ``T_d``
    the total applied torque.  ``v`` and ``v_threshold`` in the same units.
    """
    if abs(v) > v_threshold:
        return -tc_nm * _sign(v)
    return -min(abs(applied_torque_nm), ts_nm) * _sign(applied_torque_nm)


def stuck_torque_nm(v_free_next: float, c_bf: float) -> float:
    """Friction torque that makes the next wheel velocity zero, eq 11.13-11.14.

    ``v_free_next = C_d (A_d x(i) + B_dr r(i))`` is the next velocity without friction and
    ``c_bf = C_d B_df`` the next velocity per unit friction torque.  The applied torque is its
    negative (``T_d = -T``).
    """
    return -v_free_next / c_bf


# --------------------------------------------------------------------------------------------
# Backlash (eq 11.21) and torque bias (Fig. 11.20)
# --------------------------------------------------------------------------------------------
def backlash_torque_nm(dbeta, gap, stiffness):
    """Gear torque of eq 11.21: 0 for ``|db| <= b``, ``k (db - b)`` above, ``k (db + b)`` below.

    Works elementwise on arrays.  ``gap`` (b) and ``dbeta`` in the same angle unit, ``stiffness``
    (k) in torque per that unit.
    """
    d = np.asarray(dbeta, dtype=float)
    t = stiffness * (d - np.clip(d, -gap, gap))
    return float(t) if t.ndim == 0 else t


def torque_bias_profile(load, bias_fraction: float, fade_fraction: float = 0.5):
    """Motor torques (fractions of the max motor torque) vs axis load, Fig. 11.20.

    ``load`` = axis torque / max axis torque (the common current command of the torque-share
    circuit, Fig. 11.21b).  Returns ``(m1, m2) = (a + beta f(a), a - beta f(a))`` with
    ``f(a) = max(0, 1 - |a|/fade_fraction)``: a counter-torque ``+-beta`` at zero load, faded
    out linearly up to the load ``fade_fraction`` where both motors share the load equally
    (``m1 + m2 = 2a`` always).  Elementwise on arrays.
    """
    a = np.asarray(load, dtype=float)
    f = np.maximum(0.0, 1.0 - np.abs(a) / fade_fraction)
    m1, m2 = a + bias_fraction * f, a - bias_fraction * f
    if m1.ndim == 0:
        return float(m1), float(m2)
    return m1, m2


def backlash_bias_rule(gap_deg: float, torque_bias_pct: float, max_motor_torque_nm: float,
                       drive: models.DriveParams = models.DSN34M_DRIVE) -> dict:
    """Ch. 11.3.1's sizing rule for the counter-torque: "if the stiffness of the gearbox is k and
    the backlash gap is b, the torque bias should be greater than 2kb".

    ``k`` is the drive's gearbox stiffness ``drive.kg`` (the spring of the linear drive, so the
    dead zone of eq 11.21 is that spring with the gap cut out), ``b`` the gap at the gearbox
    output in rad. The book's torque bias is "the torque difference" of the two drives; with
    ``torque_bias_pct`` beta each motor's offset (+-beta at zero load, Fig. 11.20's curves) it
    is ``Delta T = 2 beta T_max N`` at the gearbox outputs. Returns ``stiffness_nm_rad``,
    ``two_kb_nm``, ``bias_torque_nm`` (Delta T) and ``bias_needed_pct`` (the smallest beta
    meeting the rule, % of the maximum motor torque), ``bias_ok``. (The check compared one
    motor's offset with 2kb before, twice as strict as the book: audit, helper-52.) A zero gap
    (b = 0, no backlash) needs no bias: ``bias_ok`` (0 > 0 warned of gears floating in a gap
    that is not there: audit helper-132, F4).
    """
    k = float(drive.kg)
    two_kb = 2.0 * k * math.radians(gap_deg)
    per_pct = 2.0 * max_motor_torque_nm * drive.N / 100.0      # Delta T per % of beta
    bias = torque_bias_pct * per_pct
    return {"stiffness_nm_rad": k, "two_kb_nm": two_kb, "bias_torque_nm": bias,
            "bias_needed_pct": two_kb / per_pct,
            "bias_ok": bool(two_kb <= 0.0 or bias > two_kb)}


def max_axis_torque_nm(max_motor_torque_nm: float,
                       drive: models.DriveParams = models.DSN34M_DRIVE) -> float:
    """The largest torque the axis' two motors give about the axis, ``2 T_max N Np`` [N m]
    (2.69e5 N m for the 34-m's 9.02 N m motors)."""
    return 2.0 * float(max_motor_torque_nm) * drive.N * drive.n_pinion


def friction_overload_reason(e: "DriveEffects",
                             drive: models.DriveParams = models.DSN34M_DRIVE) -> str | None:
    """None unless the friction is on and its stiction ``Ts`` (eq 11.11) exceeds what the two
    motors can give about the axis, :func:`max_axis_torque_nm`; then the reason. The currents
    are not limited in this model (the linear current loops of Fig. 2.8 are unbounded), so
    such an axis still breaks away, on currents its motors cannot carry (the GBT-like plant of
    fig11_17_dither needs 158 % of them: audit helper-132, F2)."""
    if not e.friction_enabled:
        return None
    t_max = max_axis_torque_nm(e.max_motor_torque_nm, drive)
    ts, tc = e.stiction_torque_nm, e.coulomb_torque_nm
    if ts <= t_max:
        return None
    return (f"stiction Ts {ts:.3g} N m exceeds the two motors' maximum axis torque "
            f"2 T_max N Np = {t_max:.3g} N m ({100.0 * ts / t_max:.0f} %; Coulomb "
            f"{100.0 * tc / t_max:.0f} %): the drive breaks away only on currents above "
            f"{e.max_motor_torque_nm / drive.km:.3g} A per motor (not limited here)")


@functools.cache
def rated_peak_motor_current_a(axis: str = "az") -> float:
    """The peak current rating of a motor of the 34-m ``axis`` ('az' or 'el'), A: the model's
    assumption (the book gives no peak current; audit helper-145, R1).

    The largest |current| of the linear two-motor drive (nominal structure, Table 2.1 drive,
    no effects, 1-kHz steps) over the rated-acceleration profile the rate limiter passes: the
    rated acceleration :data:`RATED_ACCEL_DEG_S2` for 1 s, then its reverse to rest (the
    largest acceleration step, +a to -a, of every short re-point; the flexible structure
    rings up at each step: 15.0 A at the onset and 19.7 A at the reversal on AZ, against 11.4 A
    of steady acceleration), plus the current of the 34-m friction (Tc 5.33e4 N m: 1 A per
    motor, Fig. 11.22), times :data:`PEAK_CURRENT_MARGIN`.  AZ 24.9 A, EL 20.1 A: a drive
    within its rated acceleration is not overloaded (Ch. 11.1.1), a 0.18-deg/s dither at
    10-30 Hz (113-133 A) is."""
    if axis not in ("az", "el"):
        raise ValueError(f"axis must be 'az' or 'el' (got {axis!r})")
    d = models.DSN34M_DRIVE
    st = models.AZ_STRUCTURE if axis == "az" else models.EL_STRUCTURE
    dt = 1e-3
    ax = NonlinearAxis(two_motor_axis_model(d, st), dt, DriveEffects())
    ax.reset(0.0)
    a = RATED_ACCEL_DEG_S2
    t = np.arange(4000) * dt
    u = np.where(t < 1.0, a * t, np.maximum(a * (2.0 - t), 0.0))
    ax.run(list(u))
    pk = max(ax._last["peak_motor_current_a"])
    i_fric = DriveEffects().coulomb_torque_nm / (2.0 * d.N * d.n_pinion * d.km)
    return float(PEAK_CURRENT_MARGIN * (pk + i_fric))


# --------------------------------------------------------------------------------------------
# Dither (eq 11.15)
# --------------------------------------------------------------------------------------------
class Dither:
    """Harmonic velocity dither ``d(t) = d_o sin(2 pi f t)`` (eq 11.15, Ch. 11.2.2-11.2.3).

    Added to the velocity command of the drives.  Book (Green Bank Telescope): 30 Hz, 0.18 deg/s.
    ``sample_rate_hz`` (optional): the rate at which :meth:`step` is called; the frequency must
    then be below its Nyquist frequency (a 30-Hz dither at a 50-Hz servo rate would alias to
    20 Hz -- inject it at the drive's internal rate instead).
    """

    def __init__(self, amplitude_deg_s: float = 0.18, frequency_hz: float = 30.0,
                 enabled: bool = False, sample_rate_hz: float | None = None):
        self.sample_rate_hz = sample_rate_hz
        reason = self.validate(dict(amplitude_deg_s=amplitude_deg_s, frequency_hz=frequency_hz,
                                    enabled=enabled))
        if reason:
            raise ValueError(reason)
        self.amplitude_deg_s = float(amplitude_deg_s)
        self.frequency_hz = float(frequency_hz)
        self.enabled = bool(enabled)

    def validate(self, changes: dict) -> str | None:
        """None if the changes are acceptable, else the reason."""
        unknown = set(changes) - {"amplitude_deg_s", "frequency_hz", "enabled"}
        if unknown:
            return f"unknown dither parameter(s): {sorted(unknown)}"
        cur = {k: getattr(self, k, None) for k in ("amplitude_deg_s", "frequency_hz", "enabled")}
        cur.update(changes)
        a, f, e = cur["amplitude_deg_s"], cur["frequency_hz"], cur["enabled"]
        if not isinstance(e, (bool, np.bool_)):
            return f"dither_enabled must be a bool (got {e!r})"
        for name, v in (("amplitude_deg_s", a), ("frequency_hz", f)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                return f"dither_{name} must be a finite number (got {v!r})"
        if a < 0:
            return f"dither_amplitude_deg_s must be >= 0 (got {a})"
        if f <= 0:
            return f"dither_frequency_hz must be > 0 (got {f})"
        if self.sample_rate_hz is not None and f >= 0.5 * self.sample_rate_hz:
            return (f"dither_frequency_hz must be below the Nyquist frequency "
                    f"{0.5 * self.sample_rate_hz:g} Hz of its {self.sample_rate_hz:g}-Hz "
                    f"sample rate (got {f})")
        return None

    def set_params(self, **changes) -> None:
        """Apply changes (ValueError with the reason if invalid; state unchanged then)."""
        reason = self.validate(changes)
        if reason:
            raise ValueError(reason)
        for k, v in changes.items():
            setattr(self, k, float(v) if k != "enabled" else bool(v))

    def step(self, t_s: float, u_deg_s: float = 0.0, rate_min_deg_s: float = -math.inf,
             rate_max_deg_s: float = math.inf) -> float:
        """Dither velocity [deg/s] to add at time ``t_s`` (0 when disabled).

        ``u_deg_s`` and ``[rate_min_deg_s, rate_max_deg_s]``: the velocity command the dither
        is added to and the rates allowed there (a soft limit's braking envelope,
        :meth:`~antenna_pointing.core.controller.RateAccelLimiter.position_bounds`). Near a
        limit the dither fades so that ``u +- amplitude`` stays inside them: symmetric, because
        a clipped dither would be rectified into a drift away from the limit."""
        if not self.enabled or self.amplitude_deg_s == 0.0:
            return 0.0
        d = self.amplitude_deg_s * math.sin(2.0 * math.pi * self.frequency_hz * t_s)
        room = min(rate_max_deg_s - u_deg_s, u_deg_s - rate_min_deg_s)
        if room < self.amplitude_deg_s:
            d *= max(room, 0.0) / self.amplitude_deg_s
        return d


# --------------------------------------------------------------------------------------------
# Parameters of the nonlinear effects
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DriveEffects:
    """Parameters of the nonlinear drive effects of one axis (see the module docstring).

    friction_*: eq 11.9-11.14 (``Tc = mu r F`` about the axis, ``Ts = alpha Tc``, threshold on
    the drive-point velocity in deg/s, default 0.67 mdeg/s as in Ch. 11.2.1).
    friction_location: :data:`FRICTION_LOCATIONS`: ``"drive_point"`` (one friction at the
    wheels/pinions, Fig. 11.14, the Green Bank model) or ``"motors"`` (in each gearbox, on
    the motor shaft, Fig. 11.21d, the 34-m backlash model): there ``Tc``, ``Ts`` and the
    threshold are referred to each motor shaft, ``Tc/(2 N Np)``, ``v_t N Np``, so the axis sees
    the same total friction in steady motion.
    backlash_gap_deg: ``b`` of eq 11.21 at the gearbox output (0 = no gap).
    torque_bias_pct: counter-torque, % of the maximum motor torque (Fig. 11.20);
    torque_bias_fade_pct: axis load (% of the max) at which the bias has faded out.
    dither_*: plant-side velocity dither at the internal rate (eq 11.15).
    """

    friction_enabled: bool = False
    friction_mu: float = 0.0015
    friction_radius_m: float = 9.0
    friction_normal_force_n: float = 3.95e6
    friction_alpha: float = 1.25
    friction_velocity_threshold_deg_s: float = 0.00067
    friction_location: str = "drive_point"
    backlash_enabled: bool = False
    backlash_gap_deg: float = 0.003
    torque_bias_pct: float = 0.0
    torque_bias_fade_pct: float = 50.0
    max_motor_torque_nm: float = DEFAULT_MAX_MOTOR_TORQUE_NM
    dither_enabled: bool = False
    dither_amplitude_deg_s: float = 0.18
    dither_frequency_hz: float = 30.0

    @property
    def coulomb_torque_nm(self) -> float:
        return coulomb_torque_nm(self.friction_mu, self.friction_radius_m,
                                 self.friction_normal_force_n)

    @property
    def stiction_torque_nm(self) -> float:
        return stiction_torque_nm(self.coulomb_torque_nm, self.friction_alpha)

    @property
    def active(self) -> bool:
        """True if any effect needs the nonlinear simulation."""
        return bool(self.friction_enabled or self.backlash_enabled or self.torque_bias_pct > 0
                    or self.dither_enabled)


EFFECT_FIELDS = tuple(f.name for f in fields(DriveEffects))
#: where the dry friction acts (:attr:`DriveEffects.friction_location`)
FRICTION_LOCATIONS = ("drive_point", "motors")


def validate_effects(e: DriveEffects, internal_rate_hz: float | None = None) -> str | None:
    """None if the parameters are valid, else a human-readable reason."""
    for name in ("friction_enabled", "backlash_enabled", "dither_enabled"):
        if not isinstance(getattr(e, name), (bool, np.bool_)):
            return f"{name} must be a bool (got {getattr(e, name)!r})"
    if e.friction_location not in FRICTION_LOCATIONS:
        return (f"friction_location must be one of {FRICTION_LOCATIONS} "
                f"(got {e.friction_location!r})")
    for name in EFFECT_FIELDS:
        v = getattr(e, name)
        if name.endswith("_enabled") or name == "friction_location":
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return f"{name} must be a finite number (got {v!r})"
    if e.friction_mu < 0:
        return f"friction_mu must be >= 0 (got {e.friction_mu})"
    if e.friction_radius_m < 0:
        return f"friction_radius_m must be >= 0 (got {e.friction_radius_m})"
    if e.friction_normal_force_n < 0:
        return f"friction_normal_force_n must be >= 0 (got {e.friction_normal_force_n})"
    if e.friction_alpha < 1.0:
        return (f"friction_alpha must be >= 1 (stiction Ts = alpha Tc is not below the Coulomb "
                f"torque, eq 11.11; book: 1.2-1.3) (got {e.friction_alpha})")
    if e.friction_velocity_threshold_deg_s <= 0:
        return ("friction_velocity_threshold_deg_s must be > 0 (eq 11.9 needs a positive "
                f"threshold) (got {e.friction_velocity_threshold_deg_s})")
    if e.backlash_gap_deg < 0:
        return f"backlash_gap_deg must be >= 0 (a gap has no negative size) (got {e.backlash_gap_deg})"
    if not 0 <= e.torque_bias_pct < 100:
        return f"torque_bias_pct must be in [0, 100) (got {e.torque_bias_pct})"
    if not 0 < e.torque_bias_fade_pct <= 100:
        return f"torque_bias_fade_pct must be in (0, 100] (got {e.torque_bias_fade_pct})"
    if e.torque_bias_pct >= e.torque_bias_fade_pct:
        return (f"torque_bias_pct ({e.torque_bias_pct}) must be below torque_bias_fade_pct "
                f"({e.torque_bias_fade_pct}) or a motor torque would fall as the load rises")
    if e.max_motor_torque_nm <= 0:
        return f"max_motor_torque_nm must be > 0 (got {e.max_motor_torque_nm})"
    if not (math.isfinite(e.coulomb_torque_nm) and math.isfinite(e.stiction_torque_nm)):
        return ("the Coulomb torque mu r F (eq 11.10) and the stiction alpha Tc (eq 11.11) must "
                f"be finite (got {e.coulomb_torque_nm!r}, {e.stiction_torque_nm!r})")
    if e.dither_amplitude_deg_s < 0:
        return f"dither_amplitude_deg_s must be >= 0 (got {e.dither_amplitude_deg_s})"
    if e.dither_frequency_hz <= 0:
        return f"dither_frequency_hz must be > 0 (got {e.dither_frequency_hz})"
    if (internal_rate_hz is not None and e.dither_enabled
            and e.dither_frequency_hz >= 0.5 * internal_rate_hz):
        # checked when the dither is on (set on later: checked then): a plant at the lowest
        # internal rate, 50 Hz, refused to start with its dither off
        return (f"dither_frequency_hz must be below half the internal rate "
                f"({0.5 * internal_rate_hz:g} Hz) (got {e.dither_frequency_hz})")
    return None


# --------------------------------------------------------------------------------------------
# Linear part with two motors (Fig. 11.21)
# --------------------------------------------------------------------------------------------
#: inputs of :func:`two_motor_axis_model`
TM_INPUTS = ("u_deg_s", "T_dist", "Tcorr1", "Tcorr2", "vbias1", "vbias2", "T_fric",
             "T_fric_m1", "T_fric_m2")
#: outputs of :func:`two_motor_axis_model`
TM_OUTPUTS = ("thm1", "thm2", "th_drive", "w_drive", "v2", "io1", "io2", "wm1", "wm2",
              "encoder_deg", "encoder_rate_deg_s", "beam_deg")


def _siso(sys, inp: str, out: str, name: str) -> ct.StateSpace:
    s = ct.ss(sys)
    return ct.ss(s.A, s.B, s.C, s.D, inputs=[inp], outputs=[out], name=name)


def _gain(mat, inputs, outputs, name) -> ct.StateSpace:
    return ct.ss(np.zeros((0, 0)), np.zeros((0, len(inputs))), np.zeros((len(outputs), 0)),
                 np.atleast_2d(np.asarray(mat, dtype=float)), inputs=list(inputs),
                 outputs=list(outputs), name=name)


@models.built_once
def two_motor_axis_model(drive: models.DriveParams = models.DSN34M_DRIVE,
                         structure: models.AxisStructure = models.AZ_STRUCTURE) -> ct.StateSpace:
    """Continuous linear part of the two-motor axis (Fig. 11.21 with Fig. 2.8 drives).

    Inputs :data:`TM_INPUTS` (deg/s, N m at the axis, N m at gearbox outputs, V, N m at the
    axis, N m at each motor shaft), outputs :data:`TM_OUTPUTS` (motor angles rad,
    pinion-point axis angle rad and rate rad/s, rate-loop output V, currents A, motor rates
    rad/s, encoder deg and deg/s, beam deg).
    Requires ``drive.n_drives == 2``.
    """
    d = drive
    if d.n_drives != 2:
        raise ValueError(f"the two-motor drive model needs n_drives = 2 (got {d.n_drives})")
    s = ct.tf("s")
    np_, N = d.n_pinion, d.N
    blocks = [
        _gain([[DEG]], ["u_deg_s"], ["u_rad"], "cmd"),
        _siso(d.k1 * d.k5 / (1 + d.tau1 * s), "u_rad", "v1", "amp"),
        _gain([[0.5, 0.5]], ["v2_1", "v2_2"], ["v2"], "mean_current_command"),
        _gain([[0.5 * d.kt, 0.5 * d.kt]], ["wm1", "wm2"], ["vt"], "tach_mean"),
        ct.summing_junction(inputs=["v1", "-vt"], output="er", name="sum_rate"),
        _siso(d.kr / (s * (1 + d.tau3 * s)), "er", "v2i", "rate_integral"),
    ]
    for k in ("1", "2"):
        blocks += [
            _gain([[d.kt]], ["wm" + k], ["vt" + k], "tach" + k),
            ct.summing_junction(inputs=["v1", "-vt" + k], output="er" + k, name="sum_rate" + k),
            _siso(d.kr * d.tau2 / (1 + d.tau3 * s), "er" + k, "v2p" + k, "rate_prop" + k),
            ct.summing_junction(inputs=["v2p" + k, "v2i"], output="v2_" + k, name="sum_v2" + k),
            ct.summing_junction(inputs=["v2_" + k, "vbias" + k, "-vc" + k], output="ei" + k,
                                name="sum_cur" + k),
            _gain([[d.kc]], ["io" + k], ["vc" + k], "cur_sensor" + k),
            _siso(d.kf * d.ki * (1 + d.tau4 * s) / (s * (1 + d.tau5 * s)), "ei" + k, "vo" + k,
                  "cur_ctrl" + k),
            ct.summing_junction(inputs=["vo" + k, "-vb" + k], output="va" + k, name="sum_arm" + k),
            _gain([[d.kb]], ["wm" + k], ["vb" + k], "back_emf" + k),
            _siso(1 / (d.La * s + d.Ra), "va" + k, "io" + k, "armature" + k),
            ct.ss([[0.0, 1.0], [0.0, 0.0]],
                  [[0.0, 0.0, 0.0], [d.km / d.Jm, -1.0 / (N * d.Jm), 1.0 / d.Jm]],
                  np.eye(2), np.zeros((2, 3)), inputs=["io" + k, "Tg" + k, "T_fric_m" + k],
                  outputs=["thm" + k, "wm" + k], name="motor" + k),
            _gain([[d.kg / N, d.cg / N, -d.kg * np_, -d.cg * np_, 1.0]],
                  ["thm" + k, "wm" + k, "th_drive", "w_drive", "Tcorr" + k], ["Tg" + k],
                  "gearbox" + k),
        ]
    blocks += [
        _gain([[np_, np_, 1.0, 1.0]], ["Tg1", "Tg2", "T_dist", "T_fric"], ["T_ax"], "torque_sum"),
        models.modal_structure(structure),
        _gain(np.eye(3) / DEG, ["th_enc", "w_enc", "th_beam"],
              ["encoder_deg", "encoder_rate_deg_s", "beam_deg"], "to_deg"),
    ]
    return ct.interconnect(blocks, inputs=list(TM_INPUTS), outputs=list(TM_OUTPUTS),
                           name="two_motor_axis")


def steady_motion_state(sys_c: ct.StateSpace, rest_dir: np.ndarray, enc_index: int,
                        pos_deg: float, rate_deg_s: float, inputs=None) -> np.ndarray:
    """State of a velocity loop (input 0 = rate command, unity DC rate gain) in steady motion
    at ``rate_deg_s`` with the encoder output ``enc_index`` at ``pos_deg``: solves
    ``A x + B w = rest_dir v`` and ``C_enc x = pos`` (least squares, exact when consistent),
    ``w`` the held inputs (``inputs``, default the rate command ``v`` and nothing else: a
    steady wind torque among them gives the integrators that hold it and the structure's
    deflection under it). Used to switch between the linear and the nonlinear simulation
    without a jump."""
    Ac, Bc, Cc = np.asarray(sys_c.A), np.asarray(sys_c.B), np.asarray(sys_c.C)
    w = np.zeros(Bc.shape[1])
    if inputs is None:
        w[0] = rate_deg_s
    else:
        k = min(len(inputs), len(w))
        w[:k] = np.asarray(inputs, dtype=float)[:k]
    M = np.vstack([Ac, Cc[enc_index]])
    rhs = np.concatenate([rest_dir * rate_deg_s - Bc @ w, [pos_deg]])
    x, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    return x


def _motor_friction(w, w_free, m_bf, tc, ts, vt):
    """Dry friction on the two motor shafts (eq 11.9-11.14 applied per gearbox, Fig. 11.21d).

    ``w``: motor rates now, ``w_free``: their next values without friction, ``m_bf``: next
    rates per unit friction torque (2 x 2, the motors couple through the gearboxes).  A motor
    above the threshold gets ``-Tc sign(w)``; the stuck ones get the torques that stop them at
    the next sample (eq 11.14, solved jointly), each limited to the stiction ``Ts`` (a motor
    at the limit breaks away and the other is re-solved).  Returns ``(torques, regime)``,
    regime ``"breakaway"`` if one breaks away, else ``"stuck"`` if one is stuck, else
    ``"moving"``.  Without friction torque (``mu``, ``r`` or ``F`` zero: ``ts = 0``) the torques
    are zero and the regime follows the rates (``|Ts| / 0`` was NaN, read as "breakaway" at
    rest: audit helper-132, F3).
    """
    if ts <= 0.0:
        return np.zeros(2), ("moving" if np.any(np.abs(w) > vt) else "stuck")
    T = np.zeros(2)
    stuck = []
    for k in (0, 1):
        if w[k] > vt:
            T[k] = -tc
        elif w[k] < -vt:
            T[k] = tc
        else:
            stuck.append(k)
    # a moving motor that the Coulomb torque held over the step would reverse is stopped
    # instead (dry friction never drives a shaft back; it chattered through zero)
    nxt = w_free + m_bf @ T
    for k in (0, 1):
        if k not in stuck and nxt[k] * w[k] <= 0.0:
            stuck.append(k)
            T[k] = 0.0
    stuck.sort()
    if not stuck:
        return T, "moving"
    free = w_free + m_bf @ T
    regime = "stuck"
    if len(stuck) == 2:
        Ts = np.linalg.solve(m_bf, -free)
        over = np.abs(Ts) / ts
        if over.max() <= 1.0:
            return Ts, regime
        c = int(np.argmax(over))              # the motor that breaks away ...
        T[c] = ts if Ts[c] > 0 else -ts
        free = free + m_bf[:, c] * T[c]
        stuck = [1 - c]                       # ... and the other one re-solved
        regime = "breakaway"
    k = stuck[0]
    Tk = -free[k] / m_bf[k, k]
    if abs(Tk) > ts:
        Tk, regime = (ts if Tk > 0 else -ts), "breakaway"
    T[k] = Tk
    return T, regime


# --------------------------------------------------------------------------------------------
# The stepped nonlinear axis
# --------------------------------------------------------------------------------------------
_REGIMES = ("off", "moving", "stuck", "breakaway")


def _backlash_damping_reason(e: DriveEffects, drive: models.DriveParams) -> str | None:
    """Backlash is the gearbox spring with the gap cut out (eq 11.21); a gearbox damping
    ``cg`` would still pass torque with the teeth apart (267 N m at cg 2e4 while drive_state
    said 0: audit, helper-52), so the two together are refused."""
    if e.backlash_enabled and e.backlash_gap_deg > 0 and drive.cg != 0.0:
        return (f"backlash with gearbox damping cg = {drive.cg:g} N m s/rad is not modelled "
                "(the damping would pass torque inside the gap; the DSN drives have cg = 0)")
    return None


class NonlinearAxis:
    """One axis with friction, backlash and the two-motor torque bias, stepped at ``dt_s``.

    ``sys_c`` is :func:`two_motor_axis_model` (or any model with the same inputs/outputs).
    The state is the continuous model's state vector; :meth:`set_dt` re-discretizes keeping it.
    """

    def __init__(self, sys_c: ct.StateSpace, dt_s: float, effects: DriveEffects | None = None,
                 drive: models.DriveParams = models.DSN34M_DRIVE):
        self.sys_c = sys_c
        self.drive = drive
        self.effects = effects or DriveEffects()
        reason = (validate_effects(self.effects, 1.0 / dt_s)   # (a dither beyond Nyquist)
                  or _backlash_damping_reason(self.effects, drive))
        if reason:
            raise ValueError(reason)
        Ac, Cc = np.asarray(sys_c.A), np.asarray(sys_c.C)
        ns = null_space(Ac)
        if ns.shape[1] != 1:
            raise ValueError("two-motor model must have exactly one rigid-body mode")
        v = ns[:, 0]
        self.rest_dir = v / (Cc[TM_OUTPUTS.index("encoder_deg")] @ v)
        self.n = Ac.shape[0]
        self.x = np.zeros(self.n)
        self.t_s = 0.0
        self.set_dt(dt_s)
        self._last = dict(regime="off", friction_torque_nm=0.0,
                          motor_friction_torque_nm=(0.0, 0.0), tcorr=(0.0, 0.0),
                          peak_motor_current_a=(0.0, 0.0), current_sq_integral_a2s=(0.0, 0.0),
                          duration_s=0.0)

    # -- configuration
    def set_dt(self, dt_s: float) -> None:
        """Re-discretize at the internal step ``dt_s`` (state kept)."""
        self.reconfigure(self.effects, dt_s)

    def reconfigure(self, effects: DriveEffects, dt_s: float) -> None:
        """New effects and internal step together, validated against each other first (the
        dither against the new Nyquist) and then applied, or nothing is changed (ValueError).
        Set one after the other, a new rate was checked against the old effects: a plant
        going to 50 Hz with its 30-Hz dither turned off in the same change was refused half
        way, the axis kept the old step and ran 20x slow (audit helper-132, F1)."""
        reason = (validate_effects(effects, 1.0 / dt_s)
                  or _backlash_damping_reason(effects, self.drive))
        if reason:
            raise ValueError(reason)
        if dt_s != getattr(self, "dt_s", None):
            self._discretize(dt_s)
        self.effects = effects

    def _discretize(self, dt_s: float) -> None:
        sd = models.discretize(self.sys_c, dt_s)
        self.dt_s = float(dt_s)
        self.A = np.asarray(sd.A)
        B = np.asarray(sd.B)
        self.C = np.asarray(self.sys_c.C)
        self.D = np.asarray(self.sys_c.D)
        if np.any(self.D):
            raise ValueError("two-motor model must be strictly proper")
        self.B_other = B[:, :6].copy()
        self.b_fric = B[:, 6].copy()
        self.b_fric_m = B[:, 7:9].copy()            # friction torques on the motor shafts
        # (with the currents: their peak is tracked at no extra product per step)
        idx = [TM_OUTPUTS.index(k) for k in ("thm1", "thm2", "th_drive", "w_drive", "v2",
                                            "io1", "io2")]
        self.C_nl = self.C[idx].copy()
        self.c_w = self.C[TM_OUTPUTS.index("w_drive")].copy()
        self.c_bf = float(self.c_w @ self.b_fric)   # C_d B_df of eq 11.14 (rad/s per N m)
        self.cw_A = self.c_w @ self.A
        self.cw_B = self.c_w @ self.B_other
        # motor-shaft friction (Fig. 11.21d): next motor rates per unit friction torques (2 x 2)
        self.c_wm = self.C[[TM_OUTPUTS.index("wm1"), TM_OUTPUTS.index("wm2")]].copy()
        self.m_bf = self.c_wm @ self.b_fric_m
        self.c_io = self.C[[TM_OUTPUTS.index("io1"), TM_OUTPUTS.index("io2")]].copy()
        self.cwm_A = self.c_wm @ self.A
        self.cwm_B = self.c_wm @ self.B_other

    def set_model(self, sys_c: ct.StateSpace) -> None:
        """Another structure of the same layout (the AZ model at another elevation, Ch. 3.2.4):
        re-discretized, the state kept, as the linear path swaps its AZ model."""
        if np.asarray(sys_c.A).shape != np.asarray(self.sys_c.A).shape:
            raise ValueError("set_model: the new model has another state dimension")
        Ac, Cc = np.asarray(sys_c.A), np.asarray(sys_c.C)
        v = null_space(Ac)[:, 0]
        self.sys_c = sys_c
        self.rest_dir = v / (Cc[TM_OUTPUTS.index("encoder_deg")] @ v)
        self._discretize(self.dt_s)

    def set_effects(self, effects: DriveEffects) -> None:
        """Change the effect parameters (state kept: bumpless up to the physics)."""
        self.reconfigure(effects, self.dt_s)

    # -- state
    def steady_state(self, pos_deg: float, rate_deg_s: float = 0.0,
                     torque_nm: float = 0.0) -> np.ndarray:
        """State of steady motion at ``rate_deg_s`` passing ``pos_deg`` under a held torque
        ``torque_nm`` at the axis (linear part, no effects; the velocity input, command plus
        velocity disturbance, is the rate)."""
        return steady_motion_state(self.sys_c, self.rest_dir,
                                   TM_OUTPUTS.index("encoder_deg"), pos_deg, rate_deg_s,
                                   inputs=[rate_deg_s, torque_nm])

    def reset(self, pos_deg: float, rate_deg_s: float = 0.0, t_s: float = 0.0,
              torque_nm: float = 0.0) -> None:
        self.x = self.steady_state(pos_deg, rate_deg_s, torque_nm)
        self.t_s = float(t_s)

    def outputs(self) -> np.ndarray:
        """``[encoder_deg, encoder_rate_deg_s, beam_deg]``."""
        return self.C[9:12] @ self.x

    # -- stepping
    def run(self, u_seq, torque_nm: float = 0.0, vdist_deg_s: float = 0.0) -> None:
        """Advance ``len(u_seq)`` internal steps; ``u_seq[j]`` is the (limited) rate command
        held over step ``j``; the disturbances are held over the whole call."""
        if len(u_seq) == 0:
            return                              # (nothing stepped: the last state stands)
        e = self.effects
        d = self.drive
        N, np_, kg, kc = d.N, d.n_pinion, d.kg, d.kc
        gap = e.backlash_gap_deg * DEG if e.backlash_enabled else 0.0
        beta = e.torque_bias_pct / 100.0
        afade = e.torque_bias_fade_pct / 100.0
        i_max = e.max_motor_torque_nm / d.km
        fric_m = e.friction_enabled and e.friction_location == "motors"
        fric = e.friction_enabled and not fric_m
        tc = e.coulomb_torque_nm
        ts = e.stiction_torque_nm
        vt = e.friction_velocity_threshold_deg_s * DEG
        ratio = 2.0 * N * np_                    # axis torque per motor-shaft torque, both motors
        tcm, tsm, vtm = tc / ratio, ts / ratio, vt * N * np_
        Cwm, Mbf, cwmA, cwmB, bfm = self.c_wm, self.m_bf, self.cwm_A, self.cwm_B, self.b_fric_m
        Tm = np.zeros(2)
        dith = e.dither_enabled and e.dither_amplitude_deg_s > 0
        w_d = 2.0 * math.pi * e.dither_frequency_hz
        a_d = e.dither_amplitude_deg_s
        A, Bo, bf, Cn = self.A, self.B_other, self.b_fric, self.C_nl
        cwA, cwB, cbf = self.cw_A, self.cw_B, self.c_bf
        x = self.x
        t = self.t_s
        dt = self.dt_s
        uo = np.zeros(6)
        uo[1] = torque_nm
        regime, T = "off", 0.0
        c1 = c2 = 0.0
        # the largest |current| of each motor over the call: the current loops are linear and
        # unbounded, so a demand above i_max is carried, and only reported (audit helper-132, F2)
        pk1 = pk2 = 0.0
        sq1 = sq2 = 0.0                          # sum of io^2 over the steps: the rms current
        for u in u_seq:
            y = Cn @ x
            a1, a2 = abs(y[5]), abs(y[6])     # the currents at the start of the step
            if a1 > pk1:
                pk1 = a1
            if a2 > pk2:
                pk2 = a2
            sq1 += a1 * a1
            sq2 += a2 * a2
            uin = u + vdist_deg_s
            if dith:
                uin += a_d * math.sin(w_d * t)
            uo[0] = uin
            if gap > 0.0:
                pin = np_ * y[2]
                b1 = y[0] / N - pin
                b2 = y[1] / N - pin
                c1 = -kg * (b1 if -gap <= b1 <= gap else (gap if b1 > 0 else -gap))
                c2 = -kg * (b2 if -gap <= b2 <= gap else (gap if b2 > 0 else -gap))
                uo[2], uo[3] = c1, c2
            if beta > 0.0:
                a = y[4] / (kc * i_max)
                f = 1.0 - abs(a) / afade
                vb = kc * i_max * beta * f if f > 0.0 else 0.0
                uo[4], uo[5] = vb, -vb
            if fric:
                v = y[3]
                v_free = cwA @ x + cwB @ uo     # the next rate without friction
                T = -tc if v > vt else tc if v < -vt else 0.0
                # eq 11.9 outside the band, unless the Coulomb torque held over the step
                # would reverse the wheel: dry friction stops it, it never drives it back
                # (at 50 Hz internal, or a small v_t, it chattered through zero for good)
                if abs(v) > vt and (v_free + cbf * T) * v > 0.0:
                    regime = "moving"
                else:  # eq 11.13-11.14: torque stopping the wheel at the next sample
                    T = -v_free / cbf
                    if T > ts:
                        T, regime = ts, "breakaway"
                    elif T < -ts:
                        T, regime = -ts, "breakaway"
                    else:
                        regime = "stuck"
                x = A @ x + Bo @ uo + bf * T
            elif fric_m:
                Tm, regime = _motor_friction(Cwm @ x, cwmA @ x + cwmB @ uo, Mbf, tcm, tsm, vtm)
                x = A @ x + Bo @ uo + bfm @ Tm
            else:
                x = A @ x + Bo @ uo
            t += dt
        io = self.c_io @ x                        # ... and at the end of the last one
        pk1, pk2 = max(pk1, abs(io[0])), max(pk2, abs(io[1]))
        self.x = x
        self.t_s = t
        t_axis = float(T) if fric else (0.5 * ratio * float(Tm[0] + Tm[1]) if fric_m else 0.0)
        self._last = dict(regime=regime if e.friction_enabled else "off",
                          friction_torque_nm=t_axis,
                          motor_friction_torque_nm=(float(Tm[0]), float(Tm[1])),
                          tcorr=(float(c1), float(c2)),
                          peak_motor_current_a=(float(pk1), float(pk2)),
                          current_sq_integral_a2s=(float(sq1 * dt), float(sq2 * dt)),
                          duration_s=float(len(u_seq) * dt))

    # -- reporting
    def drive_state(self) -> dict:
        """Per-motor currents [A] and torques [N m], gearbox torques at the gearbox outputs
        [N m], friction torque about the axis [N m] and regime, backlash state; the motors'
        maximum current ``i_max = T_max / km`` [A], the largest |current| of each motor over the
        last :meth:`run` and ``current_over_max`` (one of them above ``i_max`` at some step: not
        an overload by itself, i_max is the continuous rating, judged on the 60-s rms by
        :meth:`core.plant.VelocityLoopPlant.motor_overload`; audit helper-145, R1)."""
        d = self.drive
        y = self.C @ self.x
        io1, io2 = float(y[5]), float(y[6])
        pin = d.n_pinion * y[2]
        db = (float(y[0] / d.N - pin), float(y[1] / d.N - pin))
        gap = self.effects.backlash_gap_deg * DEG if self.effects.backlash_enabled else 0.0
        tg = tuple(float(d.kg * (b - min(max(b, -gap), gap))) for b in db)
        return {
            "motor_current_a": (io1, io2),
            "motor_torque_nm": (d.km * io1, d.km * io2),
            "gear_torque_nm": tg,
            "gear_angle_rad": db,
            "in_gap": tuple(bool(gap > 0 and abs(b) <= gap) for b in db),
            "friction_torque_nm": self._last["friction_torque_nm"],
            "motor_friction_torque_nm": self._last["motor_friction_torque_nm"],
            "friction_regime": self._last["regime"],
            "drive_rate_deg_s": float(y[3] / DEG),
            "max_motor_current_a": self.max_motor_current_a,
            "peak_motor_current_a": self._last["peak_motor_current_a"],
            "current_over_max": self.current_over_max,
        }

    @property
    def max_motor_current_a(self) -> float:
        """``i_max = T_max / km`` [A] (5.05 A for the 34-m, Ch. 11.3.2): the continuous rating."""
        return float(self.effects.max_motor_torque_nm / self.drive.km)

    @property
    def current_over_max(self) -> bool:
        """A motor's current went above :attr:`max_motor_current_a` in the last :meth:`run`."""
        return bool(max(self._last["peak_motor_current_a"]) > self.max_motor_current_a)
