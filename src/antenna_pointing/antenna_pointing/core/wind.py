"""Wind disturbance models of the antenna (book Ch. 5): steady torques and wind gusts.

Steady wind (Ch. 5.1)
---------------------
The drive torque of a steady wind is ``T = p A D tau`` (eq 5.1-5.2) with the dynamic pressure
``p = 0.5 rho U^2`` (eq 5.3, ``rho = 1.29 kg/m^3``) and, for the 34-m antenna, ``A D = 30,874 m^3``
(eq 5.4: ``T = U^2 tau / alpha_t``, ``alpha_t = 0.502e-4``; the book prints 0.506e-4).  (The
steady part takes its pressure from ``rho/2 = 0.645 N s^2/m^4`` (eq 5.3), the gust part from
``alpha_p = 0.6126`` (eq 5.30, through ``k_T``): 5 % apart, the book's own inconsistency,
kept.)  The dimensionless coefficients ``tau`` are the Fourier series of eq 5.10 with the
coefficients of Table 5.1: the azimuth (yaw) torque as a function of the yaw angle for EL = 10
and 60 deg, and the elevation (pitch) torque as a function of the elevation angle
(:func:`az_torque_coefficient`, :func:`el_torque_coefficient`, :class:`SteadyWind`).

Wind gusts (Ch. 5.2)
--------------------
Unit white noise is shaped by the Davenport filter ``H`` (eq 5.16) into the gust velocity
``dv_o`` of unit standard deviation (:class:`DavenportFilter`), then scaled:

* model 1 (eq 5.18-5.27): force on the dish ``F_w = k_f dv_o``, ``k_f = 2 k_F alpha v_m^2``
  (``k_F = 0.00223`` in the book's structural-model force scaling: 4.4482 N at 44.7 m/s);
* model 2 (eq 5.28-5.38): torque ``T_w = k_t dv_o`` (eq 5.35);
* model 3 (eq 5.39-5.40): the model-2 torque filtered by ``F(z) = (z-1)/(kd z dt)`` into a
  velocity added at the velocity-loop input, ``kd = 1.1e8 N m s/deg``.

``alpha = sqrt(6 kappa)`` (eq 5.25) with the surface drag coefficient
``kappa = (2.5 ln(z/z0))^-2`` (eq 5.15).  The defaults ``z = 20 m`` (dish centre),
``z0 = 0.15 m`` (Goldstone: 0.1-0.3 m) give ``alpha = 0.200``, the book's value.

Torque units at the plant (interpretation, the book is not explicit)
--------------------------------------------------------------------
``core.plant.VelocityLoopPlant`` takes the torque disturbance as the torque *about the axis* (at the
pinions, see ``core.models``).  The book's ``k_t`` of eq 5.36-5.38 is the torque at one pinion,
``T_w = dT/Np`` with the axis torque ``dT = 2 k_T v_m dv`` and ``dv = alpha v_m dv_o``
(eq 5.33-5.34, 5.24).
With ``k_T = 4661 N s^2/m`` (eq 5.32, ``c_t = 0.25`` for front and side wind; as printed: eq 5.32
with the book's values gives ``0.25 x 0.6126 x pi 34^3/4 = 4728``, 1.4 % more,
:func:`quadratic_law_torque_coefficient`) and ``alpha = 0.2``:

* azimuth: ``k_t = 2 k_T alpha / Np = 44.4 v_m^2`` with ``Np = 42`` (eq 5.37);
* elevation: ``k_t = 294.7 v_m^2`` (eq 5.38) -- the same ``k_T`` then implies an elevation
  pinion ratio ``Np = 6.33``.

Both give the same axis torque ``dT = 2 k_T alpha v_m^2 dv_o = 1864 v_m^2 dv_o`` [N m], which is
what :class:`GustGenerator` feeds to the plant (``az_torque_nm``, ``el_torque_nm``); the book's
pinion gains are available from :func:`pinion_torque_gain`.  The model-3 filter ``F = s/kd`` acts
on the same axis torque: the book's ``kd = 1.1e8 N m s/deg`` agrees in order with the
velocity-input-to-axis-torque gain of our 34-m drive model, ``0.80e8`` (:func:`drive_gain_from_model`).

Model 1 at the plant
--------------------
Two paths are provided; the plant and the nodes use the second:

* :func:`model1_equivalent_disturbance` -- the *rigid-body equivalent*: the moment of the dish force
  about each axis, scaled so that it equals the model-2 axis torque of the same wind
  (``dT = (k_T/k_F) F_w``, i.e. the book's ``c_t = 0.25`` for front and side wind), fed to the
  plant's torque inputs.  This reproduces the rigid-body response exactly but excites the flexible
  modes with the pinion participation instead of the dish participation.
* :func:`dish_force_velocity_loop` -- the *physically better* path: the 34-m velocity loop
  (Fig. 2.9, rebuilt from the ``core.models`` blocks, identical for the three standard inputs) with
  a fourth input, the dish moment, entering the modal structure with the modal displacement *at the
  dish* (``phi_beam`` of :class:`core.models.FlexMode`) instead of at the pinion.  A wind along the
  boresight (front / back) rocks the dish about the elevation axis, a side wind about the azimuth
  axis; :func:`model1_dish_fractions` splits the moment between the dish and the drive-like
  channels by ``cos^2`` / ``sin^2`` of the yaw angle (:func:`model1_plant_disturbance`).
  :class:`core.plant.VelocityLoopPlant` is built on this loop for the 34-m antenna and takes the
  dish moment as ``{az,el}_dish_moment_nm``; :class:`GustGenerator` model 1 produces it, and
  ``wind_disturbance`` publishes it.

Everything is deterministic: the white noise comes from ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.signal as sps
import control as ct

from . import models

__all__ = [
    "RHO_AIR", "ALPHA_P", "AD_34M", "D_34M", "K_T_34M", "K_F_34M", "NP_AZ", "NP_EL", "KD_34M",
    "DAVENPORT_NUM", "DAVENPORT_DEN", "DAVENPORT_FIT_SPEED_M_S", "TABLE_5_1",
    "kmh_to_m_s", "m_s_to_kmh", "dynamic_pressure", "surface_drag_coefficient",
    "gust_alpha", "davenport_spectrum", "davenport_normalized_psd",
    "fourier_coefficient", "az_torque_coefficient", "el_torque_coefficient",
    "steady_torques_nm", "SteadyWind", "davenport_filter_tf", "DavenportFilter",
    "quadratic_law_torque_coefficient", "axis_torque_gain", "pinion_torque_gain",
    "dish_force_gain", "drive_gain_from_model",
    "model1_equivalent_disturbance", "model1_plant_disturbance", "model1_dish_fractions",
    "dish_force_velocity_loop",
    "GustGenerator", "DISTURBANCE_KEYS",
]

RHO_AIR = 1.29            # kg/m^3 (eq 5.3)
AD_34M = 30874.0          # m^3, A*D of the 34-m antenna (Ch. 5.1.2)
D_34M = 34.0              # m
ALPHA_P = 0.6126          # N s^2/m^4, "static air density" of eq 5.30 (k_T, eq 5.32)
#: N s^2/m, quadratic-law torque coefficient (eq 5.32, c_t = 0.25) as the book prints it; eq 5.32
#: with its values gives 4728 (quadratic_law_torque_coefficient(0.25), 1.4 % more)
K_T_34M = 4661.0
K_F_34M = 0.00223         # N s^2/m^2, quadratic-law force coefficient (eq 5.19/5.27)
NP_AZ = 42.0              # axis-to-pinion ratio of eq 5.37
NP_EL = 2.0 * K_T_34M * 0.20 / 294.7   # 6.33: implied by eq 5.38 (see module doc)
KD_34M = 1.1e8            # N m s/deg, drive gain of eq 5.39-5.40
KMH_PER_M_S = 3.6

DISTURBANCE_KEYS = ("az_torque_nm", "el_torque_nm", "az_velocity_deg_s", "el_velocity_deg_s",
                    "az_dish_moment_nm", "el_dish_moment_nm")

#: Davenport filter, eq 5.16 (continuous, s in 1/s).
DAVENPORT_NUM = (3.9021, 230.1426, -686.3151, 3.4197)
DAVENPORT_DEN = (0.331, 38.2997, 224.7118, 22.7788, 0.3538)
#: Mean speed at which eq 5.16 stands for the Davenport spectrum: the book's example speed of
#: Ch. 5.2.1 (8.94 m/s = 20 mph). A fit of the normalized spectra over 0.001-20 Hz gives 9.2 m/s
#: minimax (the fig5_9_davenport_filter scenario's fit_speed_m_s, 0.1-m/s grid), 9.6 m/s least
#: squares (9.8 for the 0.02-s discrete filter; an audit, helper-57), close to it; the book's
#: speed is kept.
DAVENPORT_FIT_SPEED_M_S = 8.94

#: Table 5.1: (alpha_o, a0, a1..a5, b1..b5) for the AZ torque at EL = 10 and 60 deg and the EL torque.
TABLE_5_1 = {
    "az_el10": (180.0, 0.06197, (-0.05198, 0.005744, -0.01203, -0.001404, 0.002014),
                (-0.07083, -0.008286, 0.01181, -0.005739, 0.003556)),
    "az_el60": (180.0, 0.03538, (-0.02233, -0.004266, 0.0003286, -0.001649, -0.000888),
                (-0.009118, -0.005024, 0.0007024, 0.0005609, -0.0007596)),
    "el": (120.0, 0.06066, (-0.03338, 0.0, 0.0, 0.0, 0.0), (0.005447, 0.0, 0.0, 0.0, 0.0)),
}
_AZ_TABLE_ELEVATIONS = (10.0, 60.0)


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------
def _num(name: str, v: Any) -> str | None:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        return f"{name} must be a number (got {v!r})"
    if not math.isfinite(v):
        return f"{name} must be finite (got {v!r})"
    return None


def _nonneg(name: str, v: Any) -> str | None:
    r = _num(name, v)
    if r is None and v < 0:
        r = f"{name} must be >= 0 (got {v})"
    return r


def _pos(name: str, v: Any) -> str | None:
    r = _num(name, v)
    if r is None and v <= 0:
        r = f"{name} must be > 0 (got {v})"
    return r


#: the smallest dish height over terrain roughness, z/z0, for eq 5.15
TERRAIN_MIN_Z_OVER_Z0 = 10.0


def _terrain(z: Any, z0: Any) -> str | None:
    for n, v in (("z_m", z), ("z0_m", z0)):
        r = _pos(n, v)
        if r:
            return r
    if z < TERRAIN_MIN_Z_OVER_Z0 * z0:
        # the log law of eq 5.15 holds well above the roughness height; at z/z0 = 1.001 the
        # gust intensity alpha was 1959 (book: 0.2), a gust std of 17 km/s
        return (f"z_m (height of the dish centre, {z}) must be at least "
                f"{TERRAIN_MIN_Z_OVER_Z0:g} x z0_m (terrain roughness height, {z0}) for the log "
                f"law of eq 5.15 (gust intensity alpha at most "
                f"{math.sqrt(6.0) * 0.4 / math.log(TERRAIN_MIN_Z_OVER_Z0):.2f})")
    return None


# --------------------------------------------------------------------------------------------
# units, pressure, terrain
# --------------------------------------------------------------------------------------------
def kmh_to_m_s(v_kmh: float) -> float:
    """km/h -> m/s (32 km/h = 8.89 m/s, Table 5.2)."""
    return float(v_kmh) / KMH_PER_M_S


def m_s_to_kmh(v_m_s: float) -> float:
    """m/s -> km/h."""
    return float(v_m_s) * KMH_PER_M_S


def dynamic_pressure(speed_m_s: float, rho: float = RHO_AIR) -> float:
    """Wind dynamic pressure ``p = 0.5 rho U^2`` [N/m^2], eq 5.3."""
    return 0.5 * rho * speed_m_s ** 2


def surface_drag_coefficient(z_m: float, z0_m: float) -> float:
    """Surface drag coefficient ``kappa = 1/(2.5 ln(z/z0))^2``, eq 5.15 (``z >= 10 z0 > 0``)."""
    r = _terrain(z_m, z0_m)
    if r:
        raise ValueError(r)
    return 1.0 / (2.5 * math.log(z_m / z0_m)) ** 2


def gust_alpha(z_m: float = 20.0, z0_m: float = 0.15) -> float:
    """``alpha = sqrt(6 kappa)``, eq 5.25 (the gust std is ``alpha v_m``, eq 5.23)."""
    return math.sqrt(6.0 * surface_drag_coefficient(z_m, z0_m))


def davenport_spectrum(f_hz, mean_speed_m_s: float, kappa: float):
    """Davenport spectrum of the gust velocity, eq 5.14, one-sided per Hz [(m/s)^2/Hz].

    ``S = 4800 v_m kappa beta w / (1 + beta^2 w^2)^(4/3)``, ``beta = 600/(pi v_m)``, ``w = 2 pi f``
    (so ``beta w = 1200 f / v_m``); its integral over ``f`` in (0, inf) is ``6 kappa v_m^2``
    (hence eq 5.23/5.25, ``sigma_v = sqrt(6 kappa) v_m``).
    """
    x = 1200.0 * np.asarray(f_hz, dtype=float) / mean_speed_m_s
    return 4800.0 * mean_speed_m_s * kappa * x / (1.0 + x * x) ** (4.0 / 3.0)


def davenport_normalized_psd(f_hz, mean_speed_m_s: float = DAVENPORT_FIT_SPEED_M_S):
    """Davenport spectrum (eq 5.14) scaled to unit variance: ``S / (6 kappa v_m^2)``, per Hz."""
    return davenport_spectrum(f_hz, mean_speed_m_s, 1.0) / (6.0 * mean_speed_m_s ** 2)


# --------------------------------------------------------------------------------------------
# steady wind (Ch. 5.1)
# --------------------------------------------------------------------------------------------
def fourier_coefficient(alpha_deg, table_key: str):
    """Eq 5.10 with the Table 5.1 column ``table_key`` ('az_el10', 'az_el60', 'el')."""
    a_o, a0, a, b = TABLE_5_1[table_key]
    x = np.asarray(alpha_deg, dtype=float)
    out = np.full_like(x, a0, dtype=float)
    for i in range(5):
        arg = 2.0 * math.pi * (i + 1) * x / a_o
        out = out + a[i] * np.sin(arg) + b[i] * np.cos(arg)
    return out if out.ndim else float(out)


def _wrap180(angle_deg: float) -> float:
    """Wrap to (-180, 180]."""
    a = math.fmod(angle_deg, 360.0)
    if a > 180.0:
        a -= 360.0
    elif a <= -180.0:
        a += 360.0
    return a


#: yaw band (deg) next to yaw 0 and 180 in which the fitted yaw torque is tapered to zero
AZ_TORQUE_YAW_TAPER_DEG = 10.0
#: elevation (deg) at which the yaw torque has faded out: the dish looks up, the antenna is near
#: symmetric about its azimuth axis
AZ_TORQUE_ZENITH_EL_DEG = 90.0


def az_torque_coefficient(yaw_deg: float, el_deg: float) -> float:
    """Dimensionless azimuth (yaw) torque, eq 5.10 / Table 5.1 / Fig. 5.5a.

    The table covers yaw 0-180 deg at EL = 10 and 60 deg.  Other yaw angles use the
    anti-symmetry of the yaw torque (Ch. 5.1.3, Fig. 5.7): ``tau(-yaw) = -tau(yaw)``, yaw wrapped
    to (-180, 180].  The Fourier fit is not zero where the anti-symmetry needs it, at yaw 0 and
    180 (-0.0075 at EL 10, +0.022 at EL 60), so the odd extension alone stepped by twice that
    whenever the antenna azimuth crossed the wind direction (3.5e5 N m at 20 m/s, EL 60); within
    ``AZ_TORQUE_YAW_TAPER_DEG`` of yaw 0 and 180 the fit is tapered linearly to zero (our
    assumption; the fit is unchanged elsewhere).  Elevations are interpolated linearly between 10
    and 60 deg, held below 10 deg, and faded linearly to zero from 60 deg to the zenith (our
    assumption: the table gives no other elevations, and a dish looking up has no yaw torque by
    symmetry).
    """
    y = _wrap180(float(yaw_deg))
    sign = -1.0 if y < 0 else 1.0
    a = abs(y)
    taper = min(1.0, a / AZ_TORQUE_YAW_TAPER_DEG, (180.0 - a) / AZ_TORQUE_YAW_TAPER_DEG)
    t10 = fourier_coefficient(a, "az_el10")
    t60 = fourier_coefficient(a, "az_el60")
    e0, e1 = _AZ_TABLE_ELEVATIONS
    el = float(el_deg)
    w = min(max((el - e0) / (e1 - e0), 0.0), 1.0)
    fade = min(1.0, max(0.0, (AZ_TORQUE_ZENITH_EL_DEG - el) / (AZ_TORQUE_ZENITH_EL_DEG - e1)))
    return sign * taper * fade * ((1.0 - w) * t10 + w * t60)


def el_torque_coefficient(el_deg: float, yaw_deg: float = 180.0) -> float:
    """Dimensionless elevation (pitch) torque, eq 5.10 / Table 5.1 / Fig. 5.4-5.5b.

    The table gives the pitch torque for a wind along the dish axis from behind (yaw 180 deg,
    Ch. 5.1.3).  For another yaw angle it is scaled by the along-axis wind component,
    ``-cos(yaw)`` (our assumption: the book gives no other yaw angles), so a front wind reverses it
    and a side wind gives none.
    """
    return float(fourier_coefficient(float(el_deg), "el")) * (-math.cos(math.radians(yaw_deg)))


def steady_torques_nm(direction_deg: float, mean_speed_m_s: float, az_deg: float, el_deg: float,
                      ad_m3: float = AD_34M, rho: float = RHO_AIR) -> tuple[float, float]:
    """Steady (mean) wind torques about the AZ and EL axes, eq 5.2: ``T = p A D tau``.

    Yaw angle ``= direction - azimuth`` (wind direction relative to the antenna azimuth). The
    book calls the yaw "the difference between the antenna azimuth position and the wind
    direction" (Ch. 5.1.3) without its sign, nor the sign of a positive torque; the AZ yaw
    torque is odd in yaw, so the other order flips the sign of the AZ steady torque only.
    """
    p = dynamic_pressure(mean_speed_m_s, rho)
    yaw = _wrap180(direction_deg - az_deg)
    return (p * ad_m3 * az_torque_coefficient(yaw, el_deg),
            p * ad_m3 * el_torque_coefficient(el_deg, yaw))


class SteadyWind:
    """Steady wind from ``direction_deg`` at ``mean_speed_m_s`` (Ch. 5.1, eq 5.1-5.10)."""

    PARAMS = ("direction_deg", "mean_speed_m_s")

    def __init__(self, direction_deg: float = 0.0, mean_speed_m_s: float = 8.89,
                 ad_m3: float = AD_34M, rho: float = RHO_AIR):
        r = self.validate({"direction_deg": direction_deg, "mean_speed_m_s": mean_speed_m_s})
        r = r or _pos("ad_m3", ad_m3) or _pos("rho", rho)
        if r:
            raise ValueError(r)
        self.direction_deg = float(direction_deg)
        self.mean_speed_m_s = float(mean_speed_m_s)
        self.ad_m3, self.rho = float(ad_m3), float(rho)

    def validate(self, changes: dict) -> str | None:
        """None if ``changes`` are acceptable, else the reason."""
        for k, v in changes.items():
            if k == "direction_deg":
                r = _num(k, v)
            elif k == "mean_speed_m_s":
                r = _nonneg(k, v)
            else:
                r = f"unknown parameter {k!r} for SteadyWind (valid: {', '.join(self.PARAMS)})"
            if r:
                return r
        return None

    def set_params(self, **changes) -> None:
        """Apply changes (ValueError and no change if invalid)."""
        r = self.validate(changes)
        if r:
            raise ValueError(r)
        for k, v in changes.items():
            setattr(self, k, float(v))

    def torques(self, az_deg: float, el_deg: float) -> tuple[float, float]:
        """``(az_torque_nm, el_torque_nm)`` at the antenna position (eq 5.2)."""
        return steady_torques_nm(self.direction_deg, self.mean_speed_m_s, az_deg, el_deg,
                                 self.ad_m3, self.rho)


# --------------------------------------------------------------------------------------------
# Davenport filter (eq 5.16-5.17)
# --------------------------------------------------------------------------------------------
def davenport_filter_tf() -> ct.TransferFunction:
    """Continuous Davenport filter ``H(s)`` of eq 5.16 (as printed, not normalized)."""
    return ct.tf(list(DAVENPORT_NUM), list(DAVENPORT_DEN))


class DavenportFilter:
    """Discrete Davenport filter at ``dt_s``, normalized to unit output std for unit white noise.

    The discrete filter is the zero-order-hold discretization of eq 5.16 at ``dt_s``
    (``control.sample_system``; at 0.02 s it is eq 5.17 to the printed digits) scaled by
    ``1/sigma`` where ``sigma^2 = C P C^T + D D^T`` is its stationary output variance for unit
    white noise, ``P`` from the discrete Lyapunov equation ``P = A P A^T + B B^T``.  So the output
    has unit standard deviation at any sample rate, and its spectrum keeps the shape of eq 5.16
    up to the Nyquist frequency -- nearly: the sampled filter's unit variance all lies below the
    Nyquist frequency, while part of eq 5.16's (normalized to unit variance too) lies above it,
    so the normalization puts that power back into the band and at low output rates the
    low-frequency density is above eq 5.16's (1.001x at ``dt`` 0.02 s, 1.010x at 0.1, 1.077x
    at 0.5, 1.123x at 1 s; audit helper-185, 7).  That is the Davenport shape (eq 5.14) of the fit speed
    :data:`DAVENPORT_FIT_SPEED_M_S` only: Davenport's spectrum moves with the mean speed (its
    ``f S`` peak from 0.003 Hz at 2 m/s to 0.043 Hz at 30 m/s) while this one filter, as in the
    book, serves every speed (the gust std scales with the speed, eq 5.23; at 2 m/s the filter
    has 3.3x Davenport's density at 2 Hz, at 30 m/s 0.54x).  (The book's filter is already
    scaled for 0.02 s: ``sigma = 1.007`` there.)
    """

    def __init__(self, dt_s: float = 0.02):
        r = _pos("dt_s", dt_s)
        if r:
            raise ValueError(r)
        self.dt_s = float(dt_s)
        # modal (diagonal) realization: the poles span 0.02-110 rad/s and the companion form of
        # the transfer function makes the Lyapunov equation ill-conditioned at small dt
        sc, _ = ct.canonical_form(ct.ss(davenport_filter_tf()), "modal")
        sd = ct.sample_system(sc, self.dt_s, method="zoh")
        A, B, C, D = (np.asarray(m, dtype=float) for m in (sd.A, sd.B, sd.C, sd.D))
        off = A - np.diag(np.diag(A))
        if np.max(np.abs(off)) < 1e-12 * np.max(np.abs(A)):
            A = np.diag(np.diag(A))          # exactly diagonal (real distinct poles)
        P = sla.solve_discrete_lyapunov(A, B @ B.T)
        var = float((C @ P @ C.T + D @ D.T)[0, 0])
        self.raw_std = math.sqrt(var)
        self.A, self.B = A, B[:, 0].copy()
        self.C, self.D = C[0] / self.raw_std, float(D[0, 0]) / self.raw_std
        self.x = np.zeros(A.shape[0])

    def discrete_tf(self, normalized: bool = True) -> ct.TransferFunction:
        """The discrete filter as a transfer function (``normalized=False``: eq 5.17 form)."""
        k = 1.0 if normalized else self.raw_std
        return ct.tf(ct.ss(self.A, self.B[:, None], k * self.C[None, :], [[k * self.D]],
                           self.dt_s))

    def reset(self, x0=None) -> None:
        self.x = np.zeros_like(self.x) if x0 is None else np.array(x0, dtype=float)

    def stationary_state(self, rng: np.random.Generator) -> np.ndarray:
        """A state drawn from the stationary distribution (start without a transient)."""
        P = sla.solve_discrete_lyapunov(self.A, np.outer(self.B, self.B))
        L = np.linalg.cholesky(P + 1e-12 * np.eye(len(P)) * np.trace(P))
        return L @ rng.standard_normal(len(P))

    def stationary_state_given_output(self, y: float, rng: np.random.Generator) -> np.ndarray:
        """A state drawn from the stationary distribution conditioned on ``C x = y`` (a filter
        at a new sample period that continues the gust another filter has reached)."""
        P = sla.solve_discrete_lyapunov(self.A, np.outer(self.B, self.B))
        pc = P @ self.C
        s = float(self.C @ pc)
        mean = pc * (float(y) / s)
        cov = P - np.outer(pc, pc) / s
        lam, vec = np.linalg.eigh(0.5 * (cov + cov.T))
        return mean + vec @ (np.sqrt(np.clip(lam, 0.0, None)) * rng.standard_normal(len(lam)))

    def step(self, w: float) -> float:
        """One sample: white-noise input ``w`` -> gust ``dv_o`` (unit std)."""
        y = float(self.C @ self.x) + self.D * w
        self.x = self.A @ self.x + self.B * w
        return y

    def filter(self, w) -> np.ndarray:
        """Filter a whole white-noise sequence (continuing from the current state)."""
        w = np.asarray(w, dtype=float)
        A, B, C, D = self.A, self.B, self.C, self.D
        if np.count_nonzero(A - np.diag(np.diag(A))) == 0:
            # modal realization with real poles: independent first-order recursions
            out = D * w
            for i, a in enumerate(np.diag(A)):
                # x_i[k+1] = a x_i[k] + b w[k]; lfilter (DF-II transposed) output = x_i[k]
                xi, zf = sps.lfilter([0.0, B[i]], [1.0, -a], w, zi=[self.x[i]])
                out = out + C[i] * xi
                self.x[i] = zf[0]
            return out
        out = np.empty_like(w)
        x = self.x
        for k, wk in enumerate(w):
            out[k] = C @ x + D * wk
            x = A @ x + B * wk
        self.x = x
        return out

    def magnitude(self, f_hz) -> np.ndarray:
        """|H_d(e^{j 2 pi f dt})| of the normalized discrete filter."""
        z = np.exp(1j * 2 * np.pi * np.asarray(f_hz, dtype=float) * self.dt_s)
        n = self.A.shape[0]
        return np.abs(np.array([self.C @ np.linalg.solve(zi * np.eye(n) - self.A, self.B)
                                + self.D for zi in np.atleast_1d(z)]))

    def one_sided_psd(self, f_hz) -> np.ndarray:
        """One-sided output PSD per Hz for unit-variance white input: ``2 dt |H_d|^2``."""
        return 2.0 * self.dt_s * self.magnitude(f_hz) ** 2


# --------------------------------------------------------------------------------------------
# gains (eq 5.27, 5.32-5.38, 5.39)
# --------------------------------------------------------------------------------------------
def quadratic_law_torque_coefficient(c_t: float = 0.25, diameter_m: float = D_34M,
                                     alpha_p: float = ALPHA_P) -> float:
    """Eq 5.32: ``k_T = c_t alpha_p A D = c_t alpha_p pi D^3 / 4`` [N s^2/m] (``alpha_p`` of
    eq 5.30).  For the 34-m (``c_t`` 0.25, D 34 m) 4728; the book prints 4661 (1.4 % less),
    and :data:`K_T_34M` is the printed value (audit helper-185, 5)."""
    return c_t * alpha_p * math.pi * diameter_m ** 3 / 4.0


def axis_torque_gain(mean_speed_m_s: float, alpha: float = 0.2, k_T: float = K_T_34M) -> float:
    """Axis gust torque per unit ``dv_o``: ``2 k_T alpha v_m^2`` [N m] (eq 5.33 with 5.24)."""
    return 2.0 * k_T * alpha * mean_speed_m_s ** 2


def pinion_torque_gain(axis: str, mean_speed_m_s: float, alpha: float = 0.2,
                       k_T: float = K_T_34M) -> float:
    """The book's pinion torque gain ``k_t`` (eq 5.36): 44.4 v^2 (AZ, eq 5.37), 294.7 v^2 (EL, 5.38)."""
    np_ = {"az": NP_AZ, "el": NP_EL}[axis]
    return axis_torque_gain(mean_speed_m_s, alpha, k_T) / np_


