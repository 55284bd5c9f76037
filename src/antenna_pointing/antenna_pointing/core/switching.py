"""Controller types of the position loop and the bumpless hand-over between them (ROS-free).

``controller_type`` switches the axis controller at runtime: ``pi`` (PI + feedforward, Ch. 7),
``lqg`` (tracking LQG, Ch. 8), ``hinf`` (tracking H-infinity, Ch. 9), ``pid`` (PID with a
filtered derivative, eq 10.2, Ch. 8.5.5 / Ch. 10; node parameters ``pid_kp``, ``pid_ki``,
``pid_kd``, ``pid_tau_s`` [, ``pid_d_on_measurement``], see :data:`core.pid.NODE_PARAMS`). All share the command
preprocessor, anti-windup and limiters (Ch. 11.1) and the interface of
:class:`~antenna_pointing.core.controller.PIAxisController`.

Hand-over (:func:`handover`): the incoming controller starts from the outgoing one's last
encoder reading, command, command rate and limited output ``u``, so the first output of the new
controller equals the last output of the old one (up to one tick of the acceleration limit):

* to LQG / H-inf: :meth:`ModelBasedAxisController.bumpless_init` (estimate at the design
  model's steady state for ``u``, predicted one tick on as a running estimator leaves it,
  integral solved for ``u``);
* to PI: integral solved so that ``kp e + ki e_i (+ feedforward rate) = u``, limiter at ``u``,
  CPP at the command;
* to PID: the same, with the derivative filter at the moving axis's derivative (``-u`` with
  the derivative on the encoder, else 0)
  (:meth:`~antenna_pointing.core.pid.PIDAxisController.handover_from`).

Runtime parameters shared by every type are listed in :data:`SHARED_KEYS`; each type's own
(design) parameters are the node's ``lqg_*`` / ``hinf_*`` parameters, mapped by
:func:`type_params`.
"""
from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

from .controller import (PIAxisController, antiwindup_reason, bad_inputs, held_output,
                         solve_handover_integral)
from .hinf import HinfAxisController, design_hinf
from .lqg import LQGAxisController, LQGGains, design_lqg
from .model_prep import DesignModel
from .pid import PIDAxisController, PID_KEYS
from .schedule import design_schedule, schedule_elevations, schedule_index

CONTROLLER_TYPES = ('pi', 'lqg', 'hinf', 'pid')


def single_loop_type_reason(kind: str, values: dict) -> str | None:
    """Why controller type ``kind`` cannot run with the node's ``single_loop`` true (the
    plant's velocity loop off, Ch. 10), else None: only the PID can."""
    if values.get('single_loop', False) and kind != 'pid':
        return (f'controller_type {kind} cannot run single-loop (single_loop true: the plant\'s '
                'velocity loop off, Ch. 10): a PI cannot stabilize the J s^2 plant (eq 10.6) '
                'and the LQG / H-inf design models include the velocity loop; use pid '
                '(eq 10.2, the derivative stabilizes it, eq 10.7)')
    return None
#: defaults of optional pid_* node parameters (used when the node does not declare them)
_PID_OPTIONAL = {'tau_s': 0.01, 'd_on_measurement': False}
#: Runtime parameters every controller type takes (Ch. 11.1: CPP, anti-windup, limiters).
SHARED_KEYS = ('kaw', 'feedforward', 'antiwindup', 'cpp', 'cpp_ko', 'cpp_kv', 'cpp_beta',
               'cpp_accel_fraction', 'rate_limit_deg_s', 'accel_limit_deg_s2')
PI_KEYS = ('kp', 'ki', 'ki_guard')
LQG_KEYS = ('q_i', 'q_p', 'q_f', 'r', 'w', 'v_equals_q', 'v_p', 'v_f', 'v_u')
HINF_KEYS = ('q_i', 'q_p', 'q_f', 'r', 'w', 'b1_gain', 'gamma_factor', 'worst_case')
#: node parameter prefix of each model-based type (and of the PID)
PREFIX = {'lqg': 'lqg_', 'hinf': 'hinf_', 'pid': 'pid_'}
#: the AZ gain schedule of the model-based types by elevation (:mod:`.schedule`)
SCHEDULE_KEYS = ('az_schedule_step_deg', 'az_schedule_hysteresis_deg')


#: Weights the EL axis of a model-based type may have of its own (``lqg_el_separate``:
#: ``lqg_el_q_i`` ...; ``hinf_el_separate``: ``hinf_el_q_i`` ...)
EL_WEIGHT_KEYS = ('q_i', 'q_p', 'q_f')


def type_params(kind: str, values: dict, axis: str = 'az') -> dict:
    """The constructor/design keywords of controller ``kind`` from the node's flat parameter
    dict (``lqg_q_i`` -> ``q_i`` ...). The EL axis of the LQG takes ``lqg_el_q_i``,
    ``lqg_el_q_p``, ``lqg_el_q_f`` instead when ``lqg_el_separate`` is true (the axes have
    their own inertias and modes; the book tunes each axis, e.g. Table 8.3's LMT); the H-inf
    likewise with ``hinf_el_*``."""
    if kind == 'pi':
        return {k: values[k] for k in PI_KEYS + SHARED_KEYS}
    if kind == 'pid':
        out = {k: (values['pid_' + k] if k not in _PID_OPTIONAL
                   else values.get('pid_' + k, _PID_OPTIONAL[k]))
               for k in PID_KEYS if k != 'single_loop'}
        out['single_loop'] = bool(values.get('single_loop', False))
        out.update({k: values[k] for k in SHARED_KEYS})
        return out
    keys = LQG_KEYS if kind == 'lqg' else HINF_KEYS
    out = {k: values[PREFIX[kind] + k] for k in keys}
    el = PREFIX[kind] + 'el_'
    if axis == 'el' and values.get(el + 'separate', False):
        out.update({k: values[el + k] for k in EL_WEIGHT_KEYS})
    out['q_f'] = tuple(out['q_f'])
    if 'v_f' in out:
        out['v_f'] = tuple(out['v_f'])
    return out


