"""Batch scenarios of Ch. 11.2-11.3: dry friction with dither, backlash with the torque bias.

Both step the SAME core objects as the ROS nodes: the plant
:class:`~antenna_pointing.core.plant.VelocityLoopPlant` whose azimuth axis runs the nonlinear
two-motor drive simulation of :mod:`antenna_pointing.core.drive` (friction eq 11.9-11.14,
backlash eq 11.21, torque bias Fig. 11.20, dither eq 11.15) and, for the closed loop, the
:class:`~antenna_pointing.core.controller.PositionController` at the 50-Hz servo rate.

* ``fig11_17_dither``: Green-Bank-like low-rate azimuth tracking (0.0003 deg/s) with friction,
  without and with dither (Fig. 11.15 / 11.17).
* ``fig11_24_torque_bias``: open-loop square-wave velocity input (period 6.3 s, amplitude
  0.013 deg/s) with friction and backlash, torque bias 0 % and 15 % (Fig. 11.22-11.25).

Returns ``{"metrics", "book", "notes", "series"}`` (see :mod:`core.scenarios`).
"""

from __future__ import annotations

import math

import numpy as np

from . import models
from .controller import PositionController
from .drive import CURRENT_RMS_WINDOW_S, max_axis_torque_nm
from .plant import PlantConfig, VelocityLoopPlant
from .scenarios import SERVICE_PI, SERVO_DT_S, Scenario, _series

__all__ = ["SCENARIOS", "GBT_LIKE", "track_low_rate", "square_wave_test"]

#: "GBT-like" plant of fig11_17 (see its notes): the 34-m model with the friction raised.
GBT_LIKE = dict(friction_enabled=True, friction_mu=0.0015, friction_radius_m=9.0,
                friction_normal_force_n=2.52e7, friction_alpha=1.25,
                friction_velocity_threshold_deg_s=0.00067)
#: Dither of fig11_17: the book's amplitude; frequency scaled with the model dynamics (notes).
DITHER_AMPLITUDE_DEG_S = 0.18
DITHER_FREQUENCY_HZ = 10.0
BOOK_DITHER_FREQUENCY_HZ = 30.0
TRACK_RATE_DEG_S = 0.0003
TRACK_DURATION_S = 40.0
TRACK_SKIP_S = 20.0          # acquisition transient excluded from the peak error

SQUARE_PERIOD_S = 6.3
SQUARE_AMPLITUDE_DEG_S = 0.013
SQUARE_CYCLES = 4
SQUARE_DT_S = 0.002          # sampling of the open-loop test (the plant integrates at 1 kHz)
SQUARE_SETTLE_S = 1.0
#: friction in each gearbox on the motor shaft, as in the book's backlash model (Fig. 11.21d)
SQUARE_FRICTION_LOCATION = "motors"


def track_low_rate(plant_overrides: dict, duration_s: float = TRACK_DURATION_S,
                   rate_deg_s: float = TRACK_RATE_DEG_S,
                   controller_dither: dict | None = None) -> dict[str, np.ndarray]:
    """Closed-loop azimuth ramp at ``rate_deg_s`` (PI as in service, SERVICE_PI), 50 Hz servo.

    ``controller_dither``: kwargs of :class:`core.drive.Dither` for a dither added to the AZ
    velocity command at the servo rate, as `position_controller` does (eq 11.15; it then passes
    the plant's rate/acceleration limiter, unlike the plant-side dither).
    Returns arrays ``t``, ``servo_error_mdeg`` (command - encoder) and ``pointing_error_mdeg``
    (command - true RF beam, the book's pointing error, Ch. 11.2) at each tick, the tick count
    ``ticks`` and the plant's ``motor_overload`` at the end (core.plant.VelocityLoopPlant.
    motor_overload: the motor currents against their ratings; audit helper-145, R2).
    """
    from .drive import Dither
    plant = VelocityLoopPlant(PlantConfig(**plant_overrides), az_deg=0.0, el_deg=45.0)
    ctl = PositionController(SERVO_DT_S, az0_deg=0.0, el0_deg=45.0, **SERVICE_PI)
    dither = Dither(sample_rate_hz=1.0 / SERVO_DT_S, **controller_dither) \
        if controller_dither else None
    n = int(round(duration_s / SERVO_DT_S))
    t = np.arange(1, n + 1) * SERVO_DT_S
    e_srv, e_pnt = np.empty(n), np.empty(n)
    s = plant.step(0.0, 0.0, 0.0)
    for k in range(n):
        tk = k * SERVO_DT_S
        u_az, u_el, _ = ctl.step(rate_deg_s * tk, 45.0, rate_deg_s, 0.0, s.az_deg, s.el_deg)
        if dither is not None:
            u_az += dither.step(tk)
        s = plant.step(u_az, u_el, SERVO_DT_S)
        cmd = rate_deg_s * t[k]
        e_srv[k] = 1e3 * (cmd - s.az_deg)
        e_pnt[k] = 1e3 * (cmd - s.beam_az_deg)
    return {"t": t, "servo_error_mdeg": e_srv, "pointing_error_mdeg": e_pnt, "ticks": n,
            "motor_overload": plant.motor_overload()}


