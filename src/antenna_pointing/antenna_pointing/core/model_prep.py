"""Velocity-loop design models for the model-based controllers (book Ch. 6.2, eq 6.1-6.7).

The LQG (Ch. 8) and H-infinity (Ch. 9) controllers are tuned on a velocity-loop model in the
coordinates of Ch. 6.2:

1. modal coordinates (:func:`modal_form`, Ch. 6.2.1 / eq 2.25): block-diagonal state matrix,
   one 2x2 block ``[[0, w], [-w, -2 zeta w]]`` per complex mode (eq 2.25), a 1x1 block per real
   pole, the rigid-body (zero) poles first, the flexible modes sorted by natural frequency;
2. the antenna position as the first state (:func:`position_first`, eq 6.1-6.3,
   ``x_p = P x_m``, ``P = [C_m; 0 I]``);
3. augmentation with the integral of the position (:func:`augment_integral`, eq 6.4-6.7).

Modal scaling: each complex mode is scaled so that its input matrix is ``[0, b]^T`` (as eq 2.25)
and ``|B_i| = |C_i|`` (the input and output norms of the mode are equal, "balanced modal"
scaling); the weights ``q_f`` of eq 8.26 then act on comparable state magnitudes.

:func:`design_model_34m` builds the discrete design model of the 34-m AZ or EL velocity loop at
the servo period from the plant's own continuous model
(:meth:`~antenna_pointing.core.plant.VelocityLoopPlant.axis_models`) at run time: never from
hard-coded numbers, so re-tuned modes are picked up automatically.

File format (:func:`save_design_model` / :func:`load_design_model`): ``.npz`` with arrays
``A, B, C, D``, scalar ``dt`` (s, 0 = continuous), strings ``axis`` ('az' | 'el' | ''),
``notes``, and optional ``n_rigid`` (number of rigid-body states at the front) and
``mode_sizes`` (int array, sizes of the modal blocks after the rigid states) when the model is
already in modal coordinates; or ``.json`` with the same keys (matrices as nested lists).
Input: velocity (rate) command in deg/s; output: encoder angle in deg.
"""

from __future__ import annotations

import json
import zipfile
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import control as ct
import numpy as np

__all__ = [
    "DesignModel",
    "modal_form",
    "position_first",
    "augment_integral",
    "design_model_34m",
    "prepare_design_model",
    "real_poles_after_modes",
    "siso_rate_to_encoder",
    "save_design_model",
    "load_design_model",
    "same_file",
    "SERVO_DT_S",
]

#: Servo sampling period (Ch. 11.1.1).
SERVO_DT_S = 0.02
_ZERO_POLE_TOL = 1e-7