def loop_spectral_radius(model: DesignModel, kp: float, ki: float, kd: float = 0.0,
                         tau_s: float = 0.0, dt_s: float | None = None) -> float:
    """Largest closed-loop |z| of the PI / PID position loop around a discrete design model.

    The loop is the one :class:`~antenna_pointing.core.controller.PIAxisController` and
    :class:`~antenna_pointing.core.pid.PIDAxisController` run, without limits (the command
    preprocessor and the feedforward act outside the loop and do not change its poles):
    ``u_k = kp e_k + ki ei_k + kd d_k``, ``ei_{k+1} = ei_k + dt e_k``,
    ``d_k = (tau d_{k-1} + e_k - e_{k-1}) / (tau + dt)`` (eq 10.2, backward Euler), with
    ``e = -y = -C x`` and ``x_{k+1} = A x_k + B u_k``. Above 1 the loop is unstable (e.g.
    kp 1.6 on the 34-m, Fig. 7.7: 1.0026).
    """
    A, B, C = model.A, model.B, model.C
    if np.any(model.D):
        raise ValueError('the design model has a direct feedthrough D; no PI/PID loop check')
    dt = model.dt_s if dt_s is None else dt_s
    if not dt > 0:
        raise ValueError('the design model must be discrete (dt_s > 0)')
    n = A.shape[0]
    a, b = tau_s / (tau_s + dt), 1.0 / (tau_s + dt)
    # state [x (n), ei, d_prev, e_prev]; d_k = a d_prev + b (e_k - e_prev), e_k = -C x
    row_d = np.hstack([-b * C, [[0.0, a, -b]]])                    # d_k
    row_u = np.hstack([-kp * C, [[ki, 0.0, 0.0]]]) + kd * row_d     # u_k
    M = np.zeros((n + 3, n + 3))
    M[:n, :n] = A
    M[:n] += B @ row_u
    M[n, :n] = -dt * C[0]
    M[n, n] = 1.0
    M[n + 1] = row_d[0]
    M[n + 2, :n] = -C[0]
    return float(np.max(np.abs(np.linalg.eigvals(M))))


_RADIUS_CACHE: dict[tuple, tuple] = {}


def _cached_radius(model: DesignModel, dt_s: float, kp: float, ki: float, kd: float,
                   tau_s: float) -> float:
    """:func:`loop_spectral_radius`, remembered per model and gains (a parameter storm that
    toggles between a few gain sets costs one eigenvalue problem per set; the models are
    immutable, ``DesignModel`` freezes its matrices)."""
    key = (id(model), dt_s, kp, ki, kd, tau_s)
    hit = _RADIUS_CACHE.get(key)
    if hit is None or hit[0] is not model:
        if len(_RADIUS_CACHE) > 256:
            _RADIUS_CACHE.clear()
        hit = (model, loop_spectral_radius(model, kp, ki, kd, tau_s, dt_s))
        _RADIUS_CACHE[key] = hit
    return hit[1]


def loop_stability_reason(kind: str, model: DesignModel, values: dict, dt_s: float,
                          axis: str) -> str | None:
    """Why the ``pi`` / ``pid`` gains of ``values`` do not stabilize ``model`` (or None)."""
    if kind == 'pi':
        g = dict(kp=values['kp'], ki=values['ki'])
        names = f"kp {values['kp']:g}, ki {values['ki']:g}"
    else:
        tp = type_params('pid', values)
        g = dict(kp=tp['kp'], ki=tp['ki'], kd=tp['kd'], tau_s=tp['tau_s'])
        names = (f"pid_kp {tp['kp']:g}, pid_ki {tp['ki']:g}, pid_kd {tp['kd']:g}, "
                 f"pid_tau_s {tp['tau_s']:g}")
    rho = _cached_radius(model, dt_s, g['kp'], g['ki'], g.get('kd', 0.0), g.get('tau_s', 0.0))
    if rho > 1.0 + 1e-9:
        return (f'{names} do not stabilize the {axis.upper()} design model (closed-loop '
                f'|z| {rho:.4f} > 1: growing vibrations, as kp 1.6 in Fig. 7.7); lower the '
                'gains, or set stability_guard false to run them anyway')
    return None


def design(kind: str, model: DesignModel, values: dict, axis: str = 'az') -> LQGGains:
    """Gains of a model-based type for the node parameters ``values`` and ``axis`` (pure; may
    run off the control path). Raises ValueError (DesignError) with the reason."""
    p = type_params(kind, values, axis)
    if kind == 'lqg':
        return design_lqg(model, **p)
    if kind == 'hinf':
        return design_hinf(model, **p)
    raise ValueError(f'controller type {kind!r} has no model-based design')


#: the soft-limit braking's lag term, in periods of the velocity loop's lowest flexible mode
BRAKING_LAG_PERIODS = 2.0
#: a pole pair counts as a flexible mode that the braking can ring only below this damping
#: ratio: the fundamentals of the built-in models have zeta 0.017-0.048 (34-m 0.048 / 0.028,
#: LMT 0.039 / 0.040, LMT LQG 0.017 / 0.018), their other pairs 0.14-0.91 (the velocity loop's
#: own closed-loop pairs, 0.71-0.91); a pair of zeta 0.1 rings down to 1/e in 1.6 periods,
#: less than the braking's lag itself (review helper-173, F2)
BRAKING_LAG_MAX_ZETA = 0.1
#: the lag's cap, s: two periods of a 1-Hz mode, twice the built-in models' (1.03-1.36 s). An
#: identified slow pair (0.05 Hz: 40 s) made the braking from 0.8 deg/s start 33 deg before the
#: limit; above 2 s the envelope's gain 1/t (< 0.5 rad/s) is below the position loops' own
#: bandwidth anyway, and the braking starts at most 1.6 deg earlier at 0.8 deg/s than without
#: the lag (review helper-173, F2)
BRAKING_LAG_MAX_S = 2.0


def lightly_damped_modes(model: DesignModel | None) -> list[tuple[float, float]]:
    """``[(f_hz, zeta), ...]`` of the complex pole pairs of ``model``'s ``A`` (ascending
    frequency; the continuous pole ``s = log(z) / dt`` of a discrete model) whose damping ratio
    ``zeta = -Re(s) / |s|`` is below :data:`BRAKING_LAG_MAX_ZETA`. From the eigenvalues, not
    from ``mode_sizes`` / ``mode_freqs_hz``: a file model need not be in modal form, and its
    ``mode_freqs_hz`` are taken as given (review helper-173, F2). Real poles are no modes
    (lmt50m's 0.18-Hz one; a negative real ``z`` too)."""
    A = getattr(model, 'A', None)
    if A is None or np.size(A) == 0:
        return []
    z = np.linalg.eigvals(np.asarray(A, dtype=float)).astype(complex)
    discrete = float(getattr(model, 'dt_s', 0.0)) > 0.0
    out = []
    for zi in z:
        if zi.imag <= 1e-12 * max(1.0, abs(zi)):      # one of each pair; real poles skipped
            continue
        s = np.log(zi) / model.dt_s if discrete else zi
        wn = abs(s)
        if wn > 0.0 and -s.real / wn < BRAKING_LAG_MAX_ZETA:
            out.append((float(wn / (2.0 * math.pi)), float(-s.real / wn)))
    return sorted(out)


