"""Stepped two-axis antenna plant: velocity loops + drive limiters + encoders (Fig. 3.7).

:class:`VelocityLoopPlant` simulates the azimuth and elevation velocity loops (book Ch. 2,
:mod:`antenna_pointing.core.models`) at an internal rate (default 1 kHz).  The commanded rate
passes the drive rate and acceleration limiters of Fig. 3.7 at the internal rate, the encoder
reading is quantized and corrupted by Gaussian noise, and the true RF-beam angle (encoder plus
structural deformation) is reported as well.  Disturbance inputs (Ch. 5.2): the wind torque about
each axis (gust model 2 and the steady wind), a velocity at the velocity-loop input (model 3) and
the wind moment on the dish (model 1), which enters the 34-m structure with the modal
displacement at the dish (:func:`core.wind.dish_force_velocity_loop`).  Without the velocity
loop (Ch. 10) the model-3 velocity input is not applied: it is defined at the velocity-loop
input only (eq 5.39-5.40).

Speed: the continuous models are discretized once (zero-order hold, eq 2.34).  A call to
:meth:`VelocityLoopPlant.step` holds the commands over ``n`` internal steps; the piecewise
linear limited command (a ramp at the acceleration limit followed by a constant) is propagated
in closed form with cached multi-step matrices ``A^m``, ``sum A^k B`` and
``sum A^(m-1-k) B k`` -- so a servo tick costs a few small matrix-vector products per axis
independently of the internal rate, while being exactly equal to stepping the internal-rate
discrete model sample by sample.

Nonlinear drive (Ch. 11.2-11.3): with friction (eq 11.9-11.14), backlash (eq 11.21), a two-motor
torque bias (Fig. 11.20) or the plant-side velocity dither (eq 11.15) enabled, the axes in
``PlantConfig.drive_axes`` are simulated instead by :class:`core.drive.NonlinearAxis` (the
Fig. 2.8 drive with its two motors kept separate, the structure, and the nonlinear torques
computed at each internal step), sample by sample; switching either way at runtime starts the
other simulation in steady motion at the current position and rate.  Per-motor currents and
torques: :meth:`VelocityLoopPlant.drive_state`.
"""

from __future__ import annotations

from dataclasses import dataclass, asdict, fields, replace
import copy
import math

import numpy as np
from scipy.linalg import null_space
import control as ct

from . import models
from . import drive as _drive

__all__ = ["PlantConfig", "PlantSample", "VelocityLoopPlant"]

_MODELS = ("dsn34m", "rigid", "lmt50m")
_VELOCITY_CONTROLLERS = ("pi", "lqg")
_AZ_ELEVATION_BIN_DEG = 5.0  # AZ model re-discretized per 5 deg of elevation (Ch. 3.2.4)


@dataclass
class PlantConfig:
    """Plant configuration.

    model: ``'dsn34m'`` (34-m antenna, Fig. 2.8-2.9) or ``'rigid'`` (eq 2.3 with ``rigid_inertia``
    J [N m s^2/rad] and ``rigid_ko`` [N m s/rad]).  Limits (Fig. 3.7, 34-m values 0.8 deg/s and
    0.4 deg/s^2) act on the commanded rate at ``internal_rate_hz``.  ``encoder_resolution_deg``: encoder
    quantization step (0 = none); ``encoder_noise_deg``: 1-sigma Gaussian noise; ``seed``: noise
    generator seed.  ``velocity_loop=False`` (Ch. 10, single-loop control): the drive's
    tachometer feedback is removed and the step input is the drive (torque) command instead of
    the velocity command (``rigid``: ``J s^2`` plant, eq 10.5, :func:`models.rigid_torque_plant`;
    ``dsn34m``: Fig. 10.6, :func:`models.dsn34m_no_velocity_loop`); the Fig. 3.7 limiters then
    act on that command (use ``limits_enabled=False`` for the book's linear analysis).
    ``model='lmt50m'``: the LMT-like 50-m telescope with its PI velocity loop (Ch. 8.5.3,
    :func:`models.lmt50m_velocity_loop`; the PP and PL systems of Fig. 8.21) or, with
    ``velocity_controller='lqg'``, its LQG velocity loop (Ch. 8.5.5,
    :func:`lmt.lqg_velocity_loop_c`; the LP and LL systems).  ``az_elevation_dependent``: use the elevation-dependent azimuth model of
    Ch. 3.2.4 (otherwise the 45-deg "mean model").
    """

    model: str = "dsn34m"
    internal_rate_hz: float = 1000.0
    rate_limit_deg_s: float = 0.8
    accel_limit_deg_s2: float = 0.4
    encoder_resolution_deg: float = 0.0
    encoder_noise_deg: float = 0.0
    seed: int = 0
    rigid_inertia: float = 1.0
    rigid_ko: float = 20.0
    limits_enabled: bool = True
    velocity_loop: bool = True
    velocity_controller: str = "pi"
    az_elevation_dependent: bool = False
    # Nonlinear drive effects (Ch. 11.2-11.3, core.drive.DriveEffects): when any is enabled the
    # axes in drive_axes ('az', 'el', 'both') run the sample-by-sample two-motor simulation
    # (core.drive.NonlinearAxis, dsn34m velocity loop only); otherwise the exact linear path.
    drive_axes: str = "az"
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
    max_motor_torque_nm: float = _drive.DEFAULT_MAX_MOTOR_TORQUE_NM
    dither_enabled: bool = False
    dither_amplitude_deg_s: float = 0.18
    dither_frequency_hz: float = 30.0
    # Final limit switches (the drive's hardware limits, beyond the position controller's soft
    # limits): with the axis at or past one, a command further into it is braked to zero rate
    # (through the acceleration limiter) and only a command out of it passes (driving out of
    # the limit); PlantSample.az_final_limit / el_final_limit say where. Defaults: 1 deg past
    # the soft limits (AZ +-270, EL 0-90), more than the 0.8 deg a 0.8-deg/s slew needs to stop
    # at 0.4 deg/s^2.  With velocity_loop=False (no zero-rate loop to brake with) the brake is
    # a rate feedback on the drive command (VelocityLoopPlant._brake_command).
    final_limits_enabled: bool = True
    az_final_limit_min_deg: float = -271.0
    az_final_limit_max_deg: float = 271.0
    el_final_limit_min_deg: float = -1.0
    el_final_limit_max_deg: float = 91.0


