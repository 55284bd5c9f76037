"""The lock-step servo loop in one process: the reference a lock-step ROS run must reproduce.

In lock-step mode (``lockstep:=true`` on every node) the six processes run the servo loop of
Fig. 3.7 tick by tick over DDS, each tick in a fixed order:

1. ``velocity_loop_plant`` publishes /clock and the encoder sample of tick k (stamp t_k);
2. ``trajectory_predict`` answers with the command ``profile.sample(t_k - t_0)``,
   ``wind_disturbance`` with the steady torque at the encoder position plus one gust step,
   ``rf_sensor`` / ``tlc_lookup`` with their corrections for t_k;
3. ``position_controller`` (once the command, and the awaited corrections, stamped t_k are in)
   answers the sample with one velocity command (:meth:`ControllerBank.step`);
4. the plant holds that command (and the wind of t_k) over one servo period
   (:meth:`VelocityLoopPlant.step`) and publishes tick k+1.

:func:`reference_run` steps the same core objects in the same order without ROS, so a lock-step
run of the nodes and this loop agree to numerical precision (the messages carry float64).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .wind import DISTURBANCE_KEYS

__all__ = ["wind_disturbance", "reference_run"]


def wind_disturbance(steady, gusts, az_deg: float, el_deg: float, steady_enabled: bool = True,
                     gusts_enabled: bool = True) -> dict:
    """One tick of the wind node: steady torques at (az, el) (Ch. 5.2) plus one step of the
    gust generator (Ch. 5.3; the noise stream runs even when gusts are disabled).

    Returns the plant's disturbance keys (model 1: the dish moments for the yaw angle of
    ``az_deg``) and ``dish_force_n``."""
    taz = tel = 0.0
    if steady_enabled:
        taz, tel = steady.torques(az_deg, el_deg)
    g = gusts.step(az_deg)
    keys = ("az_velocity_deg_s", "el_velocity_deg_s", "az_dish_moment_nm", "el_dish_moment_nm",
            "dish_force_n")
    out = dict.fromkeys(keys, 0.0)
    if gusts_enabled:
        taz += g["az_torque_nm"]
        tel += g["el_torque_nm"]
        out = {k: float(g[k]) for k in keys}
    out["az_torque_nm"], out["el_torque_nm"] = float(taz), float(tel)
    return out


def reference_run(n_ticks: int, dt_s: float, plant, bank, profile,
                  soft_limits: tuple[float, float, float, float] = (-270.0, 270.0, 0.0, 90.0),
                  wind: Callable[[float, float], dict] | None = None) -> dict[str, np.ndarray]:
    """The lock-step loop of the nodes for ``n_ticks`` servo ticks.

    ``plant``: :class:`~antenna_pointing.core.plant.VelocityLoopPlant` at its initial position;
    ``bank``: :class:`~antenna_pointing.core.switching.ControllerBank`; ``profile``: a
    :mod:`~antenna_pointing.core.trajectory` profile (time 0 at tick 0); ``soft_limits``:
    (az_min, az_max, el_min, el_max) deg of the controller (a clamped command has zero rate);
    ``wind(az_deg, el_deg) -> disturbance dict`` (e.g. :func:`wind_disturbance`) or None.

    Returns per tick k: ``t_s`` (k dt), ``servo_error_{az,el}_mdeg`` (1000 (r - y), as on
    /servo_state), ``velocity_command_{az,el}_deg_s`` and ``encoder_{az,el}_deg``.
    """
    az_min, az_max, el_min, el_max = soft_limits
    keys = ("t_s", "servo_error_az_mdeg", "servo_error_el_mdeg", "velocity_command_az_deg_s",
            "velocity_command_el_deg_s", "encoder_az_deg", "encoder_el_deg")
    rec = {k: np.empty(n_ticks) for k in keys}
    s = plant.step(0.0, 0.0, 0.0)           # tick 0: the antenna at rest
    # as position_controller starts: at the encoder; not from its rate (start_moving), since
    # the plant's tick 0 says braking (no command yet), and the drives that brake follow a
    # zero command (a rate of 3e-10 deg/s there moved this loop off the nodes' by 4e-8 mdeg)
    bank.reset(s.az_deg, s.el_deg)
    for k in range(n_ticks):
        c = profile.sample(k * dt_s)
        r_az = min(max(c.az_deg, az_min), az_max)
        r_el = min(max(c.el_deg, el_min), el_max)
        v_az = c.az_rate_deg_s if r_az == c.az_deg else 0.0
        v_el = c.el_rate_deg_s if r_el == c.el_deg else 0.0
        bank.set_final_limits(s.az_final_limit, s.el_final_limit)     # as position_controller
        u_az, u_el, (sa, se) = bank.step(r_az, r_el, v_az, v_el, s.az_deg, s.el_deg)
        rec["t_s"][k] = k * dt_s
        rec["servo_error_az_mdeg"][k] = 1000.0 * (sa.command_deg - sa.encoder_deg)
        rec["servo_error_el_mdeg"][k] = 1000.0 * (se.command_deg - se.encoder_deg)
        rec["velocity_command_az_deg_s"][k] = u_az
        rec["velocity_command_el_deg_s"][k] = u_el
        rec["encoder_az_deg"][k] = s.az_deg
        rec["encoder_el_deg"][k] = s.el_deg
        dist = None
        if wind is not None:
            w = wind(s.az_deg, s.el_deg)
            dist = {key: w[key] for key in DISTURBANCE_KEYS}
        s = plant.step(u_az, u_el, dt_s, brake=False, disturbance=dist)
    return rec
