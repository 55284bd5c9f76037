"""Continuous and discrete velocity-loop models of the antenna (book Ch. 2, Ch. 3.2.4).

Two models are provided:

* :func:`rigid_velocity_loop` -- the rigid antenna of eq 2.1-2.3 / Fig. 2.1.
* :func:`dsn34m_velocity_loop` -- the analytical velocity loop of the NASA DSN 34-m antenna
  (Fig. 2.9): the drive of Fig. 2.8 with the Table 2.1 parameters driving a modal structural
  model (eq 2.14-2.32) with the rigid-body mode and the flexible modes of Fig. 2.3
  (2.10, 2.88, 2.99 and 3.87 Hz).

Both return continuous :class:`control.StateSpace` objects with

* inputs  ``u = [rate_cmd_deg_s, drive_torque_disturbance_nm, velocity_input_disturbance_deg_s]``
* outputs ``y = [encoder_deg, encoder_rate_deg_s, beam_deg]``

(the rigid model returns only the velocity command input and the ``[position, rate]`` outputs
unless ``with_disturbances=True``).  :func:`discretize` and :func:`modal_discrete_blocks` give the
discrete-time forms of eq 2.34-2.40.

Interpretation of Fig. 2.8 (the printed diagram is garbled; this is the cascade we implement)
------------------------------------------------------------------------------------------------
All drive quantities are per motor; the ``n_drives`` identical drives of an axis (two motors
per axis with a torque-share circuit, Ch. 11.3.2) move together and are lumped into one
(their torques add at the axis)::

    u_cmd [deg/s] --(pi/180)--> k1*k5/(1+tau1 s) --> v1   (command amplifier, 10 V per deg/s)
    e_r = v1 - kt*w_m                                      (tachometer on the motor shaft)
    v2  = kr (1+tau2 s) / (s (1+tau3 s)) * e_r             (rate-loop PI + lag)
    e_i = v2 - kc*i_o                                      (current sensor kc)
    v_o = kf*ki (1+tau4 s) / (s (1+tau5 s)) * e_i          (current-loop PI + lead, power amp kf)
    i_o = (v_o - kb*w_m) / (Ra + La s)                     (armature, eq 2.43, back emf kb)
    Jm dw_m/dt = km*i_o - T/N                              (motor + brake inertia, eq 2.44-2.45)
    T   = kg (theta_m/N - theta_p)                         (gearbox/shaft spring, eq 2.46-2.47)
    theta_p = Np * theta_drive                             (pinion angle; Np pinion/bull-gear ratio)
    T_axis  = n_drives * Np * T + T_disturbance            (torque about the axis at the pinions)

The structure (eq 2.14-2.32) is driven by ``T_axis`` and returns the drive-point (pinion) axis
angle ``theta_drive``, the encoder angle and the RF-beam angle.  The pinion velocity is fed
back to the drive through the gearbox spring, as described for Fig. 2.9.

Drive values (Table 2.1) and the assumptions needed to close the diagram
-------------------------------------------------------------------------
``k1=716.2 V s/rad``, ``k5=ks=0.8`` (the table lists ``ks``; Fig. 2.8 shows ``k1 k5``; we take
``k5 = ks``), so the command amplifier gives 10 V per deg/s; ``kt=0.0384 V s/rad``, hence the
overall motor-to-axis ratio is ``N_total = k1*k5/kt = 14920.8`` (exact by the loop's construction;
the Ch. 11 friction test's "61 kGm motor torque, 9.1e5 axis torque" ratio 14918 is no check: with
km = 1.787 N m/A its 1 A is not 61 of any unit, and two motors carry it; audit helper-63).
With the gearbox ratio ``N=354`` the pinion/bull-gear ratio is ``Np = N_total/N = 42.15``, as eq
5.37's ``Np = 42`` for the 34-m azimuth.
``kr=80``, ``tau1=0.00637 s``, ``tau2=0.094 s``, ``tau3=0.002 s``, ``kc=0.1266 V/A``, ``kf=54``,
``tau4=0.00484 s``, ``tau5=0.0021 s``, ``Ra=0.456 Ohm``, ``La=0.011 H``, ``km=1.787 Nm/A``,
``kb=1.79 V s/rad``, ``Jm=0.14 N m s^2``, ``kg=1.7e6 Nm/rad``.
Not given by the book and chosen here:

* ``ki = 75 1/s`` (the current-loop integral gain is missing from Table 2.1): current-loop
  crossover 40 Hz, phase margin 32 deg. With it the motor-only rate loop has a gain margin of
  4.8 on the motor inertia: ``Jm x 0.1`` (the Fig. 2.13 study, whose bandwidth the book says
  "changed insignificantly") is unstable here (46.5 Hz; ``Jm x 0.01`` for any ki, so the book's
  rate loop is not this continuous reading of Fig. 2.8), and a 10x stiffer gearbox lowers the
  bandwidth slightly (1.79 -> 1.70 Hz) where Fig. 2.11 says it rises (the -3 dB point is an
  anti-resonance notch, below). ``ki >= 300`` would keep ``Jm x 0.1`` stable with the nominal
  loop unchanged to 3 digits, but the Fig. 8.15 high-gain LQG then settles without the command
  preprocessor, which the book says it does not (audit helper-63): kept at 75.
* ``n_drives = 2`` per axis (Ch. 11.3.2: "the drive consists of two motors").
* ``tau6 = 0.7304 s`` of Table 2.1 cannot be placed in the garbled diagram and is not used.
* no gearbox damping (``cg = 0``); all damping of the drive mode comes from the loops.

Structure values (the book gives frequencies only)
--------------------------------------------------
Each flexible mode is given by its frequency, damping, modal inertia ``m`` and its modal
displacements at the drive (pinion), encoder and RF-beam "locations" (eq 2.21-2.22), so
``b = phi_drive/m`` and ``c = phi_encoder`` (eq 2.20).  Chosen values (see
:data:`EL_STRUCTURE`, :data:`AZ_STRUCTURE`):

* axis inertias ``J_el = 1.5e7 kg m^2`` and ``J_az(45 deg) = 2.5e7 kg m^2`` (a 34-m dish with a few
  hundred tonnes rotating at ~7-8 m radius of gyration); the reflected motor inertia
  ``n_drives*Jm*N_total^2 = 6.2e7 kg m^2`` is of the same order, as usual for such drives.
  With these inertias the drive (gearbox) mode lies at ~2.3-2.5 Hz, close to the structural
  fundamental frequency, as Ch. 2.5.1 states for the nominal gearbox stiffness.
* modal damping 2 % (first mode) and 1.5 % (others), typical of large steel antennas (the book
  gives no values).
* the first mode (2.10 Hz) is a dish-rocking mode: large at the encoder/beam, small at the
  pinion (``phi_drive = 0.2``, ``phi_encoder = 1``, ``phi_beam = 1.5``, ``m = 9.6e6`` EL,
  ``1.6e7`` AZ).  The encoder is therefore non-collocated with the drive, which is what makes
  this mode limit the proportional gain of the position loop (Ch. 7.4.2).
* modes 2-4 are drive-region modes (``phi_drive = 1``) with small encoder participation
  (``|phi_encoder| = 0.3``) and modal inertias 8-10 times the axis inertia.

Resulting properties (checked in ``test/test_models.py``; numbers for the default models)
-----------------------------------------------------------------------------------------
Velocity-loop rate transfer function (command -> encoder rate, Fig. 2.10 / Fig. 7.2 shape: the
position transfer function is an integrator up to ~1 Hz): 1.0 at DC, 1.22 (EL) / 1.35 (AZ) at
1 Hz; -3 dB bandwidth 1.8 Hz (EL: an anti-resonance notch, |H| 0.66 at 1.80 Hz, just below the
6.8 peak at 1.98 Hz, not a roll-off) / 2.8 Hz (AZ, the resonance keeps the magnitude up); largest
resonance 12.6 at 2.44 Hz (EL) / 11.6 at 2.30 Hz (AZ), further peaks (EL) 6.8 at 1.98, 4.3 at
3.56 and 6.1 at 4.48 Hz (AZ 2.1 at 1.66, 3.7 at 3.35, 2.9 at 4.09 Hz); |H(10 Hz)| < 0.1.
AZ and EL respond nearly alike to a torque (12.47 / 12.46 mdeg per 1e6 N m at 0.1 Hz, 9.5 of the
12.45 static from the gearbox wind-up): both axes have the four modes of Fig. 2.3 and the one
drive of Table 2.1, and the reflected motor inertia, 6.2e7 kg m^2, outweighs the axis inertias.
The book's results where the axes differ by a large factor (Table 5.2 AZ, Table 8.1 EL/AZ,
Table 12.2 PI EL) are missed by this construction (README, known misses).
Position loop with a discrete P controller ``u = kp (r - y)`` at 50 Hz (ZOH, Fig. 7.7):

* ``kp = 0.6``: 20-mdeg step settles to +-3 % in 5.98 s (EL) / 5.92 s (AZ), overshoot 0.03 % /
  0.02 % (book: 6 s, no overshoot); max closed-loop |z| = 0.9944.
* critical gain (max |z| = 1) 1.32 (EL) / 1.31 (AZ): gain margin of ``kp = 0.6`` is 2.2 (6.8 dB).
* ``kp = 1.6``: unstable, |z| = 1.0026 (EL) / 1.0027 (AZ) at 2.40 / 2.25 Hz, i.e. vibrations
  growing with a 7.6 / 7.4 s time constant (book: "undying vibrations").  Without the flexible
  modes the same drive tolerates kp = 3.7 (EL) / 2.5 (AZ): the structure is what limits the gain
  (Ch. 7.4.2).

The book's Fig. 7.7 is reproduced within its stated numbers; the compromise is that the rate
transfer function rises to 1.2-1.35 (not exactly 1) at 1 Hz because of the rate-loop phase
margin implied by Table 2.1 (``kr``, ``tau2``), and that the rate response to a velocity-command
*step* rings (lightly damped 2-3 Hz modes) -- in operation the acceleration limiter smooths it.
Over elevation the azimuth critical gain ranges from 1.54 (el = 0) to 1.15 (el = 90).

Elevation dependence of the azimuth model (Ch. 3.2.4, Fig. 3.10a): the azimuth inertia
``J_az(el) = 2.2e7 + 0.6e7 sin^2(el)`` (the dish's axial inertia exceeds its transverse one), the
first-mode frequency scales as ``sqrt(J_az(45)/J_az(el))`` and its damping decreases with
elevation, ``zeta_1(el) = 0.02 (1.25 - 0.5 sin^2(el))``.  The elevation model does not depend on
elevation (Fig. 3.9).  Not the book's trend in full (audit helper-63): Fig. 3.10a shows the
first mode's damping falling, as here, and the THIRD mode's frequency rising, with no magnitude;
the first mode's frequency fall (2.23 -> 1.98 Hz over 10-90 deg) is this model's inertia
reasoning, not a book observation. Tried: the book's trend (first frequency fixed, the third
+-5 % over 0-90 deg) makes the 45-deg H-inf unstable from 61 deg EL (|z| 1.0012; +-2.5 %: from
75 deg), so the elevation figures of the AZ gain schedule (README) depend on this choice.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field, fields, replace
import functools
import math
import threading

import numpy as np
import control as ct

__all__ = [
    "DriveParams",
    "FlexMode",
    "AxisStructure",
    "EL_STRUCTURE",
    "AZ_STRUCTURE",
    "DSN34M_DRIVE",
    "rigid_velocity_loop",
    "modal_block",
    "rigid_body_block",
    "modal_structure",
    "az_structure_at_elevation",
    "dsn34m_velocity_loop",
    "velocity_loop_from",
    "discretize",
    "modal_discrete_blocks",
    "INPUTS",
    "OUTPUTS",
    "DRIVE_INPUTS",
    "rigid_torque_plant",
    "drive_without_velocity_loop",
    "dsn34m_no_velocity_loop",
    "LMTDriveParams",
    "LMT_EL_STRUCTURE",
    "LMT_AZ_STRUCTURE",
    "LMT_DRIVE",
    "LMT_VELOCITY_PI",
    "lmt50m_open_loop",
    "lmt50m_velocity_loop",
]

DEG = math.pi / 180.0  # rad per deg
INPUTS = ("rate_cmd_deg_s", "drive_torque_disturbance_nm", "velocity_input_disturbance_deg_s")
OUTPUTS = ("encoder_deg", "encoder_rate_deg_s", "beam_deg")


# --------------------------------------------------------------------------------------------
# Rigid antenna (eq 2.1-2.3)
# --------------------------------------------------------------------------------------------
def rigid_velocity_loop(inertia: float = 1.0, ko: float = 20.0,
                        with_disturbances: bool = False) -> ct.StateSpace:
    """Velocity loop of a rigid antenna, Fig. 2.1, eq 2.1-2.3.

    ``J dphi_dot/dt = tau`` (eq 2.1) with the proportional velocity controller
    ``tau = ko (u - phi_dot)`` gives ``phi_dot/u = 1/(1 + T s)``, ``T = J/ko`` (eq 2.3), and the
    position is the integral of the rate.  States ``[phi_deg, phi_dot_deg_s]``.

    Parameters
    ----------
    inertia : J [N m s^2/rad], > 0.
    ko : velocity-loop gain [N m s/rad], > 0 (bandwidth ``ko/J`` rad/s).
    with_disturbances : if True return the 3-input/3-output form used by the plant,
        inputs :data:`INPUTS` (torque disturbance in N m about the axis) and outputs
        :data:`OUTPUTS` (beam = encoder for a rigid antenna).

    Returns
    -------
    control.StateSpace, inputs ``[rate_cmd_deg_s]``, outputs ``[position_deg, rate_deg_s]``
    (or the 3x3 form).
    """
    if not (inertia > 0 and ko > 0 and math.isfinite(inertia) and math.isfinite(ko)):
        raise ValueError(f"inertia and ko must be finite and > 0 (got {inertia}, {ko})")
    a = ko / inertia  # 1/T
    A = np.array([[0.0, 1.0], [0.0, -a]])
    if not with_disturbances:
        B = np.array([[0.0], [a]])
        C = np.eye(2)
        return ct.ss(A, B, C, np.zeros((2, 1)), inputs=["rate_cmd_deg_s"],
                     outputs=["position_deg", "rate_deg_s"], name="rigid")
    B = np.array([[0.0, 0.0, 0.0], [a, 1.0 / (inertia * DEG), a]])
    C = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    return ct.ss(A, B, C, np.zeros((3, 3)), inputs=list(INPUTS), outputs=list(OUTPUTS),
                 name="rigid")


# --------------------------------------------------------------------------------------------
# Built models, kept per process
# --------------------------------------------------------------------------------------------
#: most models :func:`built_once` keeps per builder (the least recently used goes first): the
#: AZ models over the elevation bins of a plant, the LQG/H-inf design models, the test models
MODEL_CACHE_SIZE = 256


def copy_ss(sys: ct.StateSpace) -> ct.StateSpace:
    """A copy of a state-space model, its own arrays, the same signal names, name and dt
    (a plain `StateSpace`: an interconnection's subsystem list is not kept)."""
    return ct.ss(np.array(sys.A), np.array(sys.B), np.array(sys.C), np.array(sys.D),
                 sys.dt, inputs=list(sys.input_labels), outputs=list(sys.output_labels),
                 states=list(sys.state_labels), name=sys.name)


def built_once(builder):
    """Keep the models `builder` returns, by its arguments, and hand out copies.

    The block interconnections of Fig. 2.8 (python-control's `interconnect`, which linearizes
    the connected blocks numerically) take 30 ms per model; a plant, a controller's design
    model and every scenario built the same few models again, in every process (11 % of the
    core tests' CPU, and 0.7 s of each position_controller start). The builders are functions
    of hashable arguments (axis names, elevations, frozen dataclasses) and of this module's
    constants (:data:`DSN34M_DRIVE`, the structures, :data:`LMT_DRIVE`), which nothing changes
    at run time: code that did would have to call ``builder.cache_clear()``. Arguments that do
    not hash (a structure with its modes in a list) are built each time. What is kept is a
    plain copy (:func:`copy_ss`: 6 kB, not the interconnection's 60 kB of blocks), and each
    caller gets a copy of its own (40 us), so changing one never changes another. Thread-safe
    (a lock around the lookups; two threads missing at once both build)."""
    cache: OrderedDict = OrderedDict()
    lock = threading.Lock()

    @functools.wraps(builder)
    def wrapper(*args, **kwargs):
        key = (args, tuple(sorted(kwargs.items())))
        try:
            hash(key)
        except TypeError:
            return builder(*args, **kwargs)
        with lock:
            sys = cache.get(key)
            if sys is not None:
                cache.move_to_end(key)
        if sys is None:
            sys = copy_ss(builder(*args, **kwargs))
            with lock:
                cache[key] = sys
                while len(cache) > MODEL_CACHE_SIZE:
                    cache.popitem(last=False)
        return copy_ss(sys)

    wrapper.cache_clear = cache.clear
    wrapper.cache_len = lambda: len(cache)
    return wrapper


# --------------------------------------------------------------------------------------------
# Modal structural model (eq 2.14-2.32)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FlexMode:
    """One flexible mode (eq 2.20-2.22).

    ``freq_hz``: natural frequency; ``zeta``: modal damping; ``modal_inertia``: modal mass
    ``m_mi`` [kg m^2] for the given mode-shape scaling; ``phi_drive``, ``phi_encoder``,
    ``phi_beam``: modal (rotational) displacements at the pinion, encoder and RF beam.
    """

    freq_hz: float
    zeta: float
    modal_inertia: float
    phi_drive: float
    phi_encoder: float
    phi_beam: float


@dataclass(frozen=True)
class AxisStructure:
    """Rigid-body inertia about the axis [kg m^2] and the flexible modes of one axis."""

    inertia: float
    modes: tuple[FlexMode, ...] = field(default_factory=tuple)


#: Elevation axis structure (values chosen, see module docstring; frequencies from Fig. 2.3).
EL_STRUCTURE = AxisStructure(
    inertia=1.5e7,
    modes=(
        FlexMode(2.10, 0.020, 9.6e6, 0.2, 1.0, 1.5),
        FlexMode(2.88, 0.015, 1.2e8, 1.0, 0.3, 0.5),
        FlexMode(2.99, 0.015, 1.5e8, 1.0, -0.3, 0.4),
        FlexMode(3.87, 0.015, 1.5e8, 1.0, 0.3, 0.3),
    ),
)

#: Azimuth axis structure at 45 deg elevation (the "mean model" of Ch. 3.2.4).
AZ_STRUCTURE = AxisStructure(
    inertia=2.5e7,
    modes=(
        FlexMode(2.10, 0.020, 1.6e7, 0.2, 1.0, 1.5),
        FlexMode(2.88, 0.015, 2.0e8, 1.0, 0.3, 0.5),
        FlexMode(2.99, 0.015, 2.5e8, 1.0, -0.3, 0.4),
        FlexMode(3.87, 0.015, 2.5e8, 1.0, 0.3, 0.3),
    ),
)

_AZ_J_FIXED = 2.2e7  # alidade + transverse dish inertia about the AZ axis at el = 0
_AZ_J_EL = 0.6e7     # increase at el = 90 (axial minus transverse dish inertia)


def az_structure_at_elevation(elevation_deg: float,
                              base: AxisStructure = AZ_STRUCTURE) -> AxisStructure:
    """Azimuth structure as a function of elevation (Ch. 3.2.4, Fig. 3.10a).

    Inertia ``J(el) = 2.2e7 + 0.6e7 sin^2(el)`` scaled so that ``J(45) = base.inertia``; the first
    mode frequency scales with ``sqrt(J(45)/J(el))``, its modal inertia with ``J(el)/J(45)`` and its
    damping decreases with elevation, ``zeta(el) = zeta(45) (1.25 - 0.5 sin^2 el)``.  At 45 deg the
    base structure is returned unchanged.
    """
    s2 = math.sin(math.radians(elevation_deg)) ** 2
    ratio = (_AZ_J_FIXED + _AZ_J_EL * s2) / (_AZ_J_FIXED + 0.5 * _AZ_J_EL)  # J(el)/J(45)
    modes = list(base.modes)
    if modes:
        m1 = modes[0]
        modes[0] = replace(m1, freq_hz=m1.freq_hz / math.sqrt(ratio),
                           modal_inertia=m1.modal_inertia * ratio,
                           zeta=m1.zeta * (1.25 - 0.5 * s2))
    return AxisStructure(inertia=base.inertia * ratio, modes=tuple(modes))


def modal_block(omega: float, zeta: float, b: float, cq: float, cv: float):
    """2x2 modal block of eq 2.25: ``x = [omega q, q_dot]`` (eq 2.27).

    ``A = [[0, w], [-w, -2 zeta w]]``, ``B = [0, b]^T``, ``C = [cq/w, cv]``.
    Returns ``(A, B, C)`` as numpy arrays (B is 2x1, C is 1x2).
    """
    A = np.array([[0.0, omega], [-omega, -2.0 * zeta * omega]])
    B = np.array([[0.0], [b]])
    C = np.array([[cq / omega, cv]])
    return A, B, C


def rigid_body_block(b: float, cq: float, cv: float):
    """Rigid-body modal block of eq 2.32: ``A=[[0,1],[0,0]]``, ``B=[0,b]^T``, ``C=[cq, cv]``."""
    return (np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [b]]),
            np.array([[cq, cv]]))


