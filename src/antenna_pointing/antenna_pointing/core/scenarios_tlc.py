"""Batch scenarios of Ch. 13 (track-level compensation): axis tilt and Table 13.1.

* ``sec13_3_axis_tilt``: a simulated constant-rate slew (0.05 deg/s, Ch. 13.2) over the
  simulated track with an azimuth-axis tilt ``a = 4.2 mdeg``, ``phi = 274.5 deg``; the tilt is
  recovered by the least squares of eq 13.1-13.9 (:func:`core.tlc.build_table`).
* ``table13_1_tlc_on_off``: the table built from that slew, then the Fig. 13.12 track
  (elevation 40 -> 80 -> 40 deg while azimuth goes 140 -> 280 deg) through the closed loop
  (core plant :class:`VelocityLoopPlant` + :class:`PositionController` as in service, track
  effect :meth:`TrackModel.apply_to_sample`), with the table off and on.  The true beam
  error is computed against the command; peak-to-peak values below 72 deg elevation as in
  Ch. 13.6 (Table 13.1).

Both return ``{"metrics", "book", "notes", "series"}`` (see :mod:`core.scenarios`).
"""

from __future__ import annotations

import math

import numpy as np

from .controller import PositionController
from .plant import PlantConfig, VelocityLoopPlant
from .scenarios import SERVICE_PI, SERVO_DT_S, Scenario, _series
from .tlc import TlcTable, build_table
from .track import (K_MDEG_PER_MM, SHIM_MM, SHIM_TILT_MDEG, TrackConfig, TrackModel,
                    TrackProfile, pointing_error_mdeg)
from .trajectory import TrajectorySample
from .wrap import clamped_cos_el

__all__ = ["SCENARIOS", "TLC_TRACK_SEED", "Fig13_12Track", "simulate_track_pass",
           "slew_table"]

#: Seed of the simulated track used by the Ch. 13 scenarios (see the table13_1 notes).
TLC_TRACK_SEED = 3
#: Inclinometer noise (1 sigma; Fig. 13.5 raw data scatter ~+-10 mdeg about the smoothed curve)
#: and rate of the simulated slew (the book gives neither number).
SLEW_NOISE_MDEG = 4.0
SLEW_SAMPLE_RATE_HZ = 10.0
SLEW_RATE_DEG_S = 0.05
#: Elevation below which Ch. 13.6 states its TLC-on statistics.
EL_LIMIT_DEG = 72.0


def _track(seed: int = TLC_TRACK_SEED, noise: float = SLEW_NOISE_MDEG) -> TrackModel:
    return TrackModel(TrackConfig(track_seed=seed, axis_tilt_mdeg=4.2, axis_tilt_phase_deg=274.5,
                                  inclinometer_noise_mdeg=noise, noise_seed=seed + 1000))


def slew_table(track: TrackModel, az0_deg: float = 0.0):
    """Simulated 0.05 deg/s slew of one revolution -> :class:`core.tlc.TableBuild`."""
    rec = track.simulate_slew(rate_deg_s=SLEW_RATE_DEG_S, sample_rate_hz=SLEW_SAMPLE_RATE_HZ,
                              az0_deg=az0_deg)
    return build_table(rec["az_deg"], rec["x_mdeg"], rec["y_mdeg"], source="simulated slew")


class Fig13_12Track:
    """Fig. 13.12 trajectory: azimuth 140 -> 280 deg at a constant rate, elevation
    ``40 + 40 sin(pi u)``, ``u = (az - 140)/140`` (above 72 deg for az ~ 181-239 deg, i.e. the
    "AZ < 240 deg" high-elevation part of Ch. 13.6).  The real pass takes
    hours; the rate here (default 0.2 deg/s) keeps the batch fast -- the track errors are
    static in azimuth, and the servo lag at 0.2 deg/s with PI + feedforward is small."""

    AZ0, AZ1, EL0, EL_AMP = 140.0, 280.0, 40.0, 40.0

    def __init__(self, rate_deg_s: float = 0.2, preroll_s: float = 30.0):
        self.rate = rate_deg_s
        self.t0 = preroll_s                      # time at which the azimuth passes 140 deg
        self.duration_s = preroll_s + (self.AZ1 - self.AZ0) / rate_deg_s

    def sample(self, t_s: float) -> TrajectorySample:
        """Moving from t = 0 (azimuth ``140 - rate * preroll`` deg, the formula continued below
        u = 0) so the start-up transient is over when the evaluated part begins."""
        az = self.AZ0 + self.rate * (t_s - self.t0)
        w = math.pi / (self.AZ1 - self.AZ0)
        u = (az - self.AZ0) / (self.AZ1 - self.AZ0)
        el = self.EL0 + self.EL_AMP * math.sin(math.pi * u)
        el_rate = self.EL_AMP * math.cos(math.pi * u) * w * self.rate
        return TrajectorySample(az, el, self.rate, el_rate)


