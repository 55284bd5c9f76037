"""Batch scenarios of Ch. 5 (wind disturbance models); registry :data:`SCENARIOS`.

Same conventions as :mod:`core.scenarios`: ``Scenario.run()`` returns ``{"scenario", "metrics",
"book", "notes", "series"}``; ``book`` holds the book's values under the metric's key where the book
gives one.  Closed-loop runs use the core objects of the nodes: ``core.plant.VelocityLoopPlant``
(34-m model, 1 kHz internal rate, drive limiters) with the wind disturbance dict, and
``core.controller.PositionController`` at ``dt = 0.02 s`` with the PI gains of the 34-m
parameter set, ``kp = 0.6``, ``ki = 0.06`` (no feedforward, no CPP: the antenna holds a fixed
position, AZ 0 deg / EL 45 deg).

* ``fig5_9_davenport_filter``       -- normalized filter magnitude vs sqrt of the Davenport spectrum.
* ``fig5_5_steady_torque``          -- Table 5.1 Fourier curves (eq 5.10).
* ``fig5_12_wind_model_equivalence`` -- open-loop EL encoder, model 2 (torque) vs model 3 (velocity).
* ``table5_2_wind_servo_errors``    -- servo-error std in 32 km/h gusts, models 1-3, front/side.
"""

from __future__ import annotations

import math

import numpy as np
import control as ct

from . import wind
from .controller import PIAxisController, PositionController
from .plant import PlantConfig, VelocityLoopPlant
from .scenarios import Scenario

__all__ = ["SCENARIOS", "SERVO_DT_S", "GUST_SPEED_M_S", "PI_GAINS", "closed_loop_servo_errors",
           "model1_dish_servo_errors"]

SERVO_DT_S = 0.02
GUST_SPEED_M_S = wind.kmh_to_m_s(32.0)        # Table 5.2: 32 km/h = 8.89 m/s
PI_GAINS = {"kp": 0.6, "ki": 0.06}            # params/dsn34m.yaml-like PI gains
_EL0 = 45.0
_MAX_POINTS = 600
_SIM_S = 600.0       # closed-loop run (the Davenport spectrum peaks near 0.006 Hz at 8.9 m/s)
_SKIP_S = 20.0       # controller transient discarded
_SEED = 7


def _series(t, y) -> dict:
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    step = max(1, int(math.ceil(len(t) / _MAX_POINTS)))
    return {"t": [float(v) for v in t[::step]], "y": [float(v) for v in y[::step]]}


