"""Batch scenario of Ch. 3 (white-noise test and identification, Fig. 3.4, 3.5 and 3.8).

``fig3_8_identification``: a simulated open-loop white-noise test (Fig. 3.2) of the 34-m EL
velocity loop in 12 km/h wind gusts, identified with :func:`core.ident.identify` (spectral
estimate eq 3.1-3.5, OKID/ERA of order <= 40 eq 3.13 -- cut where the Hankel singular values
reach the noise floor; in this wind none does and the order is 40, as before audit helper-80
M3 --, balanced truncation to <= 14 states Ch. 4.4),
then used as the design model of an LQG (Fig. 8.17b weights) that runs on the *true* plant in
16 km/h gusts, compared with the same LQG designed on the true (analytic) model.

Shorter test than the book: 300 s at 30 Hz = 9,000 samples (the book records 20,000-40,000),
which keeps the scenario at a few seconds; the identification of this simulated plant is
already accurate at that length (the coherence stays > 0.8 over 0.06-6 Hz).
"""

from __future__ import annotations

import math

import numpy as np

from . import ident
from .lqg import BOOK_FIG8_17_WEIGHTS, LQGAxisController
from .model_prep import SERVO_DT_S, design_model_34m
from .plant import PlantConfig
from .scenarios import Scenario
from .scenarios_control import simulate_axis, wind_torque_series
from .wind import kmh_to_m_s

__all__ = ["SCENARIOS", "fig3_8_identification", "TEST_DURATION_S", "LQG_WIND_KMH"]

TEST_DURATION_S = 300.0
TEST_WIND_KMH = 12.0
LQG_WIND_KMH = 16.0
LQG_SIM_S = 120.0
_MAX_SERIES = 400


def _thin(f, *ys):
    k = max(1, int(math.ceil(len(f) / _MAX_SERIES)))
    return [[float(v) for v in np.asarray(y)[::k]] for y in (f, *ys)]


def lqg_wind_rms(design_model, axis: str = "el", wind_kmh: float = LQG_WIND_KMH,
                 duration_s: float = LQG_SIM_S, seed: int = 3) -> float:
    """RMS servo error [mdeg] of an LQG (Fig. 8.17b weights) designed on ``design_model``,
    running on the true linear plant axis in model-2 wind gusts of ``wind_kmh``."""
    ctl = LQGAxisController(SERVO_DT_S, design_model, **BOOK_FIG8_17_WEIGHTS,
                            rate_limit_deg_s=math.inf, accel_limit_deg_s2=math.inf)
    n = int(round(duration_s / SERVO_DT_S))
    tq, _ = wind_torque_series(axis, n, kmh_to_m_s(wind_kmh), seed=seed)
    r = simulate_axis(ctl, duration_s, axis, torque_series=tq,
                      plant_config=PlantConfig(limits_enabled=False))
    e = r["e"][int(10.0 / SERVO_DT_S):]           # skip the first 10 s
    return 1000.0 * float(np.sqrt(np.mean(e ** 2)))