def _peak(r: dict, key: str = "pointing_error_mdeg") -> float:
    m = r["t"] >= TRACK_SKIP_S
    return float(np.max(np.abs(r[key][m])))


def fig11_17_dither() -> dict:
    """Fig. 11.15 / 11.17: low-rate tracking with dry friction, without and with dither."""
    base = dict(GBT_LIKE)
    r0 = track_low_rate(base)
    r1 = track_low_rate(dict(base, dither_enabled=True,
                             dither_amplitude_deg_s=DITHER_AMPLITUDE_DEG_S,
                             dither_frequency_hz=DITHER_FREQUENCY_HZ))
    r30 = track_low_rate(dict(base, dither_enabled=True,
                              dither_amplitude_deg_s=DITHER_AMPLITUDE_DEG_S,
                              dither_frequency_hz=BOOK_DITHER_FREQUENCY_HZ))
    rf = track_low_rate(dict(base, friction_enabled=False))
    cd = dict(enabled=True, amplitude_deg_s=DITHER_AMPLITUDE_DEG_S,
              frequency_hz=DITHER_FREQUENCY_HZ)
    rc = track_low_rate(base, controller_dither=cd)
    rc_free = track_low_rate(dict(base, limits_enabled=False), controller_dither=cd)
    r0_free = track_low_rate(dict(base, limits_enabled=False))
    p0, p1, p30 = _peak(r0), _peak(r1), _peak(r30)
    cfg = PlantConfig(**base)
    from .plant import drive_effects
    eff = drive_effects(cfg)
    # the calibrated friction against the model's motor rating (audit helper-132, F2): stated,
    # not changed (the result is calibrated on it; raising max_motor_torque_nm would invent a
    # GBT motor rating the book does not give, for motors that keep the 34-m's inertia)
    drv = models.DSN34M_DRIVE
    t_axis_max = max_axis_torque_nm(eff.max_motor_torque_nm, drv)
    amps_per_axis_nm = 2.0 * drv.km * drv.N * drv.n_pinion     # both motors, A -> axis N m
    # the dithered run's motor currents, computed (the notes gave only the friction's 126 /
    # 158 %, while the 0.18-deg/s dither through N_total 14921 runs the motors at ~110 A:
    # audit helper-145, R2)
    ov0, ov1 = r0["motor_overload"], r1["motor_overload"]
    i_max = ov1["continuous_rating_a"]
    i_pk1 = ov1["peak_motor_current_a"][0]
    metrics = {
        "peak_error_mdeg_without_dither": p0,
        "peak_error_mdeg_with_dither": p1,
        "reduction": p0 / p1,
        "peak_to_peak_error_mdeg_without_dither": float(np.ptp(
            r0["pointing_error_mdeg"][r0["t"] >= TRACK_SKIP_S])),
        "peak_servo_error_mdeg_without_dither": _peak(r0, "servo_error_mdeg"),
        "peak_servo_error_mdeg_with_dither": _peak(r1, "servo_error_mdeg"),
        "peak_error_mdeg_with_30hz_dither": p30,
        "peak_error_mdeg_without_friction": _peak(rf),
        "peak_error_mdeg_with_controller_dither": _peak(rc),
        "peak_error_mdeg_with_controller_dither_limits_off": _peak(rc_free),
        "peak_error_mdeg_without_dither_limits_off": _peak(r0_free),
        "coulomb_torque_nm": eff.coulomb_torque_nm,
        "stiction_torque_nm": eff.stiction_torque_nm,
        "dither_amplitude_deg_s": DITHER_AMPLITUDE_DEG_S,
        "dither_frequency_hz": DITHER_FREQUENCY_HZ,
        "track_rate_deg_s": TRACK_RATE_DEG_S,
        "motor_current_continuous_rating_a": i_max,
        "motor_current_peak_rating_a": ov1["peak_current_rating_a"][0],
        "peak_motor_current_a_without_dither": ov0["peak_motor_current_a"][0],
        "peak_motor_current_a_with_dither": i_pk1,
        "rms_motor_current_a_with_dither": ov1["rms_motor_current_a"][0],
        # the plant's rms is over its 60-s window with the time before the start counted as
        # cold motors (zero); over the 40-s run itself it is sqrt(60/40) larger (audit
        # helper-167, F5)
        "rms_motor_current_a_with_dither_over_run": ov1["rms_motor_current_a"][0] * math.sqrt(
            CURRENT_RMS_WINDOW_S / min(TRACK_DURATION_S, CURRENT_RMS_WINDOW_S)),
        "ticks_over_peak_rating_with_dither": ov1["current_over_peak_rating_steps"],
        "ticks_with_dither": r1["ticks"],
    }
    # the with-dither rows are the 10-Hz run; the book's own 30-Hz dither is compared too (a
    # strict xfail: 1.51 mdeg, no reduction), so that the table shows both (audit helper-167, F5)
    book = {"peak_error_mdeg_without_dither": 1.4, "peak_error_mdeg_with_dither": 0.08,
            "reduction": 18.0, "peak_error_mdeg_with_30hz_dither": 0.08}
    notes = (
        "GBT-like plant = the 34-m AZIMUTH model (45 deg elevation, Fig. 2.8-2.9 drive with its "
        "two motors kept separate, core.drive) with ONE documented change: the dry friction at "
        "the drive point raised to Tc = mu r F = 0.0015 * 9 m * 2.52e7 N = 3.4e5 N m (Ts = 1.25 "
        "Tc, threshold 0.67 mdeg/s on the drive-point velocity, eq 11.9-11.14), chosen so that "
        "the no-dither pointing error matches the book's 1.4 mdeg (calibration, not a "
        "prediction). The book's GBT friction (< 5600 N m) is not used as such: the GBT is far "
        "softer and heavier than the 34-m model, and in this model the stick-slip error scales "
        "as friction / drive-structure stiffness (~4e-6 mdeg per N m), so 5600 N m would give "
        "~0.03 mdeg. Closed loop: PI as in service (kp 0.6, ki 0.06, feedforward, CPP) tracking "
        "an azimuth ramp of 0.0003 deg/s for 40 s; peak = max |command - true RF beam| after "
        "20 s (the book's pointing error). Dither eq 11.15 added to the velocity input of the "
        "drives at the 1-kHz internal rate (plant-side dither): the book's amplitude 0.18 deg/s "
        "at 10 Hz instead of 30 Hz -- the book picks 30 Hz as 3x the top of the GBT dynamics "
        "(10 Hz); the top of this model's dynamics is ~4 Hz (last mode 3.87 Hz), and at 30 Hz "
        "its drive passes 8x less torque to the wheel (1.1e5 vs 8.9e5 N m per deg/s at 10 Hz) "
        "than needed to break the calibrated stiction, so the 30-Hz, 0.18-deg/s dither does "
        "not help here (peak_error_mdeg_with_30hz_dither; a sweep needed ~2 deg/s at 30 Hz for "
        "a ~7-fold reduction). The result is sensitive to the amplitude (at 10 Hz: 0.3 deg/s "
        "gave 0.25 mdeg, 0.5 deg/s 0.18 mdeg), as the book's tuning by simulation implies. "
        "*_controller_dither: the same dither added by position_controller at the 50-Hz servo "
        "rate, before the plant's limiter: with the 0.4 deg/s^2 limit on it is cut down (a "
        "10-Hz, 0.18-deg/s sine needs 11 deg/s^2) and the error grows; with the limits off "
        "(*_limits_off) it works as the plant-side dither does. "
        f"MOTOR OVERLOAD: the dithered result runs the motors at "
        f"{i_pk1:.1f} A peak ({i_pk1 / i_max:.1f} x their continuous rating i_max "
        f"{i_max:.3g} A, above their peak rating {ov1['peak_current_rating_a'][0]:.3g} A at "
        f"{ov1['current_over_peak_rating_steps']} of {r1['ticks']} ticks, "
        f"{ov1['rms_motor_current_a'][0]:.3g} A rms over the plant's 60-s window, which holds "
        f"the whole {TRACK_DURATION_S:g}-s run and counts the time before it as zero current "
        f"(over the run itself "
        f"{metrics['rms_motor_current_a_with_dither_over_run']:.3g} A); peak_motor_current_a_"
        f"with_dither): the {DITHER_AMPLITUDE_DEG_S:g}-deg/s dither at "
        f"{DITHER_FREQUENCY_HZ:g} Hz through the gear ratio N_total {drv.n_total:.0f} is far "
        f"beyond this drive's currents (without it the peak is "
        f"{ov0['peak_motor_current_a'][0]:.1f} A). The friction alone is also more than the "
        f"model's two motors can give: at max_motor_torque_nm {eff.max_motor_torque_nm:.3g} "
        f"N m they give at most 2 T_max N Np = {t_axis_max:.3g} N m about the axis, so sliding "
        f"(Tc) needs {100.0 * eff.coulomb_torque_nm / t_axis_max:.0f} % of it "
        f"({eff.coulomb_torque_nm / amps_per_axis_nm:.2f} A per motor) and breakaway (Ts) "
        f"{100.0 * eff.stiction_torque_nm / t_axis_max:.0f} % "
        f"({eff.stiction_torque_nm / amps_per_axis_nm:.2f} A). The currents are not limited "
        "(the linear current loops of Fig. 2.8), so the axis moves on them anyway and the "
        "1.4 -> 0.07 mdeg result is calibrated on drives far beyond their rating; the real GBT "
        "azimuth has many more motors than the 34-m's two. velocity_loop_plant warns of it "
        "on /diagnostics (stiction above the motors' axis torque; motor currents above the "
        "peak rating, and a 60-s rms above i_max, for as long as the dither is on).")
    series = {"pointing_error_no_dither_mdeg": _series(r0["t"], r0["pointing_error_mdeg"]),
              "pointing_error_dither_mdeg": _series(r1["t"], r1["pointing_error_mdeg"])}
    kinds = {"peak_error_mdeg_without_dither": "calibrated",
             # the 10-Hz dither, not the book's 30 Hz (audit helper-167, F5)
             "peak_error_mdeg_with_dither": "other input", "reduction": "other input"}
    return {"kinds": kinds, "metrics": metrics, "book": book, "notes": notes, "series": series}