def dish_force_gain(mean_speed_m_s: float, alpha: float = 0.2, k_F: float = K_F_34M) -> float:
    """``k_f = 2 k_F alpha v_m^2`` (eq 5.27; 34-m: 0.000892 v_m^2, book force scaling)."""
    return 2.0 * k_F * alpha * mean_speed_m_s ** 2


def drive_gain_from_model(axis: str = "el", f_hz: float = 0.03) -> float:
    """Drive gain ``kd`` of our 34-m velocity-loop model, N m s/deg (the book's Fig. 5.11 method).

    ``Fd(s) = kd/s`` from the velocity input to the axis torque is obtained as the ratio of the
    encoder responses to the velocity input and to the torque input, ``|G_v/G_T| * w``, at a
    frequency well inside the bandwidth.  Book (its own drive model): 1.1e8.
    """
    sys = models.dsn34m_velocity_loop(axis)
    w = 2 * math.pi * f_hz
    g = sys(1j * w)
    return float(abs(g[0, 2] / g[0, 1]) * w)


def model1_equivalent_disturbance(dish_force_n: float, mean_speed_m_s: float | None = None,
                                  k_T: float = K_T_34M, k_F: float = K_F_34M) -> dict:
    """Model-1 dish force -> equivalent plant torque inputs (rigid-body equivalent).

    The moment of the gust force about each axis is ``(k_T/k_F) F_w`` so that, for the same wind,
    it equals the model-2 axis torque (``c_t = 0.25`` for front and side wind, eq 5.32); it is
    returned as ``{'az_torque_nm', 'el_torque_nm'}`` for :meth:`VelocityLoopPlant.step`.
    (``mean_speed_m_s`` is unused: ``F_w`` already contains ``v_m^2``; kept for symmetry.)
    """
    m = dish_force_n * k_T / k_F
    return {"az_torque_nm": m, "el_torque_nm": m}


