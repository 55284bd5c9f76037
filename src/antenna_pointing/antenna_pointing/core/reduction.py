"""Model reduction of velocity-loop models with rigid-body poles (book Ch. 4, eq 4.1-4.12).

* :func:`balanced_truncation` -- balanced reduction (Ch. 4.2, eq 4.1-4.3) with python-control /
  slycot (``control.balred``, method 'truncate').  Antennas have poles at zero, for which the
  Gramians (and the Hankel singular values) do not exist (Ch. 4.4); following eq 4.11-4.12 the
  model is split into the rigid-body part (poles at zero, always kept: "infinite norm") and the
  stable part, and only the stable part is reduced.
* :func:`modal_norms` -- norms of each mode (H2, H-infinity, Hankel): exact per block, or the
  light-damping closed forms of eq 4.4-4.6.
* :func:`modal_reduction` -- modal reduction (Ch. 4.3): rank the modes by one of the norms and
  keep the largest ones; the rigid-body modes get infinite norm (eq 4.12) and are always kept.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
from scipy.linalg import solve_sylvester

from .model_prep import DesignModel, modal_form

__all__ = ["split_rigid", "balanced_truncation", "modal_norms", "modal_reduction",
           "hankel_singular_values"]

_ZERO_TOL = 1e-7


def split_rigid(sys, zero_tol: float = _ZERO_TOL):
    """Split a continuous system into rigid-body (poles at 0) and stable parts (eq 4.11).

    Block-diagonalizes ``A`` with an ordered real Schur form and a Sylvester equation:
    ``A = blockdiag(A_r, A_o)``; returns ``(rigid_ss, stable_ss)`` with
    ``sys = rigid_ss + stable_ss`` (the D term is put into the stable part).
    Raises ValueError for unstable (non-zero, Re > 0) poles.
    """
    from scipy.linalg import schur

    s = ct.ss(sys)
    A, B, C, D = (np.asarray(M, dtype=float) for M in (s.A, s.B, s.C, s.D))
    lam = np.linalg.eigvals(A)
    bad = [x for x in lam if abs(x) >= zero_tol and x.real >= 0]
    if bad:
        raise ValueError(f"system has unstable poles {bad}; only rigid-body (zero) poles allowed")
    T, Z, k = schur(A, output="real", sort=lambda re, im: math.hypot(re, im) < zero_tol)
    n = A.shape[0]
    if k == 0:
        return None, s
    # T = [[T11, T12], [0, T22]]; decouple with X: T11 X - X T22 = -T12
    T11, T12, T22 = T[:k, :k], T[:k, k:], T[k:, k:]
    X = solve_sylvester(T11, -T22, -T12)
    W = np.eye(n)
    W[:k, k:] = X          # x_schur = W x_bd  (block-diagonalizing transform)
    S = Z @ W              # x = S x_bd
    Si = np.linalg.inv(S)
    Ab = Si @ A @ S
    Bb = Si @ B
    Cb = C @ S
    rigid = ct.ss(Ab[:k, :k], Bb[:k], Cb[:, :k], np.zeros_like(D))
    stable = ct.ss(Ab[k:, k:], Bb[k:], Cb[:, k:], D)
    return rigid, stable


def hankel_singular_values(sys, zero_tol: float = _ZERO_TOL) -> np.ndarray:
    """HSVs of the stable part, with ``inf`` for each rigid-body state in front (eq 4.12)."""
    rigid, stable = split_rigid(sys, zero_tol)
    hsv = np.asarray(ct.hsvd(stable)) if stable.nstates else np.zeros(0)
    nr = 0 if rigid is None else rigid.nstates
    return np.concatenate([np.full(nr, np.inf), np.sort(hsv)[::-1]])


def _spurious_real_pole(reduced: ct.StateSpace, full: ct.StateSpace) -> bool:
    """A real pole of ``reduced`` with no real pole of ``full`` within 20 % of it."""
    def real(p):
        return [x.real for x in p if abs(x.imag) <= 1e-9 * max(abs(x), 1.0)]
    full_real = real(np.linalg.eigvals(np.asarray(full.A))) if full.nstates else []
    for x in real(np.linalg.eigvals(np.asarray(reduced.A))) if reduced.nstates else []:
        if not any(abs(x - y) <= 0.2 * abs(y) for y in full_real):
            return True
    return False


def balanced_truncation(sys, order: int, zero_tol: float = _ZERO_TOL,
                        keep_modes_whole: bool = False) -> ct.StateSpace:
    """Balanced truncation (Ch. 4.2) of a continuous system with rigid-body poles (Ch. 4.4).

    ``order``: number of STABLE states retained (the rigid-body states are always kept, so the
    result has ``order + n_rigid`` states).  The stable part is reduced with
    ``control.balred(..., method='truncate')`` (slycot ab09ad); the rigid part is added back.
    ``keep_modes_whole`` (the design models, :func:`model_prep.prepare_design_model`): an
    order that splits a lightly damped mode is raised by one: half a mode came out as a
    spurious real pole (34-m AZ, order 11: at 0.95 Hz, below the first mode, where ``q_f[0]``
    and the H-infinity wind scaling then went; audit, helper-54). A real pole of the reduced
    model is spurious when the full model has no real pole within 20 % of it.
    """
    s = ct.ss(sys)
    if s.isdtime(strict=True):
        raise ValueError("balanced_truncation expects a continuous model")
    rigid, stable = split_rigid(s, zero_tol)
    if order < 0:
        raise ValueError(f"order must be >= 0 (got {order})")
    stable_r = stable
    while order < stable.nstates:
        stable_r = ct.balred(stable, order, method="truncate") if order > 0 else \
            ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), stable.D)
        if not keep_modes_whole or not _spurious_real_pole(stable_r, stable):
            break
        order += 1                  # (the mode kept whole)
    else:
        stable_r = stable
    if rigid is None:
        return stable_r
    # parallel connection: block-diagonal A
    return ct.parallel(rigid, stable_r)


def _block_norms_exact(A: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[float, float, float]:
    """Exact H2, H-infinity and Hankel norms of one stable 2x2 block ``(A, b, c)``.

    ``G(s) = (g1 s + g0) / (s^2 - tr(A) s + det(A))`` (``g1 = c b``, ``g0 = c adj(-A) b``);
    with ``u = w^2``, ``|G(jw)|^2 = (g1^2 u + g0^2) / (u^2 + p u + det^2)``, ``p = tr^2 -
    2 det``, whose stationary points solve ``g1^2 u^2 + 2 g0^2 u - (g1^2 det^2 - g0^2 p) = 0``:
    the peak is at ``u = 0`` or at a root ``u > 0`` (``u -> inf`` gives 0). H2 and Hankel from
    the 2x2 Gramians (Ch. 4.2): ``H2 = sqrt(c Wc c^T)``, ``Hankel = sqrt(max eig(Wc Wo))``, the
    exact values eq 4.4-4.6 approximate for light damping.
    """
    from scipy.linalg import solve_continuous_lyapunov
    tr, det = float(np.trace(A)), float(np.linalg.det(A))
    g1 = float(c @ b)
    adj = np.array([[-A[1, 1], A[0, 1]], [A[1, 0], -A[0, 0]]])      # adj(-A)
    g0 = float(c @ adj @ b)
    p = tr * tr - 2.0 * det
    cand = [0.0]
    qa, qb, qc = g1 * g1, 2.0 * g0 * g0, -(g1 * g1 * det * det - g0 * g0 * p)
    if qa > 0:
        disc = qb * qb - 4.0 * qa * qc
        if disc >= 0:
            cand += [u for u in ((-qb + math.sqrt(disc)) / (2 * qa),
                                 (-qb - math.sqrt(disc)) / (2 * qa)) if u > 0]
    elif qb > 0 and -qc / qb > 0:
        cand.append(-qc / qb)
    hinf = math.sqrt(max((g1 * g1 * u + g0 * g0) / (u * u + p * u + det * det) for u in cand))
    Wc = solve_continuous_lyapunov(A, -np.outer(b, b))
    Wo = solve_continuous_lyapunov(A.T, -np.outer(c, c))
    h2 = math.sqrt(max(float(c @ Wc @ c), 0.0))
    hankel = math.sqrt(max(float(np.max(np.linalg.eigvals(Wc @ Wo).real)), 0.0))
    return h2, hinf, hankel


def modal_norms(model: DesignModel, closed_form: bool = False) -> dict[str, np.ndarray]:
    """Norms of each flexible/real mode of a modal model (Ch. 4.3, eq 4.4-4.7).

    For a 2x2 mode with natural frequency ``w``, damping ``zeta`` and input/output matrices
    ``B_mi``, ``C_mi`` (eq 2.25 block, ``C_mi`` in the coordinates ``[w q, q_dot]``) the book's
    closed forms are ``H2 ~ |B||C| / (2 sqrt(zeta w))`` (eq 4.4), ``Hinf ~ |B||C| / (2 zeta w)``
    (eq 4.5), ``Hankel ~ |B||C| / (4 zeta w)`` (eq 4.6), so ``Hinf ~ 2 Hankel`` (eq 4.7).  They
    assume light damping: on the 34-m AZ loop's zeta = 0.71 block at 2.9 Hz the H-inf form is
    0.71x and the Hankel 0.54x the exact value, and the ranking of :func:`modal_reduction` then
    kept another set of modes (audit helper-76, L3).  So the default returns the EXACT norms of
    each block (:func:`_block_norms_exact`: a 2x2 Lyapunov equation and a quadratic, cheap);
    ``closed_form=True`` returns eq 4.4-4.6 (H2 is exact for this block form either way).
    A real pole ``-a`` (1x1 block) gets the exact norms ``|bc|/sqrt(2a)``, ``|bc|/a``,
    ``|bc|/(2a)``.  Returns arrays over the modes (in the order of ``model.mode_sizes``) under
    keys 'h2', 'hinf', 'hankel', plus 'freq_hz', 'zeta'.  ValueError for a discrete or
    position-first model (:func:`_check_modal_input`).
    """
    _check_modal_input(model, "modal_norms")
    out = {k: [] for k in ("h2", "hinf", "hankel", "freq_hz", "zeta")}
    for sl in model.mode_slices():
        Ai = model.A[sl, sl]
        b = np.linalg.norm(model.B[sl, 0])
        c = np.linalg.norm(model.C[0, sl])
        if Ai.shape == (1, 1):
            a = -Ai[0, 0]
            out["h2"].append(b * c / math.sqrt(2 * a))
            out["hinf"].append(b * c / a)
            out["hankel"].append(b * c / (2 * a))
            out["freq_hz"].append(a / (2 * math.pi))
            out["zeta"].append(1.0)
        else:
            lam = np.linalg.eigvals(Ai)
            w = float(abs(lam[0]))
            zeta = float(-lam[0].real / w)
            zw = zeta * w
            if closed_form:
                norms = (b * c / (2 * math.sqrt(zw)), b * c / (2 * zw), b * c / (4 * zw))
            else:
                norms = _block_norms_exact(Ai, model.B[sl, 0], model.C[0, sl])
            for k, v in zip(("h2", "hinf", "hankel"), norms):
                out[k].append(v)
            out["freq_hz"].append(w / (2 * math.pi))
            out["zeta"].append(zeta)
    return {k: np.asarray(v, dtype=float) for k, v in out.items()}


def _check_modal_input(m: DesignModel, who: str) -> None:
    """ValueError unless ``m`` is a continuous model in the plain modal coordinates of
    :func:`modal_form` (eq 2.25).  Audit helper-76, M1: a position-first model (eq 6.1-6.3)
    has ``C = [1, 0 ... 0]``, so every modal ``C_mi`` is 0 and every norm 0; the ranking kept
    the first blocks, and the ``A_p[0, dropped]`` couplings of eq 6.2 were cut (30 % low at
    0.1 Hz).  An integral-augmented model (eq 6.4-6.7) has no modal layout."""
    if m.is_discrete:
        raise ValueError(f"{who} expects the continuous modal model (got dt_s = {m.dt_s})")
    if m.position_first:
        raise ValueError(f"{who} expects the plain modal model of modal_form (eq 2.25), got a "
                         "position-first one (eq 6.1-6.3: C = [1, 0 ... 0], every modal norm "
                         "0, and the eq 6.2 couplings of row 0 would be cut): reduce first, "
                         "then position_first")
    if m.n_rigid is None or m.mode_sizes is None:
        raise ValueError(f"{who}: the model is not in modal coordinates (n_rigid / mode_sizes "
                         "not set; an integral-augmented model, eq 6.4-6.7, has none): use "
                         "modal_form")


def modal_reduction(sys, n_modes: int, norm: str = "hinf") -> DesignModel:
    """Modal reduction (Ch. 4.3-4.4): keep the rigid-body modes and the ``n_modes`` modes with
    the largest ``norm`` ('h2' | 'hinf' | 'hankel', eq 4.4-4.6, exact per block, see
    :func:`modal_norms`); the kept modes stay in ascending frequency order.  Input: a
    continuous system or a continuous modal DesignModel (not position-first, not augmented:
    ValueError).  ``n_modes``: an integer 0..number of modes (ValueError otherwise).
    """
    if norm not in ("h2", "hinf", "hankel"):
        raise ValueError(f"norm must be 'h2', 'hinf' or 'hankel' (got {norm!r})")
    # audit helper-76, L6: n_modes 2.0 raised a TypeError, -3 silently kept no mode
    if isinstance(n_modes, (bool, np.bool_)) or not isinstance(n_modes, (int, np.integer)) \
            or n_modes < 0:
        raise ValueError(f"n_modes must be an integer >= 0 (got {n_modes!r})")
    m = sys if isinstance(sys, DesignModel) else modal_form(sys)[0]
    _check_modal_input(m, "modal_reduction")
    if n_modes > len(m.mode_sizes):
        raise ValueError(f"n_modes {n_modes} > the {len(m.mode_sizes)} modal blocks of the "
                         "model")
    norms = modal_norms(m)[norm]
    keep = sorted(np.argsort(-norms, kind="stable")[:int(n_modes)])
    slices = m.mode_slices()
    idx = list(range(m.n_rigid)) + [i for k in keep for i in range(slices[k].start,
                                                                     slices[k].stop)]
    idx = np.asarray(idx, dtype=int)
    sizes = tuple(m.mode_sizes[k] for k in keep)
    freqs = None if m.mode_freqs_hz is None else tuple(m.mode_freqs_hz[k] for k in keep)
    return DesignModel(m.A[np.ix_(idx, idx)], m.B[idx], m.C[:, idx], m.D, m.dt_s, m.axis,
                       (m.notes + f" | modal reduction: {len(keep)} modes by {norm}").strip(" |"),
                       m.n_rigid, sizes, False, freqs)