def square_wave_test(bias_pct: float, backlash: bool = True, friction: bool = True,
                     cycles: int = SQUARE_CYCLES, **overrides) -> dict[str, np.ndarray]:
    """Open-loop velocity-loop test of Ch. 11.3.2: square-wave rate command (period 6.3 s,
    amplitude 0.013 deg/s) to the azimuth velocity loop with friction and backlash.

    Returns arrays ``t``, ``encoder_deg``, ``rate_deg_s``, ``current_a`` (n x 2),
    ``torque_nm`` (n x 2), ``both_in_gap`` (bool) sampled every :data:`SQUARE_DT_S`.
    """
    overrides.setdefault("friction_location", SQUARE_FRICTION_LOCATION)
    cfg = PlantConfig(friction_enabled=friction, backlash_enabled=backlash,
                      torque_bias_pct=float(bias_pct), **overrides)
    plant = VelocityLoopPlant(cfg, az_deg=0.0, el_deg=45.0)
    dt = SQUARE_DT_S
    plant.step(0.0, 0.0, SQUARE_SETTLE_S)      # bias settles (motors wind up against each other)
    n = int(round(cycles * SQUARE_PERIOD_S / dt))
    out = {"t": np.arange(n) * dt, "encoder_deg": np.empty(n), "rate_deg_s": np.empty(n),
           "current_a": np.empty((n, 2)), "torque_nm": np.empty((n, 2)),
           "both_in_gap": np.empty(n, dtype=bool)}
    for k in range(n):
        t = k * dt
        u = SQUARE_AMPLITUDE_DEG_S if (t % SQUARE_PERIOD_S) < 0.5 * SQUARE_PERIOD_S \
            else -SQUARE_AMPLITUDE_DEG_S
        s = plant.step(u, 0.0, dt)
        ds = plant.drive_state()["az"]
        out["encoder_deg"][k] = s.az_deg
        out["rate_deg_s"][k] = s.az_rate_deg_s
        out["current_a"][k] = ds["motor_current_a"]
        out["torque_nm"][k] = ds["motor_torque_nm"]
        out["both_in_gap"][k] = ds["in_gap"][0] and ds["in_gap"][1]
    return out