# --------------------------------------------------------------------------------------------
# Fig. 5.9
# --------------------------------------------------------------------------------------------
def _fig5_9() -> dict:
    f = np.logspace(-3, math.log10(20.0), 300)
    v = wind.DAVENPORT_FIT_SPEED_M_S
    dav = np.sqrt(wind.davenport_normalized_psd(f, v))
    filt = wind.DavenportFilter(SERVO_DT_S)
    disc = np.sqrt(filt.one_sided_psd(f))
    # continuous filter normalized to unit variance: one-sided PSD 2|H|^2/var
    H = wind.davenport_filter_tf()
    hs = ct.ss(H)
    var_c = float(ct.norm(hs, p=2)) ** 2     # (1/2pi) int |H(jw)|^2 dw = 2 int_0^inf |H|^2 df
    cont = np.sqrt(2.0 * np.abs(H(2j * np.pi * f)) ** 2 / var_c)
    err_d = np.log10(disc / dav)
    err_c = np.log10(cont / dav)
    # best-fit speed of the normalized shape (grid search)
    speeds = np.linspace(5.0, 20.0, 151)
    errs = [np.max(np.abs(np.log10(cont / np.sqrt(wind.davenport_normalized_psd(f, u)))))
            for u in speeds]
    u_best = float(speeds[int(np.argmin(errs))])
    err_32 = float(np.max(np.abs(np.log10(
        cont / np.sqrt(wind.davenport_normalized_psd(f, GUST_SPEED_M_S))))))
    # unit std at other sample rates (Lyapunov normalization)
    stds = {}
    for dt in (0.001, 0.02):
        g = wind.DavenportFilter(dt)
        rng = np.random.default_rng(1)
        g.x = g.stationary_state(rng)
        stds[dt] = float(np.std(g.filter(rng.standard_normal(2_000_000))))
    metrics = {
        "max_log10_error": float(np.max(np.abs(err_c))),
        "max_log10_error_discrete_dt0.02": float(np.max(np.abs(err_d))),
        "max_log10_error_discrete_dt0.02_below_5hz": float(np.max(np.abs(err_d[f <= 5.0]))),
        "fit_speed_m_s": u_best,
        "max_log10_error_at_32kmh": err_32,
        "raw_std_book_filter_dt0.02": filt.raw_std,
        "output_std_dt0.02": stds[0.02],
        "output_std_dt0.001": stds[0.001],
    }
    # (no fit speed: the book does not give one; its 8.94 m/s is the speed of the eq 5.19
    # force-gain example, shown as "book" until an audit, helper-60)
    book = {"raw_std_book_filter_dt0.02": 1.0, "output_std_dt0.02": 1.0,
            "output_std_dt0.001": 1.0}
    # audit helper-167, F1: the raw std is the Lyapunov std of the book's own eq 5.16-5.17
    # filter (no simulation: it checks the book's "scaled to unit std"); DavenportFilter divides
    # C and D by that std, so the exact output std is 1 at every dt and output_std_* measures
    # only the sampling noise of the 2e6-sample draw (at dt 0.001 the book's filter has 0.225)
    kinds = {"raw_std_book_filter_dt0.02": "formula", "output_std_dt0.02": "by construction",
             "output_std_dt0.001": "by construction"}
    notes = ("All curves normalized to unit variance: max_log10_error is the continuous filter "
             "eq 5.16 (one-sided PSD 2|H|^2/||H||_2^2, as plotted in Fig. 5.9); the discrete one "
             "is 2*dt*|Hd|^2 (zoh of eq 5.16 at 0.02 s, Lyapunov-normalized; its error grows "
             "towards the 25-Hz Nyquist frequency), Davenport S/(6 kappa v^2) (eq 5.14, "
             "kappa cancels), at the book's 8.94 m/s example speed (Ch. 5.2.1). The fixed filter "
             "fits the Davenport shape best at v_m = 9.2 m/s (fit_speed_m_s: the smallest "
             "largest log error over a 0.1-m/s grid; least squares: 9.6 m/s), near that speed "
             "(the book does not say for which speed the filter was fitted). The book's eq 5.16 is already scaled so that its "
             "0.02-s zoh version has unit output std (raw std 1.007, the Lyapunov std of the "
             "book's filter: formula). output_std_*: DavenportFilter divides C and D by the "
             "raw filter's Lyapunov std, so its exact output std is 1 at every dt BY "
             "CONSTRUCTION; the rows are the std of one 2e6-sample draw (sampling noise; at "
             "dt 0.001 s the book's unscaled filter has std 0.225).")
    # both filters plotted: the continuous eq 5.16 (the headline metric, as in Fig. 5.9) and
    # the discrete eq 5.17 the suite steps
    series = {"sqrt_davenport": {"t": [float(x) for x in f], "y": [float(x) for x in dav]},
              "filter_magnitude": {"t": [float(x) for x in f], "y": [float(x) for x in cont]},
              "filter_magnitude_discrete_dt0.02": {"t": [float(x) for x in f],
                                                   "y": [float(x) for x in disc]}}
    return {"kinds": kinds, "metrics": metrics, "book": book, "notes": notes, "series": series}


# --------------------------------------------------------------------------------------------
# Fig. 5.5 / Table 5.1
# --------------------------------------------------------------------------------------------
def _table_direct(key: str, angle_deg: float) -> float:
    """Independent evaluation of eq 5.10 at special angles written out from Table 5.1."""
    a_o, a0, a, b = wind.TABLE_5_1[key]
    return a0 + sum(a[i] * math.sin(2 * math.pi * (i + 1) * angle_deg / a_o)
                    + b[i] * math.cos(2 * math.pi * (i + 1) * angle_deg / a_o) for i in range(5))