@dataclass(frozen=True)
class DesignModel:
    """A SISO velocity-loop design model (rate command deg/s -> encoder deg).

    ``A, B, C, D`` numpy arrays (B n x 1, C 1 x n, D 1 x 1); ``dt_s`` the sampling period
    (0 = continuous); ``axis`` 'az' / 'el' / ''; ``notes`` free text.
    ``n_rigid``: number of rigid-body (integrator) states at the front, ``mode_sizes``: sizes
    (1 or 2) of the modal blocks that follow (flexible / real modes, ascending frequency) --
    both ``None`` unless the model is in the modal coordinates of :func:`modal_form`.
    ``position_first``: True when state 0 is the encoder angle (eq 6.1).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt_s: float = 0.0
    axis: str = ""
    notes: str = ""
    n_rigid: int | None = None
    mode_sizes: tuple[int, ...] | None = None
    position_first: bool = False
    mode_freqs_hz: tuple[float, ...] | None = field(default=None, compare=False)

    def __post_init__(self):
        A = np.atleast_2d(np.asarray(self.A, dtype=float))
        n = A.shape[0]
        B = np.asarray(self.B, dtype=float).reshape(n, -1)
        C = np.asarray(self.C, dtype=float).reshape(-1, n)
        D = np.asarray(self.D, dtype=float).reshape(C.shape[0], B.shape[1])
        if A.shape != (n, n):
            raise ValueError(f"A must be square (got {A.shape})")
        if B.shape[1] != 1 or C.shape[0] != 1:
            raise ValueError("design model must be SISO (rate command -> encoder)")
        for name, M in (("A", A), ("B", B), ("C", C), ("D", D)):
            if not np.all(np.isfinite(M)):
                raise ValueError(f"{name} contains non-finite values")
        if not (self.dt_s >= 0 and math.isfinite(self.dt_s)):
            raise ValueError(f"dt_s must be >= 0 (got {self.dt_s})")
        # audit helper-76, L5: n_rigid / mode_sizes were not checked against the state count;
        # design_lqg then reported the mismatch as "no stabilizing controller"
        reason = _modal_layout_reason(self.n_rigid, self.mode_sizes, n)
        if reason:
            raise ValueError(reason)
        for name, M in (("A", A), ("B", B), ("C", C), ("D", D)):
            M.setflags(write=False)
            object.__setattr__(self, name, M)

    @property
    def nstates(self) -> int:
        return self.A.shape[0]

    @property
    def is_discrete(self) -> bool:
        return self.dt_s > 0

    def to_ss(self) -> ct.StateSpace:
        """The model as a python-control system (discrete if ``dt_s > 0``)."""
        if self.is_discrete:
            return ct.ss(self.A, self.B, self.C, self.D, self.dt_s)
        return ct.ss(self.A, self.B, self.C, self.D)

    def mode_slices(self) -> list[slice]:
        """State slices of the flexible/real modal blocks (after the rigid-body states)."""
        if self.mode_sizes is None or self.n_rigid is None:
            raise ValueError("model is not in modal coordinates (use modal_form)")
        out, k = [], self.n_rigid
        for s in self.mode_sizes:
            out.append(slice(k, k + s))
            k += s
        return out


def _modal_layout_reason(n_rigid, mode_sizes, n: int) -> str | None:
    """Why ``n_rigid`` / ``mode_sizes`` are no modal layout of ``n`` states (None: they are):
    ``n_rigid`` an integer in 0..n, each block size 1 (a real pole) or 2 (a mode, eq 2.25), and
    ``n_rigid + sum(mode_sizes) == n`` when both are given."""
    def is_int(v):
        return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))
    if n_rigid is not None and not (is_int(n_rigid) and 0 <= n_rigid <= n):
        return f"n_rigid must be an integer in 0..{n} (the state count; got {n_rigid!r})"
    if mode_sizes is not None:
        sizes = list(mode_sizes)
        if not all(is_int(k) and k in (1, 2) for k in sizes):
            return (f"mode_sizes must be 1 (a real pole) or 2 (a mode, eq 2.25) each (got "
                    f"{sizes!r})")
        if n_rigid is not None and n_rigid + sum(sizes) != n:
            return (f"n_rigid {n_rigid} + mode_sizes {sizes} = {n_rigid + sum(sizes)} states, "
                    f"but the model has {n}")
    return None


def siso_rate_to_encoder(sys: ct.StateSpace) -> ct.StateSpace:
    """SISO part rate command (input 0) -> encoder angle (output 0) of a models.py system."""
    s = ct.ss(sys)
    return ct.ss(s.A, s.B[:, :1], s.C[:1, :], s.D[:1, :1], s.dt)


# --------------------------------------------------------------------------------------------
# Ch. 6.2.1: modal coordinates
# --------------------------------------------------------------------------------------------

def _book_block(wn: float, zeta: float) -> np.ndarray:
    return np.array([[0.0, wn], [-wn, -2.0 * zeta * wn]])


def _real_basis(M: np.ndarray, lam: complex) -> np.ndarray:
    """Real 2x2 basis [Re v, Im v] of the eigenvector of M for eigenvalue lam."""
    w, V = np.linalg.eig(M)
    k = int(np.argmin(np.abs(w - lam)))
    v = V[:, k]
    return np.column_stack([v.real, v.imag])


def modal_form(sys, zero_tol: float = _ZERO_POLE_TOL, axis: str = "", notes: str = ""
               ) -> tuple[DesignModel, np.ndarray]:
    """Transform a continuous SISO model into modal coordinates (Ch. 6.2.1, eq 2.25).

    Returns ``(model, T)`` with ``x_m = T x``.  Rigid-body poles (``|lambda| < zero_tol``) come
    first as 1x1 blocks; the other modes follow sorted by natural frequency (complex modes as
    the 2x2 block of eq 2.25 with ``B_i = [0, b]^T``, ``|B_i| = |C_i|``; real poles as 1x1
    blocks scaled so that ``|B_i| = |C_i|``).  Requires diagonalizable ``A`` (distinct poles).
    :func:`prepare_design_model` then puts the real poles below the lowest mode after the modes
    (:func:`real_poles_after_modes`).
    """
    s = ct.ss(sys)
    if s.isdtime(strict=True):
        raise ValueError("modal_form expects a continuous model (reduce/transform, then "
                         "discretize)")
    A, B, C, D = (np.asarray(M, dtype=float) for M in (s.A, s.B, s.C, s.D))
    if B.shape[1] != 1 or C.shape[0] != 1:
        raise ValueError("modal_form expects a SISO model")
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) > 1e12:
        raise ValueError("A is not diagonalizable (repeated poles); cannot form modal model")
    # pick one eigenvalue per mode: zeros, reals, complex with Im > 0
    zeros = [i for i in range(len(lam)) if abs(lam[i]) < zero_tol]
    reals = [i for i in range(len(lam)) if abs(lam[i]) >= zero_tol and abs(lam[i].imag) <= 1e-9
             * max(1.0, abs(lam[i]))]
    cplx = [i for i in range(len(lam)) if lam[i].imag > 1e-9 * max(1.0, abs(lam[i]))]
    modes = [("r", i) for i in reals] + [("c", i) for i in cplx]
    modes.sort(key=lambda m: abs(lam[m[1]]))
    Vinv = np.linalg.inv(V)
    rows = []       # rows of T (x_m = T x)
    sizes = []
    freqs = []
    for i in zeros:
        # the rigid-body left eigenvector (scaled below so that its C entry is 1)
        rows.append(np.real_if_close(Vinv[i]).real.reshape(1, -1))
    n_rigid = len(zeros)
    blocks_A = [np.zeros((1, 1))] * n_rigid
    for kind, i in modes:
        if kind == "r":
            rows.append(np.real(Vinv[i]).reshape(1, -1))
            blocks_A.append(np.array([[lam[i].real]]))
            sizes.append(1)
            freqs.append(float(abs(lam[i])) / (2 * math.pi))     # (a float, as documented)
        else:
            # real invariant subspace of the pair (rows of T): Re/Im of the left eigenvector
            Ti = np.vstack([Vinv[i].real, Vinv[i].imag])
            Ai = Ti @ A @ np.linalg.pinv(Ti)
            wn = abs(lam[i])
            zeta = -lam[i].real / wn
            Ab = _book_block(wn, zeta)
            # similarity S with S Ai S^-1 = Ab: S = Wb W^-1 with W, Wb real eigen-bases
            S = _real_basis(Ab, lam[i]) @ np.linalg.inv(_real_basis(Ai, lam[i]))
            rows.append(S @ Ti)
            blocks_A.append(Ab)
            sizes.append(2)
            # audit helper-76, L8: np.float64 was stored, the field is a float tuple
            freqs.append(float(wn) / (2 * math.pi))
    T = np.vstack(rows)
    Am = T @ A @ np.linalg.inv(T)
    Bm = T @ B
    Cm = C @ np.linalg.inv(T)
    # --- normalization per block ---------------------------------------------------------
    k = 0
    Sfull = np.eye(T.shape[0])
    for _ in range(n_rigid):  # rigid body: scale so that C_m = 1 (state = its encoder angle)
        c = Cm[0, k]
        if abs(c) > 1e-300:
            Sfull[k, k] = c
        k += 1
    for sz, Ab in zip(sizes, blocks_A[n_rigid:]):
        sl = slice(k, k + sz)
        b, c = Bm[sl, 0], Cm[0, sl]
        if sz == 1:
            nb, nc = abs(b[0]), abs(c[0])
            g = math.sqrt(nc / nb) if nb > 0 and nc > 0 else 1.0
            Sfull[k, k] = g * (1.0 if b[0] >= 0 else -1.0)
        else:
            # commutant of Ab: M = alpha I + beta Ab; choose M b = [0, +|.|]
            Abb = Ab @ b
            alpha, beta = Abb[0], -b[0]
            M = alpha * np.eye(2) + beta * Ab
            if np.linalg.norm(M) < 1e-300 or abs(np.linalg.det(M)) < 1e-300:
                M = np.eye(2)
            Mb = M @ b
            if Mb[1] < 0:
                M = -M
            # balance |M b| with |c M^-1|
            nb = np.linalg.norm(M @ b)
            nc = np.linalg.norm(c @ np.linalg.inv(M))
            if nb > 0 and nc > 0:
                M = M * math.sqrt(nc / nb)
            Sfull[sl, sl] = M
        k += sz
    T = Sfull @ T
    Ti = np.linalg.inv(T)
    Am = T @ A @ Ti
    # clean the numerically-zero couplings of the block diagonal
    mask = np.zeros_like(Am, dtype=bool)
    k = 0
    for sz in [1] * n_rigid + sizes:
        mask[k:k + sz, k:k + sz] = True
        k += sz
    Am = np.where(mask, Am, 0.0)
    model = DesignModel(Am, T @ B, C @ Ti, D, 0.0, axis, notes, n_rigid, tuple(sizes), False,
                        tuple(freqs))
    return model, T


# --------------------------------------------------------------------------------------------
# Ch. 6.2.2 / 6.2.3: position as the first state, integral augmentation
# --------------------------------------------------------------------------------------------

def position_first(model: DesignModel) -> tuple[DesignModel, np.ndarray]:
    """Eq 6.1-6.3: ``x_p = P x_m``, ``P = [C_m; 0_{n-1,1} I_{n-1}]`` (position = first state).

    Requires ``C_m[0] != 0`` (the first modal state -- the rigid-body mode of
    :func:`modal_form` -- is observed by the encoder).  Returns ``(model_p, P)``.
    """
    C = model.C
    if abs(C[0, 0]) < 1e-12:
        raise ValueError("C_m[0] is zero: the first state does not reach the encoder (eq 6.3)")
    n = model.nstates
    P = np.vstack([C, np.hstack([np.zeros((n - 1, 1)), np.eye(n - 1)])])
    Pi = np.linalg.inv(P)
    A = P @ model.A @ Pi
    m = DesignModel(A, P @ model.B, C @ Pi, model.D, model.dt_s, model.axis, model.notes,
                    model.n_rigid, model.mode_sizes, True, model.mode_freqs_hz)
    return m, P


def augment_integral(model: DesignModel) -> DesignModel:
    """Eq 6.4-6.7: add the integral of the position ``y_i`` as the first state.

    Continuous: ``A_o = [[0, C_p], [0, A_p]]``, ``B_o = [0; B_p]``, ``C_o = [0, C_p]`` (eq 6.6-6.7).
    Discrete (the integrator of the controllers, ``y_i[k+1] = y_i[k] + dt y[k]``):
    ``A_o = [[1, dt C_p], [0, A_p]]``.
    """
    A, B, C = model.A, model.B, model.C
    n = model.nstates
    if model.is_discrete:
        top = np.hstack([np.ones((1, 1)), model.dt_s * C])
    else:
        top = np.hstack([np.zeros((1, 1)), C])
    Ao = np.vstack([top, np.hstack([np.zeros((n, 1)), A])])
    Bo = np.vstack([np.zeros((1, 1)), B])
    Co = np.hstack([np.zeros((1, 1)), C])
    return DesignModel(Ao, Bo, Co, model.D, model.dt_s, model.axis,
                       (model.notes + " | integral-augmented (eq 6.6-6.7)").strip(" |"),
                       None, None, False, model.mode_freqs_hz)


def _discretize(model: DesignModel, dt_s: float) -> DesignModel:
    sd = ct.sample_system(model.to_ss(), dt_s, method="zoh")
    return DesignModel(np.asarray(sd.A), np.asarray(sd.B), np.asarray(sd.C), np.asarray(sd.D),
                       dt_s, model.axis, model.notes, model.n_rigid, model.mode_sizes,
                       model.position_first, model.mode_freqs_hz)


def d2c_zoh(A, B, dt_s: float, strict: bool = False):
    """Continuous ``(Ac, Bc)`` whose ZOH discretization at ``dt_s`` is ``(A, B)``: ``logm``
    of ``[[A, B], [0, I]]`` divided by ``dt`` (the exact inverse of eq 2.34).  ``strict``:
    ValueError when the logarithm is not real (a discrete pole on the negative real axis, or
    a mode above the Nyquist frequency, has no continuous ZOH original)."""
    import scipy.linalg as sla
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n, m = B.shape
    M = np.block([[A, B], [np.zeros((m, n)), np.eye(m)]])
    L = sla.logm(M)
    if strict and np.iscomplexobj(L):
        imag = float(np.max(np.abs(L.imag)))
        if imag > 1e-6 * max(1.0, float(np.max(np.abs(L.real)))):
            raise ValueError(f"the model has no continuous ZOH original (imaginary part "
                             f"{imag:.3g} in log(A)): a pole on the negative real axis or a "
                             "mode above the Nyquist frequency of its sample time")
    L = np.real_if_close(L, tol=1e6)
    L = np.real(L) / dt_s
    return L[:n, :n], L[:n, n:]


def resample_design_model(model: DesignModel, dt_s: float) -> DesignModel:
    """The design model at the servo period ``dt_s`` (ZOH, eq 2.34), state coordinates kept
    (so the modal, position-first structure stays): a continuous model is discretized; a
    discrete one at another period goes back to continuous time first (:func:`d2c_zoh`); one
    already at ``dt_s`` is returned as it is.  A model identified from a 30-Hz test thus
    serves a 50-Hz controller.  ValueError when it cannot be (see :func:`d2c_zoh`)."""
    if not (dt_s > 0 and math.isfinite(dt_s)):
        raise ValueError(f"servo period must be > 0 (got {dt_s})")
    if model.is_discrete and abs(model.dt_s - dt_s) <= 1e-9 * dt_s:
        return model
    if model.is_discrete:
        Ac, Bc = d2c_zoh(model.A, model.B, model.dt_s, strict=True)
        model = replace(model, A=Ac, B=Bc, dt_s=0.0)
    return _discretize(model, dt_s)


def _check_servo_period(dt_s) -> None:
    """ValueError unless ``dt_s`` is a finite number >= 0 (audit helper-76, L5: a negative or
    NaN ``dt_s`` silently gave a continuous model whose notes read "ZOH dt = -0.02 s")."""
    if isinstance(dt_s, (bool, np.bool_)) or not isinstance(dt_s, (int, float, np.floating)) \
            or not (math.isfinite(dt_s) and dt_s >= 0):
        raise ValueError(f"dt_s (the servo period, s) must be a finite number >= 0, 0 = "
                         f"continuous (got {dt_s!r})")


def real_poles_after_modes(dm: DesignModel, f0: float | None = None
                           ) -> tuple[DesignModel, list[float]]:
    """``dm`` with its real-pole blocks below the fundamental ``f0`` [Hz] (default: the
    lowest-frequency flexible mode of ``dm``) moved after the flexible modes (a permutation of
    the modal states; the rigid states at the front stay), and their frequencies [Hz].

    The LQG's ``q_f[i]`` (Fig. 8.17b, eq 8.25-8.26) and the H-infinity wind scaling index
    the modal blocks: the first must be the fundamental mode, not a slow real pole (a spurious
    one of a windy identification test, audit helper-135, M2; the LMT velocity loop's 0.18-Hz
    AZ / 0.26-Hz EL poles, audit helper-160, F4). Real poles above the fundamental keep their
    place in frequency order. The same rule for identified and built-in models."""
    if not dm.mode_sizes or dm.n_rigid is None or dm.mode_freqs_hz is None:
        return dm, []
    blocks = list(zip(dm.mode_slices(), dm.mode_sizes, dm.mode_freqs_hz))
    if f0 is None:
        f0 = min((f for _, sz, f in blocks if sz == 2), default=None)
        if f0 is None:
            return dm, []
    slow = [b for b in blocks if b[1] == 1 and b[2] < f0]
    if not slow or not any(b[1] == 2 for b in blocks[blocks.index(slow[0]):]):
        return dm, []
    order = [b for b in blocks if b not in slow] + slow
    idx = list(range(dm.n_rigid)) + [i for sl, _, _ in order for i in range(sl.start, sl.stop)]
    P = np.eye(dm.nstates)[idx]               # x' = P x
    m = DesignModel(P @ dm.A @ P.T, P @ dm.B, dm.C @ P.T, dm.D, dm.dt_s, dm.axis, dm.notes,
                    dm.n_rigid, tuple(b[1] for b in order), dm.position_first,
                    tuple(float(b[2]) for b in order))
    return m, [float(b[2]) for b in slow]


def prepare_design_model(sys, dt_s: float = SERVO_DT_S, order: int | None = 12,
                         axis: str = "", notes: str = "", real_poles_last: bool = True
                         ) -> DesignModel:
    """Continuous SISO velocity loop -> reduced, modal, position-first, discrete design model.

    ``order``: number of *stable* states kept by balanced truncation
    (:func:`antenna_pointing.core.reduction.balanced_truncation`, rigid-body poles always
    kept); None = no reduction.  Then :func:`modal_form`, ZOH at ``dt_s`` (``dt_s = 0``: stay
    continuous) and :func:`position_first`.  The integral augmentation is left to the
    controller design (:func:`augment_integral`).  ValueError for a ``dt_s`` that is not a
    finite number >= 0.

    ``real_poles_last``: real poles below the lowest flexible mode are put after the modes
    (:func:`real_poles_after_modes`), so that ``q_f[0]`` weights the fundamental; identification
    passes False and moves them with its own identified fundamental (and says so).
    """
    from .reduction import balanced_truncation  # local import (reduction imports us)

    _check_servo_period(dt_s)

    s = ct.ss(sys)
    if s.ninputs != 1 or s.noutputs != 1:
        s = siso_rate_to_encoder(s)
    if order is not None:
        s = balanced_truncation(s, order, keep_modes_whole=True)
    m, _ = modal_form(s, axis=axis, notes=notes)
    if dt_s > 0:
        m = _discretize(m, dt_s)
    m, _ = position_first(m)
    if real_poles_last:
        # audit helper-160, F4: modal_form sorts real poles and modes together by |lambda|; on
        # the LMT velocity loop lqg_q_f[0] then weighted a 0.18-Hz real pole, not the
        # fundamental, while identified models had them after the modes (helper-135, M2)
        m, _ = real_poles_after_modes(m)
    return m


def design_model_34m(axis: str = "az", dt_s: float = SERVO_DT_S, order: int | None = 12,
                     plant_config=None, el_deg: float = 45.0) -> DesignModel:
    """Discrete design model of the 34-m AZ or EL velocity loop (input rate command deg/s,
    output encoder deg) at ``dt_s``, from :meth:`VelocityLoopPlant.axis_models` at run time.

    Default: balanced truncation to 12 stable states + the rigid-body state (13 states; 14
    with the integral augmentation of the controllers), modal, position-first (eq 6.1-6.3).
    """
    from .plant import PlantConfig, VelocityLoopPlant

    axis = axis.lower()
    if axis not in ("az", "el"):
        raise ValueError(f"axis must be 'az' or 'el' (got {axis!r})")
    _check_servo_period(dt_s)       # (before the plant model is built)
    plant = VelocityLoopPlant(plant_config or PlantConfig(), el_deg=el_deg)
    full = siso_rate_to_encoder(plant.axis_models(el_deg)[axis])
    notes = (f"34-m {axis.upper()} velocity loop from VelocityLoopPlant.axis_models(), "
             f"{full.nstates} states, balanced truncation to {order} stable states + rigid body, "
             f"modal (eq 2.25), position first (eq 6.1-6.3), ZOH dt = {dt_s} s")
    return prepare_design_model(full, dt_s, order, axis, notes)


#: Built-in design models of the position controller (``design_model`` parameter): the
#: velocity-loop model of the plant configuration of that name.
BUILTIN_DESIGN_MODELS = ("dsn34m", "lmt50m", "lmt50m_lqg", "rigid")
#: plant configuration (PlantConfig keywords) of each built-in design model
_BUILTIN_PLANTS = {"dsn34m": dict(model="dsn34m"), "lmt50m": dict(model="lmt50m"),
                   "lmt50m_lqg": dict(model="lmt50m", velocity_controller="lqg"),
                   "rigid": dict(model="rigid")}


def elevation_plant_config(name: str):
    """The plant configuration of built-in design model ``name`` with the elevation-dependent
    azimuth (Ch. 3.2.4), for the AZ gain schedule (:mod:`.schedule`); ValueError for a model
    whose azimuth does not depend on elevation (only ``dsn34m``'s does)."""
    from .plant import PlantConfig
    if name != "dsn34m":
        raise ValueError(f"design model {name!r} has no elevation-dependent azimuth (dsn34m "
                         "only, Ch. 3.2.4): no gain schedule")
    return PlantConfig(**_BUILTIN_PLANTS[name], az_elevation_dependent=True)


def design_model_builtin(name: str, axis: str = "az", dt_s: float = SERVO_DT_S,
                         single_loop: bool = False, el_deg: float | None = None) -> DesignModel:
    """Design model ``name`` (:data:`BUILTIN_DESIGN_MODELS`) of ``axis``: the velocity loop of
    that plant configuration (``lmt50m_lqg``: the LMT with its LQG velocity loop, Ch. 8.5.5, the
    LP / LL systems), prepared as :func:`design_model_34m` does (the 34-m: 13 states; the LMT:
    its 11; the LMT LQG loop: 13; the rigid antenna: 2). ``single_loop``: the same antenna
    without the velocity loop (Ch. 10, input the drive command; ``rigid`` and ``dsn34m``
    only), the plant single-loop PID control runs on. ``el_deg``: the model at that elevation of
    the elevation-dependent plant (:func:`elevation_plant_config`; the AZ gain schedule)."""
    if name not in BUILTIN_DESIGN_MODELS:
        raise ValueError(f"design model must be one of {BUILTIN_DESIGN_MODELS} (got {name!r})")
    from .plant import PlantConfig
    cfg = dict(_BUILTIN_PLANTS[name])
    if single_loop:
        if name not in ("rigid", "dsn34m"):
            raise ValueError(f"design model {name!r} has no single-loop form (rigid and dsn34m "
                             "only, Ch. 10)")
        return _single_loop_model(axis, dt_s, PlantConfig(**cfg, velocity_loop=False))
    if el_deg is not None:      # the AZ model at that elevation (the gain schedule)
        return design_model_34m(axis, dt_s, plant_config=elevation_plant_config(name),
                                el_deg=float(el_deg))
    return design_model_34m(axis, dt_s, plant_config=PlantConfig(**cfg))


def _single_loop_model(axis: str, dt_s: float, cfg, el_deg: float = 45.0) -> DesignModel:
    """The plant without its velocity loop (drive command -> encoder deg), ZOH at ``dt_s``,
    unreduced and not modal (the rigid ``J s^2`` has a repeated pole at 0): the model the
    single-loop PID's stability guard checks (:func:`core.switching.loop_spectral_radius`)."""
    from .plant import VelocityLoopPlant
    full = siso_rate_to_encoder(VelocityLoopPlant(cfg, el_deg=el_deg).axis_models(el_deg)[axis])
    notes = (f"{cfg.model} {axis.upper()} without the velocity loop (Ch. 10), {full.nstates} "
             f"states, ZOH dt = {dt_s} s")
    m = DesignModel(np.asarray(full.A), np.asarray(full.B), np.asarray(full.C),
                    np.asarray(full.D), 0.0, axis, notes)
    return _discretize(m, dt_s)


# --------------------------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------------------------

def save_design_model(model: DesignModel, path) -> Path:
    """Write ``model`` as ``.npz`` or ``.json`` (by the suffix), format in the module doc;
    atomically (:func:`core.files.replace_atomically`: written in place, a full disk left a
    truncated model, the file position_controller loads, where a good one had been; audit
    helper-197, 3)."""
    from .files import replace_atomically
    path = Path(path)
    d = {"A": model.A, "B": model.B, "C": model.C, "D": model.D, "dt": float(model.dt_s),
         "axis": model.axis, "notes": model.notes}
    if model.n_rigid is not None:
        d["n_rigid"] = int(model.n_rigid)
        d["mode_sizes"] = np.asarray(model.mode_sizes or (), dtype=int)
    if model.mode_freqs_hz is not None:     # (the H-inf wind scaling of B1 reads them)
        d["mode_freqs_hz"] = np.asarray(model.mode_freqs_hz, dtype=float)
    if path.suffix == ".json":
        j = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()}
        j["position_first"] = bool(model.position_first)
        with replace_atomically(path) as fh:
            fh.write(json.dumps(j, indent=1))
    else:
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        with replace_atomically(path, binary=True) as fh:
            np.savez(fh, position_first=bool(model.position_first), **d)
    return path