def modal_structure(structure: AxisStructure) -> ct.StateSpace:
    """Block-diagonal modal state-space model of one axis (eq 2.23-2.28, 2.32).

    Input: torque about the axis at the pinions ``T_ax`` [N m].  Outputs (rad, rad/s):
    ``th_drive, w_drive`` (pinion location), ``th_enc, w_enc`` (encoder), ``th_beam``.
    """
    blocks = [rigid_body_block(1.0 / structure.inertia, 1.0, 0.0)]
    phis = [(1.0, 1.0, 1.0)]
    for m in structure.modes:
        w = 2.0 * math.pi * m.freq_hz
        blocks.append(modal_block(w, m.zeta, m.phi_drive / m.modal_inertia, 1.0, 0.0))
        phis.append((m.phi_drive, m.phi_encoder, m.phi_beam))
    n = 2 * len(blocks)
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    C = np.zeros((5, n))
    for i, ((Ai, Bi, Ci), (pd, pe, pb)) in enumerate(zip(blocks, phis)):
        k = 2 * i
        A[k:k + 2, k:k + 2] = Ai
        B[k:k + 2] = Bi
        cq = Ci[0, 0]  # 1 for the rigid mode, 1/omega for a flexible one (eq 2.25)
        C[0, k], C[1, k + 1] = pd * cq, pd       # drive-point angle, rate
        C[2, k], C[3, k + 1] = pe * cq, pe       # encoder angle, rate
        C[4, k] = pb * cq                        # beam angle
    return ct.ss(A, B, C, np.zeros((5, 1)), inputs=["T_ax"],
                 outputs=["th_drive", "w_drive", "th_enc", "w_enc", "th_beam"],
                 name="structure")


