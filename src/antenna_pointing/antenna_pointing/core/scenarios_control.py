"""Batch scenarios of the model-based controllers (book Ch. 8 LQG, Ch. 9 H-infinity).

Same conventions as :mod:`antenna_pointing.core.scenarios` (``func() -> {"metrics", "book",
"notes", "series"}``, registry :data:`SCENARIOS` of :class:`~antenna_pointing.core.scenarios.Scenario`).
Time simulations step the plant of the nodes (:class:`~antenna_pointing.core.plant.VelocityLoopPlant`,
1 kHz internal rate) with the controller objects at the servo period 0.02 s; design models
come from :func:`antenna_pointing.core.model_prep.design_model_34m` (built from the plant's own
model at run time); bandwidths from the discrete closed loops
(:func:`~antenna_pointing.core.lqg.lqg_closed_loop`, :func:`~antenna_pointing.core.metrics.pi_closed_loop`)
built with the full 18-state plant model discretized at the servo rate.

Disturbance-step IAE (Fig. 9.5): a step of 0.01 deg/s (10 mdeg/s) at the velocity input; IAE =
integral of |encoder error| over 0-20 s in mdeg*s.  The book gives no size or units for this
step ("The integral over the absolute value of the responses is 98, 3.2, and 0.9"): 0.01 deg/s
is the suite's choice, made so that the PI value comes near the book's 98 with the Fig. 7.10
gains (for a PI the integral of the error of a velocity-input step ``d`` is ``d/ki``,
0.01/0.09 = 111 mdeg*s; the Fig. 9.5 peak of ~15-20 mdeg matches ``d/kp``-scale errors).  Every
IAE is linear in ``d``, so ``disturbance_step_iae_pi`` is a calibration (kind ``calibrated``)
and only the ratios between the controllers do not depend on it (audit helper-167, F4).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from . import models
from .controller import PIAxisController
from .hinf import HinfAxisController
from .lqg import BOOK_FIG8_17_WEIGHTS, LQGAxisController, lqg_closed_loop
from .metrics import (bandwidth_hz, disturbance_step, overshoot_pct, pi_closed_loop,
                      ramp_steady_state_error, settling_time_s)
from .model_prep import design_model_34m, siso_rate_to_encoder
from .plant import PlantConfig, VelocityLoopPlant
from .scenarios import FIG7_10_KI, FIG7_10_KP, SERVICE_PI, Scenario, REL_TOL  # noqa: F401

__all__ = ["SCENARIOS", "simulate_axis", "FIG9_4_LQG_WEIGHTS", "FIG9_4_HINF_WEIGHTS",
           "HIGH_GAIN_LQG_WEIGHTS", "DIST_STEP_DEG_S", "wind_torque_series", "WIND_LQG_V_U",
           "wind_state_feedback_loop", "LIMIT_RHOS", "WIND_LQG_WEIGHTS",
           "wind_lqg_controller"]

SERVO_DT_S = 0.02
_INF = math.inf
_MAX_SERIES = 600
#: Velocity-input disturbance step of the Fig. 9.5 comparison (deg/s), see the module doc:
#: the suite's choice, the book gives no size (audit helper-167, F4).
DIST_STEP_DEG_S = 0.01
#: Fig. 9.5 / Ch. 9.4: the book's PI disturbance-step IAE and PI position-loop bandwidth
BOOK_PI_IAE = 98.0
BOOK_PI_BANDWIDTH_HZ = 0.09
#: LQG weights of the Ch. 9.4 comparison (the book gives none): chosen by a grid search so
#: that settling, bandwidth and disturbance IAE land near the book's 2 s, 1.2 Hz and 3.2
#: (the earlier choice 10 / 30 / (5,) gave 3.4 s, 1.4 Hz, 4.5).
FIG9_4_LQG_WEIGHTS = dict(q_i=100.0, q_p=10.0, q_f=(50.0, 100.0))
#: H-infinity weights of the Ch. 9.4 comparison (high gain; the book gives none): chosen the
#: same way for 1 s, 6 Hz and 0.9 (the earlier 1000 / 3000 / (5,) gave 1.6 s, 5.9 Hz, 1.9).
FIG9_4_HINF_WEIGHTS = dict(q_i=1.0e5, q_p=3.0e4, q_f=(5.0,))
#: Velocity-input process noise of the wind LQG (``v_u``, eq 8.1): where the wind error
#: levels off (34-m AZ, 16 km/h: 0.277 mdeg at 0, 0.188 at 1e6, 0.179 at 1e7).
WIND_LQG_V_U = 1e6
#: Wind-tuned LQG of Table 8.1 (the book's DSS55 weights are not given): no V = Q; the
#: estimator's process noise is the velocity-input disturbance alone (v_u, eq 8.1, with a
#: vanishing position term v_p), q_p the highest weight whose wind response stays inside the
#: 0.4 deg/s^2 acceleration limit at 16 km/h (q_p = 1e4 limit-cycles on it, Fig. 8.15). In
#: 32 km/h gusts this one limit-cycles too (scenario table5_2: ~20 mdeg; Ch. 9.5).
WIND_LQG_WEIGHTS = dict(q_i=10.0, q_p=1000.0, q_f=(), v_equals_q=False, v_p=1e-6,
                        v_u=WIND_LQG_V_U)


def wind_lqg_controller(model) -> LQGAxisController:
    """The wind-tuned LQG (:data:`WIND_LQG_WEIGHTS`) on ``model``: no process noise on the
    flexible modes other than through v_u (``v_f`` all zero)."""
    return LQGAxisController(SERVO_DT_S, model, **WIND_LQG_WEIGHTS,
                             v_f=(0.0,) * len(model.mode_sizes))


#: High-gain LQG of Fig. 8.15 (accelerates ~10 deg/s^2 for a 20-mdeg step when unlimited).
HIGH_GAIN_LQG_WEIGHTS = dict(q_i=300.0, q_p=1000.0, q_f=(5.0,))
_NO_LIMITS = dict(rate_limit_deg_s=_INF, accel_limit_deg_s2=_INF)


def _series(t, y) -> dict:
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    k = max(1, int(math.ceil(len(t) / _MAX_SERIES)))
    return {"t": [float(v) for v in t[::k]], "y": [float(v) for v in y[::k]]}


def simulate_axis(ctl, duration_s: float, axis: str = "az", r_func=None, d_func=None,
                  torque_series=None, plant_config: PlantConfig | None = None,
                  dt_s: float = SERVO_DT_S) -> dict[str, np.ndarray]:
    """Step ``ctl`` (any axis controller with ``step(r, r_rate, y)``) around the plant axis.

    ``r_func(t) -> r_deg`` (default 0), ``d_func(t) -> deg/s`` velocity-input disturbance,
    ``torque_series``: array of axis torques (N m) per tick.  The other axis is at rest.
    Returns ``t, r, y, u, uo, e`` (servo error r - y) arrays.
    """
    plant = VelocityLoopPlant(plant_config or PlantConfig(), az_deg=0.0, el_deg=45.0)
    i = 0 if axis == "az" else 1
    n = int(round(duration_s / dt_s))
    y0 = (0.0, 45.0)[i]
    ctl.reset(y0)
    rec = {k: np.empty(n) for k in ("t", "r", "y", "u", "uo")}
    s = plant.step(0.0, 0.0, 0.0)
    y = (s.az_deg, s.el_deg)[i]
    r_prev = y0 + (r_func(-dt_s) if r_func else 0.0)
    for k in range(n):
        t = k * dt_s
        r = y0 + (r_func(t) if r_func else 0.0)
        u, st = ctl.step(r, (r - r_prev) / dt_s, y)
        r_prev = r
        rec["t"][k], rec["r"][k], rec["y"][k] = t, r, y
        rec["u"][k], rec["uo"][k] = u, st.velocity_command_unlimited_deg_s
        dist = {}
        if d_func is not None:
            dist[f"{axis}_velocity_deg_s"] = float(d_func(t))
        if torque_series is not None:
            dist[f"{axis}_torque_nm"] = float(torque_series[k])
        cmd = (u, 0.0) if i == 0 else (0.0, u)
        s = plant.step(cmd[0], cmd[1], dt_s, disturbance=dist or None)
        y = (s.az_deg, s.el_deg)[i]
    rec["y"] -= y0
    rec["r"] -= y0
    rec["e"] = rec["r"] - rec["y"]
    return rec


def _full_plant_d(axis: str, cfg: PlantConfig | None = None):
    plant = VelocityLoopPlant(cfg or PlantConfig())
    return ct.sample_system(siso_rate_to_encoder(plant.axis_models()[axis]), SERVO_DT_S, "zoh")


def _step_metrics(t, y, amp, t0=0.0):
    return (settling_time_s(t, y, amp, initial=0.0, t0=t0), overshoot_pct(y, amp, initial=0.0))


# --------------------------------------------------------------------------------------------

def fig8_17_lqg_gui_tuning() -> dict:
    """Fig. 8.17 / Ch. 8.4.2: 34-m AZ LQG with q_ei = 3, q_e = 10, q_f1 = 5 (others 0)."""
    amp, T = 0.01, 20.0
    model = design_model_34m("az")
    lin = PlantConfig(limits_enabled=False)
    out, series = {}, {}
    # step 2 of the GUI: q_ei 0.1, q_e 0.3 "and zero for frequency weights" (8.52 s, 18 %)
    for tag, w in (("a", dict(q_i=0.1, q_p=0.3, q_f=(0.0,))), ("b", dict(BOOK_FIG8_17_WEIGHTS))):
        ctl = LQGAxisController(SERVO_DT_S, model, **w, **_NO_LIMITS)
        r = simulate_axis(ctl, T, "az", r_func=lambda t: amp, plant_config=lin)
        ts, os_ = _step_metrics(r["t"], r["y"], amp)
        bw = bandwidth_hz(lqg_closed_loop(ctl.gains, _full_plant_d("az"))["ry"])
        out[tag] = (ts, os_, bw, ctl.gains)
        series[f"encoder_{tag}_deg"] = _series(r["t"], r["y"])
    ts, os_, bw, g = out["b"]
    metrics = {"settling_time_s": ts, "overshoot_pct": os_, "bandwidth_hz": bw,
               "kp": g.kp, "ki": g.ki,
               "settling_time_s_step2": out["a"][0], "overshoot_pct_step2": out["a"][1],
               "bandwidth_hz_step2": out["a"][2], "design_states": model.nstates + 1}
    book = {"settling_time_s": 4.0, "overshoot_pct": 13.0, "bandwidth_hz": 0.8,
            "settling_time_s_step2": 8.52, "overshoot_pct_step2": 18.0,
            "bandwidth_hz_step2": 0.21}
    notes = ("34-m AZIMUTH, LQG (Q = V, R = W = 1) on the 14-state design model (balanced "
             "truncation of the 18-state velocity loop to 12 stable states + rigid body, modal, "
             "position first, integral-augmented, dt = 0.02 s). Step 'b' = Fig. 8.17b weights "
             "q_ei 3, q_e 10, q_f1 5; '_step2' = GUI step 2 weights q_ei 0.1, q_e 0.3, q_f 0 "
             "(book 8.52 s, 18 %, 0.21 Hz). 10-mdeg step simulated on VelocityLoopPlant with "
             "limits OFF (linear, the GUI's 1-deg step scaled), settling 3 % band; bandwidth "
             "from the discrete closed loop with the full 18-state plant.")
    return {"metrics": metrics, "book": book, "notes": notes, "series": series}


def _iae_mdeg_s(e, dt=SERVO_DT_S):
    return float(1000.0 * np.sum(np.abs(e)) * dt)


#: Velocity offset of the steady-state-error criterion (Ch. 6.1, Fig. 6.2; Ch. 8.4.3: 0.1 deg/s).
VELOCITY_OFFSET_DEG_S = 0.1


def fig9_4_pi_lqg_hinf() -> dict:
    """Fig. 9.4-9.7 / Ch. 9.4: 34-m EL, 10-mdeg step and velocity-input disturbance step,
    PI vs LQG vs H-infinity."""
    amp, T = 0.01, 20.0
    axis = "el"
    model = design_model_34m(axis)
    lin = PlantConfig(limits_enabled=False)
    plant_d = _full_plant_d(axis)
    ctls = {
        "pi": lambda: PIAxisController(SERVO_DT_S, kp=FIG7_10_KP, ki=FIG7_10_KI, antiwindup=False,
                                       **_NO_LIMITS),
        "lqg": lambda: LQGAxisController(SERVO_DT_S, model, **FIG9_4_LQG_WEIGHTS,
                                         antiwindup=False, **_NO_LIMITS),
        "hinf": lambda: HinfAxisController(SERVO_DT_S, model, **FIG9_4_HINF_WEIGHTS,
                                           antiwindup=False, **_NO_LIMITS),
    }
    metrics, series = {}, {}
    for name, make in ctls.items():
        c = make()
        r = simulate_axis(c, T, axis, r_func=lambda t: amp, plant_config=lin)
        ts, os_ = _step_metrics(r["t"], r["y"], amp)
        c = make()
        d = simulate_axis(c, T, axis, d_func=lambda t: DIST_STEP_DEG_S, plant_config=lin)
        if name == "pi":
            bw = bandwidth_hz(pi_closed_loop(plant_d, FIG7_10_KP, FIG7_10_KI, SERVO_DT_S))
        else:
            bw = bandwidth_hz(lqg_closed_loop(c.gains, plant_d)["ry"])
        metrics[f"settling_time_s_{name}"] = ts
        metrics[f"overshoot_pct_{name}"] = os_
        metrics[f"bandwidth_hz_{name}"] = bw
        metrics[f"disturbance_step_iae_{name}"] = _iae_mdeg_s(d["e"])
        ds = disturbance_step(d["t"], d["e"])               # Ch. 6.1: peak and settling (3 %)
        metrics[f"disturbance_peak_mdeg_{name}"] = 1000.0 * ds["peak"]
        metrics[f"disturbance_settling_time_s_{name}"] = ds["settling_time_s"]
        # Ch. 6.1 / Fig. 6.2: steady-state error in a velocity offset (0.1 deg/s, as eq 8.27's
        # e_r), the mean over the last 2 s of the 20-s record
        v = simulate_axis(make(), T, axis, r_func=lambda t: VELOCITY_OFFSET_DEG_S * t,
                          plant_config=lin)
        metrics[f"velocity_offset_error_mdeg_{name}"] = 1000.0 * ramp_steady_state_error(
            v["t"], v["r"], v["y"], t_from_s=T - 2.0)
        series[f"step_{name}_mdeg"] = _series(r["t"], 1000 * r["y"])
        series[f"disturbance_{name}_mdeg"] = _series(d["t"], -1000 * d["e"])
        if name != "pi":
            metrics[f"kp_{name}"], metrics[f"ki_{name}"] = c.gains.kp, c.gains.ki
        metrics[f"max_rate_deg_s_{name}"] = float(np.max(np.abs(r["u"])))
        metrics[f"max_accel_deg_s2_{name}"] = float(np.max(np.abs(np.diff(r["u"]))) / SERVO_DT_S)
    # Can any PI meet the book's PI IAE and bandwidth together?  At rest after the disturbance
    # step the integrator cancels it, ki * integral(e) = d, so IAE >= d / ki: the book's 98 needs
    # ki >= d/98, eq 7.10 then needs kp >= 2 sqrt(ki), and the bandwidth rises with kp.
    ki_book = 1000.0 * DIST_STEP_DEG_S / BOOK_PI_IAE
    metrics["pi_min_ki_for_book_iae"] = ki_book
    kp_book = 2.0 * math.sqrt(ki_book) * (1.0 + 1e-9)     # at the eq 7.10 limit, just inside
    metrics["pi_min_bandwidth_hz_for_book_iae"] = bandwidth_hz(pi_closed_loop(
        plant_d, kp_book, ki_book, SERVO_DT_S))
    c = PIAxisController(SERVO_DT_S, kp=kp_book, ki=ki_book, antiwindup=False, **_NO_LIMITS)
    d = simulate_axis(c, T, axis, d_func=lambda t: DIST_STEP_DEG_S, plant_config=lin)
    metrics["pi_disturbance_step_iae_at_min_bandwidth"] = _iae_mdeg_s(d["e"])   # 20-s window
    # The argument above rests on d = DIST_STEP_DEG_S, the suite's choice (the book gives no
    # size, the IAE is linear in d). One that does not (audit helper-167, F4): a PI with the
    # book's 0.09 Hz bandwidth, at eq 7.10's limit ki = kp^2/4 (a smaller ki settles later
    # still: *_half_ki_limit), settles in ~21 s, not the book's 15 s; its IAE is the book's 98
    # for a disturbance step of ~0.005 deg/s, which is all the IAE can tell.
    for frac, tag in ((1.0, ""), (0.5, "_half_ki_limit")):
        lo, hi = 0.2, 0.8                  # bandwidth rises with kp (0.09 Hz near kp 0.45-0.5)
        for _ in range(25):
            kp_b = 0.5 * (lo + hi)
            bw_b = bandwidth_hz(pi_closed_loop(plant_d, kp_b, frac * 0.25 * kp_b ** 2,
                                               SERVO_DT_S))
            lo, hi = (kp_b, hi) if bw_b < BOOK_PI_BANDWIDTH_HZ else (lo, kp_b)
        kp_b = 0.5 * (lo + hi)
        ki_b = frac * 0.25 * kp_b ** 2
        mk = lambda: PIAxisController(SERVO_DT_S, kp=kp_b, ki=ki_b, antiwindup=False,  # noqa: E731
                                      **_NO_LIMITS)
        s_b = simulate_axis(mk(), 2.0 * T, axis, r_func=lambda t: amp, plant_config=lin)
        metrics[f"pi_kp_at_book_bandwidth{tag}"] = kp_b
        metrics[f"pi_ki_at_book_bandwidth{tag}"] = ki_b
        metrics[f"pi_bandwidth_hz_at_book_bandwidth{tag}"] = bandwidth_hz(pi_closed_loop(
            plant_d, kp_b, ki_b, SERVO_DT_S))
        metrics[f"pi_settling_time_s_at_book_bandwidth{tag}"] = settling_time_s(
            s_b["t"], s_b["y"], amp, initial=0.0)
        if not tag:
            d_b = simulate_axis(mk(), T, axis, d_func=lambda t: DIST_STEP_DEG_S, plant_config=lin)
            metrics["pi_disturbance_step_deg_s_for_book_iae_at_book_bandwidth"] = (
                DIST_STEP_DEG_S * BOOK_PI_IAE / _iae_mdeg_s(d_b["e"]))
    book = {"settling_time_s_pi": 15.0, "settling_time_s_lqg": 2.0, "settling_time_s_hinf": 1.0,
            "bandwidth_hz_pi": BOOK_PI_BANDWIDTH_HZ, "bandwidth_hz_lqg": 1.2,
            "bandwidth_hz_hinf": 6.0,
            "disturbance_step_iae_pi": BOOK_PI_IAE, "disturbance_step_iae_lqg": 3.2,
            "disturbance_step_iae_hinf": 0.9, "max_accel_deg_s2_hinf": 40.0}
    notes = (f"34-m ELEVATION (Ch. 9.4 is the EL axis), linear analysis (limits OFF in plant and "
             f"controllers, as Fig. 9.8 shows the H-inf asks ~40 deg/s^2). PI: kp {FIG7_10_KP}, "
             f"ki {FIG7_10_KI:.3g} (the Fig. 7.10 PI, no feedforward). LQG weights "
             f"{FIG9_4_LQG_WEIGHTS} and H-inf weights {FIG9_4_HINF_WEIGHTS} (the book gives "
             "none: chosen by a grid search for the book's settling, bandwidth and IAE). "
             "max_accel: of the velocity command in the step (Fig. 9.8: 40 deg/s^2 for the "
             "H-inf). Disturbance: 0.01 deg/s step "
             "at the velocity input at t = 0; IAE = integral of |servo error| over 0-20 s in "
             "mdeg*s (module doc). The book gives no size for the disturbance step: 0.01 deg/s "
             "is the suite's choice (near the book's PI 98 with the Fig. 7.10 gains), every IAE "
             "is linear in it, so disturbance_step_iae_pi is a calibration and only the IAE "
             "ratios between the controllers are independent of it. Bandwidth from the "
             "discrete closed loop with the full 18-state plant. The book's PI figures cannot "
             "all hold. With d = 0.01 deg/s (the suite's choice; the argument rests on it): "
             "IAE >= d/ki (the integrator cancels the step, ki * integral(e) = d), so IAE 98 "
             "needs ki >= 0.102, eq 7.10 (ki <= kp^2/4) then kp >= 0.64, and that loop's "
             "bandwidth is pi_min_bandwidth_hz_for_book_iae = 0.128 Hz, not 0.09 (its IAE over "
             "the 20-s window: pi_disturbance_step_iae_at_min_bandwidth ~ 97); the kp 0.6 PI "
             "here sits between (0.12 Hz, IAE 109). Independent of d: the PI with the book's "
             "0.09 Hz bandwidth at eq 7.10's limit ki = kp^2/4 (pi_kp_at_book_bandwidth ~ "
             "0.45) settles in pi_settling_time_s_at_book_bandwidth ~ 21 s, not 15 s (with "
             "half that ki ~ 26 s), and gives IAE 98 for a step of ~0.005 deg/s "
             "(pi_disturbance_step_deg_s_for_book_iae_at_book_bandwidth). "
             "velocity_offset_error_mdeg: the steady-state error "
             "in a 0.1 deg/s velocity offset (Ch. 6.1, Fig. 6.2; ramp command from t = 0, no "
             "feedforward, mean over 18-20 s; the book gives no value).")
    kinds = {"settling_time_s_lqg": "tuned", "settling_time_s_hinf": "tuned",
             "bandwidth_hz_lqg": "tuned", "bandwidth_hz_hinf": "tuned",
             "disturbance_step_iae_lqg": "tuned", "disturbance_step_iae_hinf": "tuned",
             # the disturbance size (the book gives none) was set from it: audit helper-167, F4
             "disturbance_step_iae_pi": "calibrated"}
    return {"kinds": kinds, "metrics": metrics, "book": book, "notes": notes, "series": series}


def _settled(t, y, amp, T):
    ts = settling_time_s(t, y, amp, initial=0.0, t0=0.0)
    m = t >= T - 3.0
    tail = float(np.max(np.abs(y[m] - amp)))
    return bool(math.isfinite(ts) and tail < 0.03 * amp), ts, tail


def fig8_15_high_gain_accel_limit() -> dict:
    """Fig. 8.15 / Ch. 8.3.5: high-gain LQG, 20-mdeg step, 0.4 deg/s^2 limit, without/with CPP."""
    amp, T = 0.02, 20.0
    model = design_model_34m("az")
    lin_ctl = LQGAxisController(SERVO_DT_S, model, **HIGH_GAIN_LQG_WEIGHTS, **_NO_LIMITS)
    rl = simulate_axis(lin_ctl, 5.0, "az", r_func=lambda t: amp,
                       plant_config=PlantConfig(limits_enabled=False))
    max_acc = float(np.max(np.abs(np.diff(rl["u"]))) / SERVO_DT_S)
    res = {}
    for cpp in (False, True):
        ctl = LQGAxisController(SERVO_DT_S, model, **HIGH_GAIN_LQG_WEIGHTS, cpp=cpp,
                                antiwindup=False)
        res[cpp] = simulate_axis(ctl, T, "az", r_func=lambda t: amp)
    s0 = _settled(res[False]["t"], res[False]["y"], amp, T)
    s1 = _settled(res[True]["t"], res[True]["y"], amp, T)
    metrics = {"settled_without_cpp": s0[0], "settled_with_cpp": s1[0],
               "max_accel_deg_s2": max_acc,
               "settling_time_s_with_cpp": s1[1], "tail_error_mdeg_without_cpp": 1000 * s0[2],
               "tail_error_mdeg_with_cpp": 1000 * s1[2], "kp": lin_ctl.gains.kp,
               "ki": lin_ctl.gains.ki}
    book = {"settled_without_cpp": False, "settled_with_cpp": True, "max_accel_deg_s2": 10.0}
    notes = (f"34-m AZIMUTH, high-gain LQG {HIGH_GAIN_LQG_WEIGHTS}, 20-mdeg step. "
             "max_accel_deg_s2: largest tick-to-tick change of the velocity command / dt in the "
             "linear (unlimited) response (book: 'accelerates up to 10 deg/s^2'). Then limits ON "
             "(0.8 deg/s, 0.4 deg/s^2 in controller limiter and plant), NO anti-windup (Ch. 8.3.5 "
             "precedes the Ch. 11 anti-windup; with the eq 11.8 anti-windup, kaw 2, this gain "
             "settles even without CPP), with and without the CPP (ko 0.88, kv 5, beta 20, 0.36 deg/s^2). 'settled' = finite 3 % "
             "settling time and |error| < 3 % of the step over the last 3 s of 20 s.")
    series = {"encoder_without_cpp_mdeg": _series(res[False]["t"], 1000 * res[False]["y"]),
              "encoder_with_cpp_mdeg": _series(res[True]["t"], 1000 * res[True]["y"]),
              "u_without_cpp_deg_s": _series(res[False]["t"], res[False]["u"])}
    return {"metrics": metrics, "book": book, "notes": notes, "series": series}


#: Wind model constants of Ch. 5.2.2 (book): kt = 44.4 vm^2 (AZ), 294.7 vm^2 (EL), pinion N m.
_KT_PER_VM2 = {"az": 44.4, "el": 294.7}


def wind_torque_series(axis: str, n: int, vm_m_s: float, seed: int = 0,
                       dt_s: float = SERVO_DT_S) -> tuple[np.ndarray, str]:
    """Axis wind-gust torque series (N m) per servo tick and a description of the model used.

    Uses ``core.wind.GustGenerator`` (wind model 2, torque at the drives, axis torque keys
    ``az_torque_nm`` / ``el_torque_nm``) if present; otherwise the algorithm of Ch. 5.2.3: unit white noise -> discrete Davenport filter
    (eq 5.17) -> unit standard deviation -> ``kt = 44.4 vm^2`` (AZ) / ``294.7 vm^2`` (EL)
    pinion torque (eq 5.37-5.38) -> times the pinion ratio ``Np`` of models.DSN34M_DRIVE to
    get the axis torque of the plant's ``*_torque_nm`` input.
    """
    try:
        from . import wind  # type: ignore
        if hasattr(wind, "GustGenerator"):
            gen = wind.GustGenerator(model=2, mean_speed_m_s=vm_m_s, dt_s=dt_s, seed=seed)
            key = f"{axis}_torque_nm"
            return (np.array([gen.step()[key] for _ in range(n)], float),
                    "core.wind.GustGenerator model 2 (Davenport filter, kt eq 5.37-5.38, axis "
                    "torque)")
    except ImportError:
        pass
    from scipy.signal import lfilter
    from .hinf import davenport_filter_d
    H = davenport_filter_d(dt_s)
    num = np.asarray(H.num[0][0], float)
    den = np.asarray(H.den[0][0], float)
    rng = np.random.default_rng(seed)
    warm = 5000
    x = lfilter(num, den, rng.standard_normal(n + warm))[warm:]
    x = x / np.std(x)
    tw = _KT_PER_VM2[axis] * vm_m_s ** 2 * x
    return tw * models.DSN34M_DRIVE.n_pinion, ("local Ch. 5.2.3 model (core.wind absent): eq 5.17 "
                                               "Davenport filter, kt eq 5.37-5.38, x Np")


def table8_1_pi_vs_lqg_wind() -> dict:
    """Table 8.1 / Ch. 8.3.4: 34-m servo errors in 16 km/h gusts, PI vs LQG, AZ and EL."""
    T = 300.0
    vm = 16.0 / 3.6
    n = int(round(T / SERVO_DT_S))
    metrics = {}
    src = ""
    series = {}
    for axis in ("az", "el"):
        model = design_model_34m(axis)
        tq, src = wind_torque_series(axis, n, vm, seed=1 if axis == "az" else 2)
        for name in ("pi", "lqg", "lqg_vu", "lqg_wind"):
            if name == "pi":
                ctl = PIAxisController(SERVO_DT_S, **{**SERVICE_PI, "cpp": False,
                                                      "feedforward": False})
            elif name == "lqg":
                ctl = LQGAxisController(SERVO_DT_S, model, **BOOK_FIG8_17_WEIGHTS)
            elif name == "lqg_vu":
                ctl = LQGAxisController(SERVO_DT_S, model, **BOOK_FIG8_17_WEIGHTS,
                                        v_u=WIND_LQG_V_U)
            else:
                ctl = wind_lqg_controller(model)
            r = simulate_axis(ctl, T, axis, torque_series=tq)
            k0 = int(20.0 / SERVO_DT_S)
            e = r["e"][k0:]
            metrics[f"rms_mdeg_{name}_{axis}"] = float(1000 * np.std(e))
            # fraction of ticks on which the rate/acceleration limiter changed the command
            metrics[f"limited_fraction_{name}_{axis}"] = float(np.mean(
                np.abs(r["u"][k0:] - r["uo"][k0:]) > 1e-9))
            series[f"error_{name}_{axis}_mdeg"] = _series(r["t"][:2500], 1000 * r["e"][:2500])
        metrics[f"ratio_{axis}"] = metrics[f"rms_mdeg_pi_{axis}"] / metrics[f"rms_mdeg_lqg_{axis}"]
        metrics[f"ratio_vu_{axis}"] = (metrics[f"rms_mdeg_pi_{axis}"]
                                       / metrics[f"rms_mdeg_lqg_vu_{axis}"])
        metrics[f"ratio_wind_{axis}"] = (metrics[f"rms_mdeg_pi_{axis}"]
                                         / metrics[f"rms_mdeg_lqg_wind_{axis}"])
    book = {"rms_mdeg_pi_az": 0.32, "rms_mdeg_pi_el": 2.69, "rms_mdeg_lqg_az": 0.066,
            "rms_mdeg_lqg_el": 0.42, "ratio_az": 4.9, "ratio_el": 6.5,
            "rms_mdeg_lqg_vu_az": 0.066, "rms_mdeg_lqg_vu_el": 0.42, "ratio_vu_az": 4.9,
            "ratio_vu_el": 6.5, "rms_mdeg_lqg_wind_az": 0.066, "rms_mdeg_lqg_wind_el": 0.42,
            "ratio_wind_az": 4.9, "ratio_wind_el": 6.5}
    notes = (f"34-m, mean wind 16 km/h, wind torque at the drives ({src}); 300 s per run "
             "(first 20 s dropped), rms = standard deviation of the servo error. PI: kp 0.6, "
             "ki 0.06 (service PI, no CPP/feedforward: the command is constant). LQG: Fig. 8.17b "
             "weights (q_i 3, q_p 10, q_f1 5) on each axis' own design model, estimator V = Q "
             f"(Ch. 8.4.1); lqg_vu: the same weights and V + v_u B B^T, v_u = {WIND_LQG_V_U:g} "
             "(a white disturbance at the velocity input, eq 8.1: the estimator follows the "
             "wind-excited 2-4 Hz modes; step response and bandwidth are unchanged); lqg_wind: "
             f"tuned for wind, {WIND_LQG_WEIGHTS} (no V = Q; the highest q_p inside the "
             "0.4 deg/s^2 limit). The book's DSS55 LQG weights are not given. Limits ON. "
             "The book's values are FIELD MEASUREMENTS, not simulations: servo errors of the "
             "34-m DSS55 antenna (Madrid) in 15-16 km/h wind, one run with the PI and one with "
             "the LQG coefficients, scaled to 16 km/h by the v^2 law (Ch. 8.3.4, Fig. 8.14). "
             "That antenna's EL error is 8.4x (PI) and 6.4x (LQG) its AZ error; the 34-m model "
             "here has near-identical axes and the same axis gust torque on both (core.wind).")
    notes += (" rms_mdeg_lqg_el lands near the book's 0.42 only because two misses cancel: "
              "this model's PI EL is far below the book's 2.69 and this LQG is worse than the "
              "PI on EL (ratio_el below 1); the better LQGs (lqg_vu, lqg_wind) move away from "
              "0.42.")
    kinds = {"rms_mdeg_lqg_el": "cancelling misses"}
    return {"kinds": kinds, "metrics": metrics, "book": book, "notes": notes, "series": series}


def wind_state_feedback_loop(axis: str, vm_m_s: float, rho: float,
                             dt_s: float = SERVO_DT_S) -> dict:
    """The best any controller can do in Davenport gusts (Ch. 8.3.5, "limits of performance").

    Discrete state feedback ``u = -K X`` on every state ``X = [x_plant, x_wind]`` of the 34-m
    velocity loop (:meth:`VelocityLoopPlant.axis_models`, 18 states, ZOH at ``dt_s``) and of the
    unit-std Davenport filter (:class:`core.wind.DavenportFilter`) whose output, times the axis
    gust torque gain ``2 k_T alpha v_m^2`` (eq 5.33), is the drive torque of wind model 2.
    ``K`` minimizes ``E[y^2] + rho E[u^2]`` (``scipy.linalg.solve_discrete_are``; y in deg, u in
    deg/s, rho in s^2): no causal controller, with any measurement (PI, LQG, H-inf on the
    encoder), gets a smaller rms servo error with a smaller rms velocity command (the pair is on
    the Pareto front of ``E[y^2]``, ``E[u^2]``).  Stationary covariances from the discrete Lyapunov
    equation.  Returns the matrices (``A, Bu, Bw, C, K``: closed loop ``A - Bu K``, unit white
    noise into ``Bw``) and ``rms_mdeg``, ``u_rms_deg_s``, ``accel_rms_deg_s2`` (of
    ``(u_k - u_{k-1})/dt``; the drives' limit is 0.4 deg/s^2).
    """
    import scipy.linalg as sla
    from .wind import DavenportFilter, axis_torque_gain
    G = VelocityLoopPlant(PlantConfig()).axis_models()[axis]
    G = ct.sample_system(ct.ss(G.A, G.B[:, :2], G.C[:1, :], np.zeros((1, 2))), dt_s, "zoh")
    A, B, C = (np.asarray(m, float) for m in (G.A, G.B, G.C))
    f = DavenportFilter(dt_s)
    kt = axis_torque_gain(vm_m_s)
    n, nf = A.shape[0], f.A.shape[0]
    AA = np.block([[A, kt * B[:, 1:2] @ f.C[None, :]], [np.zeros((nf, n)), f.A]])
    Bu = np.vstack([B[:, :1], np.zeros((nf, 1))])
    Bw = np.vstack([kt * f.D * B[:, 1:2], f.B[:, None]])
    CC = np.hstack([C, np.zeros((1, nf))])
    R = np.array([[float(rho)]])
    S = sla.solve_discrete_are(AA, Bu, CC.T @ CC, R)
    K = np.linalg.solve(R + Bu.T @ S @ Bu, Bu.T @ S @ AA)
    Acl = AA - Bu @ K
    X = sla.solve_discrete_lyapunov(Acl, Bw @ Bw.T)
    D = K @ (Acl - np.eye(len(Acl)))
    accel_var = float((D @ X @ D.T + K @ Bw @ Bw.T @ K.T)[0, 0])
    return {"A": AA, "Bu": Bu, "Bw": Bw, "C": CC, "K": K,
            "rms_mdeg": 1e3 * math.sqrt(float((CC @ X @ CC.T)[0, 0])),
            "u_rms_deg_s": math.sqrt(float((K @ X @ K.T)[0, 0])),
            "accel_rms_deg_s2": math.sqrt(accel_var) / dt_s}


#: Control weights of the limits-of-performance scenario (s^2).
LIMIT_RHOS = (1e-2, 1e-3, 1e-4)


def sec8_3_5_limits_of_performance() -> dict:
    """Ch. 8.3.5: smallest wind servo error of the 34-m axes for an acceleration budget."""
    vm = 16.1 / 3.6
    metrics = {}
    for axis in ("az", "el"):
        for rho in LIMIT_RHOS:
            r = wind_state_feedback_loop(axis, vm, rho)
            metrics[f"rms_mdeg_{axis}_rho{rho:g}"] = r["rms_mdeg"]
            metrics[f"accel_rms_deg_s2_{axis}_rho{rho:g}"] = r["accel_rms_deg_s2"]
    notes = ("34-m, 16.1 km/h gusts (Table 8.1 wind, model 2 torque at the drives), full-state "
             "feedback on the 18 plant states and the 4 Davenport-filter states minimizing "
             "E[y^2] + rho E[u^2] (wind_state_feedback_loop): no position controller gets a "
             "smaller rms servo error with a smaller rms velocity command. Book Table 8.1: PI "
             "0.32 / 2.69, LQG 0.066 / 0.42 mdeg (AZ / EL); the drives' acceleration limit is "
             "0.4 deg/s^2 (Ch. 8.3.5: a high-gain controller needs powerful drives).")
    return {"metrics": metrics, "book": {}, "notes": notes, "series": {}}


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("fig8_17_lqg_gui_tuning",
             "Fig. 8.17: 34-m AZ LQG, q_ei 3, q_e 10, q_f1 5: settling, overshoot, bandwidth",
             fig8_17_lqg_gui_tuning),
    Scenario("fig9_4_pi_lqg_hinf",
             "Fig. 9.4-9.7: 34-m EL PI vs LQG vs H-inf: 10-mdeg step, disturbance step, bandwidth",
             fig9_4_pi_lqg_hinf),
    Scenario("fig8_15_high_gain_accel_limit",
             "Fig. 8.15: high-gain LQG 20-mdeg step with 0.4 deg/s^2 limit, without/with CPP",
             fig8_15_high_gain_accel_limit),
    Scenario("sec8_3_5_limits_of_performance",
             "Ch. 8.3.5: best wind servo error of any controller (full-state feedback) per "
             "acceleration budget, 34-m AZ and EL, 16 km/h",
             sec8_3_5_limits_of_performance),
    Scenario("table8_1_pi_vs_lqg_wind",
             "Table 8.1: 34-m PI vs LQG rms servo error in 16 km/h wind gusts (AZ, EL)",
             table8_1_pi_vs_lqg_wind),
)}