def model1_plant_disturbance(dish_force_n: float, yaw_deg: float, k_T: float = K_T_34M,
                             k_F: float = K_F_34M) -> dict:
    """Model-1 dish force -> the plant's inputs through the dish (Ch. 5.2.1, eq 5.18-5.27).

    The moment ``M = (k_T/k_F) F_w`` about each axis (:func:`model1_equivalent_disturbance`) is
    split by :func:`model1_dish_fractions`: the part that rocks the dish enters the structure at
    the dish (``{az,el}_dish_moment_nm``, :meth:`VelocityLoopPlant.step`), the rest acts as a
    torque about the axis (``{az,el}_torque_nm``)."""
    m = model1_equivalent_disturbance(dish_force_n, k_T=k_T, k_F=k_F)["el_torque_nm"]
    f_az, f_el = model1_dish_fractions(yaw_deg)
    return {"az_torque_nm": (1.0 - f_az) * m, "el_torque_nm": (1.0 - f_el) * m,
            "az_dish_moment_nm": f_az * m, "el_dish_moment_nm": f_el * m}


def model1_dish_fractions(yaw_deg: float) -> tuple[float, float]:
    """Fraction of the dish moment that rocks the dish about (AZ, EL): ``(sin^2 yaw, cos^2 yaw)``.

    A wind along the boresight (yaw 0 or 180) rocks the dish about the elevation axis, a side
    wind (yaw 90) about the azimuth axis; the rest of each axis moment acts like a drive torque.
    """
    c2 = math.cos(math.radians(yaw_deg)) ** 2
    return 1.0 - c2, c2