# --------------------------------------------------------------------------------------------
# Drive model (Fig. 2.8, Table 2.1) and the 34-m velocity loop (Fig. 2.9)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DriveParams:
    """Drive parameters of Fig. 2.8 / Table 2.1 (per motor); see the module docstring."""

    k1: float = 716.2      # V s/rad, command amplifier
    k5: float = 0.8        # -, taken equal to ks of Table 2.1
    km: float = 1.787      # N m/A, torque constant
    kb: float = 1.79       # V s/rad, back emf
    kt: float = 0.0384     # V s/rad, tachometer
    kr: float = 80.0       # V/s/V, rate-loop gain
    kc: float = 0.1266     # V/A, current sensor
    kf: float = 54.0       # -, power amplifier
    ki: float = 75.0       # 1/s, current-loop integral gain (NOT in Table 2.1; chosen)
    kg: float = 1.7e6      # N m/rad, gearbox + shaft stiffness
    cg: float = 0.0        # N m s/rad, gearbox damping (not in the book; 0)
    Jm: float = 0.14       # N m s^2, motor + brake inertia
    Ra: float = 0.456      # Ohm
    La: float = 0.011      # H
    N: float = 354.0       # gearbox ratio
    tau1: float = 0.00637  # s
    tau2: float = 0.094    # s
    tau3: float = 0.002    # s
    tau4: float = 0.00484  # s
    tau5: float = 0.0021   # s
    n_drives: int = 2      # motors per axis (Ch. 11.3.2)

    @property
    def n_total(self) -> float:
        """Motor-to-axis speed ratio ``k1 k5 / kt`` (motor rad/s per axis rad/s)."""
        return self.k1 * self.k5 / self.kt

    @property
    def n_pinion(self) -> float:
        """Pinion-to-bull-gear ratio ``N_total / N``."""
        return self.n_total / self.N