def velocity_loop_lag_s(model: DesignModel | None) -> float:
    """The lag the soft-limit braking envelope adds to its reaction time for a velocity loop
    of design model ``model`` (:attr:`RateAccelLimiter.lag_s`): :data:`BRAKING_LAG_PERIODS`
    periods of its lowest lightly damped mode (:func:`lightly_damped_modes`), at most
    :data:`BRAKING_LAG_MAX_S` (0: no such mode, e.g. the rigid antenna).

    Near a limit the envelope ``v = sqrt((a t)^2 + 2 a d) - a t`` is a proportional position
    loop ``v ~ d / t`` of gain ``1/t`` around the velocity loop. With ``t`` the 0.13-s reaction
    of the defaults that gain (7.7 rad/s) is close to the 34-m's 1.8-1.9 Hz fundamental (Ch.
    2-3 model; its rate step response rings 6-9 s): a command riding the envelope down to zero
    (a PI without CPP, a PID) set that mode ringing and the encoder ran 2-4.8 mdeg past the
    soft limit (audit helper-160, F2). Two periods (1.1 s on the 34-m) keep the gain at 1/13 of
    the mode's frequency; swept on the full 34-m plant: 0.7 s left 0.1-0.7 mdeg, 1.0 s
    0.003-0.26 mdeg. Only the configurations that ride the envelope take it
    (:func:`braking_lag_applies`)."""
    modes = lightly_damped_modes(model)
    return min(BRAKING_LAG_PERIODS / modes[0][0], BRAKING_LAG_MAX_S) if modes else 0.0


def braking_lag_applies(controller) -> bool:
    """Whether axis ``controller``'s soft-limit braking takes the velocity loop's lag
    (:func:`velocity_loop_lag_s`): a PID (with or without CPP) and a PI without CPP, whose
    output rides the envelope down to zero and rang the 34-m's fundamental (0.6-4.8 mdeg past
    the limit: audit helper-160, F2). The PI with CPP (0.08 mdeg past without the lag), the
    LQG and the H-inf (0) do not: the lag made the envelope a position loop of gain 1/1.2 s
    near the limit for them too, and cut their tracking of a target turning round within
    0.02-0.1 deg of it 6-17x (review helper-173, F1)."""
    kind = ('pid' if isinstance(controller, PIDAxisController) else
            'pi' if isinstance(controller, PIAxisController) else None)
    return braking_lag_applies_to(kind, {'cpp': getattr(controller, 'cpp', True)})


def braking_lag_applies_to(kind: str | None, values: dict) -> bool:
    """:func:`braking_lag_applies` for the controllers a parameter set ``values`` of type
    ``kind`` makes (before they exist: :meth:`ControllerBank.validate`); the one rule."""
    return kind == 'pid' or (kind == 'pi' and not values.get('cpp', True))


def make_controller(kind: str, dt_s: float, model: DesignModel | None, values: dict,
                    gains: LQGGains | None = None, y0_deg: float = 0.0, axis: str = 'az'):
    """A new axis controller of type ``kind`` (raises ValueError with a reason)."""
    shared = {k: values[k] for k in SHARED_KEYS}
    if kind == 'pi':
        return PIAxisController(dt_s, y0_deg=y0_deg, **type_params('pi', values))
    if kind == 'pid':
        return PIDAxisController(dt_s, y0_deg=y0_deg, **type_params('pid', values))
    cls = LQGAxisController if kind == 'lqg' else HinfAxisController
    if kind not in CONTROLLER_TYPES:
        raise ValueError(f'unknown controller type {kind!r} (valid: {CONTROLLER_TYPES})')
    return cls(dt_s, design_model=model, y0_deg=y0_deg, gains=gains,
               **type_params(kind, values, axis), **shared)


def cpp_state_of(old, y_deg: float, u_deg_s: float) -> tuple:
    """``(r_prev, rp, rate, offset_prev, bypass)`` for the command preprocessor of a
    controller taking over from ``old``: ``old``'s own preprocessor state when its CPP is on
    (the profile of a slew goes on), else a profile from the antenna at its output rate (the
    feedback correction's rate left out). The incoming CPP used to start
    at the raw command with zero error, the end of a step under way, and the integral was
    solved against the whole remaining step: a switch mid-slew left the antenna 2 deg short
    15 s later, creeping in."""
    pre = getattr(old, 'preprocessor', None)
    if getattr(old, 'cpp', False) and pre is not None:
        return pre.state()
    # (its rate: the output rate less the feedback correction's, which the preprocessor passes
    # by; and the last feedback correction: CommandPreprocessor.restore)
    off = getattr(old, '_last_off', None)
    return (old._last_r, y_deg, u_deg_s - getattr(old, '_last_off_rate', 0.0), off,
            0.0 if off is None else off)


def handover(old, new) -> None:
    """Start ``new`` where ``old`` left off (see the module doc); ``old`` is not modified."""
    y, r = old._last_y, old._last_r
    r_rate, u_sent = old._last_r_rate, old.last_output_deg_s
    # right after bad-input ticks (brake_on_bad_inputs) the readings are the last good
    # tick's, and so are the output and the bound it was held at
    braked = getattr(old, 'braked', False)
    held = old.held_before_brake if braked else held_output(old)
    uo = getattr(old, '_last_uo', u_sent)
    # the output solved for: the outgoing unlimited output when the limiter was on its way to
    # it (acceleration-limited, or climbing back after a brake: 44 mdeg on a ramp when the
    # switch came a tick after the bad ticks, review helper-101), the output sent otherwise
    # (held at a bound: solve_handover_integral); the limiter goes on from the output sent
    u = uo if held is None and math.isfinite(uo) else u_sent
    cpp = cpp_state_of(old, y, old.u_before_brake if braked else u_sent)
    _handover(old, new, y, r, r_rate, u, cpp, held)
    if u_sent != u:
        new.limiter.reset(u_sent)
        new._last_u = u_sent
    if braked:          # (a second hand-over, the AZ schedule's design, solves the same)
        new.braked, new.u_before_brake = True, old.u_before_brake
        new.held_before_brake = held