# --------------------------------------------------------------------------------------------
# velocity loop with a dish-moment input (physically better model-1 path)
# --------------------------------------------------------------------------------------------
def _structure_with_dish(structure: models.AxisStructure, scale: float = 1.0) -> ct.StateSpace:
    """Modal structure (eq 2.23-2.32) with inputs ``[T_ax, M_dish]``.

    ``T_ax`` enters mode i with ``phi_drive/m_i`` (as :func:`models.modal_structure`); the dish moment
    ``M_dish`` with ``scale * phi_beam/m_i`` (the modal displacement at the dish/RF beam; the book
    gives no dish participation, ``scale`` lets one vary it).  Both enter the rigid-body mode
    with ``1/J``.
    """
    base = models.modal_structure(structure)
    A, B, C = np.asarray(base.A), np.asarray(base.B), np.asarray(base.C)
    Bd = np.zeros_like(B)
    Bd[1, 0] = 1.0 / structure.inertia
    for i, m in enumerate(structure.modes):
        Bd[2 * (i + 1) + 1, 0] = scale * m.phi_beam / m.modal_inertia
    return ct.ss(A, np.hstack([B, Bd]), C, np.zeros((C.shape[0], 2)),
                 inputs=["T_ax", "M_dish"], outputs=list(base.output_labels), name="structure")