DSN34M_DRIVE = DriveParams()

_DRIVE_FIELDS = {f.name for f in fields(DriveParams)}


def _siso(sys, inp: str, out: str, name: str) -> ct.StateSpace:
    s = ct.ss(sys)
    return ct.ss(s.A, s.B, s.C, s.D, inputs=[inp], outputs=[out], name=name)


def _gain(mat, inputs, outputs, name) -> ct.StateSpace:
    return ct.ss(np.zeros((0, 0)), np.zeros((0, len(inputs))), np.zeros((len(outputs), 0)),
                 np.atleast_2d(np.asarray(mat, dtype=float)), inputs=list(inputs),
                 outputs=list(outputs), name=name)


@built_once
def velocity_loop_from(drive: DriveParams, structure: AxisStructure) -> ct.StateSpace:
    """Interconnect the drive of Fig. 2.8 with a modal structure (Fig. 2.9).

    Returns the continuous 3x3 model with inputs :data:`INPUTS` and outputs :data:`OUTPUTS`.
    """
    d = drive
    s = ct.tf("s")
    np_, N = d.n_pinion, d.N
    blocks = [
        _gain([[DEG, DEG]], ["rate_cmd_deg_s", "velocity_input_disturbance_deg_s"], ["u_rad"],
              "cmd"),
        _siso(d.k1 * d.k5 / (1 + d.tau1 * s), "u_rad", "v1", "amp"),
        ct.summing_junction(inputs=["v1", "-vt"], output="er", name="sum_rate"),
        _gain([[d.kt]], ["wm"], ["vt"], "tach"),
        _siso(d.kr * (1 + d.tau2 * s) / (s * (1 + d.tau3 * s)), "er", "v2", "rate_ctrl"),
        ct.summing_junction(inputs=["v2", "-vc"], output="ei", name="sum_cur"),
        _gain([[d.kc]], ["io"], ["vc"], "cur_sensor"),
        _siso(d.kf * d.ki * (1 + d.tau4 * s) / (s * (1 + d.tau5 * s)), "ei", "vo", "cur_ctrl"),
        ct.summing_junction(inputs=["vo", "-vb"], output="va", name="sum_arm"),
        _gain([[d.kb]], ["wm"], ["vb"], "back_emf"),
        _siso(1 / (d.La * s + d.Ra), "va", "io", "armature"),
        ct.ss([[0.0, 1.0], [0.0, 0.0]], [[0.0, 0.0], [d.km / d.Jm, -1.0 / (N * d.Jm)]],
              np.eye(2), np.zeros((2, 2)), inputs=["io", "Tg"], outputs=["thm", "wm"],
              name="motor"),
        _gain([[d.kg / N, d.cg / N, -d.kg * np_, -d.cg * np_]],
              ["thm", "wm", "th_drive", "w_drive"], ["Tg"], "gearbox"),
        _gain([[d.n_drives * np_, 1.0]], ["Tg", "drive_torque_disturbance_nm"], ["T_ax"],
              "torque_sum"),
        modal_structure(structure),
        _gain(np.eye(3) / DEG, ["th_enc", "w_enc", "th_beam"], list(OUTPUTS), "to_deg"),
    ]
    return ct.interconnect(blocks, inputs=list(INPUTS), outputs=list(OUTPUTS),
                           name="dsn34m")