def simulate_track_pass(track: TrackModel, table: TlcTable | None, profile=None,
                        plant_config: PlantConfig | None = None,
                        controller: dict | None = None, dt_s: float = SERVO_DT_S) -> dict:
    """Closed loop over ``profile`` with the track effect and optionally the TLC table on.

    As the nodes: the plant sample gets the track effect (encoder az += Z, beam += X and
    -Y sin EL); the controller sees the encoder; with a table the correction computed from the
    last encoder sample (``TlcTable.correction_mdeg``, as ``tlc_lookup``) is added to the command
    as the position controller does (az += xel/cos(el), el += el offset).  Returns arrays
    ``t``, ``cmd_az``, ``cmd_el``, ``beam_az``, ``beam_el``, ``enc_az``, ``err_el``, ``err_xel``
    (true beam error re the uncorrected command, mdeg).
    """
    profile = profile or Fig13_12Track()
    ctl_kw = dict(SERVICE_PI) if controller is None else dict(controller)
    c0 = profile.sample(0.0)
    # Fig. 13.12's track runs AZ 140 -> 280 deg, past the 271-deg final limit switch of the
    # plant's default cable wrap (AZ +-270): the switches are off here (no wrap modelled)
    plant = VelocityLoopPlant(plant_config or PlantConfig(final_limits_enabled=False),
                              az_deg=c0.az_deg, el_deg=c0.el_deg)
    s = track.apply_to_sample(plant.step(0.0, 0.0, 0.0))
    ctl = PositionController(dt_s, az0_deg=s.az_deg, el0_deg=s.el_deg, **ctl_kw)
    n = int(round(profile.duration_s / dt_s))
    out = {k: np.empty(n) for k in ("t", "cmd_az", "cmd_el", "beam_az", "beam_el", "enc_az")}
    for k in range(n):
        t = k * dt_s
        c = profile.sample(t)
        r_az, r_el = c.az_deg, c.el_deg
        if table is not None:
            d_el, d_xel = table.correction_mdeg(s.az_deg, s.el_deg)
            r_az += 1e-3 * float(d_xel) / clamped_cos_el(r_el)
            r_el += 1e-3 * float(d_el)
        out["t"][k] = t
        out["cmd_az"][k], out["cmd_el"][k] = c.az_deg, c.el_deg
        out["beam_az"][k], out["beam_el"][k] = s.beam_az_deg, s.beam_el_deg
        out["enc_az"][k] = s.az_deg
        u_az, u_el, _ = ctl.step(r_az, r_el, c.az_rate_deg_s, c.el_rate_deg_s, s.az_deg, s.el_deg)
        s = track.apply_to_sample(plant.step(u_az, u_el, dt_s))
    out["err_el"], out["err_xel"] = pointing_error_mdeg(out["beam_az"], out["beam_el"],
                                                        out["cmd_az"], out["cmd_el"])
    return out


# --------------------------------------------------------------------------------------------
# scenarios
# --------------------------------------------------------------------------------------------