def _fig5_5() -> dict:
    yaw = np.linspace(0.0, 180.0, 181)
    el = np.linspace(10.0, 90.0, 81)
    c10 = np.array([wind.az_torque_coefficient(y, 10.0) for y in yaw])
    c60 = np.array([wind.az_torque_coefficient(y, 60.0) for y in yaw])
    cel = np.array([wind.el_torque_coefficient(e) for e in el])
    # (the series at these angles are checked against a second evaluation of Table 5.1 in the
    # tests; that is a self-check of eq 5.10, not a book comparison, so not in `book`)
    metrics, book = {}, {}
    for y in (30.0, 90.0, 120.0, 150.0):
        metrics[f"az_el10_yaw{y:g}"] = wind.az_torque_coefficient(y, 10.0)
        metrics[f"az_el60_yaw{y:g}"] = wind.az_torque_coefficient(y, 60.0)
    for e in (10.0, 30.0, 60.0, 90.0):
        metrics[f"el_el{e:g}"] = wind.el_torque_coefficient(e)
    metrics.update({
        "az_el10_max": float(c10.max()), "az_el10_max_yaw_deg": float(yaw[np.argmax(c10)]),
        "az_el60_max": float(c60.max()), "az_min": float(min(c10.min(), c60.min())),
        "el_min": float(cel.min()), "el_max": float(cel.max()),
        "az_el35_yaw90_interpolated": wind.az_torque_coefficient(90.0, 35.0),
    })
    # figure ranges of Fig. 5.5 (a: -0.05..0.15, b: 0..0.12) and eq 5.29 text (-0.05..0.25)
    book.update({"az_fig_range": [-0.05, 0.15], "el_fig_range": [0.0, 0.12]})
    # torque at the DSN 34-m for the Fig. 5.7 experiment (16.7 m/s, EL 10 deg)
    t_peak = max(abs(wind.steady_torques_nm(0.0, 16.7, -y, 10.0)[0]) for y in yaw)
    metrics["az_torque_peak_nm_16.7m_s_el10"] = float(t_peak)
    metrics["alpha_t"] = 1.0 / (0.5 * wind.RHO_AIR * wind.AD_34M)
    book["alpha_t"] = 0.506e-4
    notes = ("Coefficients from eq 5.10 with Table 5.1 (book values: the same series written out "
             "independently at those angles; the book's figures cannot be read numerically from "
             "the text). AZ coefficients interpolated linearly between EL = 10 and 60 deg, "
             "anti-symmetric in yaw. alpha_t = 1/(0.5 rho A D) = 0.502e-4 vs 0.506e-4 printed. "
             "The AZ torque peak at 16.7 m/s is about the axis (Fig. 5.7 shows motor-side Nm). "
             "Not matched: the AZ coefficient at EL 10 deg peaks at az_el10_max = 0.18, above "
             "the top of Fig. 5.5a's axis (0.15) by about 20 %, though inside the -0.05..0.25 "
             "the text gives with eq 5.29; the series is Table 5.1's as printed.")
    series = {"az_el10": _series(yaw, c10), "az_el60": _series(yaw, c60),
              "el": _series(el, cel)}
    kinds = {"alpha_t": "formula"}
    return {"kinds": kinds, "metrics": metrics, "book": book, "notes": notes, "series": series}


# --------------------------------------------------------------------------------------------
# Fig. 5.12
# --------------------------------------------------------------------------------------------
def _open_loop_el(gen: wind.GustGenerator, n: int) -> np.ndarray:
    plant = VelocityLoopPlant(PlantConfig(), az_deg=0.0, el_deg=_EL0)
    y = np.empty(n)
    for k in range(n):
        d = gen.plant_disturbance(gen.step())
        s = plant.step(0.0, 0.0, SERVO_DT_S, disturbance=d)
        y[k] = (s.el_deg - _EL0) * 1000.0
    return y