def _dsn34m_parts(axis: str, elevation_deg: float, overrides: dict
                  ) -> tuple[DriveParams, AxisStructure]:
    """Drive and structure of the 34-m axis with the keyword overrides of
    :func:`dsn34m_velocity_loop` applied (ValueError for an unknown axis or override)."""
    axis = axis.lower()
    if axis not in ("az", "el"):
        raise ValueError(f"axis must be 'az' or 'el' (got {axis!r})")
    overrides = dict(overrides)
    structure = overrides.pop("structure", EL_STRUCTURE if axis == "el" else AZ_STRUCTURE)
    elev_dep = bool(overrides.pop("elevation_dependent", True))
    if "inertia" in overrides:
        structure = replace(structure, inertia=float(overrides.pop("inertia")))
    if "modes" in overrides:
        structure = replace(structure, modes=tuple(overrides.pop("modes")))
    unknown = set(overrides) - _DRIVE_FIELDS
    if unknown:
        raise ValueError(f"unknown dsn34m override(s): {sorted(unknown)}")
    drive = replace(DSN34M_DRIVE, **overrides)
    if axis == "az" and elev_dep:
        structure = az_structure_at_elevation(elevation_deg, structure)
    return drive, structure


def dsn34m_velocity_loop(axis: str, elevation_deg: float = 45.0, **overrides) -> ct.StateSpace:
    """Continuous velocity-loop model of the DSN 34-m antenna (Fig. 2.8-2.10, Ch. 3.2.4).

    Parameters
    ----------
    axis : ``'az'`` or ``'el'``.
    elevation_deg : antenna elevation; only the azimuth model depends on it (Ch. 3.2.4).
    **overrides : any :class:`DriveParams` field (e.g. ``kg=1.7e7``, ``Jm=1.4``), or
        ``structure=AxisStructure(...)`` to replace the structural model (for AZ it is still
        made elevation dependent unless ``elevation_dependent=False``), ``inertia=...`` to
        override only the rigid inertia, ``modes=(FlexMode, ...)`` to override only the modes.

    Returns
    -------
    control.StateSpace with inputs :data:`INPUTS` and outputs :data:`OUTPUTS` (deg, deg/s, N m).
    """
    return velocity_loop_from(*_dsn34m_parts(axis, elevation_deg, overrides))