@models.built_once
def dish_force_velocity_loop(axis: str, elevation_deg: float = 45.0,
                             dish_participation_scale: float = 1.0) -> ct.StateSpace:
    """34-m velocity loop (Fig. 2.8-2.9) with a fourth input, the dish moment [N m].

    Rebuilt with the same blocks as :func:`core.models.velocity_loop_from` (so the first three
    inputs behave identically to :func:`core.models.dsn34m_velocity_loop`), with the structure of
    :func:`_structure_with_dish`.  Inputs: ``rate_cmd_deg_s, drive_torque_disturbance_nm,
    velocity_input_disturbance_deg_s, dish_moment_nm``; outputs as :data:`core.models.OUTPUTS`.
    """
    axis = axis.lower()
    if axis not in ("az", "el"):
        raise ValueError(f"axis must be 'az' or 'el' (got {axis!r})")
    structure = models.EL_STRUCTURE if axis == "el" else \
        models.az_structure_at_elevation(elevation_deg)
    d = models.DSN34M_DRIVE
    s = ct.tf("s")
    DEG = models.DEG
    np_, N = d.n_pinion, d.N
    g, si = models._gain, models._siso
    blocks = [
        g([[DEG, DEG]], ["rate_cmd_deg_s", "velocity_input_disturbance_deg_s"], ["u_rad"], "cmd"),
        si(d.k1 * d.k5 / (1 + d.tau1 * s), "u_rad", "v1", "amp"),
        ct.summing_junction(inputs=["v1", "-vt"], output="er", name="sum_rate"),
        g([[d.kt]], ["wm"], ["vt"], "tach"),
        si(d.kr * (1 + d.tau2 * s) / (s * (1 + d.tau3 * s)), "er", "v2", "rate_ctrl"),
        ct.summing_junction(inputs=["v2", "-vc"], output="ei", name="sum_cur"),
        g([[d.kc]], ["io"], ["vc"], "cur_sensor"),
        si(d.kf * d.ki * (1 + d.tau4 * s) / (s * (1 + d.tau5 * s)), "ei", "vo", "cur_ctrl"),
        ct.summing_junction(inputs=["vo", "-vb"], output="va", name="sum_arm"),
        g([[d.kb]], ["wm"], ["vb"], "back_emf"),
        si(1 / (d.La * s + d.Ra), "va", "io", "armature"),
        ct.ss([[0.0, 1.0], [0.0, 0.0]], [[0.0, 0.0], [d.km / d.Jm, -1.0 / (N * d.Jm)]],
              np.eye(2), np.zeros((2, 2)), inputs=["io", "Tg"], outputs=["thm", "wm"],
              name="motor"),
        g([[d.kg / N, d.cg / N, -d.kg * np_, -d.cg * np_]],
          ["thm", "wm", "th_drive", "w_drive"], ["Tg"], "gearbox"),
        g([[d.n_drives * np_, 1.0]], ["Tg", "drive_torque_disturbance_nm"], ["T_ax"],
          "torque_sum"),
        g([[1.0]], ["dish_moment_nm"], ["M_dish"], "dish"),
        _structure_with_dish(structure, dish_participation_scale),
        g(np.eye(3) / DEG, ["th_enc", "w_enc", "th_beam"], list(models.OUTPUTS), "to_deg"),
    ]
    return ct.interconnect(blocks, inputs=list(models.INPUTS) + ["dish_moment_nm"],
                           outputs=list(models.OUTPUTS), name="dsn34m_dish")