def _fig5_12() -> dict:
    n = int(200.0 / SERVO_DT_S)
    kd_model = wind.drive_gain_from_model("el")
    common = dict(mean_speed_m_s=GUST_SPEED_M_S, dt_s=SERVO_DT_S, seed=_SEED)
    y2 = _open_loop_el(wind.GustGenerator(model=2, **common), n)
    y3 = _open_loop_el(wind.GustGenerator(model=3, **common), n)
    y3m = _open_loop_el(wind.GustGenerator(model=3, kd_nms_deg=kd_model, **common), n)
    t = np.arange(1, n + 1) * SERVO_DT_S
    metrics = {
        "correlation": float(np.corrcoef(y2, y3)[0, 1]),
        "rms_ratio": float(np.std(y3) / np.std(y2)),
        "correlation_model_kd": float(np.corrcoef(y2, y3m)[0, 1]),
        "rms_ratio_model_kd": float(np.std(y3m) / np.std(y2)),
        "kd_model_nms_deg": kd_model,
        "el_encoder_std_mdeg_model2": float(np.std(y2)),
        "el_encoder_peak_mdeg_model2_40s": float(np.max(np.abs(y2[: int(40 / SERVO_DT_S)]
                                                               - y2[0]))),
    }
    # the 40-s peak is one draw of a random process (so is the book's figure): its spread over
    # 20 seeds, each 40 s from rest
    n40 = int(40 / SERVO_DT_S)
    peaks = np.array([np.max(np.abs(y - y[0])) for y in (
        _open_loop_el(wind.GustGenerator(model=2, mean_speed_m_s=GUST_SPEED_M_S,
                                         dt_s=SERVO_DT_S, seed=sd), n40) for sd in range(20))])
    metrics["el_encoder_peak_mdeg_model2_40s_median_20_seeds"] = float(np.median(peaks))
    metrics["el_encoder_peak_mdeg_model2_40s_min_20_seeds"] = float(np.min(peaks))
    metrics["el_encoder_peak_mdeg_model2_40s_max_20_seeds"] = float(np.max(peaks))
    book = {"correlation": 1.0, "rms_ratio": 1.0, "correlation_model_kd": 1.0,
            "rms_ratio_model_kd": 1.0, "kd_model_nms_deg": wind.KD_34M,
            "el_encoder_peak_mdeg_model2_40s": 3.0,
            "el_encoder_peak_mdeg_model2_40s_median_20_seeds": 3.0}
    notes = ("Open position loop (zero rate command), EL axis, 32 km/h, same white noise for both "
             "models. Model 3 with the book's kd = 1.1e8 N m s/deg is smaller than model 2 by "
             "kd_model/kd_book because our drive's velocity-to-axis-torque gain is 0.80e8 "
             "(Fig. 5.11 method); with kd taken from our drive model the two agree. "
             "Book 'very close' -> 1.0; Fig. 5.12 spans about +-3 mdeg (its wind speed is not "
             "stated; 32 km/h here). The 40-s peak is one draw: over seeds 0-19 it ranges "
             "3.1-6.6 mdeg (median 5.2); the scenario's seed gives the largest, and the book's "
             "3 mdeg sits at the low end of the spread. correlation_model_kd and rms_ratio_model_kd "
             "are derived: the loop is linear and kd only scales the model-3 input, so "
             "correlation_model_kd = correlation and rms_ratio_model_kd = rms_ratio x "
             "1.1e8 / kd_model_nms_deg (the run with our kd adds nothing but that scale).")
    series = {"el_encoder_model2_mdeg": _series(t[:2000], y2[:2000]),
              "el_encoder_model3_mdeg": _series(t[:2000], y3[:2000])}
    # audit helper-185, 3: the plant is linear here and kd only scales the model-3 input, so
    # the model-kd run is the book-kd run times KD_34M / kd_model: its correlation is the same
    # number and its rms ratio rms_ratio x 1.1e8 / kd_model, closed-form functions of those rows
    kinds = {"correlation": "qualitative", "rms_ratio": "qualitative",
             "correlation_model_kd": "derived", "rms_ratio_model_kd": "derived"}
    return {"kinds": kinds, "metrics": metrics, "book": book, "notes": notes, "series": series}