def roughness(encoder_deg: np.ndarray, dt_s: float = SQUARE_DT_S) -> float:
    """Encoder roughness: rms of the encoder's second difference / dt^2 [deg/s^2]."""
    return float(np.sqrt(np.mean((np.diff(encoder_deg, 2) / dt_s ** 2) ** 2)))


def fig11_24_torque_bias() -> dict:
    """Fig. 11.22-11.25: square-wave velocity test with backlash, torque bias 0 % and 15 %."""
    res = {b: square_wave_test(b) for b in (0.0, 15.0)}
    ref = square_wave_test(0.0, backlash=False)        # same test without backlash
    metrics = {}
    for b, tag in ((0.0, "0pct"), (15.0, "15pct")):
        r = res[b]
        metrics[f"fraction_time_both_motors_in_gap_{tag}"] = float(np.mean(r["both_in_gap"]))
        metrics[f"encoder_roughness_{tag}"] = roughness(r["encoder_deg"])
        metrics[f"backlash_roughness_{tag}"] = roughness(r["encoder_deg"] - ref["encoder_deg"])
        metrics[f"mean_motor_current_a_{tag}"] = [float(v) for v in r["current_a"].mean(axis=0)]
        # constant-velocity current: median |mean current| in the second half of each half period
        half = SQUARE_PERIOD_S / 2
        m = (r["t"] % half) > 0.5 * half
        metrics[f"steady_current_a_{tag}"] = float(np.median(np.abs(r["current_a"][m].mean(
            axis=1))))
    metrics["encoder_roughness_no_backlash"] = roughness(ref["encoder_deg"])
    # scale of what backlash can do: the gap seen at the axis, and the largest gap that the
    # 15 % bias closes (the torque difference 2 beta T_max N > 2 k b, Ch. 11.3.1)
    cfg = PlantConfig()
    drv = models.DSN34M_DRIVE
    metrics["gap_at_axis_mdeg"] = 1e3 * cfg.backlash_gap_deg / drv.n_pinion
    metrics["largest_gap_closed_by_15pct_bias_deg"] = float(
        2.0 * 0.15 * cfg.max_motor_torque_nm * drv.N / (2.0 * drv.kg) / models.DEG)
    metrics["bias_opposite_mean_torques_15pct"] = bool(
        metrics["mean_motor_current_a_15pct"][0] > 0 > metrics["mean_motor_current_a_15pct"][1])
    # "less chaotic with the bias": the backlash-induced roughness halved (see the notes)
    metrics["smoother_with_bias"] = bool(
        metrics["backlash_roughness_15pct"] < 0.5 * metrics["backlash_roughness_0pct"])
    book = {"steady_current_a_0pct": 1.0, "bias_opposite_mean_torques_15pct": True,
            "smoother_with_bias": True}
    notes = (
        "34-m AZIMUTH velocity loop (45 deg elevation), open loop: square-wave rate command "
        "(period 6.3 s, amplitude 0.013 deg/s, 4 periods, through the drive limiters). Dry "
        "friction in each gearbox on the motor shaft, as in the book's model (Fig. 11.21d, "
        "friction_location = motors): Tc = 5.33e4 N m about the axis, i.e. 1.787 N m per motor "
        "shaft, the book's +-1 A per motor at constant velocity (Fig. 11.22). Backlash gap "
        "0.003 deg at each gearbox output (not given in the book; 2 k b = 178 N m < the torque "
        "difference of the 15 % bias, 958 N m between the gearbox outputs (+-479 N m each), "
        "as Ch. 11.3.1 requires), torque bias 0 % and 15 % "
        "of the maximum motor torque (9.02 N m = the book's 308/61 A), faded out at 50 % load "
        "(Fig. 11.20). Sampled at 500 Hz. encoder_roughness = rms of the encoder's second "
        "difference / dt^2; backlash_roughness = the same of the encoder minus the "
        "no-backlash run. Calibrated, not reproduced: the constant-velocity current ~1 A (the "
        "friction is set from it). Reproduced: both motors in the "
        "gap 9 % of the time without bias and 0.3 % with it (friction at the motors leaves the "
        "gears nearly unloaded in steady motion, so without bias they float in the gap); the "
        "mean motor torques non-zero and opposite with the bias (Fig. 11.24); the encoder "
        "rougher without the bias. NOT reproduced: the smooth-vs-chaotic contrast of Fig. "
        "11.23/11.25 (smoother_with_bias = backlash_roughness halved): the bias lowers the "
        "encoder roughness by only ~9 % and the backlash-induced part by ~6 %. The reason is "
        "one of scale: the gap seen at the axis is 0.003 deg / 42 (pinion ratio) = 0.07 mdeg, "
        "and the book's own rule (bias > 2 k b) bounds it for a 15 % bias to 0.016 deg at the "
        "gearbox output, 0.38 mdeg at the axis, while the square-wave edges ring the lightly "
        "damped 2-3 Hz structure by ~2 mdeg in every run (the roughness without backlash is "
        "as large). With friction lumped at the drive point instead (friction_location = "
        "drive_point) the gears carry the friction load in steady motion and stay engaged, "
        "the both-in-gap time is 2 % without bias and the backlash roughness is HIGHER with "
        "the bias.")
    series = {}
    for b, tag in ((0.0, "0pct"), (15.0, "15pct")):
        r = res[b]
        series[f"encoder_{tag}_deg"] = _series(r["t"], r["encoder_deg"])
        series[f"motor1_current_{tag}_a"] = _series(r["t"], r["current_a"][:, 0])
        series[f"motor2_current_{tag}_a"] = _series(r["t"], r["current_a"][:, 1])
    kinds = {"steady_current_a_0pct": "calibrated"}
    return {"kinds": kinds, "metrics": metrics, "book": book, "notes": notes, "series": series}


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("fig11_17_dither",
             "Fig. 11.15/11.17: GBT-like 0.0003 deg/s azimuth tracking with dry friction, "
             "without and with dither", fig11_17_dither),
    Scenario("fig11_24_torque_bias",
             "Fig. 11.22-11.25: 34-m square-wave velocity test with backlash, torque bias 0 % "
             "and 15 %", fig11_24_torque_bias),
)}