def _handover(old, new, y, r, r_rate, u, cpp, held) -> None:
    new._last_off = getattr(old, '_last_off', None)
    new._last_off_rate = getattr(old, '_last_off_rate', 0.0)
    if isinstance(new, PIDAxisController):
        new.handover_from(y, r, r_rate, u, cpp_state=cpp, uo_held=held)
        # the single-loop bad-input brake's rate estimate and last reading go on (reset at
        # rest, a NaN encoder right after a hand-over let a moving axis coast; review
        # helper-65)
        if getattr(new, 'single_loop', False) and hasattr(old, '_v_est'):
            new._v_est, new._y_tick = old._v_est, getattr(old, '_y_tick', None)
        return
    if isinstance(new, PIAxisController):
        new.reset(y, r)
        new.limiter.reset(u)
        if new.cpp:
            new.preprocessor.restore(cpp)
        new._last_r, new._last_r_rate, new._last_y = r, r_rate, y
        new._last_u = new._last_uo = u
        # the output sent, from the reference the PI will use (held: left held)
        solve_handover_integral(new, u, new.ki, held)
        return
    new.bumpless_init(y, u, r, r_rate, cpp_state=cpp, uo_held=held)


def gain_report(ctl, el_ctl=None) -> tuple[list[str], list[float]]:
    """Names and values of the active gains for /servo_state: the weights and limits and the
    designed gains of ``ctl`` (AZ); of a model-based type also the EL axis' designed gains
    ``el_kp``, ``el_ki`` (``el_ctl``), its weights ``el_q_i``, ``el_q_p``, ``el_q_f<i>`` when
    they differ from the AZ ones (``lqg_el_separate``, ``hinf_el_separate``), for H-inf,
    ``gamma`` / ``el_gamma`` (eq 9.9: the attenuation level the design reached), and with an
    AZ gain schedule ``az_design_el_deg``, the elevation of the AZ design in use."""
    p = ctl.params()
    names, values = [], []
    if isinstance(ctl, PIDAxisController):
        keys = ('kp', 'ki', 'kd', 'tau_s', 'kaw', 'cpp_ko', 'cpp_kv', 'cpp_beta',
                'rate_limit_deg_s', 'accel_limit_deg_s2')
        return list(keys), [float(p[k]) for k in keys]
    if isinstance(ctl, PIAxisController):
        keys = ('kp', 'ki', 'kaw', 'cpp_ko', 'cpp_kv', 'cpp_beta', 'rate_limit_deg_s',
                'accel_limit_deg_s2')
        return list(keys), [float(p[k]) for k in keys]
    for k in ('q_i', 'q_p', 'r') + (('v_u',) if 'v_u' in p else ()):
        names.append(k)
        values.append(float(p[k]))
    for i, q in enumerate(p['q_f']):
        names.append(f'q_f{i + 1}')
        values.append(float(q))
    if el_ctl is not None and hasattr(el_ctl, 'gains'):   # EL weights of its own
        pe = el_ctl.params()
        if any(tuple(np.atleast_1d(pe[k])) != tuple(np.atleast_1d(p[k]))
               for k in EL_WEIGHT_KEYS):
            names += ['el_q_i', 'el_q_p'] + [f'el_q_f{i + 1}' for i in range(len(pe['q_f']))]
            values += [float(pe['q_i']), float(pe['q_p'])] + [float(q) for q in pe['q_f']]
    names += ['kp', 'ki', 'kaw', 'rate_limit_deg_s', 'accel_limit_deg_s2']
    values += [float(ctl.gains.kp), float(ctl.gains.ki), float(p['kaw']),
               float(p['rate_limit_deg_s']), float(p['accel_limit_deg_s2'])]
    if getattr(ctl, 'schedule_el_deg', None) is not None:     # the AZ gain schedule's design
        names.append('az_design_el_deg')
        values.append(float(ctl.schedule_el_deg))
    if el_ctl is not None and getattr(el_ctl, 'gains', None) is not None:
        names += ['el_kp', 'el_ki']
        values += [float(el_ctl.gains.kp), float(el_ctl.gains.ki)]
    for prefix, c in (('', ctl), ('el_', el_ctl)):
        info = getattr(getattr(c, 'gains', None), 'info', None) or {}
        if 'gamma' in info:
            names.append(prefix + 'gamma')
            values.append(float(info['gamma']))
    return names, values


_WORKER_MODELS: dict = {}


def worker_init(nice: int = 10, parent_pid: int | None = None) -> None:
    """Initializer of a design worker process: lower priority than the servo processes, core
    modules imported up front, and an exit of its own when the process that started it is gone
    (a SIGKILLed controller must not leave an orphaned worker holding ~200 MB)."""
    import os
    import signal
    import threading
    import time
    # a Ctrl-C at the terminal reaches the whole process group: the node ends the worker (or
    # it ends itself when the node is gone), so it is not the worker's to answer (it printed a
    # KeyboardInterrupt traceback under the node's clean shutdown)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        os.nice(nice)
    except OSError:
        pass
    parent = os.getppid() if parent_pid is None else parent_pid   # the pid given is exact,
    #                              even if the parent died while this process was starting up

    def watch_parent():
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(0)
    threading.Thread(target=watch_parent, name='parent-watch', daemon=True).start()
    from . import hinf, lqg, model_prep  # noqa: F401


def warm_up(model_source: tuple, dt_s: float) -> bool:
    """Build the worker's design models ahead of the first design request."""
    design_in_worker('lqg', None, model_source, dt_s, models_only=True)
    return True


def design_in_worker(kind: str, values: dict | None, model_source: tuple, dt_s: float,
                     models_only: bool = False):
    """Top-level (picklable) design job for a worker process: builds (and caches, per worker)
    the design models of ``model_source`` -- ``(name,)`` of a built-in model (``dsn34m``,
    ``lmt50m``, ``rigid``) or ``('file', path_az, path_el)`` -- and returns ``(models, gains)``
    for both axes."""
    from .model_prep import (design_model_builtin, load_design_model, resample_design_model,
                             same_file)
    key = (model_source, dt_s)
    if key not in _WORKER_MODELS:
        if model_source[0] == 'file':       # at the servo period, as the node's own copy
            _WORKER_MODELS[key] = {
                a: resample_design_model(load_design_model(
                    p, None if same_file(model_source[1], model_source[2]) else a), dt_s)
                for a, p in (('az', model_source[1]), ('el', model_source[2]))}
        else:
            _WORKER_MODELS[key] = {a: design_model_builtin(model_source[0], a, dt_s)
                                   for a in ('az', 'el')}
    models = _WORKER_MODELS[key]
    if models_only:
        return models, {}
    gains = {a: design(kind, models[a], values, a) for a in ('az', 'el')}
    if schedule_elevations(values.get('az_schedule_step_deg', 0.0)):
        if model_source[0] == 'file':
            raise ValueError(FILE_SCHEDULE_REASON)
        src = _WORKER_SCHEDULES.get(key)
        if src is None:
            src = _WORKER_SCHEDULES[key] = ElevationModels(model_source[0], dt_s)
        gains['az_schedule'] = design_az_schedule(kind, values, src)
    return models, gains