#: the final-limit fields of PlantConfig per axis (min, max)
FINAL_LIMIT_FIELDS = (("az_final_limit_min_deg", "az_final_limit_max_deg"),
                      ("el_final_limit_min_deg", "el_final_limit_max_deg"))


@dataclass(frozen=True)
class PlantSample:
    """Plant outputs at the end of a :meth:`VelocityLoopPlant.step` call."""

    t_s: float
    az_deg: float
    el_deg: float
    az_rate_deg_s: float
    el_rate_deg_s: float
    beam_az_deg: float
    beam_el_deg: float
    az_rate_limited: bool
    el_rate_limited: bool
    az_accel_limited: bool
    el_accel_limited: bool
    #: the axis is at or past a final limit switch: +1 the upper, -1 the lower, 0 none
    az_final_limit: int = 0
    el_final_limit: int = 0


_CONFIG_FIELDS = {f.name for f in fields(PlantConfig)}
#: the fastest rigid velocity loop taken, ko / J (rad/s; the book's is 20, eq 2.3)
MAX_RIGID_BANDWIDTH_RAD_S = 1e6

_DIST_KEYS = ("az_torque_nm", "el_torque_nm", "az_velocity_deg_s", "el_velocity_deg_s",
              "az_dish_moment_nm", "el_dish_moment_nm")


def _structural(old: "PlantConfig", new: "PlantConfig") -> bool:
    """Whether ``old`` -> ``new`` needs a new state vector (:meth:`VelocityLoopPlant.set_params`).

    The rigid model's parameters rebuild only the rigid model (a change of one the model in use
    ignores stopped a moving 34-m in one tick), and ``rigid_ko``, the velocity loop's gain
    (eq 2.3), only with the velocity loop: the single-loop rigid model (eq 10.5) has none (its
    change stopped a coasting antenna: review-A, 3)."""
    rigid = new.model == "rigid" and old.model == "rigid" and (
        new.rigid_inertia != old.rigid_inertia
        or (new.velocity_loop and new.rigid_ko != old.rigid_ko))
    return (new.model != old.model or rigid or new.velocity_loop != old.velocity_loop
            or new.velocity_controller != old.velocity_controller)


