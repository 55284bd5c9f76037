"""Batch scenarios of real targets: LEO pass with zenith keyhole, sidereal track, cable wrap.

Same conventions as :mod:`antenna_pointing.core.scenarios` (``func() -> {"metrics", "book",
"notes", "series"}``, registry :data:`SCENARIOS`).  The servo loop is that of the nodes: the
34-m :class:`~antenna_pointing.core.plant.VelocityLoopPlant` (1 kHz internal, drive limits
0.8 deg/s and 0.4 deg/s^2 of Fig. 3.7) stepped at the servo period 0.02 s, driven by
``PositionController`` (PI + feedforward of the source's analytic rate, Ch. 7.5, anti-windup
eq 11.8, no CPP since the command is already smooth) or by two ``LQGAxisController`` (Ch. 8,
the Fig. 8.17b weights, feedforward on), with commands from :mod:`antenna_pointing.core.targets`
planned by :func:`antenna_pointing.core.wrap.plan_track`.

Error definitions (mdeg): *servo error* = great-circle angle between the command and the encoder
direction (``erfa.seps``; near the zenith an azimuth error counts with cos(el)); *pointing
error* = great-circle angle between the TRUE target and the encoder.  Unplanned = the raw target
on the chosen wrap branch is commanded, so servo and pointing errors coincide.  Peaks are over
the visible pass (elevation above the 6-deg limit), after a 5-s acquisition at rest at the rise
point.

The book has no target scenarios: ``book`` is empty; expectations are in ``notes`` and checked by
``test/test_scenarios_targets.py``.
"""

from __future__ import annotations

import math

import numpy as np

from .controller import PositionController
from .plant import PlantConfig, VelocityLoopPlant
from .scenarios import Scenario
from .targets import DSS14, CelestialSource, Site, TleSource, format_tle, tabulate
from .wrap import TrackLimits, great_circle_deg, plan_track, unwrap_az_deg, wrap_violations

__all__ = ["SCENARIOS", "LEO_TLE", "WRAP_TLE", "LEO_EPOCH", "simulate_track", "PI_FF",
           "SIDEREAL_SOURCE"]

SERVO_DT_S = 0.02
_MAX_SERIES = 600

#: Crafted NOAA-like sun-synchronous orbit (~850 km, i = 98.74 deg), RAAN tuned so that the
#: pass over DSS-14 at ~920 s after LEO_EPOCH culminates at 85.0 deg (geometric).
LEO_EPOCH = "2024-03-20T00:00:00Z"
LEO_TLE = ("1 99001U 00001A   24080.00000000  .00000000  00000-0  10000-3 0  9998",
           "2 99001  98.7400 237.9689 0012000  90.0000   0.0000 14.12500000    19")
#: Crafted prograde orbit (~850 km, i = 51.6 deg) with a 49-deg pass at ~6300-7100 s after the
#: epoch that crosses North with increasing azimuth (318 -> 360 -> 113 deg).
WRAP_TLE = format_tle(99002, LEO_EPOCH, 51.6, 315.0, 0.0012, 90.0, 0.0, 14.1250, bstar=1e-4)
#: Virgo A (M87, 3C 274), ICRS J2000 (deg); transit elevation at DSS-14 ~67 deg.
SIDEREAL_SOURCE = dict(name="3C274", ra_deg=187.70593, dec_deg=12.39112)
#: PI + feedforward as in service (Ch. 7.5, eq 11.8), CPP off (smooth planned commands).
PI_FF = dict(kp=0.6, ki=0.06, kaw=2.0, feedforward=True, antiwindup=True, cpp=False,
             rate_limit_deg_s=0.8, accel_limit_deg_s2=0.4)


def _series(t, y) -> dict:
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    k = max(1, int(math.ceil(len(t) / _MAX_SERIES)))
    return {"t": [float(v) for v in t[::k]], "y": [float(v) for v in y[::k]]}


def _site() -> Site:
    return Site(**DSS14)