def sec13_3_axis_tilt() -> dict:
    """Ch. 13.3: azimuth-axis tilt a = 4.2 mdeg, phi = 274.5 deg recovered from a slew record."""
    track = _track()
    b = slew_table(track)
    # shim check (Ch. 13.2): 2.5 mm under the front-left wheel of a flat track, inclinometer 3
    az = np.arange(7200) * 0.05
    shim = TrackProfile(az, np.where(np.abs(((az - 315.0) + 180) % 360 - 180) < 1.0, SHIM_MM,
                                     0.0), source="shim")
    shim_model = TrackModel(TrackConfig(axis_tilt_mdeg=0.0, inclinometer_noise_mdeg=0.0),
                            profile=shim)
    sx, _ = shim_model.inclinometers(0.0, noise=False)
    grid = np.arange(0.0, 360.0, 0.25)
    X, Y, Z = track.rotations(grid)
    tX, tY, tZ = b.table.rotations(grid)
    dphi = (b.tilt.phase_deg - 274.5 + 180.0) % 360.0 - 180.0
    metrics = {
        "tilt_amplitude_mdeg": b.tilt.amplitude_mdeg,
        "tilt_phase_deg": b.tilt.phase_deg,
        "tilt_amplitude_error_mdeg": b.tilt.amplitude_mdeg - 4.2,
        "tilt_phase_error_deg": dphi,
        "track_pp_mm": track.profile.pp_mm,
        "shim_x_tilt_inclinometer3_mdeg": float(sx[2]),
        "shim_scaling_mdeg_per_mm": K_MDEG_PER_MM,
        "table_pp_x_mdeg": float(np.ptp(tX)), "table_pp_y_mdeg": float(np.ptp(tY)),
        "table_pp_z_mdeg": float(np.ptp(tZ)),
        "table_error_rms_x_mdeg": float(np.std(tX - X)),
        "table_error_rms_y_mdeg": float(np.std(tY - Y)),
        "table_error_rms_z_mdeg": float(np.std(tZ - Z)),
        "raw_noise_mdeg": SLEW_NOISE_MDEG,
        "slew_samples": int(len(np.arange(0.0, 360.0 / SLEW_RATE_DEG_S, 1 / SLEW_SAMPLE_RATE_HZ))),
    }
    # the tilt is the book's, put into the simulated inclinometers: recovering it checks the
    # estimator (eq 13.7, 13.9), it is not an agreement with a measurement.  (The track's
    # 1.2 mm p-p and the shim's 14.8 mdeg are inputs: reported, not compared.)
    book = {"tilt_amplitude_mdeg": 4.2, "tilt_phase_deg": 274.5}
    notes = (f"Simulated track (seed {TLC_TRACK_SEED}, 1.2 mm p-p, planar part removed) with an "
             "azimuth-axis tilt a = 4.2 mdeg, phi = 274.5 deg; one revolution at 0.05 deg/s "
             f"(Ch. 13.2), inclinometers at {SLEW_SAMPLE_RATE_HZ:g} Hz with "
             f"{SLEW_NOISE_MDEG:g} mdeg (1 sigma) white noise per channel. Samples binned on a "
             "0.05-deg grid, zero-phase Butterworth smoothing (filtfilt, 0.5 cycles/deg), then "
             "the least squares of eq 13.7 on inclinometer 1 and eq 13.9. The tilt and the track "
             "are separable because the track has no once-per-revolution component (that part "
             "of a real track IS an axis tilt). Table magnitudes over 360 deg (Fig. 13.8: X "
             "~+-5, Y ~+-10, Z ~+-10 mdeg) depend on the random track; Y includes the "
             "structural gain 3 calibrated to Fig. 13.8 (core.track.Y_STRUCTURAL_GAIN).")
    series = {"table_x_mdeg": {"t": list(map(float, grid[::4])), "y": list(map(float, tX[::4]))},
              "table_y_mdeg": {"t": list(map(float, grid[::4])), "y": list(map(float, tY[::4]))},
              "table_z_mdeg": {"t": list(map(float, grid[::4])), "y": list(map(float, tZ[::4]))},
              "incl1_x_smoothed_mdeg": {"t": list(map(float, b.grid_az_deg[::20])),
                                        "y": list(map(float, b.x_smoothed_mdeg[::20, 0]))},
              "incl1_x_detilted_mdeg": {"t": list(map(float, b.grid_az_deg[::20])),
                                        "y": list(map(float, b.x_detilted_mdeg[::20, 0]))}}
    kinds = {"tilt_amplitude_mdeg": "input", "tilt_phase_deg": "input"}
    return {"kinds": kinds, "metrics": metrics, "book": book, "notes": notes, "series": series}


def _pp(x) -> float:
    return float(np.ptp(x)) if len(x) else float("nan")