# --------------------------------------------------------------------------------------------
# Table 5.2
# --------------------------------------------------------------------------------------------
def closed_loop_servo_errors(gen: wind.GustGenerator, duration_s: float = _SIM_S,
                             skip_s: float = _SKIP_S, steady: wind.SteadyWind | None = None,
                             record: bool = False, axis_controllers=None) -> dict:
    """PI (kp 0.6, ki 0.06) around the 34-m plant holding AZ 0 / EL 45 in the wind of ``gen``
    (or the two axis controllers ``axis_controllers = (az, el)``, e.g. LQG).

    Returns ``{'az': std_mdeg, 'el': std_mdeg}`` of the servo error after ``skip_s`` (and the
    error series if ``record``).
    """
    plant = VelocityLoopPlant(PlantConfig(), az_deg=0.0, el_deg=_EL0)
    ctl = PositionController(SERVO_DT_S, az0_deg=0.0, el0_deg=_EL0, **PI_GAINS)
    if axis_controllers is not None:
        axis_controllers[0].reset(0.0)
        axis_controllers[1].reset(_EL0)

        def step(y_az, y_el):
            u_az, s_az = axis_controllers[0].step(0.0, 0.0, y_az)
            u_el, s_el = axis_controllers[1].step(_EL0, 0.0, y_el)
            return u_az, u_el, (s_az, s_el)
    else:
        def step(y_az, y_el):
            return ctl.step(0.0, _EL0, 0.0, 0.0, y_az, y_el)
    n = int(round(duration_s / SERVO_DT_S))
    e = np.empty((n, 2))
    s = plant.step(0.0, 0.0, 0.0)
    for k in range(n):
        u_az, u_el, st = step(s.az_deg, s.el_deg)
        e[k] = st[0].servo_error_mdeg, st[1].servo_error_mdeg
        d = gen.plant_disturbance(gen.step(s.az_deg))
        if steady is not None:
            taz, tel = steady.torques(s.az_deg, s.el_deg)
            d["az_torque_nm"] += taz
            d["el_torque_nm"] += tel
        s = plant.step(u_az, u_el, SERVO_DT_S, disturbance=d)
    k0 = int(skip_s / SERVO_DT_S)
    out = {"az": float(np.std(e[k0:, 0])), "el": float(np.std(e[k0:, 1]))}
    if record:
        out["series"] = e
    return out


class _RigidEquivalentModel1:
    """Gust model 1 fed to the plant's torque inputs only (the rigid-body equivalent,
    :func:`wind.model1_equivalent_disturbance`), for comparison with the dish path."""

    def __init__(self, gen: wind.GustGenerator):
        self.gen = gen

    def step(self, antenna_az_deg: float = 0.0) -> dict:
        g = self.gen.step(antenna_az_deg)
        g.update(az_dish_moment_nm=0.0, el_dish_moment_nm=0.0,
                 **wind.model1_equivalent_disturbance(g["dish_force_n"]))
        return g

    plant_disturbance = staticmethod(wind.GustGenerator.plant_disturbance)