def _commands(profile, t) -> np.ndarray:
    """Command samples (n, 6): az, el, az_rate, el_rate, az_acc, el_acc.

    A planned track is sampled in one vectorized call (``PlannedTrack.sample_array``, equal to
    its per-tick ``sample``, which trajectory_predict calls); other profiles tick by tick."""
    if hasattr(profile, "sample_array"):
        return profile.sample_array(np.asarray(t, dtype=float))
    out = np.empty((len(t), 6))
    for k, tk in enumerate(t):
        s = profile.sample(float(tk))
        out[k] = (s.az_deg, s.el_deg, s.az_rate_deg_s, s.el_rate_deg_s, s.az_accel_deg_s2,
                  s.el_accel_deg_s2)
    return out


def _lqg_pair():
    """Two LQG axis controllers (az, el). (A catch-all made any LQG failure None metrics, and
    the test then skipped every LQG check: audit helper-60.)"""
    from .lqg import LQGAxisController
    from .model_prep import design_model_34m
    return (LQGAxisController(SERVO_DT_S, design_model_34m("az"), feedforward=True),
            LQGAxisController(SERVO_DT_S, design_model_34m("el"), feedforward=True))


def simulate_track(cmd: np.ndarray, t: np.ndarray, controller: str = "pi_ff",
                   plant_config: PlantConfig | None = None) -> dict[str, np.ndarray]:
    """Servo loop over the precomputed commands ``cmd`` (see :func:`_commands`) at ticks ``t``.

    The antenna starts at rest at the first command.  Returns encoder ``az``, ``el`` and rates.
    """
    plant = VelocityLoopPlant(plant_config or PlantConfig(), az_deg=float(cmd[0, 0]),
                              el_deg=float(cmd[0, 1]))
    if controller == "pi_ff":
        ctl = PositionController(SERVO_DT_S, az0_deg=float(cmd[0, 0]), el0_deg=float(cmd[0, 1]),
                                 **PI_FF)
        step = ctl.step
    elif controller == "lqg":
        ca, ce = _lqg_pair()
        ca.reset(float(cmd[0, 0]))
        ce.reset(float(cmd[0, 1]))

        def step(ra, re, va, ve, ya, ye):
            ua, _ = ca.step(ra, va, ya)
            ue, _ = ce.step(re, ve, ye)
            return ua, ue, None
    else:
        raise ValueError(f"controller must be 'pi_ff' or 'lqg' (got {controller!r})")
    n = len(t)
    rec = {k: np.empty(n) for k in ("az", "el", "az_rate", "el_rate")}
    s = plant.step(0.0, 0.0, 0.0)
    for k in range(n):
        rec["az"][k], rec["el"][k] = s.az_deg, s.el_deg
        rec["az_rate"][k], rec["el_rate"][k] = s.az_rate_deg_s, s.el_rate_deg_s
        c = cmd[k]
        ua, ue, _ = step(c[0], c[1], c[2], c[3], s.az_deg, s.el_deg)
        s = plant.step(ua, ue, SERVO_DT_S)
    return rec


# --------------------------------------------------------------------------------------------