def same_file(a, b) -> bool:
    """Whether two paths name the same file (an absolute and a relative path too; review
    helper-84), by their resolved paths."""
    import os
    return bool(a) and bool(b) and os.path.realpath(a) == os.path.realpath(b)


def load_design_model(path, axis: str | None = None) -> DesignModel:
    """Read a design model file (``.npz`` or ``.json``, format in the module doc).

    Raises ValueError with a clear message for missing keys or malformed matrices (a JSON
    list, a corrupt ``.npz``, a list for a scalar: TypeError and BadZipFile escaped, which
    the callers do not catch; audit, helper-54). ``axis`` ('az' | 'el'): the axis the model
    is loaded for; a file labelled with the other axis is refused (an identified EL model
    given as design_model_file_az was designed on without a word: audit helper-80, L2). A
    file without an axis label is taken for either.
    """
    try:
        model = _load_design_model(Path(path))
    except (TypeError, KeyError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"{path}: not a design model file ({type(exc).__name__}: {exc})") \
            from None
    label = (model.axis or "").strip().lower()
    if axis is not None and label in ("az", "el") and label != axis.lower():
        raise ValueError(f"{path}: the {label.upper()} axis' design model (its axis label), "
                         f"given for {axis.upper()} (to design both axes on one model, give "
                         "the same file for both)")
    return model


