"""Batch scenarios of Ch. 10 (single-loop control) and Ch. 8.5 (LQG in the velocity loop, LMT).

Same conventions as :mod:`antenna_pointing.core.scenarios` (``func() -> {"metrics", "book",
"notes", "series"}``, registry :data:`SCENARIOS` of :class:`~antenna_pointing.core.scenarios.Scenario`).

* ``fig10_2_single_loop_rigid`` -- Fig. 10.2-10.3, Table 10.1: rigid antenna (J = 1) with the
  velocity loop (ko = 10, PID kd 0, kp 2.2, ki 1.4) and without it (PID kd 130, kp 300,
  ki 240), simulated with :class:`~antenna_pointing.core.pid.PIDAxisController` on
  :class:`~antenna_pointing.core.plant.VelocityLoopPlant` (``model='rigid'``,
  ``velocity_loop`` True / False, limits off) at 1 kHz.
* ``fig8_25_lmt_configurations`` -- Fig. 8.23-8.25, Table 8.3: the LMT-like 50-m telescope in
  12 m/s gusts with the PP, PL, LP and LL control systems (:mod:`antenna_pointing.core.lmt`).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from . import lmt
from .metrics import bandwidth_hz, overshoot_pct, settling_time_s
from .pid import TABLE_10_1, PIDAxisController
from .plant import PlantConfig
from .scenarios import Scenario
from .scenarios_control import simulate_axis

__all__ = ["SCENARIOS", "rigid_closed_loops"]

_INF = math.inf
_DT = 0.001
_DEG = math.pi / 180.0
_MAX_SERIES = 600


def _series(t, y) -> dict:
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    k = max(1, int(math.ceil(len(t) / _MAX_SERIES)))
    return {"t": [float(v) for v in t[::k]], "y": [float(v) for v in y[::k]]}


def rigid_closed_loops(with_velocity_loop: bool, J: float = 1.0) -> dict[str, ct.TransferFunction]:
    """Analytic closed loops of Ch. 10.1 with the Table 10.1 gains, derivative on the encoder.

    With the velocity loop (eq 10.3-10.4, ``kd = 0``): ``T = ko (kp s + ki)/(J s^3 + ko s^2 +
    ko kp s + ko ki)``; without (eq 10.7-10.8 with the derivative acting on the encoder):
    ``T = (kp s + ki)/(J s^3 + kd s^2 + kp s + ki)``; ``Gd = s/(same denominator)``.
    """
    s = ct.tf("s")
    if with_velocity_loop:
        g = TABLE_10_1["with_velocity_loop"]
        den = J * s ** 3 + g["ko"] * (1 + g["kd"]) * s ** 2 + g["ko"] * g["kp"] * s + \
            g["ko"] * g["ki"]
        return {"ry": g["ko"] * (g["kp"] * s + g["ki"]) / den, "dy": s / den}
    g = TABLE_10_1["without_velocity_loop"]
    den = J * s ** 3 + g["kd"] * s ** 2 + g["kp"] * s + g["ki"]
    return {"ry": (g["kp"] * s + g["ki"]) / den, "dy": s / den}


def fig10_2_single_loop_rigid() -> dict:
    """Fig. 10.2-10.3 / Table 10.1: rigid antenna with and without the velocity loop."""
    T = 10.0
    metrics, series = {}, {}
    for tag, vl in (("with", True), ("without", False)):
        g = TABLE_10_1[f"{tag}_velocity_loop"]
        cfg = PlantConfig(model="rigid", rigid_inertia=1.0, rigid_ko=g["ko"] or 10.0,
                          limits_enabled=False, velocity_loop=vl)

        def make():
            return PIDAxisController(_DT, kp=g["kp"], ki=g["ki"], kd=g["kd"], tau_s=0.0,
                                     d_on_measurement=True, antiwindup=False,
                                     rate_limit_deg_s=_INF, accel_limit_deg_s2=_INF)
        r = simulate_axis(make(), T, "el", r_func=lambda t: 1.0, plant_config=cfg, dt_s=_DT)
        n = len(r["t"])
        # book disturbance d = 1 (J phi_ddot = d, phi in deg): DEG*J N m at the torque input
        d = simulate_axis(make(), T, "el", torque_series=np.full(n, _DEG), plant_config=cfg,
                          dt_s=_DT)
        key = f"{tag}_velocity_loop"
        metrics[f"settling_time_s_{key}"] = settling_time_s(r["t"], r["y"], 1.0, initial=0.0)
        metrics[f"overshoot_pct_{key}"] = overshoot_pct(r["y"], 1.0, initial=0.0)
        metrics[f"disturbance_peak_{key}"] = float(np.max(np.abs(d["y"])))
        metrics[f"disturbance_iae_{key}"] = float(np.sum(np.abs(d["y"])) * _DT)
        cl = rigid_closed_loops(vl)
        metrics[f"bandwidth_hz_{key}"] = bandwidth_hz(cl["ry"])
        f = np.logspace(-3, 2, 400)
        metrics[f"disturbance_tf_max_{key}"] = float(np.max(np.abs(cl["dy"](2j * np.pi * f))))
        series[f"command_step_{key}_deg"] = _series(r["t"], r["y"])
        series[f"disturbance_step_{key}_deg"] = _series(d["t"], d["y"])
    metrics["disturbance_peak_ratio"] = (metrics["disturbance_peak_with_velocity_loop"]
                                         / metrics["disturbance_peak_without_velocity_loop"])
    book = {"settling_time_s_with_velocity_loop": 3.5, "settling_time_s_without_velocity_loop": 3.5,
            "bandwidth_hz_with_velocity_loop": 0.6, "bandwidth_hz_without_velocity_loop": 0.6,
            "disturbance_rejection_better_without_velocity_loop": True}
    metrics["disturbance_rejection_better_without_velocity_loop"] = bool(
        metrics["disturbance_peak_without_velocity_loop"]
        < metrics["disturbance_peak_with_velocity_loop"]
        and metrics["disturbance_tf_max_without_velocity_loop"]
        < metrics["disturbance_tf_max_with_velocity_loop"])
    notes = ("Rigid antenna J = 1, Table 10.1 gains; PIDAxisController at 1 kHz on "
             "VelocityLoopPlant(model='rigid', velocity_loop=True/False, limits off). 1 deg "
             "command step; the '1 deg/s disturbance step' is the unit step d of eq 10.4/10.8 "
             "(torque in the book's units, J phi_ddot = d, phi in deg). The PID derivative acts "
             "on the encoder (d_on_measurement): with the derivative on the error the kd s^2 "
             "zero of eq 10.7 gives the loop without velocity feedback 21 Hz bandwidth and 0.02 s "
             "settling, contradicting the book's 'both 3.5 s, both 0.6 Hz'. Settling: 3 % band. "
             "Bandwidths from the analytic closed loops (rigid_closed_loops).")
    return {"metrics": metrics, "book": book, "notes": notes, "series": series}


def fig8_25_lmt_configurations() -> dict:
    """Fig. 8.23-8.25 / Table 8.3: LMT-like telescope, PP / PL / LP / LL in 12 m/s gusts."""
    vm = 12.0
    metrics, series = {}, {}
    t_plot = 20.0
    n = int(round(t_plot / lmt.DT_S))
    for kind in lmt.CONFIGURATIONS:
        for axis in ("az", "el"):
            c = lmt.LMTConfiguration(kind, axis)
            metrics[f"rms_mdeg_{kind}_{axis}"] = c.wind_rms_mdeg(vm)
            if axis == "el":
                metrics[f"bandwidth_hz_{kind}_el"] = c.bandwidth_hz()
                cl = c.closed_loop()
                t = np.arange(0.0, 10.0, lmt.DT_S)   # long enough to see it settled
                y = ct.forced_response(cl[0, 0], t, np.full_like(t, 0.01)).y[0]
                metrics[f"settling_time_s_{kind}_el"] = settling_time_s(t, y, 0.01, initial=0.0)
                metrics[f"overshoot_pct_{kind}_el"] = overshoot_pct(y, 0.01, initial=0.0)
                series[f"step_{kind}_el_mdeg"] = _series(t, 1000 * y)
                # the same step as the controller object runs it, with CPP and limits
                sim = c.simulate(10.0, r_func=lambda _t: 0.01)
                metrics[f"settling_time_s_{kind}_el_limited"] = settling_time_s(
                    sim["t"], sim["y"], 0.01, initial=0.0)
            if kind in ("pp", "ll"):   # a time series of the gusts for the plots
                tq = c.gust_torque(n, vm, seed=1 if axis == "az" else 2)
                yw = ct.forced_response(c.closed_loop()[0, 1], np.arange(n) * lmt.DT_S, tq).y[0]
                series[f"error_{kind}_{axis}_mdeg"] = _series(np.arange(n) * lmt.DT_S, -1000 * yw)
    for axis in ("az", "el"):
        metrics[f"ratio_pp_pl_{axis}"] = metrics[f"rms_mdeg_pp_{axis}"] / metrics[f"rms_mdeg_pl_{axis}"]
        metrics[f"ratio_pp_lp_{axis}"] = metrics[f"rms_mdeg_pp_{axis}"] / metrics[f"rms_mdeg_lp_{axis}"]
        metrics[f"ratio_pp_ll_{axis}"] = metrics[f"rms_mdeg_pp_{axis}"] / metrics[f"rms_mdeg_ll_{axis}"]
    book = {"rms_mdeg_pp_az": 0.35, "rms_mdeg_pp_el": 1.4, "rms_mdeg_pl_az": 0.15,
            "rms_mdeg_pl_el": 0.74, "rms_mdeg_lp_az": 0.012, "rms_mdeg_lp_el": 0.150,
            "rms_mdeg_ll_az": 0.0012, "rms_mdeg_ll_el": 0.0057,
            "bandwidth_hz_pp_el": 1.8, "bandwidth_hz_pl_el": 1.5, "bandwidth_hz_lp_el": 20.0,
            "bandwidth_hz_ll_el": 40.0,
            # Fig. 8.24's settling times are of the book's position loops, which include the
            # command preprocessor and the velocity and acceleration limiters (Ch. 8.5.3: "...
            # command preprocessors ..., and velocity and acceleration limiters"): compared
            # with the *_limited step, not the raw linear one (audit helper-167, F2)
            "settling_time_s_pp_el_limited": 3.0, "settling_time_s_pl_el_limited": 1.2,
            "settling_time_s_lp_el_limited": 0.6, "settling_time_s_ll_el_limited": 0.5}
    # PP rms is the calibration of the gust torque k_T (core.lmt.LMT_K_T): audit helper-167, F1
    kinds = {"rms_mdeg_pp_az": "calibrated", "rms_mdeg_pp_el": "calibrated"}
    notes = ("LMT-like 50-m model (core.models.lmt50m_open_loop, chosen values: fundamental "
             "1.7 Hz EL / 1.9 Hz AZ), all loops at 1 ms (core.lmt). Book naming: first letter = "
             "velocity loop, second = position loop (PL = PI velocity + LQG position; LP = LQG "
             "velocity + PID position 10/6/5). rms: exact stationary rms of the encoder servo "
             "error for Davenport gusts (DavenportFilter at 1 ms, wind torque 2 k_T alpha v^2 "
             "dv_o at the drives, discrete Lyapunov equation). k_T per axis (core.lmt.LMT_K_T) "
             "CALIBRATED so that PP matches the book (0.35 / 1.4 mdeg); PL, LP, LL are model "
             "predictions with chosen LQG weights. Bandwidths: linear closed loop, EL axis "
             "(transfer-function readings); the PP, LP and LL bandwidths miss the book by more "
             "than 30 % (README), the PL bandwidth is within. settling_time_s_*_el_limited "
             "(compared with Fig. 8.24, whose position loops include the command "
             "preprocessor and the limiters, Ch. 8.5.3): the 10-mdeg EL step stepped through "
             "the controller object with CPP, anti-windup and the 1 deg/s, 0.5 deg/s^2 limits "
             "(10 s; LL with the CPP acceleration at half the limit, core.lmt.CPP_LL): PP "
             "within 30 % of the book, PL, LP and LL not. settling_time_s_*_el and "
             "overshoot_pct_*_el (no book value): the LINEAR loop's step, feedforward ON with "
             "the backward-difference rate of a RAW step (no CPP), whose one-tick 10 deg/s "
             "feedforward pulse inflates the overshoot. Time "
             "series: core.wind.GustGenerator model 2 (20 s, PP and LL).")
    return {"kinds": kinds, "metrics": metrics, "book": book, "notes": notes, "series": series}


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("fig10_2_single_loop_rigid",
             "Fig. 10.2-10.3 / Table 10.1: rigid antenna PID with and without the velocity loop",
             fig10_2_single_loop_rigid),
    Scenario("fig8_25_lmt_configurations",
             "Fig. 8.23-8.25 / Table 8.3: LMT PP, PL, LP, LL rms servo error in 12 m/s gusts",
             fig8_25_lmt_configurations),
)}