def leo_pass() -> dict:
    """LEO pass with ~85 deg maximum elevation: keyhole planning vs raw target, PI+FF and LQG."""
    site = _site()
    src = TleSource(*LEO_TLE, site, epoch=LEO_EPOCH)
    limits = TrackLimits()
    planned = plan_track(src, 0.0, 1800.0, limits, current_az_deg=0.0)
    raw = plan_track(src, 0.0, 1800.0, limits, current_az_deg=0.0, keyhole=False)
    t = np.arange(planned.t_aos_s - 5.0, planned.t_los_s, SERVO_DT_S)
    vis = t >= planned.t_aos_s
    cmd_p = _commands(planned.profile, t)
    cmd_u = _commands(raw.profile, t)
    tgt = cmd_u  # raw target on the chosen branch (before AOS: hold = same for both)
    metrics: dict = {}
    series = {}
    for ctl in ("pi_ff", "lqg"):
        for tag, cmd in (("planned", cmd_p), ("unplanned", cmd_u)):
            key = f"{ctl}_{tag}"
            r = simulate_track(cmd, t, ctl)
            servo = 1000.0 * great_circle_deg(cmd[:, 0], cmd[:, 1], r["az"], r["el"])
            point = 1000.0 * great_circle_deg(tgt[:, 0], tgt[:, 1], r["az"], r["el"])
            metrics[f"peak_error_mdeg_{key}"] = float(np.max(servo[vis]))
            metrics[f"rms_error_mdeg_{key}"] = float(np.sqrt(np.mean(servo[vis] ** 2)))
            metrics[f"peak_pointing_error_mdeg_{key}"] = float(np.max(point[vis]))
            metrics[f"wrap_violations_{key}"] = wrap_violations(r["az"], limits)
            if ctl == "pi_ff":
                metrics[f"antenna_max_az_rate_deg_s_{tag}"] = float(np.max(np.abs(r["az_rate"])))
                series[f"servo_error_mdeg_{key}"] = _series(t, servo)
                series[f"pointing_error_mdeg_{key}"] = _series(t, point)
                series[f"encoder_az_deg_{key}"] = _series(t, r["az"])
    metrics.update({
        "max_rate_deg_s": float(np.max(np.abs(cmd_p[vis][:, 2:4]))),
        "max_accel_deg_s2": float(np.max(np.abs(cmd_p[vis][:, 4:6]))),
        "target_max_el_deg": planned.max_el_deg,
        "target_max_az_rate_deg_s": planned.required_max_rate_deg_s["az"],
        "target_max_el_rate_deg_s": planned.required_max_rate_deg_s["el"],
        "target_max_az_accel_deg_s2": planned.required_max_accel_deg_s2["az"],
        "plan_max_error_mdeg": planned.max_error_mdeg,
        "plan_rms_error_mdeg": planned.rms_error_mdeg,
        "planned_axes": list(planned.planned_axes),
        "pass_duration_s": planned.t_los_s - planned.t_aos_s,
        "wrap_offset_deg": planned.wrap.offset_deg,
        "rate_limit_deg_s": limits.az_rate_limit_deg_s,
        "accel_limit_deg_s2": limits.az_accel_limit_deg_s2,
        "plan_margin": limits.plan_margin,
    })
    series["target_az_deg"] = _series(t, tgt[:, 0])
    series["planned_az_deg"] = _series(t, cmd_p[:, 0])
    series["target_el_deg"] = _series(t, tgt[:, 1])
    notes = (
        "Crafted NOAA-like TLE (850 km, i 98.74 deg) over DSS-14 (35.4259 N, 116.8895 W, 1002 m), "
        f"pass {planned.t_aos_s:.0f}-{planned.t_los_s:.0f} s after {LEO_EPOCH}, max el "
        f"{planned.max_el_deg:.2f} deg, az 12 -> 348 -> 197 deg (crosses North; wrap branch "
        f"offset {planned.wrap.offset_deg:g}). The target needs "
        f"{planned.required_max_rate_deg_s['az']:.2f} deg/s in azimuth near culmination, 7x "
        "the 0.8 deg/s drive limit (el needs 0.45 deg/s). Planned: the azimuth is re-planned by "
        "the minimax LP of core.wrap within 0.9x the limits (0.72 deg/s, 0.36 deg/s^2): the "
        "antenna starts its azimuth swing minutes early and finishes it late; the unavoidable "
        f"pointing error (plan vs target) peaks at {planned.max_error_mdeg / 1000:.1f} deg -- a "
        "34-m antenna with these drives cannot follow an 85-deg LEO pass (an ISS-like 420-km "
        "orbit would even exceed the elevation rate limit). Expected properties: planned "
        "commands within the limits (max_rate_deg_s <= 0.72, max_accel_deg_s2 <= 0.36); the "
        "servo error of the planned command is small (tens of mdeg, feedforward of the plan's "
        "rate) while the unplanned command saturates the drives and the servo error grows to "
        "degrees; peak pointing error with planning ~= the plan's unavoidable error and below "
        "the unplanned one. PI+FF: kp 0.6, ki 0.06, feedforward of the command rate, "
        "anti-windup kaw 2, CPP off. LQG: Fig. 8.17b weights (q_i 3, q_p 10, q_f 5) per axis "
        "with feedforward.")
    return {"metrics": metrics, "book": {}, "notes": notes, "series": series}