def model1_dish_servo_errors(yaw_deg: float, mean_speed_m_s: float = GUST_SPEED_M_S,
                             seed: int = _SEED, duration_s: float = _SIM_S,
                             skip_s: float = _SKIP_S) -> dict:
    """Model 1 through the dish (:func:`wind.dish_force_velocity_loop`), PI closed loop: an
    implementation independent of the plant's, which the tests compare with the plant path
    that the scenario (and the nodes) use.

    The loop is exact at the servo rate: the 4-input velocity loop is zoh-discretized at 0.02 s
    (the rate command and the gust are held over a tick, as in the plant); the PI controller is
    :class:`PIAxisController` (kp 0.6, ki 0.06).  The drive limiters are not reached by gusts.
    The dish moment ``(k_T/k_F) F_w`` is split by :func:`wind.model1_dish_fractions` into the
    dish channel and the drive-torque channel.
    """
    gen = wind.GustGenerator(model=1, mean_speed_m_s=mean_speed_m_s, dt_s=SERVO_DT_S, seed=seed)
    n = int(round(duration_s / SERVO_DT_S))
    moments = np.empty(n)
    for k in range(n):
        moments[k] = wind.model1_equivalent_disturbance(   # the moment about each axis
            gen.step()["dish_force_n"])["el_torque_nm"]
    fr = dict(zip(("az", "el"), wind.model1_dish_fractions(yaw_deg)))
    out = {}
    for axis in ("az", "el"):
        sd = ct.sample_system(wind.dish_force_velocity_loop(axis), SERVO_DT_S, method="zoh")
        A, B, C = np.asarray(sd.A), np.asarray(sd.B), np.asarray(sd.C)[0]
        ctl = PIAxisController(SERVO_DT_S, **PI_GAINS)
        x = np.zeros(A.shape[0])
        e = np.empty(n)
        f_dish = fr[axis]
        for k in range(n):
            y = float(C @ x)
            u, st = ctl.step(0.0, 0.0, y)
            e[k] = st.servo_error_mdeg
            m = moments[k]
            x = A @ x + B @ np.array([u, (1.0 - f_dish) * m, 0.0, f_dish * m])
        out[axis] = float(np.std(e[int(skip_s / SERVO_DT_S):]))
    return out


_BOOK_5_2 = {
    ("front", "az", 1): 0.33, ("front", "el", 1): 1.73, ("side", "az", 1): 0.30,
    ("side", "el", 1): 1.02,
    ("front", "az", 2): 0.32, ("front", "el", 2): 1.20, ("side", "az", 2): 0.32,
    ("side", "el", 2): 1.20,
    ("front", "az", 3): 0.44, ("front", "el", 3): 1.21, ("side", "az", 3): 0.44,
    ("side", "el", 3): 1.07,
}
FIELD_DATA_MDEG = {("front", "az"): (0.23, 0.48), ("front", "el"): (0.6, 1.2),
                   ("side", "az"): (0.23, 0.48), ("side", "el"): (0.9, 1.5)}
YAW_DEG = {"front": 0.0, "side": 90.0}


