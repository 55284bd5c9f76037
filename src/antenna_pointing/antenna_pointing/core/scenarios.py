"""Batch scenarios that reproduce the book's closed-loop figures (Ch. 7 and Ch. 11).

Each scenario steps the SAME core objects as the ROS nodes -- the plant
:class:`~antenna_pointing.core.plant.VelocityLoopPlant` (1 kHz internal rate, drive limiters of
Fig. 3.7), the controller :class:`~antenna_pointing.core.controller.PositionController` (two
:class:`~antenna_pointing.core.controller.PIAxisController` with CPP, feedforward, anti-windup and
limiters) and a trajectory profile of :mod:`antenna_pointing.core.trajectory` -- at the servo
period ``dt = 0.02 s`` (Ch. 11.1.1), in a plain Python loop, deterministically and much faster
than real time.  Frequency-domain metrics (bandwidth, closed-loop eigenvalues) use the discrete
closed loop :func:`antenna_pointing.core.metrics.pi_closed_loop` built from the plant's own
continuous model (:meth:`VelocityLoopPlant.axis_models`).

Registry: :data:`SCENARIOS` (name -> :class:`Scenario`), :func:`list_scenarios`,
:func:`run_scenario`.  ``Scenario.run()`` returns::

    {"scenario": name, "metrics": {...}, "book": {...}, "kinds": {...}, "notes": str,
     "series": {name: {"t": [...], "y": [...]}, ...}}

``metrics`` and ``book`` hold plain floats / bools / lists (JSON-serializable); ``book`` holds the
book's values under the same keys as ``metrics`` where the book gives one.  ``kinds`` marks a
compared metric that is not a plain simulation result (:data:`KINDS`; the README's results table
shows it).  ``series`` is for plotting (downsampled).

Conventions used by the scenarios (and by ``test/test_scenarios.py``):

* settling time: Ch. 6.1, +-3 % band of the step (``metrics.settling_time_s``), measured from
  the step time;
* "no overshoot" means an overshoot below :data:`NO_OVERSHOOT_FRACTION` of the step (the book's
  plots cannot resolve less); "small/minimal overshoot" means below
  :data:`SMALL_OVERSHOOT_FRACTION` of the step;
* all 34-m scenarios use the AZIMUTH axis at 45 deg elevation (the "mean model", Ch. 3.2.4):
  Fig. 7.10 is labelled "azimuth position" and Fig. 11.7 is an azimuth trajectory; the
  elevation axis is held at 45 deg by the same controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: what a compared metric is when it is not a plain simulation result (``kinds`` of a
#: scenario's result; audit helper-60: such rows read as reproductions)
KINDS = {
    "limit": "a limit of the controller, read back from the simulation",
    "formula": "arithmetic on the book's constants, no simulation",
    "derived": "a closed-form function of another simulated row of the same table",
    "calibrated": "a model parameter was set so that this row matches the book",
    "input": "the book's value is put into the simulation and recovered",
    "seed chosen": "a random track seed was chosen among eight to match the off-table rows; "
                   "the other rows so marked follow from that track (its table prediction, "
                   "off / on)",
    "tuned": "gains or weights the book does not give were searched to match these rows",
    "qualitative": "the book says it in words ('very close'); 1 stands for that",
    # audit helper-167, F1 / F5: rows that equal the book's because the model is built so, and
    # a row run with another input than the book's, read as reproductions without a kind
    # (or another row: Table 5.2's model-1 front AZ is the model-2 AZ path on another noise
    # draw, audit helper-185, 2)
    "by construction": "the model is built so that this row equals the book's value, or "
                       "another row of the same table up to the noise draw (a check of the "
                       "implementation, not a reproduction)",
    "other input": "run with an input other than the book's (the notes say which and why)",
    # the twenty-seventh session's open item: Table 8.1's LQG EL lands near 0.42 only because
    # the PI EL misses low and this LQG is worse than the PI on EL (test_table8_1_values)
    "cancelling misses": "lands near the book's value only because misses of other rows of the "
                         "same table cancel (the notes say which); not a reproduction",
}
from typing import Callable

import numpy as np

from .controller import PositionController
from .metrics import (bandwidth_hz, overshoot_abs, overshoot_pct, pi_closed_loop, pi_open_loop,
                      settling_time_s, stability_margins)
from .plant import PlantConfig, VelocityLoopPlant
from .trajectory import Step

__all__ = [
    "Scenario",
    "SCENARIOS",
    "list_scenarios",
    "run_scenario",
    "simulate",
    "SERVO_DT_S",
    "NO_OVERSHOOT_FRACTION",
    "SMALL_OVERSHOOT_FRACTION",
    "REL_TOL",
]

#: Servo sampling period (Ch. 11.1.1).
SERVO_DT_S = 0.02
#: Overshoot below this fraction of the step counts as "no overshoot" (Fig. 7.7, Fig. 11.6).
NO_OVERSHOOT_FRACTION = 0.01
#: Overshoot below this fraction of the step counts as "small / minimal" (Fig. 11.8, 11.12).
SMALL_OVERSHOOT_FRACTION = 0.10
#: Tolerance of calibrated absolute values against the book's (issue: +-30 %).
REL_TOL = 0.30

_INF = math.inf
_AZ0_DEG = 0.0
_EL0_DEG = 45.0
_MAX_SERIES_POINTS = 600


# --------------------------------------------------------------------------------------------
# simulation loop
# --------------------------------------------------------------------------------------------

def simulate(profile, duration_s: float, plant_config: PlantConfig | None = None,
             controller: dict | None = None, axis: str = "az", dt_s: float = SERVO_DT_S,
             ff_backward_difference: bool = False) -> dict[str, np.ndarray]:
    """Run the servo loop of the nodes in batch: profile -> PositionController -> plant.

    At tick ``k`` (``t_k = k dt``) the controller receives the command ``profile.sample(t_k)``
    and the encoder reading taken at ``t_k``, and its velocity command is held by the plant over
    ``[t_k, t_k + dt)`` (``plant.step(u_az, u_el, dt)``), exactly as the position-controller node
    answering each /encoder message.

    ``controller``: keyword arguments for both :class:`PIAxisController` axes.
    ``ff_backward_difference``: give the controller the backward difference of the command as
    its command rate (what the CPP delivers in its linear regime, eq 11.2/11.5 and what
    ``metrics.pi_closed_loop(feedforward=True)`` models) instead of the profile's analytic rate.

    Returns arrays (one entry per tick) of the simulated ``axis``: ``t`` (tick time),
    ``command``, ``preprocessed`` (CPP output), ``preprocessed_rate``, ``encoder`` (at ``t``),
    ``rate`` (antenna encoder rate at ``t``), ``u`` (limited velocity command), ``uo``
    (unlimited controller output), ``integral``.
    """
    plant = VelocityLoopPlant(plant_config or PlantConfig(), az_deg=_AZ0_DEG, el_deg=_EL0_DEG)
    ctl = PositionController(dt_s, az0_deg=_AZ0_DEG, el0_deg=_EL0_DEG, **(controller or {}))
    n = int(round(duration_s / dt_s))
    idx = 0 if axis == "az" else 1
    rec = {k: np.empty(n) for k in ("t", "command", "preprocessed", "preprocessed_rate",
                                    "encoder", "rate", "u", "uo", "integral")}
    s = plant.step(0.0, 0.0, 0.0)  # encoder reading at t = 0 (at rest)
    y_az, y_el = s.az_deg, s.el_deg
    rate = (s.az_rate_deg_s, s.el_rate_deg_s)[idx]
    prev = profile.sample(-dt_s)  # command before the first tick (for the backward difference)
    for k in range(n):
        t = k * dt_s
        c = profile.sample(t)
        if ff_backward_difference:
            v_az = (c.az_deg - prev.az_deg) / dt_s
            v_el = (c.el_deg - prev.el_deg) / dt_s
        else:
            v_az, v_el = c.az_rate_deg_s, c.el_rate_deg_s
        prev = c
        u_az, u_el, states = ctl.step(c.az_deg, c.el_deg, v_az, v_el, y_az, y_el)
        st = states[idx]
        rec["t"][k] = t
        rec["command"][k] = st.command_deg
        rec["preprocessed"][k] = st.preprocessed_command_deg
        rec["encoder"][k] = st.encoder_deg
        rec["rate"][k] = rate
        rec["u"][k] = st.velocity_command_deg_s
        rec["uo"][k] = st.velocity_command_unlimited_deg_s
        rec["integral"][k] = st.integral
        rec["preprocessed_rate"][k] = (ctl.az if idx == 0 else ctl.el).preprocessor.u_deg_s
        s = plant.step(u_az, u_el, dt_s)
        y_az, y_el = s.az_deg, s.el_deg
        rate = (s.az_rate_deg_s, s.el_rate_deg_s)[idx]
    return rec


def _series(t, y, t_shift: float = 0.0) -> dict:
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    step = max(1, int(math.ceil(len(t) / _MAX_SERIES_POINTS)))
    return {"t": [float(v - t_shift) for v in t[::step]], "y": [float(v) for v in y[::step]]}


def _plant_model(config: PlantConfig, axis: str = "az"):
    """SISO continuous model (rate command -> encoder) of the plant as configured."""
    plant = VelocityLoopPlant(config, az_deg=_AZ0_DEG, el_deg=_EL0_DEG)
    return plant.axis_models()[axis][0, 0]


def _spectral_radius_p_loop(model, kp: float, dt_s: float = SERVO_DT_S) -> float:
    """Spectral radius of the discrete P-controller loop (PI with ki = 0, eq 7.1).

    With ``ki = 0`` the integrator state of ``pi_closed_loop`` is decoupled (its eigenvalue 1
    is neither fed back nor observed), so it is dropped.
    """
    cl = pi_closed_loop(model, kp, 0.0, dt_s)
    a = np.asarray(cl.A)[1:, 1:]
    return float(np.max(np.abs(np.linalg.eigvals(a))))


def _critical_kp(model, lo: float = 0.1, hi: float = 5.0, tol: float = 1e-3) -> float:
    """Smallest P gain with a closed-loop eigenvalue on the unit circle (bisection)."""
    if _spectral_radius_p_loop(model, hi) < 1.0:
        return _INF
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if _spectral_radius_p_loop(model, mid) < 1.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _window_peak(t, x, t_from: float, t_to: float) -> float:
    m = (t >= t_from) & (t < t_to)
    return float(np.max(np.abs(x[m])))


def _accel(rate: np.ndarray, dt_s: float = SERVO_DT_S) -> np.ndarray:
    return np.diff(rate, prepend=rate[0]) / dt_s


def _f(x) -> float:
    return float(x)


# --------------------------------------------------------------------------------------------
# scenarios
# --------------------------------------------------------------------------------------------

def _linear_plant(model: str = "dsn34m") -> PlantConfig:
    return PlantConfig(model=model, limits_enabled=False)


def _linear_pi(kp: float, ki: float, feedforward: bool = False, ki_guard: bool = True) -> dict:
    """PI without limits, CPP or anti-windup (linear analysis)."""
    return dict(kp=kp, ki=ki, feedforward=feedforward, antiwindup=False, cpp=False,
                rate_limit_deg_s=_INF, accel_limit_deg_s2=_INF, ki_guard=ki_guard)


def fig7_7_pi_flexible() -> dict:
    """Fig. 7.7 / Ch. 7.4.2: P(I) controller (ki = 0) on the flexible 34-m antenna, 20-mdeg step."""
    amp, T = 0.02, 30.0
    cfg = _linear_plant()
    model = _plant_model(cfg, "az")
    out = {}
    series = {}
    for kp, tag in ((0.6, "kp0_6"), (1.6, "kp1_6")):
        r = simulate(Step(0.0, az_amplitude_deg=amp), T, cfg, _linear_pi(kp, 0.0))
        out[tag] = r
        series[f"encoder_{tag}_deg"] = _series(r["t"], r["encoder"])
    t = out["kp0_6"]["t"]
    y06 = out["kp0_6"]["encoder"]
    e16 = out["kp1_6"]["encoder"] - amp
    rho06 = _spectral_radius_p_loop(model, 0.6)
    rho16 = _spectral_radius_p_loop(model, 1.6)
    # simulated oscillation: peak error in the last 5 s vs in 5-10 s after the step
    early = _window_peak(t, e16, 5.0, 10.0)
    late = _window_peak(t, e16, T - 5.0, T)
    decays_16 = late < 0.5 * early
    metrics = {
        "settling_time_s_kp0_6": settling_time_s(t, y06, amp, initial=0.0, t0=0.0),
        "overshoot_pct_kp0_6": overshoot_pct(y06, amp, initial=0.0),
        "stable_kp1_6": bool(rho16 < 1.0 and decays_16),
        "stable_kp0_6": bool(rho06 < 1.0),
        "step_deg": amp,
        "spectral_radius_kp0_6": rho06,
        "spectral_radius_kp1_6": rho16,
        "critical_kp": _critical_kp(model),
        "sim_error_peak_5_10s_kp1_6_mdeg": 1000.0 * early,
        "sim_error_peak_last_5s_kp1_6_mdeg": 1000.0 * late,
    }
    # gain and phase margins of the discrete P loop (core.metrics, python-control)
    for kp, tag in ((0.6, "kp0_6"), (1.6, "kp1_6")):
        mg = stability_margins(pi_open_loop(model, kp, 0.0, SERVO_DT_S))
        metrics[f"gain_margin_{tag}"] = mg["gain_margin"]
        metrics[f"phase_margin_deg_{tag}"] = mg["phase_margin_deg"]
        metrics[f"phase_crossover_hz_{tag}"] = mg["phase_crossover_hz"]
        metrics[f"margins_closed_loop_stable_{tag}"] = mg["closed_loop_stable"]
    book = {"settling_time_s_kp0_6": 6.0, "overshoot_pct_kp0_6": 0.0, "stable_kp1_6": False}
    notes = ("34-m AZIMUTH axis (45 deg elevation mean model), discrete P loop (PI with ki = 0) at "
             "dt = 0.02 s, 20-mdeg step. Limits OFF in controller and plant: the first tick asks "
             "for kp*0.02 = 0.012 deg/s, i.e. 0.6 deg/s^2 > 0.4 deg/s^2, so the acceleration limit "
             "would be hit for ~2 ticks; the book's figure is a linear analysis. Stability from the "
             "discrete closed-loop eigenvalues (spectral radius < 1) AND the simulated kp = 1.6 "
             "oscillation decaying (last-5-s peak < half the 5-10 s peak). Gain and phase "
             "margins of the loop kp G(z) (core.metrics.stability_margins, at the first "
             "crossovers as Ch. 6.1 reads them; the loop has several): the gain margin at "
             "kp 0.6 is critical_kp / 0.6; at kp 1.6 it is below 1 (unstable), the phase "
             "crossover at the 2.2-Hz structural mode.")
    return {"metrics": metrics, "book": book, "notes": notes, "series": series}


#: PI gains of the Fig. 7.10 scenario (the book does not give them), see its notes.
FIG7_10_KP = 0.6
FIG7_10_KI = 0.25 * FIG7_10_KP ** 2


def fig7_10_feedforward() -> dict:
    """Fig. 7.10 / 7.11: 34-m PI step response and bandwidth with and without feedforward."""
    amp, T = 0.02, 40.0
    kp, ki = FIG7_10_KP, FIG7_10_KI
    cfg = _linear_plant()
    res = {}
    for ff in (False, True):
        res[ff] = simulate(Step(0.0, az_amplitude_deg=amp), T, cfg, _linear_pi(kp, ki, ff),
                           ff_backward_difference=True)
    t = res[False]["t"]
    bw = {}
    for axis in ("az", "el"):
        model = _plant_model(cfg, axis)
        for ff in (False, True):
            bw[(axis, ff)] = bandwidth_hz(pi_closed_loop(model, kp, ki, SERVO_DT_S, ff))
    metrics = {
        "settling_time_s_pi": settling_time_s(t, res[False]["encoder"], amp, initial=0.0, t0=0.0),
        "settling_time_s_pi_ff": settling_time_s(t, res[True]["encoder"], amp, initial=0.0,
                                                 t0=0.0),
        "bandwidth_hz_pi": bw[("az", False)],
        "bandwidth_hz_pi_ff": bw[("az", True)],
        "overshoot_pct_pi": overshoot_pct(res[False]["encoder"], amp, initial=0.0),
        "overshoot_pct_pi_ff": overshoot_pct(res[True]["encoder"], amp, initial=0.0),
        "bandwidth_hz_pi_el": bw[("el", False)],
        "bandwidth_hz_pi_ff_el": bw[("el", True)],
        "kp": kp,
        "ki": ki,
        "step_deg": amp,
    }
    book = {"settling_time_s_pi": 15.0, "settling_time_s_pi_ff": 4.0,
            "bandwidth_hz_pi": 0.1, "bandwidth_hz_pi_ff": 1.4}
    notes = (f"34-m AZIMUTH axis (Fig. 7.10 is labelled azimuth), 20-mdeg step, kp = {kp:g}, "
             f"ki = {ki:g} = 0.25 kp^2 (the critical integral gain of eq 7.10; the book gives no "
             "gains: kp = 0.6 matches the 0.1 Hz bandwidth, and ki at the eq 7.10 limit gives "
             "the slow integral tail that sets the book's ~15 s settling; smaller ki makes the "
             "tail exit the 3 % band later, e.g. ki = 0.06 -> ~20 s). Feedforward rate = "
             "backward difference of the command (CPP linear regime, eq 11.2/11.5), so the step "
             "gives 1 deg/s for one tick: limits are OFF in controller and plant (linear "
             "analysis, as metrics.pi_closed_loop). Bandwidth: -3 dB of the discrete closed "
             "loop r -> encoder (metrics.pi_closed_loop, feedforward flag); elevation-axis "
             "values are given as *_el. The one-tick feedforward impulse excites the lightly "
             "damped 2.1 Hz structural mode of the plant model (rate transfer-function "
             "resonance peak ~12), hence the large feedforward overshoot and the long ringing "
             "that dominates settling_time_s_pi_ff. bandwidth_hz_pi_ff is the metric's literal "
             "Ch. 6.1 reading, the first frequency 3 dB below the low-frequency level: with "
             "feedforward |T| rises instead (+2.9 dB at 1 Hz, +5.4 at 1.4 Hz, +26 at the "
             "2.28-Hz peak) and first drops 3 dB below at 2.78 Hz. NOT reproduced: the book's "
             "1.4 Hz (2x); the book's plant has less resonance in this loop, and no reading of "
             "this |T| (peak, -3 dB from the peak) gives 1.4 Hz.")
    series = {"encoder_pi_deg": _series(t, res[False]["encoder"]),
              "encoder_pi_ff_deg": _series(t, res[True]["encoder"])}
    kinds = {"settling_time_s_pi": "tuned", "bandwidth_hz_pi": "tuned"}
    return {"kinds": kinds, "metrics": metrics, "book": book, "notes": notes, "series": series}


#: PI gains "as in service" (params/dsn34m.yaml): Fig. 7.7 low-gain kp, ki below eq 7.10.
SERVICE_PI = dict(kp=0.6, ki=0.06, kaw=2.0, feedforward=True, antiwindup=True, cpp=True,
                  cpp_ko=0.88, cpp_kv=5.0, cpp_beta=20.0, cpp_accel_fraction=0.9,
                  rate_limit_deg_s=0.8, accel_limit_deg_s2=0.4)


def fig11_6_cpp_large_step() -> dict:
    """Fig. 11.6: 10-deg step through the CPP (eq 11.1-11.7), 34-m closed loop in service."""
    amp, t0, T = 10.0, 1.0, 50.0
    r = simulate(Step(t0, az_amplitude_deg=amp), T, PlantConfig(), dict(SERVICE_PI))
    t = r["t"]
    rp, rp_rate = r["preprocessed"], r["preprocessed_rate"]
    rp_acc = _accel(rp_rate)
    y = r["encoder"]
    ant_rate = r["rate"]
    ant_acc = _accel(ant_rate)
    metrics = {
        "overshoot_deg": overshoot_abs(rp, amp, initial=0.0),
        "max_rate_deg_s": float(np.max(np.abs(rp_rate))),
        "max_accel_deg_s2": float(np.max(np.abs(rp_acc))),
        "cpp_settling_time_s": settling_time_s(t, rp, amp, initial=0.0, t0=t0),
        "antenna_overshoot_deg": overshoot_abs(y, amp, initial=0.0),
        "antenna_max_rate_deg_s": float(np.max(np.abs(ant_rate))),
        "antenna_max_accel_deg_s2": float(np.max(np.abs(ant_acc))),
        "antenna_settling_time_s": settling_time_s(t, y, amp, initial=0.0, t0=t0),
        "final_cpp_error_deg": float(amp - rp[-1]),
        "step_deg": amp,
    }
    book = {"overshoot_deg": 0.0, "max_rate_deg_s": 0.8, "max_accel_deg_s2": 0.36}
    notes = ("34-m AZIMUTH axis with limits ON (0.8 deg/s, 0.4 deg/s^2, Fig. 3.7), CPP ko = 0.88, "
             "kv = 5, beta = 20, CPP accel limit 0.9*0.4 = 0.36 deg/s^2, CPP rate limit 0.8 deg/s; "
             "PI as in service (kp 0.6, ki 0.06, feedforward of the CPP rate, anti-windup kaw 2). "
             "Step at t = 1 s. Rate/accel of the preprocessed command are its CPP integrator "
             "input u (eq 11.1) and its backward difference; antenna rate from the plant encoder "
             "rate, antenna accel its backward difference at the servo rate.")
    series = {"preprocessed_deg": _series(t, rp), "preprocessed_rate_deg_s": _series(t, rp_rate),
              "preprocessed_accel_deg_s2": _series(t, rp_acc), "encoder_deg": _series(t, y),
              "antenna_rate_deg_s": _series(t, ant_rate)}
    kinds = {"max_rate_deg_s": "limit", "max_accel_deg_s2": "limit"}
    return {"kinds": kinds, "metrics": metrics, "book": book, "notes": notes, "series": series}


def fig11_8_cpp_small_step() -> dict:
    """Fig. 11.8: 0.01-deg step with CPP, 34-m closed loop (PI + feedforward as in service)."""
    amp, t0, T = 0.01, 1.0, 20.0
    r = simulate(Step(t0, az_amplitude_deg=amp), T, PlantConfig(), dict(SERVICE_PI))
    t = r["t"]
    rp, y = r["preprocessed"], r["encoder"]
    ant_rate = r["rate"]
    ost = overshoot_pct(y, amp, initial=0.0)
    metrics = {
        "cpp_settling_time_s": settling_time_s(t, rp, amp, initial=0.0, t0=t0),
        "antenna_settling_time_s": settling_time_s(t, y, amp, initial=0.0, t0=t0),
        "antenna_overshoot_pct": ost,
        "antenna_overshoot_small": bool(ost < 100.0 * SMALL_OVERSHOOT_FRACTION),
        "cpp_overshoot_pct": overshoot_pct(rp, amp, initial=0.0),
        "antenna_max_rate_deg_s": float(np.max(np.abs(ant_rate))),
        "antenna_max_accel_deg_s2": float(np.max(np.abs(_accel(ant_rate)))),
        "max_tracking_error_mdeg": 1000.0 * float(np.max(np.abs(rp - y))),
        "step_deg": amp,
    }
    book = {"cpp_settling_time_s": 1.0, "antenna_settling_time_s": 1.25,
            "antenna_overshoot_small": True}
    notes = ("34-m AZIMUTH axis, limits ON, CPP (ko 0.88, kv 5, beta 20, accel 0.36 deg/s^2) + "
             "PI as in service: kp 0.6, ki 0.06, feedforward of the CPP output rate, anti-windup "
             "kaw 2. Step 0.01 deg at t = 1 s. Book: CPP settles in 'less than 1 s' "
             "(cpp_settling_time_s is an upper bound 1.0 s), the antenna follows closely, "
             "settling read from Fig. 11.8 as ~1-1.5 s (1.25 s, +-30 %), 'very little "
             "overshoot' (antenna_overshoot_small: < 10 % of the step). FINDING: the CPP output "
             "is fast and clean (no overshoot), and the antenna follows it within ~0.3 s, but "
             "the encoder then rings at ~2.3 Hz with +-20 % of the step, decaying slowly; this "
             "ringing (the lightly damped drive/first-mode resonance of the plant model, rate "
             "transfer-function peak ~12 at 2.3-2.6 Hz, 2 % modal damping) sets the antenna "
             "settling time and overshoot. Without feedforward (and ki = 0) the same loop "
             "settles in ~6 s without overshoot.")
    series = {"command_deg": _series(t, r["command"]), "preprocessed_deg": _series(t, rp),
              "encoder_deg": _series(t, y), "antenna_rate_deg_s": _series(t, ant_rate),
              "antenna_accel_deg_s2": _series(t, _accel(ant_rate))}
    return {"metrics": metrics, "book": book, "notes": notes, "series": series}


#: PI gains of the anti-windup scenario (Fig. 11.12), see its notes.
FIG11_12_PI = dict(kp=0.6, ki=0.09, kaw=2.0, feedforward=False, cpp=False,
                   rate_limit_deg_s=0.8, accel_limit_deg_s2=0.4)


def fig11_12_anti_windup() -> dict:
    """Fig. 11.12 / eq 11.8: 10-deg offset without CPP, limits on, with and without anti-windup."""
    amp, t0, T = 10.0, 1.0, 120.0
    res = {}
    for aw in (False, True):
        res[aw] = simulate(Step(t0, az_amplitude_deg=amp), T, PlantConfig(),
                           dict(FIG11_12_PI, antiwindup=aw))
    t = res[True]["t"]
    out = {}
    for aw, tag in ((False, "without_aw"), (True, "with_aw")):
        y = res[aw]["encoder"]
        ts = settling_time_s(t, y, amp, initial=0.0, t0=t0)
        tail = _window_peak(t, y - amp, T - 10.0, T)
        out[f"overshoot_deg_{tag}"] = overshoot_abs(y, amp, initial=0.0)
        out[f"settling_time_s_{tag}"] = ts
        out[f"tail_peak_error_deg_{tag}"] = tail
        out[f"settled_{tag}"] = bool(math.isfinite(ts) and tail < NO_OVERSHOOT_FRACTION * amp)
    metrics = dict(out)
    metrics["kp"] = FIG11_12_PI["kp"]
    metrics["ki"] = FIG11_12_PI["ki"]
    metrics["kaw"] = FIG11_12_PI["kaw"]
    metrics["step_deg"] = amp
    book = {"settled_with_aw": True, "settled_without_aw": False}
    notes = ("34-m AZIMUTH axis, 10-deg offset at t = 1 s WITHOUT CPP, rate/accel limits ON in "
             "controller (Fig. 3.7 limiter, 0.8 deg/s, 0.4 deg/s^2) and plant; PI kp 0.6, "
             "ki 0.09 = 0.25 kp^2 (eq 7.10 limit, a real integral so the windup is visible), no "
             "feedforward; anti-windup eq 11.8 with kaw = 2 vs plain integrator. 'settled' = "
             "finite 3 % settling time within the 120-s run and |error| < 1 % of the offset in "
             "the last 10 s. Book: without AW unstable (large oscillation), with AW stable with "
             "minimal overshoot (test: overshoot_deg_with_aw < 10 % of the offset and far below "
             "the no-AW overshoot). FINDING: with this plant and PI gains within eq 7.10 the "
             "no-AW response overshoots by ~70 % of the offset and oscillates, but the "
             "oscillation decays (settles in ~33 s), i.e. it is not unstable as in the book; "
             "a sweep kp 0.6-1.2, ki 0.15-0.25 kp^2 gave the same (overshoot 50-90 %, "
             "settling 33-94 s, no sustained limit cycle).")
    series = {"encoder_without_aw_deg": _series(t, res[False]["encoder"]),
              "encoder_with_aw_deg": _series(t, res[True]["encoder"]),
              "integral_without_aw": _series(t, res[False]["integral"]),
              "integral_with_aw": _series(t, res[True]["integral"])}
    return {"metrics": metrics, "book": book, "notes": notes, "series": series}


FIG7_5_KP = [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
#: ki / kp of the Fig. 7.5 grid; the book's range is 0.2-0.9 kp, but 0.9 kp exceeds eq 7.10's
#: 0.25 kp^2 on the whole kp grid (kp < 3.6), as 0.8 kp does below 3.2 (audit helper-167)
FIG7_5_KI_RATIOS = [0.2, 0.4, 0.6, 0.8]


def fig7_5_rigid_pi() -> dict:
    """Fig. 7.5a,b: settling time and bandwidth of the rigid antenna (eq 2.3) with PI (eq 7.1)."""
    amp, T = 0.02, 30.0
    cfg = _linear_plant("rigid")
    model = _plant_model(cfg, "az")
    ts_grid: list[list[float]] = []
    bw_grid: list[list[float]] = []
    guard_off: list[list[float]] = []
    series = {}
    for ratio in FIG7_5_KI_RATIOS:
        ts_row, bw_row = [], []
        for kp in FIG7_5_KP:
            ki = ratio * kp
            guard = ki <= 0.25 * kp ** 2
            if not guard:
                guard_off.append([kp, round(ki, 9)])
            r = simulate(Step(0.0, az_amplitude_deg=amp), T, cfg,
                         _linear_pi(kp, ki, ki_guard=guard))
            ts_row.append(settling_time_s(r["t"], r["encoder"], amp, initial=0.0, t0=0.0))
            bw_row.append(bandwidth_hz(pi_closed_loop(model, kp, ki, SERVO_DT_S)))
            if kp in (0.5, 3.0):
                series[f"encoder_kp{kp:g}_ki{ratio:g}kp_deg"] = _series(r["t"], r["encoder"])
        ts_grid.append(ts_row)
        bw_grid.append(bw_row)
    ts_arr = np.array(ts_grid)
    bw_arr = np.array(bw_grid)
    metrics = {
        "kp_values": list(FIG7_5_KP),
        "ki_ratios": list(FIG7_5_KI_RATIOS),
        "settling_time_s": [[_f(v) for v in row] for row in ts_grid],
        "bandwidth_hz": [[_f(v) for v in row] for row in bw_grid],
        "settling_decreases_with_kp": bool(np.all(np.diff(ts_arr, axis=1) < 0)),
        "bandwidth_increases_with_kp": bool(np.all(np.diff(bw_arr, axis=1) > 0)),
        "settling_decreases_with_ki": bool(np.all(np.diff(ts_arr, axis=0) < 0)),
        # extremes of the grid compared with the book: slowest = smallest kp, fastest = largest
        "settling_time_s_max_kp0_5": _f(np.max(ts_arr[:, 0])),
        "settling_time_s_min_kp3": _f(np.min(ts_arr[:, -1])),
        "bandwidth_hz_min_kp0_5": _f(np.min(bw_arr[:, 0])),
        "bandwidth_hz_max_kp3": _f(np.max(bw_arr[:, -1])),
        "ki_guard_off_for": guard_off,
    }
    book = {"settling_decreases_with_kp": True, "bandwidth_increases_with_kp": True,
            "settling_decreases_with_ki": True,             # "and also decreases with ki"
            "settling_time_s_max_kp0_5": 12.0, "settling_time_s_min_kp3": 3.0,
            "bandwidth_hz_min_kp0_5": 0.1, "bandwidth_hz_max_kp3": 0.6}
    notes = ("Rigid antenna (plant model 'rigid', J = 1, ko = 20, eq 2.3), discrete PI at "
             "dt = 0.02 s, limits OFF (linear analysis), 20-mdeg step. Grid [ki_ratio][kp]; "
             "ki = ratio*kp exceeds the eq 7.10 limit 0.25 kp^2 for the pairs listed in "
             "ki_guard_off_for, which were run with ki_guard=False (ki_guard=True otherwise). "
             "Settling time simulated (3 % band), bandwidth from the discrete closed loop "
             "(metrics.pi_closed_loop). Book values are rough readings of the grid extremes: "
             "slowest settling ~12 s (kp 0.5; Fig. 7.5a, and the 3-12 s settling axis of "
             "Fig. 7.6), fastest ~3 s (kp 3; Fig. 7.6 axis starts at 3 s, Fig. 7.5a's lowest "
             "curve reads ~2-3 s), bandwidth ~0.1 Hz (kp 0.5) to ~0.6 Hz (kp 3, Fig. 7.5b). The "
             "book also says settling decreases with ki: settling_decreases_with_ki reports "
             "whether that holds on this grid (for ki > 0.25 kp^2 the loop is oscillatory and "
             "the 3 % settling time can grow again with ki). The book's ki range is "
             "0.2-0.9 kp; the grid stops at 0.8 kp because ki = 0.9 kp is above eq 7.10's "
             "0.25 kp^2 for every kp below 3.6, i.e. the whole grid (0.8 kp already is below "
             "kp 3.2): a 0.9 kp row would add only more guard-off, oscillatory pairs (audit "
             "helper-167).")
    return {"metrics": metrics, "book": book, "notes": notes, "series": series}


# --------------------------------------------------------------------------------------------
# registry
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Scenario:
    """A named batch scenario; ``run()`` returns the result dict described in the module doc."""

    name: str
    description: str
    func: Callable[[], dict]
    #: the x quantity of series that are not against time, s: ``(name prefix, x label, x scale
    #: 'linear' / 'log')``, the first prefix a series' name starts with (``scenario run
    #: --plot`` draws each x quantity on an axis of its own)
    series_x: tuple = ()

    def x_of(self, series_name: str) -> tuple[str, str]:
        """``(x label, x scale)`` of the series ``series_name`` (:attr:`series_x`)."""
        for prefix, label, scale in self.series_x:
            if series_name.startswith(prefix):
                return label, scale
        return "time, s", "linear"

    def run(self) -> dict:
        r = self.func()
        unknown = set(r.get("kinds", {}).values()) - set(KINDS)
        if unknown:
            raise ValueError(f"{self.name}: unknown kinds {sorted(unknown)} "
                             f"(valid: {list(KINDS)})")
        return {"scenario": self.name, "metrics": _plain(r["metrics"]), "book": _plain(r["book"]),
                "kinds": dict(r.get("kinds", {})), "notes": str(r["notes"]),
                "series": r["series"]}


def _plain(x):
    """Convert numpy scalars / containers to plain Python (JSON-serializable)."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x)
    return x


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("fig7_7_pi_flexible",
             "Fig. 7.7: 34-m AZ, PI with ki = 0, 20-mdeg step; kp 0.6 settles, kp 1.6 unstable",
             fig7_7_pi_flexible),
    Scenario("fig7_10_feedforward",
             "Fig. 7.10/7.11: 34-m AZ PI step and bandwidth with and without feedforward",
             fig7_10_feedforward),
    Scenario("fig11_6_cpp_large_step",
             "Fig. 11.6: 10-deg step through the command preprocessor (rate/accel limited)",
             fig11_6_cpp_large_step),
    Scenario("fig11_8_cpp_small_step",
             "Fig. 11.8: 0.01-deg step, 34-m AZ closed loop with CPP and PI + feedforward",
             fig11_8_cpp_small_step),
    Scenario("fig11_12_anti_windup",
             "Fig. 11.12: 34-m AZ 10-deg offset, limits on, no CPP, with/without anti-windup",
             fig11_12_anti_windup),
    Scenario("fig7_5_rigid_pi",
             "Fig. 7.5: rigid antenna PI settling time and bandwidth vs kp and ki",
             fig7_5_rigid_pi),
)}


def list_scenarios() -> list[str]:
    """Names of the registered scenarios."""
    return list(SCENARIOS)


def run_in(registry: dict[str, Scenario], name: str) -> dict:
    """Run scenario ``name`` of ``registry``; KeyError (listing the valid names) if unknown."""
    try:
        sc = registry[name]
    except (KeyError, TypeError):
        raise KeyError(f"unknown scenario {name!r} (valid: {', '.join(registry)})") from None
    return sc.run()


def run_scenario(name: str) -> dict:
    """Run the scenario ``name`` of this module; KeyError if unknown."""
    return run_in(SCENARIOS, name)