_WORKER_SCHEDULES: dict = {}
FILE_SCHEDULE_REASON = ('an AZ gain schedule (az_schedule_step_deg) needs the AZ design model '
                         'at each elevation: design_model dsn34m (a model file holds one)')


class ElevationModels:
    """The AZ design models of built-in design model ``name`` by elevation and the check of a
    design on its full elevation-dependent velocity loop (:mod:`.schedule`); cached per
    elevation. ValueError for a model without an elevation-dependent azimuth."""

    def __init__(self, name: str, dt_s: float):
        from .model_prep import elevation_plant_config
        self.name, self.dt_s = name, dt_s
        self.plant_config = elevation_plant_config(name)
        self._models: dict[float, DesignModel] = {}
        self._loops: dict[tuple, Any] = {}

    def model(self, el_deg: float) -> DesignModel:
        from .model_prep import design_model_builtin
        el = round(float(el_deg), 6)
        if el not in self._models:
            self._models[el] = design_model_builtin(self.name, 'az', self.dt_s, el_deg=el)
        return self._models[el]

    def radius(self, gains: LQGGains, el_deg: list[float]) -> dict[float, float]:
        """Closed-loop spectral radius of ``gains`` on the full AZ velocity loop at each
        elevation (:func:`~antenna_pointing.core.lqg.spectral_radius_over_elevations`, the
        discretized loops cached: a weight change re-checks the same elevations)."""
        from .lqg import spectral_radius_over_elevations
        return spectral_radius_over_elevations(gains, 'az', el_deg,
                                               plant_config=self.plant_config,
                                               cache=self._loops)


def design_az_schedule(kind: str, values: dict, source: ElevationModels) -> list:
    """The AZ gain schedule ``[(el_deg, model, gains), ...]`` of ``values``
    (``az_schedule_step_deg``, ``az_schedule_hysteresis_deg``) for model-based ``kind``, each
    design checked over its band (:func:`.schedule.design_schedule`)."""
    els = schedule_elevations(values.get('az_schedule_step_deg', 0.0))
    return design_schedule(kind, els, lambda m: design(kind, m, values, 'az'), source.model,
                           source.radius, values.get('az_schedule_hysteresis_deg', 1.0))


def same_model(a: DesignModel | None, b: DesignModel | None) -> bool:
    """Whether two design models are the same model (the object, or equal matrices: the
    design worker's come back as copies)."""
    if a is b:
        return True
    if a is None or b is None:
        return False
    return (a.dt_s == b.dt_s and all(np.array_equal(getattr(a, k), getattr(b, k))
                                     for k in ('A', 'B', 'C', 'D')))


def copy_runtime(values: dict) -> dict[str, Any]:
    return {k: values[k] for k in SHARED_KEYS}


def _antiwindup_reason_of(kind: str, dt_s: float, values: dict, gains: dict) -> str | None:
    """eq 11.8 stability (:func:`antiwindup_reason`) with the designed integral gains."""
    sched = [(f'AZ at {el:g} deg EL', g) for el, _, g in gains.get('az_schedule') or ()]
    for name, g in [(a.upper(), gains[a]) for a in ('az', 'el')] + sched:
        reason = antiwindup_reason(dt_s, values['kaw'], g.ki, values['antiwindup'])
        if reason:
            return (f'{kind} design ({name}): {reason}; the design\'s k_i grows with '
                    f'the integral weight q_i and falls with r')
    return None


_MISSING = object()      # (a value not among the applied ones)


