"""Batch scenarios of Ch. 12 (RF beam control); registry :data:`SCENARIOS`.

Same conventions as :mod:`core.scenarios` (``Scenario.run()`` returns ``{"scenario", "metrics",
"book", "notes", "series"}``; ``book`` holds the book's value under the metric's key).

Position loops (the same core objects as the nodes):

* PI: :class:`core.controller.PIAxisController` ``kp = 0.6, ki = 0.06`` (the 34-m PI, Ch. 7;
  no feedforward/CPP -- the command is constant apart from the RF corrections);
* LQG: :class:`core.lqg.LQGAxisController` with the Fig. 8.17b weights (``q_i 3, q_p 10,
  q_f1 5``) and the velocity-input process noise ``v_u = 1e6`` (:data:`LQG_WEIGHTS`) on each
  axis' own reduced design model (:func:`core.model_prep.design_model_34m`).
  This is the suite's LQG, not the book's (identified-model) one.

Closed-loop time simulations (:func:`simulate_rf_loop`) step
:class:`core.plant.VelocityLoopPlant` (34-m, 1 kHz internal, limits on) at the 50-Hz servo rate
with both axes, the RF controller :class:`core.rf.RfBeamController` and a
:class:`core.rf.MonopulseDetector` (0.1-s delay).  Frequency-domain results (bandwidths, critical
gains) use the discrete closed loops ``command -> RF beam`` built from the plant's own continuous
model (:func:`position_loop_beam_tf`).  Scan scenarios (Tables 12.3-12.5, Fig. 12.19) need only
the estimator: the antenna is assumed to follow the scan (open loop, as the book's estimator
studies do), which keeps them fast and is what the tables characterize.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from . import rf
from .controller import PIAxisController
from .lqg import BOOK_FIG8_17_WEIGHTS, LQGAxisController, observer_closed_loop
from .metrics import bandwidth_hz, pi_closed_loop
from .model_prep import design_model_34m
from .plant import PlantConfig, VelocityLoopPlant
from .scenarios import Scenario
from .scenarios_control import WIND_LQG_V_U

__all__ = ["SCENARIOS", "SERVO_DT_S", "PI_GAINS", "RF_GAIN", "position_loop_beam_tf",
           "critical_rf_gain", "simulate_rf_loop", "lqg_gains", "WIND_25_KMH_M_S"]

SERVO_DT_S = 0.02
PI_GAINS = {"kp": 0.6, "ki": 0.06}
#: Nominal RF controller gains k of eq 12.8 (Ch. 12.1).
RF_GAIN = {"pi": 0.75, "lqg": 1.0}
#: Monopulse measurement delay (Ch. 12.2.5).
MONOPULSE_DELAY_S = 0.1
WIND_25_KMH_M_S = 25.0 / 3.6
_EL0 = 45.0
_MAX_POINTS = 600
_GAIN_CACHE: dict = {}
#: The position-loop LQG of the RF scenarios: the Fig. 8.17b weights with the velocity-input
#: process noise of the wind LQG (core.scenarios_control.WIND_LQG_V_U; eq 8.1), so that the
#: estimator follows the wind-excited modes. Tracking (bandwidth, critical RF gains) is that of
#: the Fig. 8.17b LQG: the estimator's noise model does not enter the command response.
LQG_WEIGHTS = dict(BOOK_FIG8_17_WEIGHTS, v_u=WIND_LQG_V_U)


def _series(t, y) -> dict:
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    step = max(1, int(math.ceil(len(t) / _MAX_POINTS)))
    return {"t": [float(v) for v in t[::step]], "y": [float(v) for v in y[::step]]}


def lqg_gains(axis: str):
    """LQG gains of the axis (:data:`LQG_WEIGHTS`), designed once per process."""
    g = _GAIN_CACHE.get(axis)
    if g is None:
        g = LQGAxisController(SERVO_DT_S, design_model_34m(axis), **LQG_WEIGHTS).gains
        _GAIN_CACHE[axis] = g
    return g


def _make_controller(kind: str, axis: str, pi_kwargs: dict | None = None):
    if kind == "pi":
        return PIAxisController(SERVO_DT_S, **{"feedforward": False, "cpp": False, **PI_GAINS,
                                               **(pi_kwargs or {})})
    return LQGAxisController(SERVO_DT_S, _design_model(axis), gains=lqg_gains(axis))


def _design_model(axis: str):
    key = ("dm", axis)
    m = _GAIN_CACHE.get(key)
    if m is None:
        m = design_model_34m(axis)
        _GAIN_CACHE[key] = m
    return m


# --------------------------------------------------------------------------------------------
# linear analysis
# --------------------------------------------------------------------------------------------
def position_loop_beam_tf(kind: str, axis: str) -> ct.StateSpace:
    """Discrete closed position loop ``command -> RF beam`` (deg/deg) at 50 Hz, limits off.

    PI: :func:`metrics.pi_closed_loop` on the ZOH plant; LQG: :func:`lqg.observer_closed_loop`
    with the full plant.  The output is the plant's beam output (encoder + structural beam
    deformation) instead of the encoder.
    """
    plant = VelocityLoopPlant(PlantConfig())
    full = plant.axis_models()[axis]
    d = ct.sample_system(ct.ss(full.A, full.B[:, :1], full.C, np.zeros((3, 1))), SERVO_DT_S, "zoh")
    enc = ct.ss(d.A, d.B, d.C[:1], 0, SERVO_DT_S)
    beam = np.asarray(d.C[2:3])
    if kind == "pi":
        cl = pi_closed_loop(enc, PI_GAINS["kp"], PI_GAINS["ki"], SERVO_DT_S)
        C = np.hstack([np.zeros((1, 1)), beam])
        return ct.ss(cl.A, cl.B, C, 0, SERVO_DT_S)
    g = lqg_gains(axis)
    cl = observer_closed_loop(g, enc, outputs="y")
    C = np.hstack([np.zeros((1, 1)), beam, np.zeros((1, g.n))])
    return ct.ss(cl.A, cl.B[:, :1], C, 0, SERVO_DT_S)


def _rf_loop_radius(Tz: ct.StateSpace, k: float, delay_samples: int) -> float:
    """Spectral radius of the RF loop: the integrator of :meth:`core.rf.RfBeamController.step`
    (``c += k dt e``, the new ``c`` used at once: ``k dt z/(z-1)``), ``delay_samples`` of
    measurement delay, the position loop ``Tz``.  (Audit helper-86: it was ``k dt/(z-1)``, one
    tick more than the loop :func:`simulate_rf_loop` steps, and the critical gains came out
    11-15 % low: PI AZ 6.65 where the simulated loop is stable to 7.86.)"""
    F = ct.tf([k * SERVO_DT_S, 0.0], [1.0, -1.0], SERVO_DT_S)
    if delay_samples:
        F = F * ct.tf([1.0], [1.0] + [0.0] * delay_samples, SERVO_DT_S)
    cl = ct.feedback(ct.ss(F) * Tz, 1)
    return float(np.max(np.abs(np.linalg.eigvals(np.asarray(cl.A)))))


def critical_rf_gain(Tz: ct.StateSpace, delay_s: float = MONOPULSE_DELAY_S,
                     extra_ticks: int = 0) -> float:
    """Largest RF gain ``k`` (eq 12.8, the integrator of :func:`_rf_loop_radius` at 50 Hz,
    measurement delay ``delay_s`` plus ``extra_ticks`` servo ticks) for which the RF loop around
    ``Tz`` is stable (bisection on the spectral radius).  ``extra_ticks = 1``: the real-time
    node pipeline, where position_controller answers tick k before rf_sensor's correction of
    tick k is in and uses it at tick k + 1 (in lock-step, with rf_sensor in
    ``lockstep_wait_for``, it is used at tick k, as in :func:`simulate_rf_loop`)."""
    d = int(round(delay_s / SERVO_DT_S)) + int(extra_ticks)
    lo, hi = 0.01, 1.0
    while _rf_loop_radius(Tz, hi, d) < 1.0:
        lo, hi = hi, 2 * hi
        if hi > 1e3:
            return math.inf
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _rf_loop_radius(Tz, mid, d) < 1.0 else (lo, mid)
    return lo


def table12_1_monopulse_loop() -> dict:
    """Table 12.1: monopulse closed-loop parameters, eq 12.1 and 12.9."""
    metrics, book = {}, {}
    for kind, T_book in (("pi", 1.592), ("lqg", 0.159)):
        bw = bandwidth_hz(position_loop_beam_tf(kind, "az"))
        T = 1.0 / (2 * math.pi * bw)
        k = RF_GAIN[kind]
        p = rf.monopulse_loop_parameters(k, T)
        pb = rf.monopulse_loop_parameters(k, T_book)
        metrics[f"position_loop_bandwidth_hz_{kind}"] = bw
        metrics[f"T_s_{kind}"] = T
        metrics[f"omega0_rad_s_{kind}"] = p["omega0_rad_s"]
        metrics[f"f0_hz_{kind}"] = p["f0_hz"]
        metrics[f"zeta_{kind}"] = p["zeta"]
        metrics[f"omega0_rad_s_{kind}_bookT"] = pb["omega0_rad_s"]
        metrics[f"f0_hz_{kind}_bookT"] = pb["f0_hz"]
        metrics[f"zeta_{kind}_bookT"] = pb["zeta"]
    book.update(omega0_rad_s_pi=0.69, omega0_rad_s_lqg=2.51, f0_hz_pi=0.11, f0_hz_lqg=0.40,
                zeta_pi=0.46, zeta_lqg=1.25, T_s_pi=1.592, T_s_lqg=0.159,
                position_loop_bandwidth_hz_pi=0.1, position_loop_bandwidth_hz_lqg=1.0)
    notes = ("eq 12.1: G = 1/(1+Ts) with T = 1/(2 pi f_o), f_o the -3 dB bandwidth of this suite's "
             "34-m AZ position loop (command -> RF beam, discrete, 50 Hz); F = k/s (k 0.75 PI, "
             "1.0 LQG); omega_o, zeta from the closed-loop poles of eq 12.2 (= eq 12.9). '_bookT' "
             "is a formula check, not a result: eq 12.9 with the book's own T (1.592 s, "
             "0.159 s) gives Table 12.1's omega_o, f_o, zeta (tested to 1 %). The suite's "
             "LQG (Fig. 8.17b weights) has a 0.77 Hz bandwidth, not the book's 1.0 Hz.")
    kinds = {"T_s_pi": "derived", "T_s_lqg": "derived", "omega0_rad_s_pi": "derived",
             "omega0_rad_s_lqg": "derived", "f0_hz_pi": "derived", "f0_hz_lqg": "derived",
             "zeta_pi": "derived", "zeta_lqg": "derived"}
    return {"kinds": kinds, "metrics": metrics, "book": book, "notes": notes, "series": {}}


def table12_2_monopulse_critical_gain() -> dict:
    """Table 12.2: critical RF gains of the full-order loops (with the 0.1-s monopulse delay)."""
    metrics = {}
    for kind in ("pi", "lqg"):
        for axis in ("az", "el"):
            Tz = position_loop_beam_tf(kind, axis)
            metrics[f"critical_gain_{kind}_{axis}"] = critical_rf_gain(Tz)
            metrics[f"critical_gain_{kind}_{axis}_no_delay"] = critical_rf_gain(Tz, 0.0)
            metrics[f"critical_gain_{kind}_{axis}_real_time"] = critical_rf_gain(
                Tz, extra_ticks=1)
    book = {"critical_gain_pi_az": 8.3, "critical_gain_pi_el": 16.7,
            "critical_gain_lqg_az": 5.9, "critical_gain_lqg_el": 7.1}
    notes = ("Full-order discrete loops command -> RF beam (34-m model, 50 Hz) closed by the "
             "integrator k dt z/(z-1) (the correction used at the tick it is computed, as in the "
             "batch loop simulate_rf_loop and in lock-step with rf_sensor awaited) with the "
             "0.1-s monopulse delay (5 samples, Ch. 12.2.5); the critical k is found by "
             "bisection on the closed-loop spectral radius. '_real_time': one servo tick more "
             "(the real-time nodes, where position_controller uses rf_sensor's correction of a "
             "tick at the next one), about 15 % lower. The book "
             "obtained its values from simulations of identified AZ/EL models whose PI loops "
             "differ between axes; this suite's AZ and EL PI loops are nearly identical "
             "(bandwidth 0.11 Hz both), so the EL critical gain is not reproduced (see the "
             "'_no_delay' values: without the delay the PI gains are 3.6-4.5x larger, the LQG's 1.5-1.6x).")
    return {"metrics": metrics, "book": book, "notes": notes, "series": {}}


# --------------------------------------------------------------------------------------------
# closed-loop time simulation with the monopulse
# --------------------------------------------------------------------------------------------
class _EncoderError:
    """AZ encoder error of Ch. 12.2.4 item 3 (assumed magnitudes; the book gives none):
    radial run-out 0.5 mdeg at a 120-s period (the antenna azimuth changes slowly while tracking),
    segment-gap jumps of +-0.2 mdeg every 40 s, and 0.05-mdeg white jitter."""

    def __init__(self, rng: np.random.Generator, enabled: bool):
        self.rng = rng
        self.enabled = enabled

    def __call__(self, t: float) -> float:
        if not self.enabled:
            return 0.0
        runout = 0.5 * math.sin(2 * math.pi * t / 120.0)
        gap = 0.2 if int(t // 40.0) % 2 else -0.2
        return 1e-3 * (runout + gap + 0.05 * self.rng.standard_normal())


def simulate_rf_loop(kind: str = "pi", k: float | None = None, duration_s: float = 120.0,
                     detector: dict | None = None, target_offset_mdeg=(0.0, 0.0),
                     wind_m_s: float = 0.0, servo_noise_deg_s: float = 0.0,
                     encoder_error: bool = False, closed_loop: bool = True,
                     seed: int = 0, pi_kwargs: dict | None = None) -> dict[str, np.ndarray]:
    """Both axes of the 34-m antenna with the position loop ``kind`` ('pi' | 'lqg'), the RF
    controller ``k/s`` (default the nominal gain) and a monopulse detector (``detector``: kwargs of
    :class:`core.rf.MonopulseDetector`; default linear, 1-mdeg noise, 0.1-s delay).

    The target sits at the initial command (AZ 0, EL 45 deg) plus ``target_offset_mdeg`` (EL, XEL).
    Disturbances: wind gusts (``core.wind.GustGenerator`` model 2, drive torque, mean speed
    ``wind_m_s``), servo noise (white velocity-input noise, deg/s 1 sigma), AZ encoder error
    (:class:`_EncoderError`).  ``pi_kwargs``: PIAxisController keywords over the book's PI
    (no feed-forward, no CPP).  Returns arrays ``t``, ``err_el``, ``err_xel`` (true RF beam error
    target - beam, mdeg), ``beam_el``, ``beam_xel`` (beam offset from the initial command, mdeg),
    ``meas_el``, ``meas_xel`` (detector output: NaN out of lock, and for the delay at the
    start, while the delay line fills), ``corr_el``, ``corr_xel``, ``enc_az`` (mdeg) and
    ``err_enc_el``, ``err_enc_xel`` (target - true encoder angle, mdeg: the antenna output of an
    identified encoder-output model such as the book's).
    """
    from . import wind
    dt = SERVO_DT_S
    rng = np.random.default_rng(seed)
    plant = VelocityLoopPlant(PlantConfig(), az_deg=0.0, el_deg=_EL0)
    ctl = [_make_controller(kind, "az", pi_kwargs), _make_controller(kind, "el", pi_kwargs)]
    ctl[0].reset(0.0)
    ctl[1].reset(_EL0)
    k = RF_GAIN[kind] if k is None else k
    det = rf.MonopulseDetector(dt, **{"delay_s": MONOPULSE_DELAY_S, "seed": seed + 1,
                                      **(detector or {})})
    rfc = rf.RfBeamController(dt, k=k, enabled=closed_loop)
    gust = wind.GustGenerator(model=2, mean_speed_m_s=wind_m_s, dt_s=dt, seed=seed + 2) \
        if wind_m_s > 0 else None
    enc_err = _EncoderError(np.random.default_rng(seed + 3), encoder_error)
    cos_el = math.cos(math.radians(_EL0))
    tgt_el = _EL0 + 1e-3 * target_offset_mdeg[0]
    tgt_az = 1e-3 * target_offset_mdeg[1] / cos_el
    n = int(round(duration_s / dt))
    keys = ("t", "err_el", "err_xel", "beam_el", "beam_xel", "meas_el", "meas_xel", "corr_el",
            "corr_xel", "enc_az", "err_enc_el", "err_enc_xel")
    rec = {kk: np.empty(n) for kk in keys}
    s = plant.step(0.0, 0.0, 0.0)
    for i in range(n):
        t = i * dt
        e_el = 1e3 * (tgt_el - s.beam_el_deg)
        e_xel = 1e3 * (tgt_az - s.beam_az_deg) * cos_el
        m_el, m_xel, p_sum = det.step(e_el, e_xel)
        y_az = s.az_deg + enc_err(t)
        # (the antenna's measured offset from the command, for the anti-windup: as rf_sensor)
        c_el, c_xel = rfc.step(m_el, m_xel, p_sum,
                               achieved=(1e3 * (s.el_deg - _EL0), 1e3 * y_az * cos_el),
                               no_measurement=det.filling)
        r_az = 1e-3 * c_xel / cos_el      # XEL -> AZ (Fig. 12.9a), done by position_controller
        r_el = _EL0 + 1e-3 * c_el
        u_az, _ = ctl[0].step(r_az, 0.0, y_az, r_az)        # (the correction: not fed forward)
        u_el, _ = ctl[1].step(r_el, 0.0, s.el_deg, r_el - _EL0)
        dist = {}
        if gust is not None:
            g = gust.step()
            dist["az_torque_nm"], dist["el_torque_nm"] = g["az_torque_nm"], g["el_torque_nm"]
        if servo_noise_deg_s > 0:
            v = servo_noise_deg_s * rng.standard_normal(2)
            dist["az_velocity_deg_s"], dist["el_velocity_deg_s"] = float(v[0]), float(v[1])
        for kk, v in zip(keys, (t, e_el, e_xel, 1e3 * (s.beam_el_deg - _EL0),
                                1e3 * s.beam_az_deg * cos_el, m_el, m_xel, c_el, c_xel,
                                1e3 * s.az_deg, 1e3 * (tgt_el - s.el_deg),
                                1e3 * (tgt_az - s.az_deg) * cos_el)):
            rec[kk][i] = v
        s = plant.step(u_az, u_el, dt, disturbance=dist or None)
    return rec


def _servo_noise_for_jitter(target_mdeg: float = 0.1, seed: int = 11) -> float:
    """Velocity-input noise (deg/s, 1 sigma) giving ``target_mdeg`` encoder jitter with the PI loop
    (Ch. 12.2.4 item 2), by one linear calibration run (std scales with the noise)."""
    probe = 1e-3
    r = simulate_rf_loop("pi", duration_s=40.0, servo_noise_deg_s=probe, closed_loop=False,
                         detector={"noise_mdeg": 0.0}, seed=seed)
    jit = float(np.std(r["enc_az"][250:]))
    return probe * target_mdeg / max(jit, 1e-12)


def _lowpass_rms(ex, ee, f_hz: float = 1.0) -> float:
    """rms of the part of the EL/XEL errors below ``f_hz`` (FFT mask)."""
    tot = 0.0
    for e in (ex, ee):
        E = np.fft.rfft(e - np.mean(e))
        f = np.fft.rfftfreq(len(e), SERVO_DT_S)
        E[f > f_hz] = 0.0
        lo = np.fft.irfft(E, len(e)) + np.mean(e)
        tot += float(np.mean(lo ** 2))
    return math.sqrt(tot)


def fig12_8_monopulse_errors() -> dict:
    """Fig. 12.8: total rms RF pointing error under all disturbances vs RF gain (x nominal)."""
    duration, skip = 200.0, 30.0
    sv = _servo_noise_for_jitter()
    metrics, series = {}, {}
    alphas = (0.5, 1.0, 2.0, 4.0)
    for kind in ("pi", "lqg"):
        tot = {"az": [], "el": []}
        for a in alphas:
            r = simulate_rf_loop(kind, a * RF_GAIN[kind], duration, wind_m_s=WIND_25_KMH_M_S,
                                 servo_noise_deg_s=sv, encoder_error=True, seed=5)
            i0 = int(skip / SERVO_DT_S)
            ex, ee = r["err_xel"][i0:], r["err_el"][i0:]
            tot["az"].append(float(np.sqrt(np.mean(ex ** 2))))
            tot["el"].append(float(np.sqrt(np.mean(ee ** 2))))
            if a == 1.0:
                metrics[f"total_rms_mdeg_{kind}_nominal"] = float(
                    np.sqrt(np.mean(ex ** 2 + ee ** 2)))
                metrics[f"total_rms_mdeg_{kind}_nominal_encoder"] = float(np.sqrt(np.mean(
                    r["err_enc_el"][i0:] ** 2 + r["err_enc_xel"][i0:] ** 2)))
                lo = _lowpass_rms(ex, ee)
                metrics[f"total_rms_mdeg_{kind}_nominal_below_1hz"] = lo
                series[f"err_el_{kind}_nominal_mdeg"] = _series(r["t"], r["err_el"])
                series[f"err_xel_{kind}_nominal_mdeg"] = _series(r["t"], r["err_xel"])
        for axis in ("az", "el"):
            for a, v in zip(alphas, tot[axis]):
                metrics[f"rms_mdeg_{kind}_{axis}_x{a:g}"] = v
            series[f"rms_vs_gain_{kind}_{axis}"] = {"t": list(alphas), "y": tot[axis]}
            metrics[f"rms_mdeg_{kind}_{axis}_nominal"] = tot[axis][1]
    metrics["servo_noise_deg_s"] = sv
    book = {"total_rms_mdeg_pi_nominal": 1.23, "total_rms_mdeg_lqg_nominal": 0.2}
    notes = ("34-m AZ+EL, 200 s (first 30 s dropped), 25 km/h gusts (core.wind.GustGenerator "
             "model 2), servo noise = white velocity-input noise calibrated to 0.1 mdeg encoder "
             "jitter with the PI loop, AZ encoder error (assumed 0.5 mdeg run-out, +-0.2 mdeg "
             "segment gaps, 0.05 mdeg jitter), linear monopulse with 1-mdeg white receiver noise "
             "and 0.1-s delay, RF integrator k = alpha k_nom. total = sqrt(mean(e_el^2 + e_xel^2)) "
             "of the true beam error (target - beam). Book: PI 1.23 mdeg (mostly wind), LQG < 0.2 "
             "(the LQG book value is an upper bound). '_encoder': target - encoder angle (the output of "
             "an identified encoder model such as the book's); '_below_1hz': the beam error "
             "without its content above 1 Hz (wind-excited 2-4 Hz structural modes of the "
             "suite's plant model, which no RF loop can remove).")
    return {"metrics": metrics, "book": book, "notes": notes, "series": series}


def fig12_11_monopulse_acquisition() -> dict:
    """Fig. 12.11: acquisition of a (5, 5)-mdeg offset with the nonlinear detector, SNR 40/12."""
    metrics, series = {}, {}
    sv = _servo_noise_for_jitter()
    for snr in (40.0, 12.0):
        det = dict(detector="nonlinear", snr_db=snr, noise_mdeg=0.0, null_depth_db=30.0,
                   calib_phase_deg=10.0, demod_noise_deg=1.0)
        r = simulate_rf_loop("lqg", None, 90.0, detector=det, target_offset_mdeg=(5.0, 5.0),
                             wind_m_s=WIND_25_KMH_M_S, servo_noise_deg_s=sv,
                             encoder_error=True, seed=21)
        i0 = int(20.0 / SERVO_DT_S)
        r0 = simulate_rf_loop("lqg", None, 90.0, detector=det, target_offset_mdeg=(5.0, 5.0),
                              seed=21)
        # audit helper-162: the circling (the beam about its own mean) and the offset of that
        # mean from the target are separate metrics; one rms distance from (5, 5) mixed them,
        # and at 40 dB-Hz it was mostly the null leak's boresight offset (0.39 mdeg in EL,
        # MonopulseDetector.boresight_offset_mdeg), not a circling
        for run, tag in ((r0, "_detector_only"), (r, "")):
            el, xel = run["beam_el"][i0:], run["beam_xel"][i0:]
            me, mx = float(np.mean(el)), float(np.mean(xel))
            metrics[f"circling_radius_mdeg_snr{snr:g}{tag}"] = float(
                np.sqrt(np.mean((el - me) ** 2 + (xel - mx) ** 2)))
            metrics[f"mean_offset_mdeg_snr{snr:g}{tag}"] = math.hypot(me - 5.0, mx - 5.0)
            metrics[f"rms_from_target_mdeg_snr{snr:g}{tag}"] = float(
                np.sqrt(np.mean((el - 5.0) ** 2 + (xel - 5.0) ** 2)))
        metrics[f"mean_beam_el_mdeg_snr{snr:g}"] = float(np.mean(r["beam_el"][i0:]))
        metrics[f"mean_beam_xel_mdeg_snr{snr:g}"] = float(np.mean(r["beam_xel"][i0:]))
        series[f"beam_el_vs_xel_snr{snr:g}"] = _series(r["beam_el"], r["beam_xel"])
    # the detector's own zero: the beam settles this far above the target in EL (beam - target,
    # positive; MonopulseDetector.boresight_offset_mdeg is target - beam: the name says which,
    # review helper-171 F3)
    metrics["detector_zero_beam_above_target_el_mdeg"] = -rf.MonopulseDetector(
        SERVO_DT_S, **det).boresight_offset_mdeg
    book = {"circling_radius_mdeg_snr40": 0.5, "circling_radius_mdeg_snr12": 5.0,
            "mean_beam_el_mdeg_snr40": 5.0, "mean_beam_xel_mdeg_snr40": 5.0}
    notes = ("LQG position loops, RF gain 1.0, nonlinear detector of Fig. 12.9b (core.rf."
             "MonopulseDetector: squinted-Gaussian difference pattern, 30 dB null depth, 10 deg "
             "calibration phase error, 1 deg demodulation noise, 0.1 s delay; SNR = Pc/N0 in dB-Hz "
             "with a 0.02-s BVR update), plus the Fig. 12.8 disturbances (25 km/h wind, servo "
             "noise, AZ encoder error). Target offset (5, 5) mdeg from t = 0; after 20 s: circling "
             "radius = rms distance of the beam from its own mean (the book's circling of the "
             "destination point), mean_offset = distance of that mean from (5, 5), "
             "rms_from_target = rms distance from (5, 5) (both together); '_detector_only': "
             "without wind, servo noise and encoder error (detector noise alone). The mean is "
             "above the target in EL by the detector's boresight offset "
             "(detector_zero_beam_above_target_el_mdeg, about 10^(-null/20) slope_range = 0.39 mdeg): "
             "the book's coherent null leak (Ch. 12.2.5) is real and moves the detector's zero.")
    return {"metrics": metrics, "book": book, "notes": notes, "series": series}


# --------------------------------------------------------------------------------------------
# scans (estimator studies, open loop)
# --------------------------------------------------------------------------------------------
_SCAN_TRIALS = 300


def _scan_errors(kind: str, noise: str, trials: int = _SCAN_TRIALS, seed: int = 3,
                 first_order: bool = False) -> tuple[float, float]:
    """Std of the (EL, XEL) estimate over ``trials`` scan periods with the target on the scan
    centre, for ``noise`` = 'el' / 'xel' (1-mdeg white antenna-position noise per sample,
    Tables 12.3-12.4) or 'power' (white power noise of 10 % of peak, Table 12.5).

    ``first_order``: power from the first-order expansion of the position noise,
    ``eps^2 ~ |s-a|^2 - 2 n.(s-a)`` (drops the ``|n|^2`` term), for comparison.
    """
    pat = rf.book_scan(kind)
    est = rf.ScanEstimator(pat)
    t = np.arange(est.samples_per_period) * SERVO_DT_S
    ae, ax = pat.offset(t)
    rng = np.random.default_rng(seed)
    h2 = rf.KA_BEAMWIDTH_MDEG ** 2
    out = []
    for _ in range(trials):
        if noise == "power":
            rx = rf.RfReceiver(snr_db=20.0, seed=int(rng.integers(2 ** 31)))
            p = rx.power(-ae, -ax, t)
        else:
            nz = rng.standard_normal(t.size)
            ne, nx = (nz, 0.0 * nz) if noise == "el" else (0.0 * nz, nz)
            if first_order:
                p = np.exp(-rf.MU / h2 * (ae ** 2 + ax ** 2 + 2 * (ne * ae + nx * ax)))
            else:
                p = rf.beam_power(-ae - ne, -ax - nx)
        out.append(est.estimate(p, ae, ax))
    out = np.asarray(out)
    return float(out[:, 0].std()), float(out[:, 1].std())


def table12_3_4_scan_position_noise() -> dict:
    """Tables 12.3-12.4: estimation errors (mdeg) due to 1-mdeg antenna-position noise."""
    metrics = {}
    for kind in rf.SCAN_KINDS:
        for noise in ("el", "xel"):
            # a draw of its own per noise axis: with one seed for both, the EL -> XEL and
            # XEL -> EL entries were the same draw mirrored (audit helper-60)
            seed = 3 if noise == "el" else 4
            f_el, f_xel = _scan_errors(kind, noise, first_order=True, seed=seed)
            metrics[f"err_mdeg_{kind}_{noise}_el"] = f_el
            metrics[f"err_mdeg_{kind}_{noise}_xel"] = f_xel
            e_el, e_xel = _scan_errors(kind, noise, trials=150, seed=seed)
            metrics[f"err_mdeg_{kind}_{noise}_el_gaussian"] = e_el
            metrics[f"err_mdeg_{kind}_{noise}_xel_gaussian"] = e_xel
    b = {("conscan", "el"): (0.025, 0.013), ("lissajous", "el"): (0.025, 0.017),
         ("rosette", "el"): (0.037, 0.010), ("conscan", "xel"): (0.015, 0.027),
         ("lissajous", "xel"): (0.019, 0.029), ("rosette", "xel"): (0.010, 0.037)}
    book = {}
    for (kind, noise), (v_el, v_xel) in b.items():
        book[f"err_mdeg_{kind}_{noise}_el"] = v_el
        book[f"err_mdeg_{kind}_{noise}_xel"] = v_xel
    notes = (f"Key err_mdeg_<scan>_<noise axis>_<estimate axis>. White 1-mdeg (1 sigma per 50-Hz "
             f"sample) antenna-position noise in one axis, target on the scan centre, one 60-s "
             f"period per estimate, log least squares; std over {_SCAN_TRIALS} periods (Monte "
             "Carlo, +-4 %). Main values: the power model of the book's derivation (first-order "
             "in the noise, eq 12.19-12.20: eps^2 ~ |s-a|^2 - 2 n.(s-a)); for conscan the "
             "same-axis error is then sigma sqrt(3/(2n)) = 0.022 and the cross-axis one "
             "sigma/sqrt(2n) = 0.013 mdeg. '_gaussian': the exact Gaussian beam (eq 12.18) with "
             "the noisy position, whose |n|^2 term adds ~0.012 mdeg (quadratically) to every "
             "entry -- that model misses the book's small cross-axis values by 30-55 %.")
    return {"metrics": metrics, "book": book, "notes": notes, "series": {}}


def table12_5_scan_power_noise() -> dict:
    """Table 12.5: estimation errors (mdeg) due to power noise of 10 % of the peak power."""
    metrics = {}
    for kind in rf.SCAN_KINDS:
        e_el, e_xel = _scan_errors(kind, "power")
        metrics[f"err_mdeg_{kind}_el"] = e_el
        metrics[f"err_mdeg_{kind}_xel"] = e_xel
        pat = rf.book_scan(kind)
        g = 2 * rf.MU * pat.radius_mdeg / rf.KA_BEAMWIDTH_MDEG ** 2            # eq 12.23
        t = np.arange(3000) * SERVO_DT_S
        ke, _ = pat.basis(t)
        metrics[f"err_mdeg_{kind}_analytic"] = float(0.1 / (g * math.sqrt(np.sum(ke ** 2))))
    book = {"err_mdeg_conscan_el": 0.089, "err_mdeg_conscan_xel": 0.089,
            "err_mdeg_lissajous_el": 0.083, "err_mdeg_lissajous_xel": 0.080,
            "err_mdeg_rosette_el": 0.080, "err_mdeg_rosette_xel": 0.088}
    notes = (f"White power noise of 0.1 p0 (RfReceiver snr_db = 20), target on the scan centre, "
             f"60-s periods at 50 Hz; std over {_SCAN_TRIALS} periods. '_analytic' = "
             "sigma_p / (g sqrt(sum k_i^2)) of the least-squares solution eq 12.28.")
    return {"metrics": metrics, "book": book, "notes": notes, "series": {}}


def _time_to_target(t_est, s_est, step_time, step, updates, tol=0.05) -> tuple[float, float]:
    """(time from the last estimate update at or before the step, time from the step) until the
    estimate stays within ``tol*step`` of the new target position."""
    t_est = np.asarray(t_est)
    s_est = np.asarray(s_est)
    ok = np.abs(s_est - step) <= tol * abs(step)
    idx = None
    for i in range(len(ok) - 1, -1, -1):
        if not ok[i]:
            break
        idx = i
    if idx is None or t_est[idx] < step_time:
        return math.inf, math.inf
    t_hit = float(t_est[idx])
    before = [u for u in updates if u <= step_time + 1e-9]
    t_ref = before[-1] if before else 0.0
    return t_hit - t_ref, t_hit - step_time


def fig12_19_sliding_window() -> dict:
    """Fig. 12.19: 0.15-mdeg target step at 150 s; conscan (T = 60 s) vs sliding window (5 s)."""
    dt = SERVO_DT_S
    T_end, step_t, step = 330.0, 150.0, 0.15
    metrics, series = {}, {}
    for name, sliding in (("conscan", False), ("sliding", True)):
        pat = rf.book_scan("conscan")
        est = rf.ScanEstimator(pat, dt, sliding=sliding, update_s=5.0)
        te, se, sx = [], [], []
        for i in range(int(round(T_end / dt)) + 1):
            t = i * dt
            s = step if t >= step_t - 1e-9 else 0.0
            ae, ax = pat.offset(t)
            r = est.push(t, rf.beam_power(s - ae, s - ax), ae, ax)
            if r is not None:
                te.append(t + dt)      # the estimate is available after the sample
                se.append(r[0])
                sx.append(r[1])
        from_update, from_step = _time_to_target(te, se, step_t, step, te)
        metrics[f"time_to_target_s_{name}"] = from_update
        metrics[f"time_after_step_s_{name}"] = from_step
        metrics[f"final_estimate_el_mdeg_{name}"] = se[-1]
        series[f"estimate_el_{name}"] = {"t": te, "y": se}
        series[f"estimate_xel_{name}"] = {"t": te, "y": sx}
    book = {"time_to_target_s_conscan": 120.0, "time_to_target_s_sliding": 60.0,
            "final_estimate_el_mdeg_conscan": 0.15, "final_estimate_el_mdeg_sliding": 0.15}
    notes = ("Open-loop estimator (the antenna follows the conscan circle, r 1.55 mdeg, T 60 s, "
             "50 Hz), target steps by 0.15 mdeg in EL and XEL at 150 s (mid-circle). "
             "time_to_target = from the last estimate made before the step to the first estimate "
             "(that stays) within 5 % of the new target -- the interval the book's Fig. 12.19 "
             "shows (conscan updates at 120 and 240 s, sliding at 150 and 210 s); "
             "time_after_step measures from the step itself (conscan 90 s, sliding 60 s).")
    return {"metrics": metrics, "book": book, "notes": notes, "series": series}


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("table12_1_monopulse_loop",
             "Table 12.1: monopulse closed-loop omega_o, f_o, zeta over PI and LQG (eq 12.9)",
             table12_1_monopulse_loop),
    Scenario("table12_2_monopulse_critical_gain",
             "Table 12.2: critical RF gains, PI and LQG position loops, AZ and EL",
             table12_2_monopulse_critical_gain),
    Scenario("fig12_8_monopulse_errors",
             "Fig. 12.8: monopulse total rms error vs RF gain (wind, servo noise, encoder, "
             "receiver noise)", fig12_8_monopulse_errors,
             series_x=(("rms_vs_gain_", "RF gain, x nominal", "log"),)),
    Scenario("fig12_11_monopulse_acquisition",
             "Fig. 12.11: nonlinear monopulse acquisition of a (5, 5) mdeg offset, SNR 40/12 dB",
             fig12_11_monopulse_acquisition,
             series_x=(("beam_el_vs_xel", "beam EL, mdeg (y: XEL, mdeg)", "linear"),)),
    Scenario("table12_3_4_scan_position_noise",
             "Tables 12.3-12.4: scan estimation errors due to 1-mdeg position noise",
             table12_3_4_scan_position_noise),
    Scenario("table12_5_scan_power_noise",
             "Table 12.5: scan estimation errors due to 10 % power noise",
             table12_5_scan_power_noise),
    Scenario("fig12_19_sliding_window",
             "Fig. 12.19: target step, regular conscan vs sliding-window conscan",
             fig12_19_sliding_window),
)}