def _load_design_model(path: Path) -> DesignModel:
    if not path.exists():
        raise ValueError(f"design model file {path} does not exist")
    if path.suffix == ".json":
        try:
            raw = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from None
    else:
        try:
            with np.load(path, allow_pickle=False) as z:
                raw = {k: z[k] for k in z.files}
        except ValueError as exc:       # (numpy's reason names neither file nor format)
            raise ValueError(f"{path}: not a design model file (.npz of A, B, C, ...: "
                             f"{exc})") from None
        except AttributeError:          # a .npy array, not an archive
            raise ValueError(f"{path}: not a design model file (an array, not an .npz "
                             "archive of A, B, C, ...)") from None
    if not isinstance(raw, dict):
        raise ValueError(f"{path}: the top level must be an object of A, B, C, ... (got "
                         f"{type(raw).__name__})")
    missing = [k for k in ("A", "B", "C") if k not in raw]
    if missing:
        raise ValueError(f"{path}: missing key(s) {missing} (need A, B, C; optional D, dt, axis, "
                         f"notes)")

    def scal(k, default, typ):
        v = raw.get(k, default)
        v = v.item() if isinstance(v, np.ndarray) else v
        if typ is bool:
            if not isinstance(v, (bool, np.bool_)):
                raise ValueError(f"{path}: {k} must be true or false (got {v!r})")
            return bool(v)
        if isinstance(v, (list, dict)):
            raise ValueError(f"{path}: {k} must be a single value (got {v!r})")
        return typ(v)

    A = np.atleast_2d(np.asarray(raw["A"], dtype=float))
    n = A.shape[0]
    B = np.asarray(raw["B"], dtype=float)
    C = np.asarray(raw["C"], dtype=float)
    D = np.asarray(raw.get("D", np.zeros((1, 1))), dtype=float)
    try:
        B = B.reshape(n, 1)
        C = C.reshape(1, n)
        D = D.reshape(1, 1)
    except ValueError:
        raise ValueError(f"{path}: matrix shapes A {A.shape}, B {B.shape}, C {C.shape}, "
                         f"D {D.shape} are not a SISO state-space model") from None
    if np.any(D != 0.0):
        raise ValueError(f"{path}: D = {D.item()!r}: a design model must be strictly proper "
                         "(D = 0; the designs and their closed-loop check have no "
                         "feed-through, a D was taken as 0)")
    n_rigid = raw.get("n_rigid")
    sizes = raw.get("mode_sizes")
    freqs = raw.get("mode_freqs_hz")
    n_rigid = None if n_rigid is None else int(np.asarray(n_rigid).item())
    sizes = None if sizes is None else tuple(int(v) for v in np.asarray(sizes).ravel())
    if n_rigid is not None and sizes is not None:     # (the file's reasons, with its path)
        if n_rigid + sum(sizes) != n:
            raise ValueError(f"{path}: n_rigid {n_rigid} + mode_sizes {list(sizes)} != "
                             f"{n} states")
        if any(k not in (1, 2) for k in sizes):
            raise ValueError(f"{path}: mode_sizes must be 1 (a real pole) or 2 (a mode) each, "
                             f"got {list(sizes)} (the per-mode weights went to other states)")
    dt, ax, nt = scal("dt", 0.0, float), scal("axis", "", str), scal("notes", "", str)
    pf = scal("position_first", False, bool)
    try:
        m = DesignModel(A, B, C, D, dt, ax, nt, n_rigid, sizes, pf)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    if m.n_rigid is None or m.mode_sizes is None:
        return m
    i = m.n_rigid       # the blocks must be the model's: A block diagonal under them
    for k in m.mode_sizes:
        off = A[i:i + k].copy()
        off[:, i:i + k] = 0.0
        if np.any(np.abs(off[:, m.n_rigid:]) > 1e-9 * max(1.0, np.abs(A).max())):
            raise ValueError(f"{path}: A is not block diagonal under mode_sizes "
                             f"{list(m.mode_sizes)} (states {i}..{i + k - 1} couple to others)")
        i += k
    if freqs is None:       # (a file written before they were saved): from the modal blocks
        freqs = block_frequencies_hz(m)
    freqs = tuple(float(f) for f in np.asarray(freqs, dtype=float).ravel())
    if len(freqs) != len(m.mode_sizes) or not all(math.isfinite(f) and f >= 0 for f in freqs):
        raise ValueError(f"{path}: mode_freqs_hz must give one frequency >= 0 per modal block "
                         f"({len(m.mode_sizes)}), got {list(freqs)}")
    return replace(m, mode_freqs_hz=freqs)


def block_frequencies_hz(model: DesignModel) -> tuple[float, ...]:
    """Natural frequency |lambda| / 2 pi of each modal block after the rigid body (Hz; the
    continuous pole of a discrete model: log(z) / dt), as :func:`modal_form` records them."""
    out, i = [], int(model.n_rigid)
    for size in model.mode_sizes:
        lam = np.linalg.eigvals(model.A[i:i + size, i:i + size])
        if model.is_discrete:
            lam = np.log(lam.astype(complex)) / model.dt_s
        out.append(float(np.max(np.abs(lam))) / (2.0 * math.pi))
        i += size
    return tuple(out)