def fig3_8_identification() -> dict:
    """Fig. 3.4/3.5/3.8: identify the 34-m EL loop in 12 km/h wind; LQG on it in 16 km/h."""
    rec = ident.white_noise_test("el", TEST_DURATION_S, wind_kmh=TEST_WIND_KMH, seed=0,
                                 wind_seed=1)
    res = ident.identify(rec, order=40, reduce=14, axis="el")
    est = res.estimate
    true_c = ident.true_axis_model("el")
    dt_rec = 1.0 / rec.rate_hz
    band = (est.f_hz >= 0.06) & (est.f_hz <= 6.0)
    mask = est.band(0.06, 6.0, 0.8)
    G_id = ident.discrete_frf(res.reduced, est.f_hz, dt_rec)
    G_true = ident.discrete_frf(true_c, est.f_hz, dt_rec)
    err_true = float(np.max(np.abs(20 * np.log10(np.abs(G_id[band]) / np.abs(G_true[band])))))
    true_modes = ident.flexible_modes(true_c)
    id_modes = ident.flexible_modes(res.reduced)
    freq_err = max(min(abs(fi - ft) / ft for fi, _ in id_modes) for ft, _ in true_modes)
    rms_id = lqg_wind_rms(res.design_model)
    rms_true = lqg_wind_rms(design_model_34m("el"))
    m = res.metrics
    metrics = {
        "tf_error_db_max": m["tf_error_db_max"],
        "tf_error_db_max_vs_true": err_true,
        "coherence_mean": m["coherence_mean"],
        "coherent_fraction": m["coherent_fraction"],
        "mode_freq_error_max_pct": 100.0 * freq_err,
        "fundamental_hz": m["fundamental_hz"],
        "eq3_14_hz": m["eq3_14"]["eq3_14_hz"],
        "n_states_identified": m["n_states_identified"],
        "era_order": m["era_order"],
        "fit_error_db_max": m["fit_error_db_max"],
        "n_warnings": len(m["warnings"]),
        # of them the truncation's slow real pole put after the flexible modes (audit
        # helper-135, M2): the warning this record is expected to give (review helper-143)
        "n_warnings_slow_real_pole": sum(w.startswith("the reduced model has a real pole")
                                         and "after the flexible modes" in w
                                         for w in m["warnings"]),
        "n_states_design_model": res.design_model.nstates,
        # the block q_f[0] (Fig. 8.17b) weights: the fundamental (audit helper-135, M2)
        "design_model_first_mode_hz": res.design_model.mode_freqs_hz[0],
        "lqg_rms_identified_mdeg": rms_id,
        "lqg_rms_true_mdeg": rms_true,
        "lqg_rms_ratio_identified_vs_true": rms_id / rms_true,
        "test_samples": len(rec.t),
    }
    book = {
        "coherence_above_0_8_band_hz": [0.06, 6.0],
        "identified_order": 40,
        "reduced_order_max": 14,
        "eq3_14_34m_hz": 20.0 * 34.0 ** -0.7,
    }
    f, gd, gi, gt, coh = _thin(est.f_hz[1:], np.abs(est.G_velocity[1:]),
                               np.abs(G_id[1:] * (np.exp(2j * np.pi * est.f_hz[1:] * dt_rec) - 1)
                                      / dt_rec),
                               np.abs(G_true[1:] * (np.exp(2j * np.pi * est.f_hz[1:] * dt_rec)
                                                    - 1) / dt_rec),
                               est.coherence[1:])
    series = {"f_hz": f, "mag_data": gd, "mag_identified": gi, "mag_true": gt,
              "coherence": coh}
    notes = (f"Open-loop white-noise test (Fig. 3.2), 34-m EL, {TEST_WIND_KMH} km/h model-2 "
             f"gusts, {len(rec.t)} samples at {rec.rate_hz} Hz ({TEST_DURATION_S} s; the book "
             "uses 20,000-40,000 samples -- shortened to keep the scenario fast). Velocity FRF "
             f"from the differentiated encoder (eq 3.1-3.5, Welch). OKID/ERA order "
             f"{m['era_order']} (<= 40, Hankel singular values above 1e-8 of the largest; "
             "eq 3.13), "
             f"balanced truncation to {m['n_states_reduced']} states, design model "
             f"{res.design_model.nstates} states at 0.02 s. tf_error_db_max: reduced model vs "
             "data where coherence > 0.8 in 0.06-6 Hz (Fig. 3.8); its size is dominated by the "
             "Hann-window smoothing of the data estimate at the lightly damped resonances "
             "(the noise-free test gives ~1.6 dB); fit_error_db_max: the model's response to the "
             "recorded input estimated like the data, against the data (the window in both; "
             "warned above 3 dB). LQG (Fig. 8.17b weights, no limits) on the "
             f"true plant in {LQG_WIND_KMH} km/h gusts, RMS after 10 s of {LQG_SIM_S} s. "
             "Series magnitudes are of the velocity loop (rate command -> rate).")
    return {"metrics": metrics, "book": book, "notes": notes, "series": series}


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("fig3_8_identification",
             "Fig. 3.4-3.8: white-noise test of the 34-m EL loop in 12 km/h wind, OKID/ERA "
             "order <= 40, reduced to <= 14 states, LQG on it vs on the true model in 16 km/h "
             "wind",
             fig3_8_identification),
)}