# --------------------------------------------------------------------------------------------
# Discrete time (eq 2.34-2.40)
# --------------------------------------------------------------------------------------------
def discretize(sys: ct.StateSpace, dt_s: float) -> ct.StateSpace:
    """Zero-order-hold discretization, eq 2.34-2.35 (``A_d = e^{A dt}``, ``B_d = int e^{A t} B``)."""
    if not (dt_s > 0 and math.isfinite(dt_s)):
        raise ValueError(f"dt_s must be > 0 (got {dt_s})")
    return ct.sample_system(sys, dt_s, method="zoh")


def modal_discrete_blocks(omega: float, zeta: float, dt_s: float, book_signs: bool = False):
    """Discrete modal block of eq 2.37 and the input transformation ``S_i`` of eq 2.39.

    Returns ``(A_dmi, S_i)`` so that ``B_dmi = S_i B_mi`` (eq 2.39).  Valid for small damping and
    ``omega dt < pi`` (eq 2.41).  Eq 2.37 as printed (``[[c, -s], [s, c]]``) belongs to the modal
    coordinates with the sign of the first state flipped with respect to eq 2.25/2.27; by default
    the blocks are returned in the eq 2.25 coordinates ``x = [omega q, q_dot]`` (i.e. transformed by
    ``T = diag(-1, 1)``) so that they can be used with :func:`modal_block` directly; with
    ``book_signs=True`` they are returned exactly as printed.
    """
    wt = omega * dt_s
    r = math.exp(-zeta * omega * dt_s)
    c, s = math.cos(wt), math.sin(wt)
    Ad = r * np.array([[c, -s], [s, c]])
    S = np.array([[s, -1.0 + c], [1.0 - c, s]]) / omega
    if not book_signs:
        T = np.diag([-1.0, 1.0])
        Ad = T @ Ad @ T
        S = T @ S @ T
    return Ad, S


# --------------------------------------------------------------------------------------------
# Single-loop control (Ch. 10): drives WITHOUT the velocity (tachometer) feedback
# --------------------------------------------------------------------------------------------
#: Input of the models without a velocity loop: the drive (torque) command.  It replaces the
#: velocity command channel (input 0 of :data:`INPUTS`), so the plant keeps its 3x3 form.
DRIVE_INPUTS = ("drive_cmd", "drive_torque_disturbance_nm", "velocity_input_disturbance_deg_s")


def rigid_torque_plant(inertia: float = 1.0, drive_gain: float = 1.0,
                       with_disturbances: bool = False) -> ct.StateSpace:
    """Rigid antenna without velocity feedback, Fig. 10.1b, eq 10.5: ``phi/tau = 1/(J s^2)``.

    The drive command ``u`` is the torque in the book's units, so that
    ``J phi_ddot = drive_gain * u`` with ``phi`` in deg (``drive_gain = 1``: Fig. 10.1b, where the
    position controller output is the torque).  The torque disturbance (N m about the axis)
    enters as in :func:`rigid_velocity_loop` (``1/(J DEG)`` deg/s^2 per N m).  The third input
    (``velocity_input_disturbance_deg_s``) is kept for the plant's 3x3 form but not connected
    (a zero column): gust model 3 (eq 5.39-5.40, ``F = s/kd``) is a velocity at the input of a
    velocity loop, ``kd`` that loop's velocity-input-to-torque gain (Fig. 5.11); without the
    loop it has no meaning, and added to the torque command it was an acceleration (0.01
    deg/s of it grew the rate 0.01 deg/s every second: audit helper-185, 1).  States
    ``[phi_deg, phi_dot_deg_s]``.

    Returns the SISO ``[drive_cmd] -> [position_deg, rate_deg_s]`` model, or with
    ``with_disturbances=True`` the 3x3 form (inputs :data:`DRIVE_INPUTS`, outputs
    :data:`OUTPUTS`).
    """
    if not (inertia > 0 and drive_gain > 0 and math.isfinite(inertia)
            and math.isfinite(drive_gain)):
        raise ValueError(f"inertia and drive_gain must be finite and > 0 (got {inertia}, "
                         f"{drive_gain})")
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    g = drive_gain / inertia
    if not with_disturbances:
        return ct.ss(A, np.array([[0.0], [g]]), np.eye(2), np.zeros((2, 1)),
                     inputs=["drive_cmd"], outputs=["position_deg", "rate_deg_s"],
                     name="rigid_no_velocity_loop")
    B = np.array([[0.0, 0.0, 0.0], [g, 1.0 / (inertia * DEG), 0.0]])   # (no velocity input)
    C = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    return ct.ss(A, B, C, np.zeros((3, 3)), inputs=list(DRIVE_INPUTS), outputs=list(OUTPUTS),
                 name="rigid_no_velocity_loop")