def _table5_2() -> dict:
    metrics, book = {}, {}
    common = dict(mean_speed_m_s=GUST_SPEED_M_S, dt_s=SERVO_DT_S, seed=_SEED)
    res = {2: closed_loop_servo_errors(wind.GustGenerator(model=2, **common)),
           3: closed_loop_servo_errors(wind.GustGenerator(model=3, **common))}
    res1_rigid = closed_loop_servo_errors(_RigidEquivalentModel1(wind.GustGenerator(model=1,
                                                                                     **common)))
    for side in ("front", "side"):
        # model 1 through the dish input of the plant, as velocity_loop_plant gets it from
        # wind_disturbance (antenna at AZ 0: yaw = direction)
        r1 = closed_loop_servo_errors(wind.GustGenerator(model=1, direction_deg=YAW_DEG[side],
                                                         **common))
        for axis in ("az", "el"):
            for m, r in ((1, r1), (2, res[2]), (3, res[3])):
                key = f"std_mdeg_{side}_{axis}_model{m}"
                metrics[key] = r[axis]
                book[key] = _BOOK_5_2[(side, axis, m)]
            metrics[f"std_mdeg_{side}_{axis}_model1_rigid_equivalent"] = res1_rigid[axis]
            book[f"field_mdeg_{side}_{axis}"] = list(FIELD_DATA_MDEG[(side, axis)])
    # velocity-squared law: same seed, twice the speed
    r2x = closed_loop_servo_errors(wind.GustGenerator(
        model=2, mean_speed_m_s=2 * GUST_SPEED_M_S, dt_s=SERVO_DT_S, seed=_SEED))
    metrics["speed_squared_ratio_az"] = r2x["az"] / res[2]["az"]
    metrics["speed_squared_ratio_el"] = r2x["el"] / res[2]["el"]
    book["speed_squared_ratio_az"] = book["speed_squared_ratio_el"] = 4.0
    # steady wind added (front wind, 32 km/h): the PI integrator removes the mean torque
    rs = closed_loop_servo_errors(wind.GustGenerator(model=2, **common),
                                  steady=wind.SteadyWind(0.0, GUST_SPEED_M_S))
    metrics["std_mdeg_front_el_model2_with_steady"] = rs["el"]
    # the LQG (Fig. 8.17b weights, velocity-input process noise): Table 5.2's simulated values
    # are the Table 8.1 LQG column scaled by the v^2 law (32 / 16.1 km/h)^2 = 3.95:
    # AZ 0.066 -> 0.26, EL 0.42 -> 1.66 mdeg (Table 5.2: 0.30-0.44, 1.02-1.73), while the
    # Table 8.1 PI column would give AZ 1.26, EL 10.6
    from .lqg import BOOK_FIG8_17_WEIGHTS, LQGAxisController
    from .model_prep import design_model_34m
    from .scenarios_control import WIND_LQG_V_U, wind_lqg_controller
    ms = {a: design_model_34m(a) for a in ("az", "el")}
    lqg = tuple(LQGAxisController(SERVO_DT_S, ms[a], **BOOK_FIG8_17_WEIGHTS, v_u=WIND_LQG_V_U)
                for a in ("az", "el"))
    rl = closed_loop_servo_errors(wind.GustGenerator(model=2, **common), axis_controllers=lqg)
    metrics["std_mdeg_front_az_model2_lqg"] = rl["az"]
    metrics["std_mdeg_front_el_model2_lqg"] = rl["el"]
    # the wind-tuned LQG of Table 8.1 (16 km/h: 3.2x / 2.6x better than the PI) at 32 km/h:
    # its reaction to the gusts reaches the 0.4 deg/s^2 limit and the loop limit-cycles
    # (Ch. 9.5: in windy weather a high-gain controller exceeds the acceleration limits)
    lw = tuple(wind_lqg_controller(ms[a]) for a in ("az", "el"))
    rw = closed_loop_servo_errors(wind.GustGenerator(model=2, **common), axis_controllers=lw)
    metrics["std_mdeg_front_az_model2_lqg_wind"] = rw["az"]
    metrics["std_mdeg_front_el_model2_lqg_wind"] = rw["el"]
    book["std_mdeg_front_az_model2_lqg"] = _BOOK_5_2[("front", "az", 2)]
    book["std_mdeg_front_el_model2_lqg"] = _BOOK_5_2[("front", "el", 2)]
    metrics["kt_pinion_az_per_v2"] = wind.pinion_torque_gain("az", 1.0)
    metrics["kt_pinion_el_per_v2"] = wind.pinion_torque_gain("el", 1.0)
    metrics["axis_torque_gain_per_v2"] = wind.axis_torque_gain(1.0)
    # (the EL pinion gain is 294.7 by construction: NP_EL is defined from it; not a result)
    book["kt_pinion_az_per_v2"] = 44.4
    # audit helper-167, F1: the pinion gain is eq 5.37's arithmetic (2 k_T alpha / Np with the
    # book's 4661, 0.2, 42), no simulation; the model-2 gust gain is 2 k_T alpha v^2 and the
    # Davenport filter does not depend on v, so on this (nearly linear) loop the speed ratio is
    # 4 by construction: it checks the v^2 scaling of the code, it reproduces nothing
    kinds = {"kt_pinion_az_per_v2": "formula", "speed_squared_ratio_az": "by construction",
             "speed_squared_ratio_el": "by construction"}
    # audit helper-185, 2: rows that are other rows again. Models 2 and 3 do not depend on the
    # direction (c_t 0.25 front and side): their side rows are the front runs (res[2], res[3])
    # reported again. Model 1's side wind (yaw 90) puts none of the moment on the EL dish
    # channel (cos^2 90 = 0): all of it at the EL torque input at the model-2 gain, on the same
    # (EL) noise stream, so side EL model 1 is side EL model 2. Its front wind (yaw 0) does the
    # same to AZ, on model 1's one stream (model 2's EL stream) instead of model 2's AZ one: the
    # model-2 AZ path on another draw, equal to that row up to the sampling noise
    for axis in ("az", "el"):
        for m in (2, 3):
            kinds[f"std_mdeg_side_{axis}_model{m}"] = "derived"
    kinds["std_mdeg_side_el_model1"] = "derived"
    kinds["std_mdeg_front_az_model1"] = "by construction"
    notes = (f"34-m plant (1 kHz, limiters on), PI kp {PI_GAINS['kp']} ki {PI_GAINS['ki']} at "
             f"0.02 s holding AZ 0 / EL 45, 32 km/h gusts, {_SIM_S:g} s (first {_SKIP_S:g} s "
             "discarded), same seed for every model. Models 2 and 3 use c_t = 0.25 for front and "
             "side wind (eq 5.32), so they do not depend on the direction (the book's values "
             "barely do). Gust torque at the plant = axis torque 2 k_T alpha v^2 dv_o = 1864 v^2 "
             "dv_o for both axes (book pinion gains 44.4 v^2 AZ at Np 42, 294.7 v^2 EL). Model 1 "
             "(std_mdeg_*_model1) goes through the plant's dish input (modal participation at the "
             "dish; the path velocity_loop_plant takes from wind_disturbance) with "
             "the dish moment scaled to the model-2 torque; *_model1_rigid_equivalent feeds the "
             "same moment to the plant's torque inputs. Our AZ loop has the same drive as EL "
             "(one drive design, two motors) so AZ errors come out ~EL errors, ~3.6x the book's "
             "AZ values. The book's Table 5.2 simulations match its Table 8.1 LQG column by the "
             "v^2 law (AZ 0.066 x 3.95 = 0.26, EL 0.42 x 3.95 = 1.66 mdeg), not its PI column "
             "(1.26, 10.6): *_model2_lqg is the suite's LQG (Fig. 8.17b weights, v_u = 1e6) in "
             "the same wind; *_lqg_wind: the wind-tuned LQG of Table 8.1 (3.2x better than the PI "
             "at 16 km/h) limit-cycles on the 0.4 deg/s^2 limit at 32 km/h (Ch. 9.5). "
             "speed_squared_ratio_*: 4 by construction (the gust gain is 2 k_T alpha v^2, "
             "the filter does not depend on v); kt_pinion_az_per_v2: eq 5.37 arithmetic. "
             "Rows that are other rows again: std_mdeg_side_*_model2/3 are the front-wind "
             "runs reported again (derived: models 2 and 3 do not depend on the direction); "
             "std_mdeg_side_el_model1 = std_mdeg_side_el_model2 (derived: at yaw 90 none of "
             "the moment rocks the EL dish, cos^2 90 = 0, so it all enters the EL torque input "
             "at the model-2 gain, on the same EL noise stream); std_mdeg_front_az_model1 is "
             "the model-2 AZ path on model 1's one noise stream instead of model 2's AZ stream "
             "(by construction: equal to std_mdeg_front_az_model2 up to the noise draw). Model "
             "1 proper: std_mdeg_front_el_model1 and std_mdeg_side_az_model1.")
    return {"kinds": kinds, "metrics": metrics, "book": book, "notes": notes, "series": {}}


SCENARIOS: dict[str, Scenario] = {
    "fig5_9_davenport_filter": Scenario(
        "fig5_9_davenport_filter",
        "Davenport filter (eq 5.16-5.17) magnitude vs sqrt of the Davenport spectrum (eq 5.14), "
        "0.001-20 Hz", _fig5_9, series_x=(("", "frequency, Hz", "log"),)),
    "fig5_5_steady_torque": Scenario(
        "fig5_5_steady_torque",
        "Dimensionless steady wind torques, eq 5.10 with Table 5.1 (Fig. 5.5)", _fig5_5,
        series_x=(("az_", "yaw angle, deg", "linear"), ("el", "elevation, deg", "linear"))),
    "fig5_12_wind_model_equivalence": Scenario(
        "fig5_12_wind_model_equivalence",
        "Open-loop EL encoder response to gust model 2 (torque) and model 3 (velocity input)",
        _fig5_12),
    "table5_2_wind_servo_errors": Scenario(
        "table5_2_wind_servo_errors",
        "34-m servo-error std in 32 km/h gusts, models 1-3, front and side wind (Table 5.2)",
        _table5_2),
}