def validate_config(cfg: PlantConfig) -> str | None:
    """Return None if ``cfg`` is valid, else a human-readable reason."""
    if cfg.model not in _MODELS:
        return f"model must be one of {_MODELS} (got {cfg.model!r})"
    for name in ("internal_rate_hz", "rate_limit_deg_s", "accel_limit_deg_s2",
                 "encoder_resolution_deg", "encoder_noise_deg", "rigid_inertia", "rigid_ko"):
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return f"{name} must be a number (got {v!r})"
        if not math.isfinite(v):
            return f"{name} must be finite (got {v})"
    for name in ("internal_rate_hz", "rate_limit_deg_s", "accel_limit_deg_s2", "rigid_inertia",
                 "rigid_ko"):
        if getattr(cfg, name) <= 0:
            return f"{name} must be > 0 (got {getattr(cfg, name)})"
    for name in ("encoder_resolution_deg", "encoder_noise_deg"):
        if getattr(cfg, name) < 0:
            return f"{name} must be >= 0 (got {getattr(cfg, name)})"
    if (cfg.model == "rigid" and cfg.velocity_loop
            and cfg.rigid_ko / cfg.rigid_inertia > MAX_RIGID_BANDWIDTH_RAD_S):
        # (beyond about 2e15 the steady motion a rebuild starts from lost the position: a
        # moving axis at 101 deg restarted at 0.01, audit helper-113)
        return (f"rigid_ko / rigid_inertia (the velocity-loop bandwidth ko / J of eq 2.3, "
                f"{cfg.rigid_ko / cfg.rigid_inertia:.3g} rad/s) must be <= "
                f"{MAX_RIGID_BANDWIDTH_RAD_S:g} rad/s")
    if cfg.internal_rate_hz > 1e5:
        return f"internal_rate_hz must be <= 1e5 (got {cfg.internal_rate_hz})"
    if isinstance(cfg.seed, bool) or not isinstance(cfg.seed, (int, np.integer)) or cfg.seed < 0:
        return f"seed must be a non-negative integer (got {cfg.seed!r})"
    if not cfg.velocity_loop and cfg.model == "lmt50m":
        return "velocity_loop=False is available for the 'rigid' and 'dsn34m' models only"
    if cfg.velocity_controller not in _VELOCITY_CONTROLLERS:
        return (f"velocity_controller must be one of {_VELOCITY_CONTROLLERS} "
                f"(got {cfg.velocity_controller!r})")
    if cfg.velocity_controller == "lqg" and cfg.model != "lmt50m":
        return ("velocity_controller 'lqg' is the LQG velocity loop of the 'lmt50m' model "
                f"(Ch. 8.5.5); model {cfg.model!r} has its PI velocity loop only (set "
                "velocity_controller to 'pi' first)")
    for name in ("limits_enabled", "az_elevation_dependent", "velocity_loop",
                 "final_limits_enabled"):
        if not isinstance(getattr(cfg, name), (bool, np.bool_)):
            return f"{name} must be a bool (got {getattr(cfg, name)!r})"
    for lo_name, hi_name in FINAL_LIMIT_FIELDS:
        lo, hi = getattr(cfg, lo_name), getattr(cfg, hi_name)
        for name, v in ((lo_name, lo), (hi_name, hi)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                return f"{name} must be a finite number (got {v!r})"
        if lo >= hi:
            return f"{lo_name} ({lo:g}) must be below {hi_name} ({hi:g})"
    return _validate_drive(cfg)


_DRIVE_AXES = {"az": (0,), "el": (1,), "both": (0, 1)}


def drive_effects(cfg: PlantConfig) -> _drive.DriveEffects:
    """The nonlinear drive parameters of ``cfg`` (Ch. 11.2-11.3, :class:`drive.DriveEffects`)."""
    return _drive.DriveEffects(**{k: getattr(cfg, k) for k in _drive.EFFECT_FIELDS})


def nonlinear_axes(cfg: PlantConfig) -> tuple[int, ...]:
    """Indices (0 = az, 1 = el) of the axes simulated by the nonlinear drive model."""
    return _DRIVE_AXES.get(cfg.drive_axes, ()) if drive_effects(cfg).active else ()


def _validate_drive(cfg: PlantConfig) -> str | None:
    """Checks of the nonlinear drive parameters (Ch. 11.2-11.3)."""
    if cfg.drive_axes not in _DRIVE_AXES:
        return f"drive_axes must be one of {sorted(_DRIVE_AXES)} (got {cfg.drive_axes!r})"
    eff = drive_effects(cfg)
    reason = _drive.validate_effects(eff, cfg.internal_rate_hz)
    if reason:
        return reason
    if eff.active and (cfg.model != "dsn34m" or not getattr(cfg, "velocity_loop", True)):
        return ("friction, backlash, torque bias and dither need the two-motor drive of the "
                f"'dsn34m' velocity loop (got model {cfg.model!r}"
                f"{'' if getattr(cfg, 'velocity_loop', True) else ', velocity_loop=False'})")
    return None


class _DiscreteAxis:
    """One axis: ZOH model at the internal step with cached multi-step propagators."""

    def __init__(self, sys_c: ct.StateSpace, dt_s: float):
        self.sys_c = sys_c
        sd = models.discretize(sys_c, dt_s)
        self.A = np.asarray(sd.A)
        self.B = np.asarray(sd.B)
        self.C = np.asarray(sd.C)
        self.D = np.asarray(sd.D)
        self.n = self.A.shape[0]
        # cache[m] = (A^m, Gamma_m = sum_{j<m} A^(m-1-j) B, Lambda_m = sum_{j<m} A^(m-1-j) B[:,0] j)
        self._cache = {0: (np.eye(self.n), np.zeros_like(self.B), np.zeros(self.n))}
        # rest direction: A_c v = 0 with encoder(v) = 1 (rigid-body mode, eq 2.30-2.32)
        ns = null_space(np.asarray(sys_c.A))
        if ns.shape[1] != 1:
            raise ValueError("velocity-loop model must have exactly one rigid-body mode")
        v = ns[:, 0]
        self.rest_dir = v / (np.asarray(sys_c.C)[0] @ v)

    def propagators(self, m: int):
        c = self._cache.get(m)
        if c is None:
            k = max(j for j in self._cache if j < m)
            Ak, Gk, Lk = self._cache[k]
            A, B0 = self.A, self.B
            for j in range(k, m):  # extend one internal step at a time
                Lk = A @ Lk + B0[:, 0] * j
                Gk = A @ Gk + B0
                Ak = A @ Ak
                self._cache[j + 1] = (Ak, Gk, Lk)
            c = self._cache[m]
        return c


class VelocityLoopPlant:
    """Two independent axes (AZ, EL) of the antenna velocity loop with limiters and encoders.

    See the spec (``PlantConfig``, ``PlantSample``).  Inputs to :meth:`step` are the velocity
    commands from the position controller (deg/s); the plant applies the rate limit and then
    the acceleration limit of Fig. 3.7 at the internal rate.
    """

    def __init__(self, config: PlantConfig | None = None, az_deg: float = 0.0,
                 el_deg: float = 45.0):
        config = PlantConfig() if config is None else replace(config)
        reason = validate_config(config)
        if reason is not None:
            raise ValueError(reason)
        self._cfg = config
        self._rng = np.random.default_rng(config.seed)
        self._az_cache: dict = {}
        self._nl: list = [None, None]   # core.drive.NonlinearAxis per axis, or None (linear)
        #: single loop: the axes whose overspeed trip brakes them, and the trips so far
        self.overspeed = [False, False]
        self.overspeed_trips = 0
        #: nonlinear drive, the motor ratings (the currents are not limited: the current loops
        #: are linear; audit helper-132, F2: the GBT-like plant ran on 6.5 A per 5.05-A motor).
        #: Continuous rating i_max = max_motor_torque_nm / km against the rms current over the
        #: last CURRENT_RMS_WINDOW_S of plant time; peak rating
        #: (core.drive.rated_peak_motor_current_a) against each internal step's |current| (an
        #: instantaneous i_max called every rated slew an overload: audit helper-145, R1).
        #: The steps (calls of :meth:`step`) over either, the plant time of the last one over
        #: the peak rating, and the largest |current| per axis, all since start
        self.current_rms_over_rating_steps = 0
        self.current_over_peak_rating_steps = 0
        self.current_over_peak_rating_last_t_s: float | None = None
        self.peak_motor_current_a = [0.0, 0.0]
        self._peak_rating_a: tuple | None = None    # (:meth:`_update_peak_rating`)
        self._clear_current_window()
        self._build()
        self._update_peak_rating()
        self.reset(az_deg, el_deg)

    # ------------------------------------------------------------------ configuration
    @property
    def config(self) -> PlantConfig:
        """A copy of the current configuration."""
        return replace(self._cfg)

    @property
    def dt_s(self) -> float:
        """Internal step [s]."""
        return 1.0 / self._cfg.internal_rate_hz

    @property
    def t_s(self) -> float:
        """Plant time [s] (0 at :meth:`reset`)."""
        return self._t0 + self._k * self.dt_s

    def validate(self, changes: dict) -> str | None:
        """Return None if ``changes`` (PlantConfig field -> value) are acceptable, else a reason."""
        unknown = set(changes) - _CONFIG_FIELDS
        if unknown:
            return f"unknown plant parameter(s): {sorted(unknown)}"
        try:
            cfg = replace(self._cfg, **changes)
        except TypeError as exc:  # pragma: no cover - defensive
            return str(exc)
        reason = validate_config(cfg)
        old = self._cfg
        single = not (cfg.velocity_loop and old.velocity_loop)
        if reason is None and single and _structural(old, cfg):
            rates = [abs(float(self._true_out(i)[1])) for i in range(2)]
            if max(rates) > self.MAX_RATE_FOR_LOOP_CHANGE_DEG_S:
                # a drive does not switch its tachometer loop at speed: the other loop's input
                # is another quantity (a rate, a torque), so the antenna would stop in one tick.
                # Without the velocity loop a new model starts at rest too (no steady motion of
                # a torque-driven structure to start it in): a model or rigid_inertia change
                # there stopped a coasting antenna in one tick (review-A, 3)
                what = ("velocity_loop" if cfg.velocity_loop != old.velocity_loop else
                        "without the velocity loop, " + ", ".join(
                            k for k in ("model", "rigid_inertia", "velocity_controller")
                            if getattr(cfg, k) != getattr(old, k)))
                return (f"{what}: stop the antenna first (rates az {rates[0]:.3g}, el "
                        f"{rates[1]:.3g} deg/s; the change is made at rest, below "
                        f"{self.MAX_RATE_FOR_LOOP_CHANGE_DEG_S:g} deg/s)")
        return reason

    def set_params(self, **changes) -> None:
        """Apply parameter changes at runtime (raises ValueError and keeps the old config if invalid).

        Limits, encoder and noise parameters take effect at the next step without disturbing
        the state.  Changing ``internal_rate_hz`` re-discretizes and keeps the (continuous)
        state; changing the model, the velocity controller or (of the rigid model) the rigid
        parameters rebuilds the model in steady motion at the present position and rate under
        the held disturbances it takes (the rigid model no other model's torques:
        :meth:`_held_for_switch`); ``velocity_loop`` changes at rest only (refused while moving),
        and the new loop starts at rest.  Changing ``seed`` re-seeds the noise.
        """
        reason = self.validate(changes)
        if reason is not None:
            raise ValueError(reason)
        # transactional: a commit that raises half way (the nonlinear axis refused the new rate
        # against its old dither) left the new config over axes of the old one, the nonlinear
        # one stepping 20x slow (audit helper-132, F1): everything it touches is restored.
        # The lists and the nonlinear axes are copied (their configuration attributes are
        # rebound, never changed in place, so a shallow copy keeps the old ones)
        saved = {k: (copy.copy(v) if isinstance(v, (list, dict)) else v)
                 for k, v in self.__dict__.items()}
        saved_nl = [copy.copy(nl) for nl in self._nl]
        try:
            self._commit_params(changes)
        except BaseException:
            self.__dict__.clear()
            self.__dict__.update(saved)
            self._nl = saved_nl
            raise

    def _commit_params(self, changes: dict) -> None:
        """The body of :meth:`set_params` (validated changes)."""
        old = self._cfg
        new = replace(old, **changes)
        snap = [tuple(float(v) for v in self._true_out(i)[:2]) for i in range(2)]
        structural = _structural(old, new)
        rebuild = structural or new.internal_rate_hz != old.internal_rate_hz \
            or new.az_elevation_dependent != old.az_elevation_dependent
        if rebuild:
            pos = (float(self._true_out(0)[0]), float(self._true_out(1)[0]))
            t_s = self.t_s
            self._cfg = new
            self._az_cache = {}
            self._build(pos[1])             # (a failure: set_params restores everything)
            self._t0, self._k = t_s, 0
            if structural:
                # a new state vector: in steady motion at the current position and rate under
                # the held disturbances, with the velocity loop on both sides (it put a moving
                # antenna at rest in one tick); without it (a velocity_loop change is refused
                # while the antenna moves) at rest. Only the disturbances the new model takes
                # are held (:meth:`_held_for_switch`)
                self._dist = self._held_for_switch(old.model, new.model)
                for i in range(2):
                    ax = self._axes[i]
                    if new.velocity_loop and old.velocity_loop:
                        self._x[i] = self._steady_linear(i, pos[i], snap[i][1])
                    else:
                        self._x[i] = ax.rest_dir * pos[i]
                        self._u[i] = 0.0
        self._cfg = new
        self._sync_drive(old, snap, structural)
        self._update_peak_rating()
        if new.seed != old.seed:
            self._rng = np.random.default_rng(new.seed)

    # ------------------------------------------------------------------ nonlinear drive (Ch. 11)
    def _nl_az_key(self, el_deg: float):
        """The elevation bin of the AZ structure (None: one model for all elevations)."""
        if not self._cfg.az_elevation_dependent:
            return None
        return round(float(np.clip(el_deg, -90.0, 180.0)) / _AZ_ELEVATION_BIN_DEG)

    def _nonlinear_model(self, i: int, el_deg: float) -> ct.StateSpace:
        if i == 0:
            key = self._nl_az_key(el_deg)
            st = (models.AZ_STRUCTURE if key is None
                  else models.az_structure_at_elevation(key * _AZ_ELEVATION_BIN_DEG))
        else:
            st = models.EL_STRUCTURE
        return _drive.two_motor_axis_model(models.DSN34M_DRIVE, st)

    def _make_nonlinear(self, i: int, el_deg: float) -> "_drive.NonlinearAxis":
        nl = _drive.NonlinearAxis(self._nonlinear_model(i, el_deg), self.dt_s,
                                  drive_effects(self._cfg))
        if i == 0:
            nl.az_key = self._nl_az_key(el_deg)
        return nl

    def _update_nonlinear_az(self, el_deg: float) -> None:
        """The nonlinear AZ axis follows the elevation as the linear one does (its structure
        was fixed at the axis' creation, and az_elevation_dependent was ignored)."""
        nl = self._nl[0]
        if nl is None:
            return
        key = self._nl_az_key(el_deg)
        if key != getattr(nl, "az_key", None):
            nl.set_model(self._nonlinear_model(0, el_deg))
            nl.az_key = key

    def _sync_drive(self, old: PlantConfig, snap, structural: bool) -> None:
        """After a parameter change: move axes between the linear and the nonlinear simulation
        (in steady motion at their current position and rate, so without a jump), update the
        effects of the nonlinear ones and re-discretize them if the internal rate changed."""
        new = self._cfg
        want = nonlinear_axes(new)
        el_now = snap[1][0]
        for i in range(2):
            nl = self._nl[i]
            pos, rate = snap[i]
            if i in want:
                if nl is None or structural:
                    nl = self._make_nonlinear(i, el_now)
                    tq, _, dm = self._dist[i]
                    moving = not structural or (new.velocity_loop and old.velocity_loop)
                    nl.reset(pos, rate if moving else 0.0, self.t_s, torque_nm=tq + dm)
                    self._nl[i] = nl
                else:
                    # the new effects at the new step, checked together (the new rate was
                    # checked against the old dither first: audit helper-132, F1)
                    nl.reconfigure(drive_effects(new), self.dt_s)
                    if i == 0 and new.az_elevation_dependent != old.az_elevation_dependent:
                        self._update_nonlinear_az(el_now)
            elif nl is not None:
                self._x[i] = self._steady_linear(i, pos, rate)
                self._nl[i] = None

    def _clear_current_window(self) -> None:
        # per axis: (plant time at the end of a step, its integrals of io^2 dt per motor), and
        # the running sums of those integrals over the window
        self._current_window: list = [[], []]
        self._current_sq_sums = [[0.0, 0.0], [0.0, 0.0]]

    def _rms_motor_current_a(self) -> tuple:
        """Per axis, the larger of its two motors' rms current over the last
        CURRENT_RMS_WINDOW_S of plant time (zero before the start: the motors start cold)."""
        w = _drive.CURRENT_RMS_WINDOW_S
        return tuple(math.sqrt(max(0.0, *sums) / w) for sums in self._current_sq_sums)

    def peak_current_rating_a(self) -> tuple:
        """Per axis, the peak current rating [A]: :func:`core.drive.rated_peak_motor_current_a`
        (the model's own rated-acceleration current plus friction, with a margin), at least
        the continuous rating i_max."""
        if self._peak_rating_a is None:     # (asked of a linear plant: computed here, once)
            i_max = self._cfg.max_motor_torque_nm / models.DSN34M_DRIVE.km
            self._peak_rating_a = tuple(max(i_max, _drive.rated_peak_motor_current_a(a))
                                        for a in ("az", "el"))
        return self._peak_rating_a

    def _update_peak_rating(self) -> None:
        """The peak rating of the present configuration, computed here (the constructor,
        :meth:`set_params`: outside :meth:`step`) when an axis is nonlinear, and only then: the
        first rating of a process simulates 2 x 4000 drive steps (cached per axis by
        core.drive), and asked for in the first step it took 34-126 ms of every plant's first
        servo tick, LMT, rigid and linear included (review helper-154, F3)."""
        self._peak_rating_a = None
        if nonlinear_axes(self._cfg):
            self.peak_current_rating_a()

    def _count_motor_currents(self) -> None:
        over_peak = False
        # (set outside the step whenever an axis is nonlinear: _update_peak_rating)
        rating = self._peak_rating_a
        t_old = self.t_s - _drive.CURRENT_RMS_WINDOW_S
        for i, nl in enumerate(self._nl):
            win, sums = self._current_window[i], self._current_sq_sums[i]
            if nl is not None:
                pk = max(nl._last["peak_motor_current_a"])
                self.peak_motor_current_a[i] = max(self.peak_motor_current_a[i], pk)
                over_peak = over_peak or pk > rating[i]
                e = nl._last["current_sq_integral_a2s"]
                win.append((self.t_s, e))
                sums[0] += e[0]
                sums[1] += e[1]
            drop = 0
            while drop < len(win) and win[drop][0] <= t_old:
                sums[0] -= win[drop][1][0]
                sums[1] -= win[drop][1][1]
                drop += 1
            if drop:
                del win[:drop]
                if not win:
                    sums[0] = sums[1] = 0.0     # (no rounding left behind)
        i_max = self._cfg.max_motor_torque_nm / models.DSN34M_DRIVE.km
        if max(self._rms_motor_current_a()) > i_max:
            self.current_rms_over_rating_steps += 1
        if over_peak:
            self.current_over_peak_rating_steps += 1
            self.current_over_peak_rating_last_t_s = self.t_s

    def motor_overload(self) -> dict:
        """The motor-rating checks of the nonlinear axes (audit helper-132, F2; helper-145, R1):
        ``friction`` (:func:`core.drive.friction_overload_reason`: the stiction above the two
        motors' maximum axis torque ``2 T_max N Np``, None if not);
        ``continuous_rating_a`` (i_max = max_motor_torque_nm / km), ``rms_motor_current_a``
        (per axis, the larger motor's rms over the last CURRENT_RMS_WINDOW_S = 60 s of plant
        time), ``rms_over_continuous_rating`` (now) and ``current_rms_over_rating_steps``;
        ``peak_current_rating_a`` (per axis, :meth:`peak_current_rating_a`),
        ``peak_motor_current_a`` (per axis, since start), ``current_over_peak_rating_steps`` and
        ``current_over_peak_rating_last_t_s`` (plant time; None: never)."""
        eff = drive_effects(self._cfg)
        i_max = eff.max_motor_torque_nm / models.DSN34M_DRIVE.km
        rms = self._rms_motor_current_a()
        return {"friction": (_drive.friction_overload_reason(eff, models.DSN34M_DRIVE)
                             if nonlinear_axes(self._cfg) else None),
                "continuous_rating_a": i_max,
                "rms_motor_current_a": rms,
                "rms_over_continuous_rating": max(rms) > i_max,
                "current_rms_over_rating_steps": self.current_rms_over_rating_steps,
                "peak_current_rating_a": self.peak_current_rating_a(),
                "peak_motor_current_a": tuple(self.peak_motor_current_a),
                "current_over_peak_rating_steps": self.current_over_peak_rating_steps,
                "current_over_peak_rating_last_t_s": self.current_over_peak_rating_last_t_s}

    def drive_state(self) -> dict:
        """Nonlinear drive state per axis (``{'az': dict | None, 'el': dict | None}``): per-motor
        currents [A] and torques [N m], gearbox torques, friction torque and regime, backlash
        (:meth:`core.drive.NonlinearAxis.drive_state`); None for an axis on the linear path."""
        return {name: (nl.drive_state() if nl is not None else None)
                for name, nl in zip(("az", "el"), self._nl)}

    # ------------------------------------------------------------------ model construction
    def _continuous(self, axis: str, el_deg: float = 45.0) -> ct.StateSpace:
        c = self._cfg
        if c.model == "lmt50m":
            if c.velocity_controller == "lqg":
                from .lmt import lqg_velocity_loop_c
                return lqg_velocity_loop_c(axis)
            return models.lmt50m_velocity_loop(axis)
        if not c.velocity_loop:  # Ch. 10: input 0 is the drive (torque) command
            if c.model == "rigid":
                return models.rigid_torque_plant(c.rigid_inertia, with_disturbances=True)
            return models.dsn34m_no_velocity_loop(axis, el_deg)
        if c.model == "rigid":
            return models.rigid_velocity_loop(c.rigid_inertia, c.rigid_ko, with_disturbances=True)
        return models.dsn34m_velocity_loop(axis, el_deg)

    def _with_dish_input(self, axis: str, el_deg: float = 45.0) -> ct.StateSpace:
        """The axis model of :meth:`_continuous` with a fourth input, the wind moment on the
        dish [N m] (gust model 1, Ch. 5.2.1, eq 5.18-5.27).

        34-m with its velocity loop: :func:`core.wind.dish_force_velocity_loop`, the same loop
        whose structure takes the moment with the modal displacement at the dish (the structure's
        input matrix at the dish, not at the pinion). Other models (rigid, LMT, no velocity
        loop) have no dish participation: the moment acts as a torque about the axis (the
        rigid-body equivalent)."""
        c = self._cfg
        if c.model == "dsn34m" and c.velocity_loop:
            from . import wind
            return wind.dish_force_velocity_loop(axis, el_deg)
        sys = self._continuous(axis, el_deg)
        B, D = np.asarray(sys.B), np.asarray(sys.D)
        return ct.ss(sys.A, np.hstack([B, B[:, 1:2]]), sys.C, np.hstack([D, D[:, 1:2]]))

    def _az_axis_for(self, el_deg: float) -> _DiscreteAxis:
        key = None if self._cfg.model in ("rigid", "lmt50m") else self._nl_az_key(el_deg)
        ax = self._az_cache.get(key)
        if ax is None:
            el = 45.0 if key is None else key * _AZ_ELEVATION_BIN_DEG
            ax = _DiscreteAxis(self._with_dish_input("az", el), self.dt_s)
            self._az_cache[key] = ax
        return ax

    def _build(self, el_now: float = 45.0) -> None:
        el_axis = _DiscreteAxis(self._with_dish_input("el"), self.dt_s)
        self._axes = [self._az_axis_for(el_now), el_axis]

    def axis_models(self, el_deg: float | None = None) -> dict[str, ct.StateSpace]:
        """Continuous velocity-loop models ``{'az': ss, 'el': ss}`` (inputs/outputs as in
        :mod:`models`) for the current configuration, e.g. for bandwidth analysis."""
        if el_deg is None:
            el_deg = self._true_out(1)[0] if self._cfg.az_elevation_dependent else 45.0
        return {"az": self._continuous("az", el_deg), "el": self._continuous("el")}

    # ------------------------------------------------------------------ state
    def reset(self, az_deg: float = 0.0, el_deg: float = 45.0) -> None:
        """Put both axes at rest at the given encoder positions (time restarts at 0)."""
        for v in (az_deg, el_deg):
            if not math.isfinite(v):
                raise ValueError(f"reset position must be finite (got {v})")
        self._t0, self._k = 0.0, 0
        self.current_over_peak_rating_last_t_s = None   # (plant time restarts; counts stand)
        self._clear_current_window()
        self._axes[0] = self._az_axis_for(el_deg)
        self._x = [self._axes[0].rest_dir * float(az_deg), self._axes[1].rest_dir * float(el_deg)]
        self._u = [0.0, 0.0]  # applied (limited) rate commands, deg/s
        self._dist = [(0.0, 0.0, 0.0), (0.0, 0.0, 0.0)]   # disturbances of the last step
        self._nl = [None, None]
        for i in nonlinear_axes(self._cfg):
            self._nl[i] = self._make_nonlinear(i, float(el_deg))
            self._nl[i].reset((az_deg, el_deg)[i], 0.0, 0.0)

    def _held_for_switch(self, old_model: str, new_model: str) -> list:
        """The held disturbances (``self._dist``) a switch from ``old_model`` to ``new_model``
        starts the new model under: the torque entries (at the pinions and the dish moment, N m)
        only between the 34-m and the LMT (both in N m about the axis) and within the rigid
        model; a switch into or out of the rigid model (eq 2.1-2.3, J and ko in the book's
        normalized units, the torques it is fed are not the other models' N m: the node feeds it
        the gust velocity input only, and without the velocity loop no wind at all,
        ``VelocityLoopPlantNode._wind_for_model``) keeps the
        velocity input only. The 34-m's held wind torques (6.6e4 N m) started the rigid model in
        a steady motion under a droop it never took again: it unwound at 1e5 deg/s through both
        final limits in one tick (audit helper-174, F1)."""
        if (old_model == "rigid") == (new_model == "rigid"):
            return list(self._dist)
        return [(0.0, vd, 0.0) for _, vd, _ in self._dist]

    def _steady_linear(self, i: int, pos: float, rate: float) -> np.ndarray:
        """Linear state of axis ``i`` in steady motion at ``pos``, ``rate`` under the
        disturbances of the last step (the velocity input ``u + v_dist`` is the rate)."""
        ax = self._axes[i]
        tq, vd, dm = self._dist[i]
        return _drive.steady_motion_state(ax.sys_c, ax.rest_dir, 0, pos, rate,
                                          inputs=[rate - vd, tq, vd, dm])

    def _true_out(self, i: int) -> np.ndarray:
        if self._nl[i] is not None:
            return self._nl[i].outputs()
        ax = self._axes[i]
        return ax.C @ self._x[i]

    def applied_rate_cmd_deg_s(self) -> tuple[float, float]:
        """Limited velocity commands currently applied to the AZ and EL velocity loops."""
        return self._u[0], self._u[1]

    def state(self) -> dict:
        """Copy of the internal state (for debugging / tests)."""
        xs = [self._nl[i].x.copy() if self._nl[i] is not None else self._x[i].copy()
              for i in range(2)]
        return {"t_s": self.t_s, "x_az": xs[0], "x_el": xs[1],
                "u_az": self._u[0], "u_el": self._u[1]}

    # ------------------------------------------------------------------ stepping
    def _steps(self, duration_s: float) -> int:
        if not (duration_s >= 0 and math.isfinite(duration_s)):
            raise ValueError(f"duration_s must be finite and >= 0 (got {duration_s})")
        n_f = duration_s * self._cfg.internal_rate_hz
        n = int(round(n_f))
        if abs(n_f - n) > 1e-6 * max(1.0, n_f):
            raise ValueError(f"duration_s={duration_s} is not a multiple of the internal step "
                             f"{self.dt_s}")
        return n

    def _advance_axis(self, i: int, cmd: float, n: int, torque: float, vdist: float,
                      dish: float = 0.0, braking: bool = False):
        """Advance axis i by n internal steps; returns (rate_limited, accel_limited).

        ``rate_limited``: the held command exceeded the rate limit.  ``accel_limited``: the
        acceleration limiter had not reached the rate-limited command by the end of the step
        (a command increment of at most ``accel_limit * duration_s`` per step is not flagged).

        Limiter of Fig. 3.7 at the internal rate: ``target = clip(cmd, +-rate_limit)``, then
        ``u_j = u_(j-1) + clip(target - u_(j-1), +-accel_limit*dt)``.  The resulting sequence is a
        ramp of ``m`` full increments followed by the constant target, propagated in closed form.
        """
        cfg = self._cfg
        ax = self._axes[i]
        u_prev = self._u[i]
        rate_lim = accel_lim = False
        target = cmd
        m = 0
        # a brake (command timeout, final limit switch) decelerates at least at the drives'
        # rated MIN_BRAKE_DECEL_DEG_S2, whatever lower acceleration limit was set for motion
        accel = (max(cfg.accel_limit_deg_s2, self.MIN_BRAKE_DECEL_DEG_S2) if braking
                 else cfg.accel_limit_deg_s2)
        if cfg.limits_enabled and not cfg.velocity_loop:
            # single loop (Ch. 10): the drive command is a torque, clipped at the torque of the
            # rated acceleration (the model's drive-command scale times accel); no rate limit
            # (nothing in the drive measures the rate: the overspeed trip of step() guards it)
            # and no slew limit (the current loop is fast)
            tmax = self._drive_scale() * accel
            target = min(max(cmd, -tmax), tmax)
            rate_lim = target != cmd
        elif cfg.limits_enabled:
            rl = cfg.rate_limit_deg_s
            target = min(max(cmd, -rl), rl)
            rate_lim = target != cmd
            inc = accel * self.dt_s
            d = abs(target - u_prev)
            if d > inc * (1.0 + 1e-9):
                m = max(1, math.ceil(d / inc - 1e-9) - 1)  # full increments before the target
                # flagged when the limiter still holds the command back at the end of the step
                accel_lim = m >= n
        nl = self._nl[i]
        if nl is not None:  # nonlinear drive (Ch. 11.2-11.3): sample by sample
            u_seq = np.full(n, float(target))
            if m > 0:
                delta = math.copysign(accel * self.dt_s, target - u_prev)
                mr = min(m, n)
                u_seq[:mr] = u_prev + delta * np.arange(1, mr + 1)
            nl.t_s = self.t_s
            nl.run(u_seq, torque + dish, vdist)   # no dish input: the rigid-body equivalent
            self._u[i] = float(u_seq[-1]) if n > 0 else u_prev
            return rate_lim, accel_lim
        x = self._x[i]
        if m == 0:
            An, Gn, _ = ax.propagators(n)
            x = An @ x + Gn @ np.array([target, torque, vdist, dish])
            u_end = target
        else:
            delta = math.copysign(accel * self.dt_s, target - u_prev)
            mr = min(m, n)
            Am, Gm, Lm = ax.propagators(mr)
            # ramp inputs u_j = u_prev + (j+1) delta applied at internal steps j = 0..mr-1
            x = Am @ x + Gm @ np.array([u_prev + delta, torque, vdist, dish]) + Lm * delta
            if mr < n:
                Ar, Gr, _ = ax.propagators(n - mr)
                x = Ar @ x + Gr @ np.array([target, torque, vdist, dish])
                u_end = target
            else:
                u_end = u_prev + mr * delta
        self._x[i] = x
        self._u[i] = u_end
        return rate_lim, accel_lim

    def step(self, az_rate_cmd_deg_s: float, el_rate_cmd_deg_s: float, duration_s: float,
             brake: bool = False, disturbance: dict | None = None) -> PlantSample:
        """Advance by ``duration_s`` (a multiple of the internal step) holding the commands.

        ``brake=True`` forces the commanded rate to 0 (single-loop control: the brake command of
        :meth:`_brake_command`) (decelerating through the acceleration
        limiter when limits are enabled).  ``disturbance``: optional dict with keys
        ``az_torque_nm``, ``el_torque_nm`` (torque about the axis at the pinions, N m) and
        ``az_velocity_deg_s``, ``el_velocity_deg_s`` (gust model 3, eq 5.39-5.40: added to the
        limited velocity command; without the velocity loop not applied, there is no velocity
        loop for it to enter: :func:`models.rigid_torque_plant`) and
        ``az_dish_moment_nm``, ``el_dish_moment_nm`` (gust model 1: the wind moment on the dish,
        entering the structure with the modal displacement at the dish, see
        :meth:`_with_dish_input`), held constant over the step.
        """
        n = self._steps(duration_s)
        cmds = [float(az_rate_cmd_deg_s), float(el_rate_cmd_deg_s)]
        if not all(math.isfinite(c) for c in cmds):
            raise ValueError(f"rate commands must be finite (got {cmds})")
        braking = [False, False]
        c = self._cfg
        single = c.limits_enabled and not c.velocity_loop
        # the outputs at the start of the step (nothing below changes the state before the
        # axes advance): computed once, not once per use
        y0 = [self._true_out(0), self._true_out(1)]
        for i in range(2):      # a final limit switch brakes a command further into it
            side = self._final_limit(i, y0[i][0])
            rate = float(y0[i][1])
            if single:          # single loop: the overspeed trip
                if not self.overspeed[i] and abs(rate) > self.OVERSPEED_FACTOR * c.rate_limit_deg_s:
                    self.overspeed[i] = True
                    self.overspeed_trips += 1
                elif self.overspeed[i] and abs(rate) < c.rate_limit_deg_s:
                    self.overspeed[i] = False
            elif self.overspeed[i]:
                # the trip guards the single loop only: with the velocity loop back (or the
                # limits off) a latched trip braked the axis for good, unreported
                self.overspeed[i] = False
            if brake or side * cmds[i] > 0.0 or (single and self.overspeed[i]):
                cmds[i] = self._brake_command(i)
                braking[i] = True
            elif side * rate > 0.0:
                # in a final limit switch and still moving into it under a zero (or outward)
                # command: that command is reached at the brake's deceleration at least (at a
                # lowered accel_limit_deg_s2 the axis ran 3-6 deg past the switch). Without
                # the velocity loop a zero command is zero torque and the axis coasted on
                # (18 deg past): the brake, or the command where it pushes out harder (a weak
                # outward torque, -0.001, let the rigid axis coast 14.7 deg past: audit
                # helper-113)
                if not c.velocity_loop:
                    b = self._brake_command(i)
                    cmds[i] = min(cmds[i], b) if side > 0 else max(cmds[i], b)
                braking[i] = True
        tq = [0.0, 0.0]
        vd = [0.0, 0.0]
        dm = [0.0, 0.0]
        if disturbance:
            bad = set(disturbance) - set(_DIST_KEYS)
            if bad:
                raise ValueError(f"unknown disturbance key(s) {sorted(bad)}; use {_DIST_KEYS}")
            tq = [float(disturbance.get("az_torque_nm", 0.0)),
                  float(disturbance.get("el_torque_nm", 0.0))]
            vd = [float(disturbance.get("az_velocity_deg_s", 0.0)),
                  float(disturbance.get("el_velocity_deg_s", 0.0))]
            dm = [float(disturbance.get("az_dish_moment_nm", 0.0)),
                  float(disturbance.get("el_dish_moment_nm", 0.0))]
            if not all(math.isfinite(x) for x in tq + vd + dm):
                # (a NaN made the state NaN for good, and a NaN position trips no limit)
                raise ValueError(f"disturbances must be finite (got {disturbance})")
            for i in range(2):
                # the velocity input (gust model 3, added after the limiter and the brake) is
                # not applied further into a final limit switch the axis is in, nor while the
                # missing-command brake holds it (``brake``): the brake holds the axis (5 deg/s
                # of it drove the axis 26 deg past: audit helper-113; braked, 0.5 deg/s moved
                # it 5 deg in 10 s: review helper-119)
                if brake or self._final_limit(i, y0[i][0]) * vd[i] > 0.0:
                    vd[i] = 0.0
            if not c.velocity_loop:
                # gust model 3 is defined at the input of a velocity loop only (F = s/kd, kd
                # that loop's velocity-input-to-torque gain, eq 5.39-5.40, Fig. 5.11): added to
                # the drive (torque) command it was an acceleration (audit helper-185, 1). The
                # models' velocity input is a zero column; not held either
                vd = [0.0, 0.0]
        self._dist = [(tq[i], vd[i], dm[i]) for i in range(2)]   # held: for a model switch
        if self._cfg.az_elevation_dependent and self._cfg.model != "rigid":
            el_now = y0[1][0]
            self._axes[0] = self._az_axis_for(el_now)
            self._update_nonlinear_az(el_now)
        flags = [(False, False), (False, False)]
        if n > 0:
            flags = [self._advance_axis(i, cmds[i], n, tq[i], vd[i], dm[i], braking[i])
                     for i in range(2)]
            self._k += n
            self._count_motor_currents()
        y = [self._true_out(0), self._true_out(1)]
        enc = [self._encoder(y[0][0]), self._encoder(y[1][0])]
        return PlantSample(
            t_s=self.t_s, az_deg=enc[0], el_deg=enc[1],
            az_rate_deg_s=float(y[0][1]), el_rate_deg_s=float(y[1][1]),
            beam_az_deg=float(y[0][2]), beam_el_deg=float(y[1][2]),
            az_rate_limited=flags[0][0], el_rate_limited=flags[1][0],
            az_accel_limited=flags[0][1], el_accel_limited=flags[1][1],
            az_final_limit=self._final_limit(0, y[0][0]),
            el_final_limit=self._final_limit(1, y[1][0]))

    #: the fastest rate (deg/s) at which velocity_loop may be switched (at rest)
    MAX_RATE_FOR_LOOP_CHANGE_DEG_S = 1e-3

    #: the deceleration a brake reaches at least, deg/s^2 (the 34-m drives' rated 0.4): an
    #: ``accel_limit_deg_s2`` set lower (it may go down to 1e-6) slows commanded motion, not
    #: the stop at a final limit switch or after a command timeout
    MIN_BRAKE_DECEL_DEG_S2 = 0.4

    #: single-loop brake: rate feedback with this time constant (s) per model, see
    #: :meth:`_brake_command`; the 34-m's is the fastest that stays stable on its flexible
    #: structure without the tachometer loop (1 s diverges)
    SINGLE_LOOP_BRAKE_TAU_S = {"rigid": 0.5, "dsn34m": 5.0}

    #: single-loop overspeed trip: above this multiple of rate_limit_deg_s the drive brakes
    #: the axis (until it is back below rate_limit_deg_s), see :meth:`step`
    OVERSPEED_FACTOR = 1.25

    def _drive_scale(self) -> float:
        """Drive command per deg/s^2 of acceleration without the velocity loop (``J`` of the
        rigid model, 1 for the 34-m model normalized to 1/s^2)."""
        c = self._cfg
        return c.rigid_inertia if c.model == "rigid" else 1.0

    def _brake_command(self, i: int) -> float:
        """The command that brakes axis ``i``: zero rate through the velocity loop; without it
        (``velocity_loop=False``, Ch. 10) zero drive torque would let the axis coast, so the
        drive's brake is a rate feedback ``u = -rate m / tau`` (``m``: the model's drive-command
        scale, ``rigid_inertia`` for ``rigid``, 1 for the 34-m model normalized to 1/s^2;
        ``tau`` = :attr:`SINGLE_LOOP_BRAKE_TAU_S`), held over the step like any command and
        passed through the Fig. 3.7 limiters.  From 0.5 deg/s it stops the rigid axis in 0.25
        deg (0.36 deg with the limiters acting on the drive command) and the 34-m in 2.5 deg
        (with or without them; audit helper-113): single-loop control needs final limit switches further out than 1 deg."""
        c = self._cfg
        if c.velocity_loop:
            return 0.0
        return (-float(self._true_out(i)[1]) * self._drive_scale()
                / self.SINGLE_LOOP_BRAKE_TAU_S[c.model])

    def _final_limit(self, i: int, angle_deg: float | None = None) -> int:
        """+1 / -1 when axis ``i``'s true angle (``angle_deg``, default the current one) is at
        or past its upper / lower final limit switch (PlantConfig final_limits_*), else 0."""
        c = self._cfg
        if not c.final_limits_enabled:
            return 0
        lo_name, hi_name = FINAL_LIMIT_FIELDS[i]
        x = float(self._true_out(i)[0] if angle_deg is None else angle_deg)
        if x >= getattr(c, hi_name):
            return 1
        if x <= getattr(c, lo_name):
            return -1
        return 0

    def _encoder(self, angle_deg: float) -> float:
        c = self._cfg
        a = float(angle_deg)
        if c.encoder_noise_deg > 0:
            a += c.encoder_noise_deg * self._rng.standard_normal()
        if c.encoder_resolution_deg > 0:
            a = c.encoder_resolution_deg * round(a / c.encoder_resolution_deg)
        return a

    def as_dict(self) -> dict:
        """Current configuration as a plain dict (e.g. for ROS parameters)."""
        return asdict(self._cfg)