@built_once
def drive_without_velocity_loop(drive: DriveParams, structure: AxisStructure,
                                normalize: bool = True) -> ct.StateSpace:
    """The 34-m drive of Fig. 2.8 with the velocity feedback removed (Fig. 10.6).

    As in Ch. 10.2, the tachometer feedback is broken (``ktach = 0``) and the rate-loop
    amplifier (``kr (1 + tau2 s)/(s (1 + tau3 s))``, "Amplifier 1" of Fig. 10.5) is replaced by
    a gain; the current loop, motor, gearbox and structure are those of
    :func:`velocity_loop_from`.  The book sets that gain "such that the open loop gain ... is
    equal to 1"; here (``normalize=True``) it is chosen so that at low frequency the encoder
    responds to the drive command ``u`` as ``1/s^2`` (``u`` = 1 gives 1 deg/s^2 of the rigid
    body: the :func:`rigid_torque_plant` form with ``J = 1``), which makes position gains
    comparable between the rigid and 34-m models.  Inputs :data:`DRIVE_INPUTS`, outputs
    :data:`OUTPUTS`; the velocity-loop input ``velocity_input_disturbance_deg_s`` (gust model
    3, eq 5.39-5.40) is not connected, as in :func:`rigid_torque_plant`: there is no velocity
    loop for it to enter (through the amplifier gain it was a drive command, an acceleration:
    audit helper-185, 1).
    """
    d = drive
    s = ct.tf("s")
    np_, N = d.n_pinion, d.N

    def build(gain: float) -> ct.StateSpace:
        blocks = [
            _gain([[gain, 0.0]], ["drive_cmd", "velocity_input_disturbance_deg_s"], ["v2"],
                  "amp_gain"),
            ct.summing_junction(inputs=["v2", "-vc"], output="ei", name="sum_cur"),
            _gain([[d.kc]], ["io"], ["vc"], "cur_sensor"),
            _siso(d.kf * d.ki * (1 + d.tau4 * s) / (s * (1 + d.tau5 * s)), "ei", "vo",
                  "cur_ctrl"),
            ct.summing_junction(inputs=["vo", "-vb"], output="va", name="sum_arm"),
            _gain([[d.kb]], ["wm"], ["vb"], "back_emf"),
            _siso(1 / (d.La * s + d.Ra), "va", "io", "armature"),
            ct.ss([[0.0, 1.0], [0.0, 0.0]], [[0.0, 0.0], [d.km / d.Jm, -1.0 / (N * d.Jm)]],
                  np.eye(2), np.zeros((2, 2)), inputs=["io", "Tg"], outputs=["thm", "wm"],
                  name="motor"),
            _gain([[d.kg / N, d.cg / N, -d.kg * np_, -d.cg * np_]],
                  ["thm", "wm", "th_drive", "w_drive"], ["Tg"], "gearbox"),
            _gain([[d.n_drives * np_, 1.0]], ["Tg", "drive_torque_disturbance_nm"], ["T_ax"],
                  "torque_sum"),
            modal_structure(structure),
            _gain(np.eye(3) / DEG, ["th_enc", "w_enc", "th_beam"], list(OUTPUTS), "to_deg"),
        ]
        return ct.interconnect(blocks, inputs=list(DRIVE_INPUTS), outputs=list(OUTPUTS),
                               name="dsn34m_no_velocity_loop")

    sys = build(1.0)
    if not normalize:
        return sys
    w = 1e-3  # rad/s, far below the drive/structure dynamics: encoder/u = g/s^2 there
    g = abs(complex(sys(1j * w)[0, 0])) * w * w
    return build(1.0 / g)


def dsn34m_no_velocity_loop(axis: str, elevation_deg: float = 45.0, **overrides
                            ) -> ct.StateSpace:
    """34-m antenna without velocity feedback (Ch. 10.2, Fig. 10.6); arguments as
    :func:`dsn34m_velocity_loop`.  Inputs :data:`DRIVE_INPUTS` (drive command normalized to
    ``1/s^2`` at low frequency, see :func:`drive_without_velocity_loop`), outputs :data:`OUTPUTS`.
    """
    return drive_without_velocity_loop(*_dsn34m_parts(axis, elevation_deg, overrides))


# --------------------------------------------------------------------------------------------
# LMT-like 50-m telescope (Ch. 8.5.2-8.5.6)
# --------------------------------------------------------------------------------------------
# The book gives for the Large Millimeter Telescope only: fundamental frequency 1.7 Hz, a
# digital velocity loop at 1 ms with PI gains 300/300 (AZ) and 300/400 (EL) giving a 1.0 Hz
# velocity-loop bandwidth, and an open-loop drive (velocity feedback removed) "scaled to obtain
# maximal velocity of 1 deg/s for 10 V command" (Ch. 8.5.5).  Everything else is chosen here:
#
# * voltage-driven drive lumped at the axis: drive (motor + gear) inertia ``Jd`` reflected to
#   the axis, back-emf damping ``b`` (``Jd dw_d/dt = kv V - b w_d - Tg``) and the gear/shaft
#   spring ``Tg = kg (th_d - th_pinion)``; ``kv = 0.1 deg/s per V * b`` so that 10 V gives
#   1 deg/s at steady state; ``b = (Js + Jd)/tau_m`` with the mechanical time constant
#   ``tau_m = 4 s`` chosen so that the book's PI 300/300 closes the velocity loop at ~1.0 Hz;
#   ``kg`` puts the two-inertia drive mode (drive against the rigid structure) at 6 Hz (a stiff
#   drive, LMT "sturdy"; the locked-structure mode sqrt(kg/Jd) is then 4.9 Hz);
# * structure: axis inertias of a 50-m dish (the 34-m values scaled by (50/34)^5 ~ 7): EL
#   1.0e8, AZ 1.6e8 kg m^2, drive inertia half of that; modes: a dish-rocking fundamental
#   (1.7 Hz EL -- the book's value -- and 1.9 Hz AZ), non-collocated (phi_drive 0.2, encoder 1,
#   beam 1.5), plus two drive-region modes (2.6/2.9 Hz and 3.4/3.8 Hz); damping 2 % / 1.5 %;
# * the velocity loop measures the drive (tachometer) velocity; the encoder is on the axis.
@dataclass(frozen=True)
class LMTDriveParams:
    """Lumped voltage-driven drive of the LMT-like telescope (values chosen, see above)."""

    drive_inertia: float          # Jd, kg m^2 (reflected to the axis)
    tau_m_s: float = 4.0          # mechanical time constant (Js + Jd)/b
    drive_mode_hz: float = 6.0    # two-inertia drive mode sqrt(kg (1/Jd + 1/Js))
    deg_s_per_volt: float = 0.1   # steady-state velocity per volt (10 V -> 1 deg/s)