class ControllerBank:
    """The position loop's two axis controllers (az, el) of one switchable type.

    ``values`` is the flat parameter set of the position_controller node (``controller_type``,
    the PI gains, ``lqg_*``, ``hinf_*`` and the shared runtime keys). ``model_factory(axis)``
    returns the discrete design model of an axis (cached here; only model-based types need it).

    :meth:`validate` runs in the parameter thread: it checks a candidate parameter set and, for
    a model-based type, designs the gains of both axes (the slow part, 15-250 ms) and returns
    them staged; :meth:`apply` runs at a servo tick and only installs what was staged, so no tick
    waits for a design.
    """

    def __init__(self, dt_s: float, values: dict, model_factory, designer=None,
                 elevation_models=None):
        self.dt_s = dt_s
        self._model_factory = model_factory
        self._designer = designer
        #: ``elevation_models()`` -> :class:`ElevationModels` (the AZ gain schedule; None: no
        #: schedule can be made, az_schedule_step_deg must stay 0)
        self._elevation_models_factory = elevation_models
        self._elevation_models_made = None
        self._models: dict[str, DesignModel] = {}
        #: each axis's :func:`velocity_loop_lag_s` (its design model is fixed: design_model_file,
        #: servo_rate_hz and single_loop are read-only), computed where the braking lag comes
        #: to apply: at the start (:meth:`set_position_limits`), else in :meth:`validate` (the
        #: parameter thread), so that :meth:`apply` in the servo tick only reads it (review-B F1)
        self._lags: dict[str, float] = {}
        #: the AZ gain schedule [(el_deg, model, gains), ...] of the active model-based type
        #: (None: off), the index in use and the last elevation reading
        self._schedule: list | None = None
        self._sched_i: int | None = None
        self._sched_failed: int | None = None
        self._last_el: float | None = None
        #: why the scheduled design of the present band is not in use (None: no fault)
        self.schedule_fault: str | None = None
        self._values = dict(values)
        self.kind = values['controller_type']
        reason = self._schedule_params_reason(values, values)
        if reason:
            raise ValueError(reason)
        reason = single_loop_type_reason(self.kind, values)
        if reason:
            raise ValueError(reason)
        # the PI set must be valid whatever type starts (eq 7.10 guard), as :meth:`validate`
        # holds it at every change: a later switch to 'pi' installs it
        PIAxisController(dt_s, **type_params('pi', values))
        if self.kind in ('pi', 'pid'):
            reason = self.stability_reason(self.kind, values)
            if reason:
                raise ValueError(reason)
        staged = (self._design_all(self.kind, values, in_process=True)
                  if self.kind not in ('pi', 'pid') else None)
        if staged is not None:
            reason = _antiwindup_reason_of(self.kind, dt_s, values, staged)
            if reason:
                raise ValueError(reason)
        self.axes = {a: make_controller(self.kind, dt_s, self.model(a) if staged else None,
                                        values, staged[a] if staged else None, axis=a)
                     for a in ('az', 'el')}
        self._schedule = staged.get('az_schedule') if staged else None
        #: soft limits and braking share of each axis (:meth:`set_position_limits`)
        self._pos_limits = {a: (-np.inf, np.inf, 0.0, 0.1) for a in ('az', 'el')}

    def set_position_limits(self, axis: str, lo: float, hi: float,
                            approach_fraction: float = 0.5, reaction_s: float = 0.1) -> None:
        """Soft limits ``[lo, hi]`` (deg) of ``axis``: every controller type's limiter brakes
        ahead of them (:meth:`RateAccelLimiter.set_position_limits`), also the controllers a
        later type switch builds."""
        self.axes[axis].limiter.set_position_limits(lo, hi, approach_fraction, reaction_s)
        self._pos_limits[axis] = (float(lo), float(hi), float(approach_fraction),
                                  float(reaction_s))
        self.axes[axis].limiter.lag_s = self.braking_lag_s(axis)

    def _limits_to(self, axis: str, controller) -> None:
        """The soft limits of ``axis`` and its velocity-loop lag into a new ``controller``'s
        limiter."""
        controller.limiter.set_position_limits(*self._pos_limits[axis])
        controller.limiter.lag_s = self.braking_lag_s(axis, controller)

    def _refresh_lags(self) -> None:
        """Each axis's braking lag for its controller as it now is: a ``cpp`` switch goes
        through ``set_params``, not through a new controller (review helper-173, F1)."""
        for a in ('az', 'el'):
            self.axes[a].limiter.lag_s = self.braking_lag_s(a)

    def braking_lag_s(self, axis: str, controller=None) -> float:
        """:func:`velocity_loop_lag_s` of ``axis``'s design model for its ``controller``
        (default: the one running) when :func:`braking_lag_applies` to it; 0 without a
        design model at hand, or single-loop: there the torque is bounded from the axis's
        state instead."""
        if controller is None:
            controller = self.axes[axis]
        if not braking_lag_applies(controller) or self._values.get('single_loop', False) or (
                self._model_factory is None and axis not in self._models):
            return 0.0
        return self._lag_of(axis)

    def _lag_of(self, axis: str) -> float:
        """``axis``'s :func:`velocity_loop_lag_s`, computed once (:attr:`_lags`)."""
        if axis not in self._lags:
            self._lags[axis] = velocity_loop_lag_s(self.model(axis))
        return self._lags[axis]

    def _lag_reason(self, kind: str, candidate: dict) -> str | None:
        """For a ``candidate`` whose controllers take the braking lag
        (:func:`braking_lag_applies_to`): both axes' lags computed now, in the parameter
        thread, or why they cannot be (the design model cannot be made). Review-B F1: with
        ``stability_guard`` false and the PI + CPP no model was made at the start; the first
        ``cpp false`` or ``controller_type pid`` then built it inside :meth:`apply`, in a
        servo tick (276 ms on the 34-m: 14 ticks; the LMT 50 at 1 kHz ~50), and a model
        factory that raised (a bad design_model_file) let the set be reported successful and
        then refused at the tick (an apply fault)."""
        if not braking_lag_applies_to(kind, candidate) or candidate.get('single_loop', False) \
                or (self._model_factory is None and not self._models):
            return None
        try:
            for a in ('az', 'el'):
                if self._model_factory is not None or a in self._models:
                    self._lag_of(a)
        except Exception as exc:         # (whatever the model factory raises: refused, said)
            return (f'the soft-limit braking of a {kind}' + (' without CPP' if kind == 'pi'
                                                             else '') +
                    f' needs the velocity loop\'s lag from the design model, which could not '
                    f'be made: {exc}')
        return None

    def stability_reason(self, kind: str, values: dict) -> str | None:
        """:func:`loop_stability_reason` on both axes' design models, when the node's
        ``stability_guard`` is on (absent: on) and a design model is at hand (a bank built
        without a ``model_factory`` has none to check against)."""
        if not values.get('stability_guard', True) or (
                self._model_factory is None and not self._models):
            return None
        for a in ('az', 'el'):
            model = self.model(a)
            reason = (loop_stability_reason(kind, model, values, self.dt_s, a)
                      if model is not None else None)
            if reason:
                return reason
        return None

    def model(self, axis: str) -> DesignModel:
        if axis not in self._models:
            self._models[axis] = self._model_factory(axis)
        return self._models[axis]

    def _design_all(self, kind: str, values: dict, in_process: bool = False) -> dict:
        """Gains of both axes (and ``'az_schedule'``, the AZ gain schedule, when
        ``az_schedule_step_deg`` is on); through ``designer(kind, values) -> (models, gains)``
        when one was given (e.g. a worker process, so that no design holds this process's
        GIL) and not ``in_process``."""
        if self._designer is None or in_process:
            gains = {a: design(kind, self.model(a), values, a) for a in ('az', 'el')}
            if schedule_elevations(values.get('az_schedule_step_deg', 0.0)):
                gains['az_schedule'] = design_az_schedule(kind, values,
                                                          self._elevation_models())
            return gains
        models, gains = self._designer(kind, values)
        for a in ('az', 'el'):
            self._models.setdefault(a, models[a])
        return gains

    def _elevation_models(self) -> 'ElevationModels':
        if self._elevation_models_made is None:
            if self._elevation_models_factory is None:
                raise ValueError('an AZ gain schedule (az_schedule_step_deg) needs the AZ '
                                 'design model at each elevation; none is at hand')
            self._elevation_models_made = self._elevation_models_factory()
        return self._elevation_models_made

    def _schedule_params_reason(self, candidate: dict, changes: dict) -> str | None:
        """Why ``az_schedule_step_deg`` cannot be used (a step between 0 and 5 deg, or no
        elevation-dependent design models), else None."""
        if not any(k in changes for k in SCHEDULE_KEYS):
            return None
        try:
            els = schedule_elevations(candidate.get('az_schedule_step_deg', 0.0))
            if els:
                self._elevation_models()
        except ValueError as exc:
            return str(exc)
        hyst = candidate.get('az_schedule_hysteresis_deg', 1.0)
        if els and not hyst < 0.5 * 90.0 / len(els):
            return (f'az_schedule_hysteresis_deg {hyst:g} must be below '
                    f'{0.5 * 90.0 / len(els):g} deg, half the band width ({90.0 / len(els):g} '
                    'deg): the design in use was kept past the next band, which was skipped')
        return None

    @property
    def schedule_el_deg(self) -> float | None:
        """Design elevation of the AZ controller in use (None: no schedule)."""
        return getattr(self.axes['az'], 'schedule_el_deg', None) if self._schedule else None

    def _install(self, a: str, kind: str, model: DesignModel, gains: LQGGains,
                 schedule_el: float | None = None) -> None:
        """Put ``gains`` designed on ``model`` into axis ``a``: a bumpless gain swap when the
        running controller has that model, else a new controller with a hand-over (a
        scheduled design, or leaving the schedule)."""
        old = self.axes[a]
        if same_model(getattr(old, 'design_model', None), model):
            # (checked with the kaw / antiwindup being applied with them, set next by apply)
            old.swap_gains(gains, type_params(kind, self._values, a),
                           {k: self._values[k] for k in ('kaw', 'antiwindup')
                            if k in self._values})
            new = old
        else:
            new = make_controller(kind, self.dt_s, model, self._values, gains, axis=a)
            handover(old, new)
            self._limits_to(a, new)
            new.limiter.blocked = old.limiter.blocked
            self.axes[a] = new
        new.schedule_el_deg = schedule_el

    def _schedule_to(self, el_deg: float, fresh: bool = False) -> None:
        """Use the scheduled AZ design of ``el_deg`` (hysteresis about the one in use). A
        non-finite reading counts as the last finite one (none yet: the design in use stays).
        A design that cannot go in (it was checked at design time, so this is a fault) leaves
        the one in use running and is reported in :attr:`schedule_fault`; it is not tried
        again at every tick. A reading the axis controllers refuse (:func:`bad_inputs`: 1e300,
        a string) counts as not finite too: one EL reading of 1e300 switched the AZ design
        15 -> 75 -> 15 deg, and a string raised (audit helper-96)."""
        if not bad_inputs(0.0, 0.0, el_deg):
            self._last_el = float(el_deg)
        elif self._last_el is not None:
            el_deg = self._last_el
        elif self._sched_i is not None or not fresh:
            return
        else:
            el_deg = 45.0           # nothing known yet: the unscheduled design's elevation
        if not self._schedule:
            return
        els = [e for e, _, _ in self._schedule]
        i = schedule_index(els, el_deg, None if fresh else self._sched_i,
                           self._values.get('az_schedule_hysteresis_deg', 1.0))
        el, model, gains = self._schedule[i]
        if i == self._sched_failed:
            return
        if i != self._sched_i:      # (a new schedule resets _sched_i: its design goes in)
            try:
                self._install('az', self.kind, model, gains, schedule_el=el)
            except ValueError as exc:
                self._sched_failed = i
                self.schedule_fault = (f'the AZ design of {el:g} deg EL could not go in: '
                                       f'{exc}; the {self.schedule_el_deg} deg one stays')
                return
        self._sched_i, self._sched_failed = i, None
        self.schedule_fault = None          # (a band left whose design could not go in)

    def validate(self, candidate: dict, changes: dict):
        """``(reason, staged)``: reason None if acceptable; staged = (kind, {axis: gains}) when
        a design was run for the candidate.

        Every check runs on what differs from the applied values (:attr:`_values`), not on the
        request's own ``changes``: :meth:`apply` installs the whole difference at the next tick.
        Checking the request alone let a type toggled away and back between two ticks
        (``pi``, ``kaw 30``, ``hinf``: each request fine against what it saw) install unchecked
        values: a ``kaw`` that raised in the servo tick and ended the node, PID gains the
        stability guard refuses, an LQG weight reported set and never designed in (audit,
        helper-55). The staged design is thus always the candidate's own."""
        changes = {k: v for k, v in candidate.items() if k in changes
                   or self._values.get(k, _MISSING) != v}
        kind = candidate['controller_type']
        if kind not in CONTROLLER_TYPES:
            return f'unknown controller type {kind!r} (valid: {CONTROLLER_TYPES})', None
        reason = single_loop_type_reason(kind, candidate)
        if reason:
            return reason, None
        if any(k in changes for k in PI_KEYS + SHARED_KEYS) or (kind == 'pi' != self.kind):
            try:   # the PI set must stay valid whatever type is active (eq 7.10 guard)
                PIAxisController(self.dt_s, **type_params('pi', candidate))
            except ValueError as exc:
                return str(exc), None
        if kind == 'pid' and (kind != self.kind or any(k.startswith('pid_') for k in changes)
                              or any(k in changes for k in SHARED_KEYS + ('single_loop',))):
            try:
                PIDAxisController(self.dt_s, **type_params('pid', candidate))
            except (ValueError, KeyError) as exc:
                return str(exc), None
        # the PI gains are checked whatever type is active (a later switch must find them
        # sound), the PID ones when the PID is or becomes active
        guard_on = candidate.get('stability_guard', True) and (
            'stability_guard' in changes or kind != self.kind)
        reason = self._lag_reason(kind, candidate)
        if reason:
            return reason, None
        if not candidate.get('single_loop', False) and (   # (no PI runs single-loop)
                any(k in changes for k in PI_KEYS) or (kind == 'pi' and guard_on)):
            reason = self.stability_reason('pi', candidate)
            if reason:
                return reason, None
        if kind == 'pid' and (guard_on or any(k.startswith('pid_') for k in changes)):
            reason = self.stability_reason('pid', candidate)
            if reason:
                return reason, None
        reason = self._schedule_params_reason(candidate, changes)
        if reason:
            return reason, None
        staged = None
        if kind not in ('pi', 'pid'):
            prefix = PREFIX[kind]
            if kind != self.kind or any(k.startswith(prefix) or k in SCHEDULE_KEYS
                                        for k in changes):
                try:
                    staged = (kind, self._design_all(kind, candidate))
                except (ValueError, TypeError, np.linalg.LinAlgError) as exc:
                    return f'{kind} design failed: {exc}', None
            if staged is not None or any(k in changes for k in ('kaw', 'antiwindup')):
                # every design that may go in: the staged ones, else the running ones (the
                # candidate differs from them in nothing a design depends on) with every band
                # of the schedule
                gains = staged[1] if staged else {
                    'az': self.axes['az'].gains, 'el': self.axes['el'].gains,
                    'az_schedule': self._schedule}
                reason = _antiwindup_reason_of(kind, self.dt_s, candidate, gains)
                if reason:
                    return reason, None
        return None, staged

    def apply(self, values: dict, changes: dict, staged) -> None:
        """Install accepted changes at a tick (bumpless), all or nothing: a change that
        fails (a check :meth:`validate` missed) leaves the bank as it was and raises (it had
        given the EL axis its new gains before the AZ axis refused them, and the node said
        the running controllers stayed: audit helper-96). The snapshot is a deep copy of the
        two axis controllers, ~0.1 ms."""
        snapshot = dict(self.__dict__, axes=copy.deepcopy(self.axes))
        try:
            self._apply(values, changes, staged)
            self._refresh_lags()        # (a type or cpp switch: review helper-173, F1)
        except Exception:
            self.__dict__.clear()
            self.__dict__.update(snapshot)
            raise

    def _apply(self, values: dict, changes: dict, staged) -> None:
        kind = values['controller_type']
        self._values = dict(values)
        if kind != self.kind:
            gains = staged[1] if staged and staged[0] == kind else None
            model_based = kind not in ('pi', 'pid')
            if model_based and gains is None:
                gains = self._design_all(kind, values)     # not staged: designed here
            for a in ('az', 'el'):
                new = make_controller(kind, self.dt_s, self.model(a) if model_based else None,
                                      values, gains[a] if gains else None, axis=a)
                handover(self.axes[a], new)
                self._limits_to(a, new)
                self.axes[a] = new
            self.kind = kind
            self._set_schedule(gains.get('az_schedule') if gains else None)
            return
        if staged and staged[0] == kind:
            self._install('el', kind, self.model('el'), staged[1]['el'])
            schedule = staged[1].get('az_schedule')
            if schedule is None:
                self._install('az', kind, self.model('az'), staged[1]['az'])
            self._set_schedule(schedule)
        if kind == 'pid':
            tp = type_params('pid', values)
            sub = {k: tp[k] for k in PID_KEYS if 'pid_' + k in changes or k in changes}
            sub.update({k: values[k] for k in SHARED_KEYS if k in changes})
            if sub:
                for a in ('az', 'el'):
                    self.axes[a].set_params(**sub)
            return
        keys = (PI_KEYS + SHARED_KEYS) if kind == 'pi' else SHARED_KEYS
        sub = {k: values[k] for k in keys if k in changes}
        if sub:
            for a in ('az', 'el'):
                self.axes[a].set_params(**sub)

    def _set_schedule(self, schedule: list | None) -> None:
        """Take a new AZ gain schedule (None: none); its design for the last elevation
        reading goes in now, bumplessly."""
        self._schedule, self._sched_i = schedule, None
        self._sched_failed, self.schedule_fault = None, None
        if schedule and self._last_el is not None:
            self._schedule_to(self._last_el, fresh=True)

    @staticmethod
    def _check_positions(what: str, az_deg, el_deg) -> None:
        """ValueError unless both positions are numbers (finite, below MAX_INPUT): a NaN
        given to :meth:`reset`, :meth:`start_moving` or :meth:`resume` made every later
        output NaN, good ticks too (audit helper-96)."""
        for name, y in (('az', az_deg), ('el', el_deg)):
            if bad_inputs(0.0, 0.0, y):
                raise ValueError(f'{what}: {name} position {y!r} deg is not a finite number')

    def reset(self, az_deg: float, el_deg: float) -> None:
        self._check_positions('reset', az_deg, el_deg)
        self._schedule_to(el_deg, fresh=True)
        self.axes['az'].reset(az_deg)
        self.axes['el'].reset(el_deg)

    def start_moving(self, az_deg: float, el_deg: float, az_rate_deg_s: float,
                     el_rate_deg_s: float) -> None:
        """Start (after :meth:`reset`) on an antenna already moving at the measured rates: the
        output starts at them (within the rate limit), as a bumpless hand-over from a
        controller that tracked the encoder position moving at that rate (:func:`handover`),
        and leaves them at the acceleration limit. A controller restarted in a lock-step run
        (where nothing brakes between ticks) stepped the velocity command from 0.05 deg/s to 0
        in one tick, 6.7x its acceleration limit. Not for single-loop control (the output is a
        torque there, not a rate): it starts from zero torque."""
        self._check_positions('start_moving', az_deg, el_deg)
        for a, y, v in (('az', az_deg, az_rate_deg_s), ('el', el_deg, el_rate_deg_s)):
            c = self.axes[a]
            if getattr(c, 'single_loop', False) or not np.isfinite(v) or v == 0.0:
                continue
            lim = c.limiter.rate_limit_deg_s
            u = float(min(max(v, -lim), lim))

            # the outgoing controller handover() reads: it tracked the encoder moving at the
            # antenna's rate (a feedforward carries it, not the integral: no overshoot of the
            # rate when the command has that rate) and served the tick before, one tick back
            # along the motion: this controller's first step is at this reading (a hand-over
            # predicts on to the next one; from here an LQG met an innovation of u dt,
            # review helper-79, M1)
            y_prev = float(y) - u * c.dt_s

            class _Held:
                _last_y = _last_r = y_prev
                _last_r_rate = u
                last_output_deg_s = u
            handover(_Held, c)

    def resume(self, az_deg: float, el_deg: float) -> None:
        """Continue after an encoder outage during which zero rate was commanded: the output
        limiter restarts from that zero, a model-based estimate restarts at rest at the
        encoder; the integrators and the command preprocessor keep their state (bumpless)."""
        self._check_positions('resume', az_deg, el_deg)
        for a, y in (('az', az_deg), ('el', el_deg)):
            c = self.axes[a]
            c.limiter.reset(0.0)
            c._last_u = c._last_uo = 0.0
            c._last_y = y
            if hasattr(c, 'x_hat'):
                c.x_hat = np.zeros_like(c.x_hat)
                c.x_hat[0] = y
            if isinstance(c, PIDAxisController):
                # the derivative restarts at this reading, at rest: the first tick differenced
                # the whole outage's motion (-0.57 deg/s on a 0.1-deg/s ramp at kd 1, review
                # helper-79, L4)
                c.d_f = c._steady_derivative(0.0)
                c._x_stale = True

    def set_final_limits(self, az_side: int, el_side: int) -> None:
        """The plant's final limit switch states from the encoder message (+1 upper, -1 lower,
        0 none): the active controllers' limiters command nothing further into a switch, so
        that anti-windup holds the integrators while the plant brakes the axis (set each tick;
        a controller a type switch builds gets them at the next)."""
        self.axes['az'].limiter.blocked = int(az_side)
        self.axes['el'].limiter.blocked = int(el_side)

    def step(self, r_az, r_el, v_az, v_el, y_az, y_el, off_az=None, off_el=None):
        """One tick of both axes; ``off_az`` / ``off_el``: the pointing corrections in
        ``r_az`` / ``r_el`` (deg; their rate is not fed forward, CommandPreprocessor)."""
        self._schedule_to(y_el)
        u_az, s_az = self.axes['az'].step(r_az, v_az, y_az, off_az)
        u_el, s_el = self.axes['el'].step(r_el, v_el, y_el, off_el)
        return u_az, u_el, (s_az, s_el)