def _transit_time_s(src: CelestialSource) -> float:
    t = np.arange(0.0, 86400.0, 300.0)
    _, el = src.position(t)
    i = int(np.argmax(el))
    tt = np.arange(t[i] - 300.0, t[i] + 300.0, 10.0)
    _, el = src.position(tt)
    return float(tt[int(np.argmax(el))])


def sidereal_track() -> dict:
    """A radio source (Virgo A) tracked for one hour around transit at DSS-14, PI+FF."""
    site = _site()
    day = CelestialSource(SIDEREAL_SOURCE["ra_deg"], SIDEREAL_SOURCE["dec_deg"], site,
                          "2024-03-20T00:00:00Z")
    t_tr = _transit_time_s(day)
    t_start = t_tr - 1800.0
    jd0 = (day.epoch_jd[0], day.epoch_jd[1] + t_start / 86400.0)
    src = CelestialSource(SIDEREAL_SOURCE["ra_deg"], SIDEREAL_SOURCE["dec_deg"], site, jd0,
                          name=SIDEREAL_SOURCE["name"])
    duration = 3600.0
    limits = TrackLimits()
    # exact ERFA positions+rates every 10 s, Hermite-interpolated at the servo rate (targets.tabulate)
    tab = tabulate(src, 0.0, duration, 10.0)
    plan = plan_track(tab, 0.0, duration, limits, current_az_deg=180.0)
    t = np.arange(0.0, duration, SERVO_DT_S)
    st = tab.evaluate(t)
    az = unwrap_az_deg(st.az_deg) + plan.wrap.offset_deg
    cmd = np.column_stack([az, st.el_deg, st.az_rate_deg_s, st.el_rate_deg_s,
                           st.az_accel_deg_s2, st.el_accel_deg_s2])
    r = simulate_track(cmd, t, "pi_ff")
    servo = 1000.0 * great_circle_deg(cmd[:, 0], cmd[:, 1], r["az"], r["el"])
    settle = t >= 10.0
    sky_rate = np.hypot(np.cos(np.radians(st.el_deg)) * st.az_rate_deg_s, st.el_rate_deg_s)
    # interpolation check against exact atco13 at 50 random instants
    rng = np.random.default_rng(0)
    tc = np.sort(rng.uniform(0.0, duration, 50))
    ex_az, ex_el = src.position(tc)
    ta = tab.evaluate(tc)
    tab_err = 1000.0 * great_circle_deg(ex_az, ex_el, ta.az_deg, ta.el_deg)
    sidereal = 360.0 / 86164.0905 * math.cos(math.radians(SIDEREAL_SOURCE["dec_deg"]))
    metrics = {
        "rms_error_mdeg": float(np.sqrt(np.mean(servo[settle] ** 2))),
        "peak_error_mdeg": float(np.max(servo[settle])),
        "mean_rate_deg_s": float(np.mean(sky_rate)),
        "expected_sidereal_sky_rate_deg_s": sidereal,
        "mean_az_rate_deg_s": float(np.mean(st.az_rate_deg_s)),
        "mean_el_rate_deg_s": float(np.mean(st.el_rate_deg_s)),
        "el_start_deg": float(st.el_deg[0]),
        "el_max_deg": float(np.max(st.el_deg)),
        "el_end_deg": float(st.el_deg[-1]),
        "tabulation_max_error_mdeg": float(np.max(tab_err)),
        "wrap_violations": wrap_violations(r["az"], limits),
        "duration_s": duration,
    }
    notes = ("Virgo A (3C 274, RA 187.70593, Dec 12.39112 deg ICRS) at DSS-14, one hour centred "
             "on transit (el 65.9-66.8 deg), erfa.atco13 with standard pressure for 1002 m, 10 C, "
             "50 % RH, X band (35 700 um); positions and rates exact every 10 s, Hermite "
             "interpolated at 50 Hz (tabulation_max_error_mdeg vs exact atco13). PI+FF (kp 0.6, "
             "ki 0.06, feedforward of the source rate). Expected: mean sky rate ~= the sidereal "
             "rate 15.04 arcsec/s x cos(dec) (expected_sidereal_sky_rate_deg_s; refraction "
             "changes it slightly); with the analytic feedforward the servo error of the slow "
             "sidereal motion is far below 1 mdeg (noise-free encoder); no wrap violation.")
    series = {"servo_error_mdeg": _series(t, servo), "az_deg": _series(t, cmd[:, 0]),
              "el_deg": _series(t, cmd[:, 1])}
    return {"metrics": metrics, "book": {}, "notes": notes, "series": series}