LMT_EL_STRUCTURE = AxisStructure(
    inertia=1.0e8,
    modes=(FlexMode(1.7, 0.020, 0.6e8, 0.2, 1.0, 1.5),
           FlexMode(2.6, 0.015, 4.0e8, 1.0, 0.3, 0.5),
           FlexMode(3.4, 0.015, 5.0e8, 1.0, -0.3, 0.4)))
LMT_AZ_STRUCTURE = AxisStructure(
    inertia=1.6e8,
    modes=(FlexMode(1.9, 0.020, 1.0e8, 0.2, 1.0, 1.5),
           FlexMode(2.9, 0.015, 6.4e8, 1.0, 0.3, 0.5),
           FlexMode(3.8, 0.015, 8.0e8, 1.0, -0.3, 0.4)))
LMT_DRIVE = {"el": LMTDriveParams(drive_inertia=0.5e8), "az": LMTDriveParams(drive_inertia=0.8e8)}
#: Book velocity-loop PI gains (kp, ki), Ch. 8.5.3.
LMT_VELOCITY_PI = {"az": (300.0, 300.0), "el": (300.0, 400.0)}
#: Outputs of the LMT open loop (the tachometer rate is what the velocity loop measures).
LMT_OPEN_OUTPUTS = ("encoder_deg", "encoder_rate_deg_s", "beam_deg", "tach_rate_deg_s")
LMT_OPEN_INPUTS = ("drive_voltage_v", "drive_torque_disturbance_nm")


@built_once
def lmt50m_open_loop(axis: str) -> ct.StateSpace:
    """Open-loop LMT-like axis (velocity feedback removed, Ch. 8.5.5): inputs
    :data:`LMT_OPEN_INPUTS` (drive voltage V, axis torque disturbance N m), outputs
    :data:`LMT_OPEN_OUTPUTS` (deg, deg/s).  See the comment block above for the chosen values."""
    axis = axis.lower()
    if axis not in ("az", "el"):
        raise ValueError(f"axis must be 'az' or 'el' (got {axis!r})")
    st = LMT_EL_STRUCTURE if axis == "el" else LMT_AZ_STRUCTURE
    d = LMT_DRIVE[axis]
    Js, Jd = st.inertia, d.drive_inertia
    b = (Js + Jd) / d.tau_m_s
    kv = d.deg_s_per_volt * DEG * b
    kg = (2 * math.pi * d.drive_mode_hz) ** 2 / (1 / Jd + 1 / Js)
    drv = ct.ss([[0.0, 1.0], [0.0, -b / Jd]], [[0.0, 0.0], [kv / Jd, -1.0 / Jd]], np.eye(2),
                np.zeros((2, 2)), inputs=["drive_voltage_v", "Tg"], outputs=["thd", "wd"],
                name="drive")
    blocks = [
        drv,
        _gain([[kg, -kg]], ["thd", "th_drive"], ["Tg"], "gear"),
        _gain([[1.0, 1.0]], ["Tg", "drive_torque_disturbance_nm"], ["T_ax"], "torque_sum"),
        modal_structure(st),
        _gain(np.eye(4) / DEG, ["th_enc", "w_enc", "th_beam", "wd"], list(LMT_OPEN_OUTPUTS),
              "to_deg"),
    ]
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # structure.w_drive is not used
        return ct.interconnect(blocks, inputs=list(LMT_OPEN_INPUTS),
                               outputs=list(LMT_OPEN_OUTPUTS), name=f"lmt50m_open_{axis}")


def lmt50m_velocity_loop(axis: str, kp: float | None = None, ki: float | None = None
                         ) -> ct.StateSpace:
    """LMT-like velocity loop closed by the PI of Ch. 8.5.3 (the "P" velocity loop), continuous.

    ``V = kp (u - w_tach) + ki int(u - w_tach)`` (book gains :data:`LMT_VELOCITY_PI`).  The book's
    loop is digital at 1 ms; at that rate the continuous PI is indistinguishable below 50 Hz
    (the exact 1-ms loop is :func:`antenna_pointing.core.lmt.p_velocity_loop_d`).  Returns the
    3x3 plant form: inputs :data:`INPUTS`, outputs :data:`OUTPUTS`.
    """
    axis = axis.lower()
    kp0, ki0 = LMT_VELOCITY_PI.get(axis, (None, None))
    kp = kp0 if kp is None else kp
    ki = ki0 if ki is None else ki
    if kp is None or ki is None:
        raise ValueError(f"axis must be 'az' or 'el' (got {axis!r})")
    return _close_lmt_pi(lmt50m_open_loop(axis), float(kp), float(ki), axis)


def _close_lmt_pi(G: ct.StateSpace, kp: float, ki: float, axis: str) -> ct.StateSpace:
    """Continuous PI velocity loop around the open loop ``G`` (3x3 plant form)."""
    Gs = ct.ss(G)
    A, B, C = np.asarray(Gs.A), np.asarray(Gs.B), np.asarray(Gs.C)
    n = A.shape[0]
    bv, bt = B[:, :1], B[:, 1:2]
    ct_ = C[3:4, :]
    # states [x, z], z_dot = u + vd - tach ; V = kp (u + vd - tach) + ki z
    Acl = np.block([[A - kp * bv @ ct_, ki * bv], [-ct_, np.zeros((1, 1))]])
    Bu = np.vstack([kp * bv, np.ones((1, 1))])
    Bcl = np.hstack([Bu, np.vstack([bt, np.zeros((1, 1))]), Bu])
    Ccl = np.hstack([C[:3, :], np.zeros((3, 1))])
    return ct.ss(Acl, Bcl, Ccl, np.zeros((3, 3)), inputs=list(INPUTS), outputs=list(OUTPUTS),
                 name=f"lmt50m_{axis}")