def table13_1_tlc_on_off() -> dict:
    """Table 13.1 / Fig. 13.12-13.13: pointing error along the Fig. 13.12 track, TLC off/on."""
    track = _track()
    b = slew_table(track)
    prof = Fig13_12Track()
    res = {on: simulate_track_pass(track, b.table if on else None, prof) for on in (False, True)}
    r = res[False]
    inside = r["cmd_az"] >= prof.AZ0
    low = inside & (r["cmd_el"] < EL_LIMIT_DEG)
    m = {}
    for on, tag in ((False, "off"), (True, "on")):
        e = res[on]
        m[f"pp_mdeg_el_{tag}"] = _pp(e["err_el"][low])
        m[f"pp_mdeg_xel_{tag}"] = _pp(e["err_xel"][low])
        m[f"pp_mdeg_el_{tag}_all_el"] = _pp(e["err_el"][inside])
        m[f"pp_mdeg_xel_{tag}_all_el"] = _pp(e["err_xel"][inside])
        m[f"std_mdeg_el_{tag}"] = float(np.std(e["err_el"][low]))
        m[f"std_mdeg_xel_{tag}"] = float(np.std(e["err_xel"][low]))
    m["reduction_el"] = m["pp_mdeg_el_off"] / m["pp_mdeg_el_on"]
    m["reduction_xel"] = m["pp_mdeg_xel_off"] / m["pp_mdeg_xel_on"]
    # predicted from the table (Fig. 13.13 dashed lines) and the Z part the servo removed
    az_phys = r["cmd_az"][low]
    pel, pxel = b.table.pointing_error_mdeg(az_phys, r["cmd_el"][low])
    _, _, z = track.rotations(az_phys)
    m["pp_mdeg_el_predicted"] = _pp(pel)
    m["pp_mdeg_xel_predicted"] = _pp(pxel)
    m["pp_mdeg_xel_z_part_removed_by_servo"] = _pp(z * np.cos(np.radians(r["cmd_el"][low])))
    m["pp_mdeg_encoder_az_minus_cmd"] = _pp(1e3 * (r["enc_az"][low] - r["cmd_az"][low]))
    m["track_seed"] = TLC_TRACK_SEED
    m["az_rate_deg_s"] = prof.rate
    book = {"pp_mdeg_el_off": 7.5, "pp_mdeg_el_on": 1.2, "pp_mdeg_xel_off": 20.4,
            "pp_mdeg_xel_on": 2.2, "reduction_el": 6.0, "reduction_xel": 10.0,
            "pp_mdeg_el_predicted": 7.0, "pp_mdeg_xel_predicted": 12.0}
    notes = (
        "Table built from the simulated 0.05 deg/s slew of sec13_3_axis_tilt (same track, "
        f"seed {TLC_TRACK_SEED}). Fig. 13.12 track: az 140 -> 280 deg at 0.2 deg/s (the real "
        "pass takes hours; errors are static in azimuth), el = 40 + 40 sin(pi u); closed loop = "
        "core VelocityLoopPlant (34-m, limits on) + PositionController as in service (PI kp 0.6, "
        "ki 0.06, feedforward, CPP, anti-windup). Track effect: encoder az += Z, beam el += X, "
        "beam xel += -Y sin(EL) (+ Z cos EL, removed by the az servo since the encoder sees it; "
        "pp_mdeg_xel_z_part_removed_by_servo is what Z alone would have caused). Error = true "
        "beam - command, pp over the part below 72 deg elevation (Ch. 13.6; *_all_el: whole "
        "track). Table on: correction -X in el and +Y sin(EL) in xel from the last encoder "
        "sample. Residual with the table on: table estimation error (inclinometer noise after "
        "smoothing, smoothing bias at the segment gaps), servo error, plant structural "
        "dynamics. Book 'on' values are RF measurements with 0.41/0.72 mdeg std (measurement "
        "noise included) -- the simulation has no RF measurement noise. Off-table magnitudes "
        "depend on the random track: seed 3 was chosen among seeds 0-7 as the one whose "
        "off-table errors on this trajectory are closest to Table 13.1 (the predicted "
        "rows, the table's prediction on the same track, and the reductions, off / on, "
        "follow from that choice: kind 'seed chosen'; other seeds give "
        "3-7 mdeg EL and 9-18 mdeg XEL below 72 deg, with Y_STRUCTURAL_GAIN 3); the book's "
        "20.4 mdeg XEL exceeds its own table prediction (12 mdeg, Fig. 13.13b) because of the "
        "high-elevation deterministic residual, which this model does not have.")
    t = r["t"]
    series = {"err_el_off_mdeg": _series(t, res[False]["err_el"]),
              "err_el_on_mdeg": _series(t, res[True]["err_el"]),
              "err_xel_off_mdeg": _series(t, res[False]["err_xel"]),
              "err_xel_on_mdeg": _series(t, res[True]["err_xel"]),
              "cmd_az_deg": _series(t, r["cmd_az"]), "cmd_el_deg": _series(t, r["cmd_el"])}
    # audit helper-167, F1: the table's prediction is the same seed-chosen track's (off ~
    # predicted below 72 deg in this model), and the reduction is off / on: both follow from
    # the seed choice and carry no information independent of it
    kinds = {k: "seed chosen" for k in ("pp_mdeg_el_off", "pp_mdeg_xel_off", "reduction_el",
                                          "reduction_xel", "pp_mdeg_el_predicted",
                                          "pp_mdeg_xel_predicted")}
    return {"kinds": kinds, "metrics": m, "book": book, "notes": notes, "series": series}


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("sec13_3_axis_tilt",
             "Ch. 13.3: azimuth-axis tilt (4.2 mdeg, 274.5 deg) from a simulated 0.05 deg/s slew",
             sec13_3_axis_tilt, series_x=(("", "azimuth, deg", "linear"),)),
    Scenario("table13_1_tlc_on_off",
             "Table 13.1 / Fig. 13.12: pointing error along the track with the TLC table off/on",
             table13_1_tlc_on_off),
)}