def wrap_selection() -> dict:
    """A pass crossing North with the antenna parked near the CW wrap limit."""
    site = _site()
    src = TleSource(*WRAP_TLE, site, epoch=LEO_EPOCH)
    limits = TrackLimits()
    park_az = 250.0
    plan = plan_track(src, 6000.0, 7400.0, limits, current_az_deg=park_az)
    t = np.arange(plan.t_aos_s - 5.0, plan.t_los_s, SERVO_DT_S)
    cmd = _commands(plan.profile, t)
    r = simulate_track(cmd, t, "pi_ff")
    # naive alternatives on the planning grid
    tg = np.arange(plan.t_aos_s, plan.t_los_s, 1.0)
    az0, _ = src.position(tg)
    azu = unwrap_az_deg(az0)                       # branch of the [0, 360) start value
    k = round((park_az - azu[0]) / 360.0)          # branch nearest the parked antenna
    naive_nearest = azu + 360.0 * k
    pointing = 1000.0 * great_circle_deg(cmd[:, 0], cmd[:, 1], r["az"], r["el"])
    vis = t >= plan.t_aos_s
    metrics = {
        "wrap_violations": wrap_violations(cmd[:, 0], limits) + wrap_violations(r["az"], limits),
        "command_wrap_violations": wrap_violations(cmd[:, 0], limits),
        "encoder_wrap_violations": wrap_violations(r["az"], limits),
        "naive_0_360_wrap_violations": wrap_violations(azu, limits),
        "naive_nearest_branch_wrap_violations": wrap_violations(naive_nearest, limits),
        "crosses_north": bool(np.any(np.abs(np.diff(az0)) > 180.0)),
        "wrap_offset_deg": plan.wrap.offset_deg,
        "az_start_deg": plan.wrap.az_start_deg,
        "az_end_deg": plan.wrap.az_end_deg,
        "wrap_margin_deg": plan.wrap.margin_deg,
        "park_az_deg": park_az,
        "max_el_deg": plan.max_el_deg,
        "keyhole_planned": plan.keyhole,
        "peak_servo_error_mdeg": float(np.max(pointing[vis])),
    }
    notes = ("Crafted 850-km, 51.6-deg TLE; pass over DSS-14 crossing North with increasing "
             "azimuth (318 -> 360 -> 113 deg), antenna parked at az 250 deg, wrap -270..+270. "
             "The [0, 360) start value (318) continued through North would run to 473 deg "
             "(naive_0_360_wrap_violations 1-s samples beyond +270), and the branch nearest the "
             "parked antenna is the same; core.wrap.choose_wrap takes -42 -> 113 deg. Expected: "
             "wrap_violations (command + encoder at 50 Hz) = 0.")
    series = {"command_az_deg": _series(t, cmd[:, 0]), "encoder_az_deg": _series(t, r["az"]),
              "naive_az_deg": _series(tg, azu)}
    return {"metrics": metrics, "book": {}, "notes": notes, "series": series}


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("leo_pass", "LEO pass, 85 deg max el: keyhole planning, PI+FF and LQG servo error",
             leo_pass),
    Scenario("sidereal_track", "Radio source (Virgo A) tracked for an hour at DSS-14, PI+FF",
             sidereal_track),
    Scenario("wrap_selection", "Pass crossing North: cable-wrap branch chosen at acquisition",
             wrap_selection),
)}
