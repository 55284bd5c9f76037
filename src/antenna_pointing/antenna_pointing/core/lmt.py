"""The LMT-like 50-m telescope and its four control configurations (book Ch. 8.5.2-8.5.6).

Configurations (Fig. 8.21, Table 8.3): in the book's names the FIRST letter is the
VELOCITY-loop controller and the second the POSITION-loop controller (Ch. 8.5.2 and 8.5.4: "PL
... the PI controller is in the velocity loop, and LQG controller is in the position loop";
Ch. 8.5.5: "LP ... the PID controller in the position loop, and the LQG controller in the
velocity loop"):

====  ============================================  ==============================
name  position loop                                 velocity loop (1 ms)
====  ============================================  ==============================
PP    PI kp 3, ki 1 + FF, CPP kv 6 ko 0.6 beta 20   PI 300/300 (AZ), 300/400 (EL)
PL    LQG + FF, CPP kv 6 ko 0.6 beta 20             PI (as PP)
LP    PID kp 10, ki 6, kd 5 + FF, CPP 6/0.93/30     LQG (:func:`design_velocity_lqg`)
LL    LQG + FF, CPP                                 LQG (as LP)
====  ============================================  ==============================

(The LP position controller is a PID -- the PI "P" with a derivative, Ch. 8.5.5.  The book does
not give the CPP of LL; the LP values are used with the CPP acceleration at half the limit,
:data:`CPP_LL`.)

Everything runs at the book's 1-ms sampling time (Ch. 8.5.3: "a discrete-time (digital) control
system, with 0.001-s sampling time") -- the position loop too: the 20-40 Hz position-loop
bandwidths of LP / LL are impossible at a 50 Hz servo rate.

Plant: :func:`antenna_pointing.core.models.lmt50m_open_loop` (voltage-driven drive with the
velocity feedback removed, structure with the 1.7 Hz fundamental) discretized by ZOH at 1 ms.
Velocity loops:

* "P": discrete PI ``V = kp e + ki z``, ``z += dt e``, ``e = u - w_tach`` (Ch. 8.5.3);
* "L": continuous LQG designed on the open loop (velocity feedback removed, Ch. 8.5.5) with an
  integral of the antenna-velocity error, process noise at the drive input and at the torque
  input (where the wind enters), measurements tachometer + encoder rate; implemented at 1 ms by
  the bilinear (Tustin) transform.  Weights :data:`VELOCITY_LQG_WEIGHTS` (chosen, the book
  gives none). Measured (audit helper-63): EL bandwidth 2.90 Hz against the book's 1.8
  (+61 %; its 0.22-s settling matches the book's 0.2 s), AZ 14.9 Hz (the book gives no AZ
  value); the LP/LL wind factors of Fig. 8.25 are reached with this wide AZ loop.

Position-loop LQG (PL, LL): :class:`~antenna_pointing.core.lqg.LQGAxisController` on the
design model of the closed velocity loop (:func:`design_model_for`, balanced truncation,
modal, position first, ZOH 1 ms), weights :data:`POSITION_LQG_WEIGHTS` (chosen).

:class:`LMTConfiguration` bundles one axis of one configuration: the controller objects, the
discrete closed loop (:meth:`LMTConfiguration.closed_loop`), the exact stationary rms servo
error in Davenport wind gusts (:meth:`LMTConfiguration.wind_rms_mdeg`, discrete Lyapunov
equation with :class:`~antenna_pointing.core.wind.DavenportFilter`) and a time-domain batch
simulation stepping the controller objects with limits and CPP (:meth:`LMTConfiguration.simulate`).

Wind (Ch. 8.5.3-8.5.6, "12 m/s wind gusts", torques applied to the drives): the book gives no LMT
wind coefficient.  The axis gust torque is ``2 k_T alpha v_m^2 dv_o`` (Ch. 5.2, eq 5.33) with
``alpha = 0.2`` and ``k_T`` per axis from :data:`LMT_K_T` -- chosen so that the PP configuration
reproduces the book's PP rms (0.35 mdeg AZ, 1.4 mdeg EL); PL, LP, LL are then predictions of the
model.  (For scale: the 34-m ``k_T = 4661`` scaled by (50/34)^3 is 1.5e4.)
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import control as ct
import numpy as np
import scipy.linalg as sla

from . import models
from .controller import PIAxisController
from .lqg import LQGAxisController
from .model_prep import DesignModel, prepare_design_model, siso_rate_to_encoder
from .pid import LP_PID, PIDAxisController
from .wind import DavenportFilter, GustGenerator, gust_alpha

__all__ = ["DT_S", "CONFIGURATIONS", "LMT_K_T", "VELOCITY_LQG_WEIGHTS", "POSITION_LQG_WEIGHTS",
           "PP_PI", "CPP_PP", "CPP_LP", "CPP_LL", "RATE_LIMIT_DEG_S", "ACCEL_LIMIT_DEG_S2",
           "p_velocity_loop_d", "design_velocity_lqg", "velocity_controller_d",
           "velocity_loop_d", "lqg_velocity_loop_c", "design_model_for", "controller_ss",
           "LMTConfiguration", "wind_torque_gain"]

DT_S = 0.001
CONFIGURATIONS = ("pp", "pl", "lp", "ll")
RATE_LIMIT_DEG_S = 1.0      # Ch. 8.5.3
ACCEL_LIMIT_DEG_S2 = 0.5    # Ch. 8.5.3
PP_PI = dict(kp=3.0, ki=1.0)
CPP_PP = dict(cpp_kv=6.0, cpp_ko=0.6, cpp_beta=20.0)     # Ch. 8.5.4 (PP, PL)
CPP_LP = dict(cpp_kv=6.0, cpp_ko=0.93, cpp_beta=30.0)    # Ch. 8.5.5 (LP)
#: LL (chosen; the book gives no LL CPP): the LP values with the CPP's acceleration at half the
#: limit. The LL position loop (kp ~ 300 1/s) needs the margin: with the usual 0.9 a 10-mdeg
#: step drives the acceleration limiter into a limit cycle that has not died out after 10 s;
#: with 0.5 it settles in 0.67 s (a 1-mdeg step, linear: 0.55 s; book, Fig. 8.24: 0.5 s).
CPP_LL = dict(CPP_LP, cpp_accel_fraction=0.5)
#: LMT quadratic-law gust torque coefficient per axis, N s^2/m (chosen: PP matches the book).
LMT_K_T = {"az": 1.926e3, "el": 5.333e3}
#: Velocity-loop LQG weights (chosen): integral of the velocity error, antenna velocity,
#: control weight, process noise (drive input, torque input), measurement noise.
VELOCITY_LQG_WEIGHTS = {
    "az": dict(q_i=2.0e6, q_v=30.0, r=1.0e-6, v_u=1.0, v_t=1.0e-2, w=1.0e-8),
    "el": dict(q_i=1.0e4, q_v=30.0, r=1.0e-6, v_u=1.0, v_t=1.0e-2, w=1.0e-8),
}
#: Time constant of the LP PID derivative filter (chosen: kd = 5 with tau < ~0.1 s destabilizes
#: the loop through the velocity-loop phase lag; the book gives no filter).
LP_TAU_S = 0.2
#: Position-loop LQG weights (chosen) for PL and LL. PL: the design model's first four blocks
#: are the flexible modes (1.86 Hz AZ / 1.66 Hz EL first) and its 5th the PI velocity loop's
#: slow real pole (0.18 Hz AZ / 0.26 Hz EL), which q_f 1 weights: the weight it was tuned
#: with when that pole came first (real poles now after the modes, audit helper-160, F4).
POSITION_LQG_WEIGHTS = {
    ("pl", "az"): dict(q_i=10.0, q_p=700.0, q_f=(0.0, 0.0, 0.0, 0.0, 1.0)),
    ("pl", "el"): dict(q_i=10.0, q_p=200.0, q_f=(0.0, 0.0, 0.0, 0.0, 1.0)),
    ("ll", "az"): dict(q_i=100.0, q_p=1.0e6, q_f=(1.0,)),
    ("ll", "el"): dict(q_i=10.0, q_p=1.0e5, q_f=(1.0,)),
}
_DESIGN_ORDER = 12


def _axis(axis: str) -> str:
    a = str(axis).lower()
    if a not in ("az", "el"):
        raise ValueError(f"axis must be 'az' or 'el' (got {axis!r})")
    return a


def _open_d(axis: str) -> ct.StateSpace:
    return ct.sample_system(models.lmt50m_open_loop(axis), DT_S, method="zoh")


# --------------------------------------------------------------------------------------------
# velocity loops
# --------------------------------------------------------------------------------------------

def _pi_velocity_controller_d(axis: str) -> ct.StateSpace:
    """Discrete PI ``V = kp e + ki z``, ``z[k+1] = z[k] + dt e``; inputs [u, tach, enc_rate]."""
    kp, ki = models.LMT_VELOCITY_PI[axis]
    return ct.ss([[1.0]], [[DT_S, -DT_S, 0.0]], [[ki]], [[kp, -kp, 0.0]], DT_S,
                 inputs=["u", "tach", "rate"], outputs=["V"], name="vel_ctrl")


@dataclass(frozen=True)
class VelocityLQG:
    """Continuous velocity-loop LQG: ``K`` (on ``[xi, x]``), estimator gain ``L``, the design
    plant ``(A, B, C)`` (outputs tach, encoder rate) and the weights."""

    K: np.ndarray
    L: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    weights: dict

    def controller(self) -> ct.StateSpace:
        """Continuous controller, states ``[xi, x_hat]``, inputs ``[u, tach, rate]``, output V.

        ``xi_dot = rate - u`` (integral of the antenna-velocity error), ``V = -K [xi; x_hat]``,
        ``x_hat_dot = A x_hat + B V + L (y - C x_hat)``.
        """
        A, B, C, K, L = self.A, self.B, self.C, self.K, self.L
        n = A.shape[0]
        Kxi, Kx = K[:, :1], K[:, 1:]
        Ak = np.block([[np.zeros((1, 1)), np.zeros((1, n))],
                       [-B @ Kxi, A - B @ Kx - L @ C]])
        Bk = np.block([[-np.ones((1, 1)), np.zeros((1, 1)), np.ones((1, 1))],
                       [np.zeros((n, 1)), L]])
        Ck = -K
        return ct.ss(Ak, Bk, Ck, np.zeros((1, 3)), inputs=["u", "tach", "rate"],
                     outputs=["V"], name="vel_ctrl")


def design_velocity_lqg(axis: str, q_i: float = 2.0e3, q_v: float = 2.0e2, r: float = 1e-5,
                        v_u: float = 1.0, v_t: float = 1e-2, w: float = 1e-8) -> VelocityLQG:
    """Velocity-loop LQG of the LP / LL systems (Ch. 8.5.5), designed on the open loop.

    Design plant: minimal realization of drive voltage -> [tachometer rate, encoder rate] of
    :func:`models.lmt50m_open_loop` (the absolute position is unobservable from velocities and
    drops out).  Regulator ``control.lqr`` on ``[xi, x]`` with ``Q = diag(q_i, q_v C_r^T C_r)``,
    ``R = r``; estimator ``control.lqe`` with process noise ``diag(v_u, v_t)`` at the drive input
    and at the torque-disturbance input and measurement noise ``w I``.
    """
    axis = _axis(axis)
    G = models.lmt50m_open_loop(axis)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        Gm = ct.minreal(ct.ss(G.A, G.B, np.asarray(G.C)[[3, 1], :], np.zeros((2, 2))),
                        verbose=False)
    A, B2, C = np.asarray(Gm.A), np.asarray(Gm.B), np.asarray(Gm.C)
    B = B2[:, :1]
    n = A.shape[0]
    Cr = C[1:2, :]
    Aa = np.block([[np.zeros((1, 1)), Cr], [np.zeros((n, 1)), A]])
    Ba = np.vstack([np.zeros((1, 1)), B])
    Q = np.zeros((n + 1, n + 1))
    Q[0, 0] = q_i
    Q[1:, 1:] = q_v * Cr.T @ Cr
    K, _, _ = ct.lqr(Aa, Ba, Q + 1e-12 * np.eye(n + 1), np.array([[r]]))
    L, _, _ = ct.lqe(A, B2, C, np.diag([v_u, v_t]), w * np.eye(2))
    return VelocityLQG(np.asarray(K), np.asarray(L), A, B, C,
                       dict(q_i=q_i, q_v=q_v, r=r, v_u=v_u, v_t=v_t, w=w))


def velocity_controller_d(axis: str, kind: str, lqg: VelocityLQG | None = None
                          ) -> ct.StateSpace:
    """Discrete (1 ms) velocity controller: ``'p'`` (PI) or ``'l'`` (LQG, Tustin)."""
    axis = _axis(axis)
    if kind == "p":
        return _pi_velocity_controller_d(axis)
    if kind != "l":
        raise ValueError(f"velocity-loop kind must be 'p' or 'l' (got {kind!r})")
    lqg = lqg or design_velocity_lqg(axis, **VELOCITY_LQG_WEIGHTS[axis])
    k = ct.sample_system(lqg.controller(), DT_S, method="tustin")
    return ct.ss(k.A, k.B, k.C, k.D, DT_S, inputs=["u", "tach", "rate"], outputs=["V"],
                 name="vel_ctrl")


def _close_velocity(plant_d: ct.StateSpace, ctrl_d: ct.StateSpace) -> ct.StateSpace:
    p = ct.ss(plant_d.A, plant_d.B, plant_d.C, plant_d.D, DT_S,
              inputs=list(models.LMT_OPEN_INPUTS), outputs=list(models.LMT_OPEN_OUTPUTS),
              name="plant")
    k = ct.ss(ctrl_d.A, ctrl_d.B, ctrl_d.C, ctrl_d.D, DT_S, inputs=["u", "tach", "rate"],
              outputs=["V"], name="vel_ctrl")
    conn = [["plant.drive_voltage_v", "vel_ctrl.V"], ["vel_ctrl.tach", "plant.tach_rate_deg_s"],
            ["vel_ctrl.rate", "plant.encoder_rate_deg_s"]]
    return ct.interconnect([p, k], connections=conn,
                           inplist=["vel_ctrl.u", "plant.drive_torque_disturbance_nm"],
                           inputs=["rate_cmd_deg_s", "drive_torque_disturbance_nm"],
                           outlist=["plant.encoder_deg", "plant.encoder_rate_deg_s",
                                    "plant.beam_deg"],
                           outputs=["encoder_deg", "encoder_rate_deg_s", "beam_deg"],
                           name="velocity_loop")


def p_velocity_loop_d(axis: str) -> ct.StateSpace:
    """The book's 1-ms PI velocity loop (Ch. 8.5.3): inputs [rate_cmd_deg_s, torque N m],
    outputs [encoder_deg, encoder_rate_deg_s, beam_deg]."""
    axis = _axis(axis)
    return _close_velocity(_open_d(axis), _pi_velocity_controller_d(axis))


def velocity_loop_d(axis: str, kind: str, lqg: VelocityLQG | None = None) -> ct.StateSpace:
    """Discrete closed velocity loop ``'p'`` or ``'l'`` (inputs/outputs as
    :func:`p_velocity_loop_d`)."""
    axis = _axis(axis)
    return _close_velocity(_open_d(axis), velocity_controller_d(axis, kind, lqg))


def lqg_velocity_loop_c(axis: str, lqg: VelocityLQG | None = None) -> ct.StateSpace:
    """The LQG ("L") velocity loop of the LP / LL systems (Ch. 8.5.5), continuous, in the plant
    form of :func:`models.lmt50m_velocity_loop`: inputs :data:`models.INPUTS` (rate command
    deg/s, axis torque disturbance N m, velocity-input disturbance deg/s, added to the rate
    command as wind model 3 enters, eq 5.39), outputs :data:`models.OUTPUTS` (encoder deg,
    encoder rate deg/s, beam deg).

    The controller is :meth:`VelocityLQG.controller` (default weights
    :data:`VELOCITY_LQG_WEIGHTS`); this is the model ``velocity_loop_plant`` runs with
    ``model: lmt50m, velocity_controller: lqg`` (discretized at its internal rate, 1 kHz; the
    1-ms Tustin loop of :func:`velocity_loop_d` differs from it by the discretization only).
    """
    axis = _axis(axis)
    lqg = lqg or design_velocity_lqg(axis, **VELOCITY_LQG_WEIGHTS[axis])
    G = ct.ss(models.lmt50m_open_loop(axis))
    p = ct.ss(G.A, G.B, G.C, G.D, inputs=list(models.LMT_OPEN_INPUTS),
              outputs=list(models.LMT_OPEN_OUTPUTS), name="plant")
    k = lqg.controller()
    u_sum = ct.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), [[1.0, 1.0]],
                  inputs=["rate_cmd_deg_s", "velocity_input_disturbance_deg_s"], outputs=["u"],
                  name="u_sum")
    conn = [["plant.drive_voltage_v", "vel_ctrl.V"], ["vel_ctrl.tach", "plant.tach_rate_deg_s"],
            ["vel_ctrl.rate", "plant.encoder_rate_deg_s"], ["vel_ctrl.u", "u_sum.u"]]
    sys = ct.interconnect(
        [p, k, u_sum], connections=conn,
        inplist=["u_sum.rate_cmd_deg_s", "plant.drive_torque_disturbance_nm",
                 "u_sum.velocity_input_disturbance_deg_s"],
        inputs=list(models.INPUTS),
        outlist=["plant.encoder_deg", "plant.encoder_rate_deg_s", "plant.beam_deg"],
        outputs=list(models.OUTPUTS), name=f"lmt50m_lqg_velocity_loop_{axis}")
    return ct.ss(sys.A, sys.B, sys.C, sys.D, inputs=list(models.INPUTS),
                 outputs=list(models.OUTPUTS), name=f"lmt50m_lqg_velocity_loop_{axis}")


def _velocity_loop_c(axis: str, kind: str, lqg: VelocityLQG | None = None) -> ct.StateSpace:
    """Continuous counterpart (design models): rate command -> encoder."""
    if kind == "p":
        return siso_rate_to_encoder(models.lmt50m_velocity_loop(axis))
    return siso_rate_to_encoder(lqg_velocity_loop_c(axis, lqg))


def design_model_for(axis: str, kind: str, order: int | None = _DESIGN_ORDER) -> DesignModel:
    """Position-loop design model (1 ms) of the closed velocity loop ``'p'`` or ``'l'``
    (balanced truncation to ``order`` stable states, modal, position first, Ch. 6.2)."""
    axis = _axis(axis)
    sys = ct.ss(_velocity_loop_c(axis, kind))
    return prepare_design_model(sys, DT_S, order, axis,
                                f"LMT-like {axis.upper()} {kind.upper()} velocity loop")


# --------------------------------------------------------------------------------------------
# linear form of the position controllers (limits, CPP, anti-windup off)
# --------------------------------------------------------------------------------------------

def controller_ss(ctl) -> ct.StateSpace:
    """Discrete LTI equivalent of a position-controller object in its linear regime.

    Inputs ``[r, y]`` (command, encoder, deg), output ``u`` (deg/s); the feedforward rate is the
    backward difference ``(r - r_prev)/dt`` (the CPP's linear regime, eq 11.2), included when
    ``ctl.feedforward``.  Supports :class:`PIAxisController`, :class:`PIDAxisController`,
    :class:`LQGAxisController` (and H-infinity, same structure).
    """
    dt = ctl.dt_s
    ff = 1.0 if ctl.feedforward else 0.0
    if isinstance(ctl, PIDAxisController):
        kp, ki, kd, tau = ctl.kp, ctl.ki, ctl.kd, ctl.tau_s
        a = tau / (tau + dt)
        g = 1.0 / (tau + dt)
        sm = ctl.d_on_measurement
        # states [ei, r_prev, x_prev, d_f]; x = -y or r - y; d_f+ = a d_f + g (x - x_prev)
        cx = np.array([0.0, -1.0]) if sm else np.array([1.0, -1.0])
        A = np.zeros((4, 4))
        B = np.zeros((4, 2))
        A[0, 0] = 1.0
        B[0] = [dt, -dt]
        B[1] = [1.0, 0.0]
        B[2] = cx
        A[3, 2], A[3, 3] = -g, a
        B[3] = g * cx
        # u = kp e + ki ei + kd d_f_new + ff (r - r_prev)/dt
        C = np.array([[ki, -ff / dt, -kd * g, kd * a]])
        D = np.array([[kp + kd * g * cx[0] + ff / dt, -kp + kd * g * cx[1]]])
        return ct.ss(A, B, C, D, dt)
    if isinstance(ctl, PIAxisController):
        kp, ki = ctl.kp, ctl.ki
        A = np.array([[1.0, 0.0], [0.0, 0.0]])
        B = np.array([[dt, -dt], [1.0, 0.0]])
        C = np.array([[ki, -ff / dt]])
        D = np.array([[kp + ff / dt, -kp]])
        return ct.ss(A, B, C, D, dt)
    g = ctl.gains
    n = g.n
    M = g.M.reshape(n, 1)
    Cm = g.C.reshape(1, n)
    Bm = g.B.reshape(n, 1)
    kx = g.kx.reshape(1, n)
    IMC = np.eye(n) - M @ Cm
    # xc = IMC xh + M y ; u = ki ei + kp (r - y) - kx xc + ff (r - r_prev)/dt
    Cu = np.hstack([[[g.ki]], [[-ff / dt]], -kx @ IMC])
    Du = np.array([[g.kp + ff / dt, -g.kp - float((kx @ M)[0, 0])]])
    A = np.zeros((n + 2, n + 2))
    B = np.zeros((n + 2, 2))
    A[0, 0] = 1.0
    B[0] = [dt, -dt]
    B[1] = [1.0, 0.0]
    # xh+ = A_est xc + B u
    A[2:, :] = Bm @ Cu
    A[2:, 2:] += g.A_est @ IMC
    B[2:, :] = Bm @ Du
    B[2:, 1] += (g.A_est @ M)[:, 0]
    if g.worst_case:   # H-inf eq 9.9: + bw w_hat, w_hat = wi ei + wp (r - y) - wx xc
        bw = g.bw.reshape(n, 1)
        wx = g.wx.reshape(1, n)
        A[2:, :1] += bw * g.wi
        A[2:, 2:] += -bw @ wx @ IMC
        B[2:, 0] += bw[:, 0] * g.wp
        B[2:, 1] += bw[:, 0] * (-g.wp - float((wx @ M)[0, 0]))
    return ct.ss(A, B, Cu, Du, dt)


def wind_torque_gain(axis: str, mean_speed_m_s: float = 12.0) -> float:
    """Axis gust torque per unit gust velocity ``dv_o``: ``2 k_T alpha v_m^2`` (eq 5.33).
    ``mean_speed_m_s`` finite and >= 0 (a negative speed gave the positive one's torque, NaN
    failed deep in scipy: audit helper-164)."""
    if not (math.isfinite(mean_speed_m_s) and mean_speed_m_s >= 0.0):
        raise ValueError(f"mean_speed_m_s must be finite and >= 0 (got {mean_speed_m_s!r})")
    return 2.0 * LMT_K_T[_axis(axis)] * gust_alpha() * mean_speed_m_s ** 2


# --------------------------------------------------------------------------------------------
# one axis of one configuration
# --------------------------------------------------------------------------------------------

class LMTConfiguration:
    """One axis of one LMT control configuration (``'pp' | 'pl' | 'lp' | 'll'``).

    Attributes: ``position_controller`` (an axis-controller object with the common interface,
    1 ms), ``velocity_loop`` (discrete closed velocity loop, inputs [rate_cmd, torque], outputs
    [encoder, rate, beam]), ``design_model`` (LQG position loops only).
    """

    def __init__(self, kind: str, axis: str, limits: bool = True, cpp: bool = True,
                 position_weights: dict | None = None, velocity_weights: dict | None = None):
        kind = str(kind).lower()
        if kind not in CONFIGURATIONS:
            raise ValueError(f"configuration must be one of {CONFIGURATIONS} (got {kind!r})")
        self.kind, self.axis = kind, _axis(axis)
        self.velocity_kind = kind[0]      # book naming: velocity-loop letter first
        vw = velocity_weights or VELOCITY_LQG_WEIGHTS[self.axis]
        self.velocity_lqg = design_velocity_lqg(self.axis, **vw) \
            if self.velocity_kind == "l" else None
        self.velocity_loop = velocity_loop_d(self.axis, self.velocity_kind, self.velocity_lqg)
        inf = math.inf
        lim = dict(rate_limit_deg_s=RATE_LIMIT_DEG_S if limits else inf,
                   accel_limit_deg_s2=ACCEL_LIMIT_DEG_S2 if limits else inf)
        common = dict(feedforward=True, cpp=cpp, antiwindup=True, **lim)
        self.design_model = None
        if kind == "pp":
            self.position_controller = PIAxisController(DT_S, **PP_PI, **CPP_PP, **common)
        elif kind == "lp":
            self.position_controller = PIDAxisController(DT_S, **LP_PID, tau_s=LP_TAU_S,
                                                         **CPP_LP, **common)
        else:
            self.design_model = self._design_model(vw)
            pw = position_weights or POSITION_LQG_WEIGHTS[(kind, self.axis)]
            self.position_controller = LQGAxisController(
                DT_S, self.design_model, **pw, **(CPP_PP if kind == "pl" else CPP_LL),
                **common)
        vl = self.velocity_loop
        self._A, self._B, self._C = (np.asarray(m) for m in (vl.A, vl.B, vl.C))

    def _design_model(self, vw) -> DesignModel:
        sys = ct.ss(_velocity_loop_c(self.axis, self.velocity_kind, self.velocity_lqg))
        return prepare_design_model(sys, DT_S, _DESIGN_ORDER, self.axis,
                                    f"LMT-like {self.axis.upper()} "
                                    f"{self.velocity_kind.upper()} velocity loop")

    # -- linear analysis ------------------------------------------------------------------
    def closed_loop(self) -> ct.StateSpace:
        """Discrete closed position loop (linear regime), inputs ``[r_deg, torque_nm]``,
        outputs ``[encoder_deg, u_deg_s]``."""
        k = controller_ss(self.position_controller)
        k = ct.ss(k.A, k.B, k.C, k.D, DT_S, inputs=["r", "y"], outputs=["u"], name="pos")
        vl = ct.ss(self._A, self._B, self._C, np.zeros((3, 2)), DT_S,
                   inputs=["u", "T"], outputs=["y", "rate", "beam"], name="vl")
        return ct.interconnect([k, vl], connections=[["vl.u", "pos.u"], ["pos.y", "vl.y"]],
                               inplist=["pos.r", "vl.T"], inputs=["r", "T"],
                               outlist=["vl.y", "pos.u"], outputs=["y", "u"])

    def wind_rms_mdeg(self, mean_speed_m_s: float = 12.0) -> float:
        """Exact stationary rms servo error (mdeg) in Davenport gusts (Ch. 5.2) of
        ``mean_speed_m_s``: unit white noise -> :class:`DavenportFilter` (unit std) ->
        :func:`wind_torque_gain` -> axis torque -> encoder; discrete Lyapunov equation."""
        cl = self.closed_loop()[0, 1]
        H = DavenportFilter(DT_S)
        kw = wind_torque_gain(self.axis, mean_speed_m_s)
        Ah, Bh, Ch, Dh = H.A, H.B.reshape(-1, 1), H.C.reshape(1, -1), np.array([[H.D]])
        Ac, Bc, Cc = np.asarray(cl.A), np.asarray(cl.B), np.asarray(cl.C)
        nh, nc = Ah.shape[0], Ac.shape[0]
        A = np.block([[Ah, np.zeros((nh, nc))], [kw * Bc @ Ch, Ac]])
        B = np.vstack([Bh, kw * Bc @ Dh])
        C = np.hstack([np.zeros((1, nh)), Cc])
        P = sla.solve_discrete_lyapunov(A, B @ B.T)
        return 1000.0 * math.sqrt(max(float((C @ P @ C.T)[0, 0]), 0.0))

    def bandwidth_hz(self) -> float:
        from .metrics import bandwidth_hz
        return bandwidth_hz(self.closed_loop()[0, 0])

    # -- time domain ------------------------------------------------------------------------
    def simulate(self, duration_s: float, r_func=None, torque=None) -> dict[str, np.ndarray]:
        """Step the position-controller object (limits, CPP, anti-windup as configured) around
        the discrete velocity loop at 1 ms.  ``r_func(t)`` command (deg, default 0),
        ``torque``: array of axis torques (N m) per tick.  Returns ``t, r, y, u, e``."""
        n = int(round(duration_s / DT_S))
        if torque is not None and len(torque) < n:
            # checked up front: a short array crashed part-way through (audit helper-164)
            raise ValueError(f"torque has {len(torque)} samples, the run needs {n}")
        ctl = self.position_controller
        ctl.reset(0.0)
        A, B, C = self._A, self._B, self._C
        x = np.zeros(A.shape[0])
        rec = {k: np.empty(n) for k in ("t", "r", "y", "u")}
        r_prev = r_func(-DT_S) if r_func else 0.0
        c0 = C[0]
        for k in range(n):
            t = k * DT_S
            y = float(c0 @ x)
            r = r_func(t) if r_func else 0.0
            u, _ = ctl.step(r, (r - r_prev) / DT_S, y)
            r_prev = r
            rec["t"][k], rec["r"][k], rec["y"][k], rec["u"][k] = t, r, y, u
            x = A @ x + B[:, 0] * u + (B[:, 1] * torque[k] if torque is not None else 0.0)
        rec["e"] = rec["r"] - rec["y"]
        return rec

    def gust_torque(self, n: int, mean_speed_m_s: float = 12.0, seed: int = 0) -> np.ndarray:
        """``n`` samples (1 ms) of the axis gust torque from :class:`core.wind.GustGenerator`
        (model 2, torque at the drives) with the LMT ``k_T``."""
        gen = GustGenerator(model=2, mean_speed_m_s=mean_speed_m_s, dt_s=DT_S, seed=seed,
                            k_T=LMT_K_T[self.axis])
        return gen.series(n)[f"{self.axis}_torque_nm"]