# --------------------------------------------------------------------------------------------
# gust generator
# --------------------------------------------------------------------------------------------
class GustGenerator:
    """Wind-gust disturbance at the plant inputs, one sample per ``step()`` (Ch. 5.2, Fig. 5.8).

    Parameters
    ----------
    model : 1 (force on the dish), 2 (torque at the drives), 3 (velocity at the velocity-loop input).
    mean_speed_m_s : mean wind speed ``v_m`` (>= 0).
    dt_s : sample period (fixed; the Davenport filter is discretized and normalized for it).
    seed : white-noise seed (identical seed -> identical series).
    z_m, z0_m : dish-centre height and terrain roughness height (eq 5.15), ``z >= 10 z0 > 0``.
    k_T : quadratic-law torque coefficient (eq 5.32), default 4661 N s^2/m (34-m, ``c_t = 0.25``).
    k_F : quadratic-law force coefficient (eq 5.19), default 0.00223 (book's force scaling).
    kd_nms_deg : drive gain of filter F (eq 5.39-5.40), default 1.1e8.
    direction_deg : wind direction (model 1: the yaw angle with the antenna azimuth decides the dish fractions,
        :func:`model1_dish_fractions`; not used by models 2 and 3, which use ``c_t = 0.25`` for any
        direction as the book does).

    AZ and EL get independent white-noise streams (models 2 and 3); model 1 has a single gust
    force on the dish (one stream) acting on both axes.  The filters start from a draw of their
    stationary distribution (no start-up transient).

    ``step(antenna_az_deg)`` returns the plant's disturbance inputs :data:`DISTURBANCE_KEYS`
    (model 1: the dish moment split between the dish and the axis torque by the yaw angle
    ``direction_deg - antenna_az_deg``, :func:`model1_plant_disturbance`), ``dish_force_n`` the
    model-1 force ``F_w`` (eq 5.26) and ``dv_az``, ``dv_el`` the unit-std gust velocities.  Use
    :meth:`plant_disturbance` for only the plant keys.
    """

    PARAMS = ("model", "mean_speed_m_s", "seed", "z_m", "z0_m", "k_T", "k_F", "kd_nms_deg",
              "direction_deg")

    def __init__(self, model: int = 2, mean_speed_m_s: float = 8.89, dt_s: float = 0.02,
                 seed: int = 0, z_m: float = 20.0, z0_m: float = 0.15, k_T: float = K_T_34M,
                 k_F: float = K_F_34M, kd_nms_deg: float = KD_34M, direction_deg: float = 0.0):
        p = dict(model=model, mean_speed_m_s=mean_speed_m_s, seed=seed, z_m=z_m, z0_m=z0_m,
                 k_T=k_T, k_F=k_F, kd_nms_deg=kd_nms_deg, direction_deg=direction_deg)
        r = self._validate_full(p)
        if r:
            raise ValueError(r)
        self._p = {k: (int(v) if k in ("model", "seed") else float(v)) for k, v in p.items()}
        self._gains = None        # (axis torque gain, dish force gain) of the current params
        self.dt_s = float(dt_s)
        self._filters = [DavenportFilter(dt_s), DavenportFilter(dt_s)]
        self._reseed(self._p["seed"])

    # -- parameters ---------------------------------------------------------------------------
    def params(self) -> dict:
        return dict(self._p)

    def __getattr__(self, name):
        p = self.__dict__.get("_p")
        if p is not None and name in p:
            return p[name]
        raise AttributeError(name)

    @property
    def alpha(self) -> float:
        """``sqrt(6 kappa)`` (eq 5.25) for the current terrain."""
        return gust_alpha(self._p["z_m"], self._p["z0_m"])

    def _validate_full(self, p: dict) -> str | None:
        m = p["model"]
        if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m not in (1, 2, 3):
            return f"model must be 1 (dish force), 2 (drive torque) or 3 (velocity input) (got {m!r})"
        s = p["seed"]
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            return f"seed must be a non-negative integer (got {s!r})"
        r = (_nonneg("mean_speed_m_s", p["mean_speed_m_s"]) or _terrain(p["z_m"], p["z0_m"])
             or _pos("k_T", p["k_T"]) or _pos("k_F", p["k_F"])
             or _pos("kd_nms_deg", p["kd_nms_deg"]) or _num("direction_deg", p["direction_deg"]))
        return r

    def validate(self, changes: dict) -> str | None:
        """None if ``changes`` (merged with the current values) are acceptable, else the reason."""
        for k in changes:
            if k not in self.PARAMS:
                return f"unknown parameter {k!r} for GustGenerator (valid: {', '.join(self.PARAMS)})"
        return self._validate_full({**self._p, **changes})

    def set_params(self, **changes) -> None:
        """Apply changes (ValueError, nothing changed, if invalid).

        The filter states are kept, so the unit gust ``dv_o`` continues smoothly; a speed or terrain
        change rescales the outputs from the next step (the physical effect).  Model 3 differentiates
        ``dv_o`` (not the scaled torque), so a gain change causes no velocity spike.  A new ``seed``
        restarts the white-noise stream (filter states kept).
        """
        r = self.validate(changes)
        if r:
            raise ValueError(r)
        for k, v in changes.items():
            self._p[k] = int(v) if k in ("model", "seed") else float(v)
        self._gains = None
        if "seed" in changes:
            self._rng = np.random.default_rng(self._p["seed"])

    def set_dt(self, dt_s: float) -> None:
        """A new sample period (eq 5.17 is discretized for it): new filters whose states are
        drawn conditioned on the gusts reached, so the output continues without a jump (a
        fresh stationary draw stepped the torque by ~0.8 sigma); the white-noise stream goes
        on."""
        r = _pos("dt_s", dt_s)
        if r:
            raise ValueError(r)
        if float(dt_s) == self.dt_s:
            return          # (it drew new states, and the white-noise stream moved on)
        new = [DavenportFilter(dt_s), DavenportFilter(dt_s)]
        ratio = float(dt_s) / self.dt_s
        for i, (old, f) in enumerate(zip(self._filters, new)):
            y_next = float(old.C @ old.x)       # where the old filter goes next: the new start
            f.x = f.stationary_state_given_output(y_next, self._rng)
            # model 3 differentiates dv_o over one period: the last output is moved back to one
            # NEW period before y_next (it is one old period before), else the first velocity
            # is a dt_old difference over dt_new (3.4 sigma from 0.02 to 0.002 s, audit F3)
            self._dv_prev[i] = y_next - (y_next - self._dv_prev[i]) * ratio
        self._filters = new
        self.dt_s = float(dt_s)

    def _reseed(self, seed: int) -> None:
        self._rng = np.random.default_rng(seed)
        for f in self._filters:
            f.x = f.stationary_state(self._rng)
        self._dv_prev = [float(f.C @ f.x) for f in self._filters]

    def reset(self, seed: int | None = None, dt_s: float | None = None) -> None:
        """Restart the series (with ``seed`` or the current one; at the sample period ``dt_s``
        or the current one): the series a new generator with these values gives.  A lock-step
        node restarted with its plant goes back to its first-tick period this way (its filters
        were re-discretized for the measured tick period, :meth:`set_dt`, and a restart on
        those gave another first sample than the first run: audit helper-115)."""
        if dt_s is not None:
            r = _pos("dt_s", dt_s)
            if r:
                raise ValueError(r)
        if seed is not None:
            self.set_params(seed=seed)
        if dt_s is not None and float(dt_s) != self.dt_s:
            self._filters = [DavenportFilter(dt_s), DavenportFilter(dt_s)]
            self.dt_s = float(dt_s)
        self._reseed(self._p["seed"])

    # -- gains ----------------------------------------------------------------------------------
    def _gain_pair(self) -> tuple[float, float]:
        # eq 5.25-5.26 / 5.33 depend on the parameters only: computed once per change
        if self._gains is None:
            a, v = self.alpha, self._p["mean_speed_m_s"]
            self._gains = (axis_torque_gain(v, a, self._p["k_T"]),
                           dish_force_gain(v, a, self._p["k_F"]))
        return self._gains

    def axis_torque_gain(self) -> float:
        return self._gain_pair()[0]

    def dish_force_gain(self) -> float:
        return self._gain_pair()[1]

    # -- stepping -------------------------------------------------------------------------------
    def step(self, antenna_az_deg: float = 0.0) -> dict:
        """One sample of the gust disturbances (see the class docstring); ``antenna_az_deg``
        sets the model-1 yaw angle ``direction_deg - antenna_az_deg`` (a non-finite azimuth
        counts as 0: inf raised a math domain error, NaN gave NaN torques)."""
        if not math.isfinite(antenna_az_deg):
            antenna_az_deg = 0.0
        w = self._rng.standard_normal(2)
        dv = [self._filters[0].step(w[0]), self._filters[1].step(w[1])]
        m = self._p["model"]
        out = dict.fromkeys(DISTURBANCE_KEYS, 0.0)
        out["dish_force_n"] = 0.0
        out["dv_az"], out["dv_el"] = dv
        if m == 2:
            kt = self.axis_torque_gain()
            out["az_torque_nm"], out["el_torque_nm"] = kt * dv[0], kt * dv[1]
        elif m == 3:
            kt = self.axis_torque_gain()
            k = kt / (self._p["kd_nms_deg"] * self.dt_s)            # eq 5.40
            out["az_velocity_deg_s"] = k * (dv[0] - self._dv_prev[0])
            out["el_velocity_deg_s"] = k * (dv[1] - self._dv_prev[1])
        else:
            f = self.dish_force_gain() * dv[1]                       # eq 5.26
            out["dish_force_n"] = f
            out.update(model1_plant_disturbance(
                f, self._p["direction_deg"] - antenna_az_deg, k_T=self._p["k_T"],
                k_F=self._p["k_F"]))
        self._dv_prev = dv
        return out

    @staticmethod
    def plant_disturbance(sample: dict) -> dict:
        """Only the keys :meth:`VelocityLoopPlant.step` accepts."""
        return {k: sample[k] for k in DISTURBANCE_KEYS}

    def series(self, n: int) -> dict[str, np.ndarray]:
        """``n`` samples as arrays (same as calling :meth:`step` ``n`` times)."""
        rows = [self.step() for _ in range(int(n))]
        return {k: np.array([r[k] for r in rows]) for k in rows[0]} if rows else {}
