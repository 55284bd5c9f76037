"""Gain scheduling of the azimuth model-based controller by elevation (ROS-free).

The azimuth structure of the 34-m antenna changes with elevation (Ch. 3.2.4, Fig. 3.10a: the
first mode's damping falls, the third mode moves; in this project's model, models.py, the lowest
closed velocity-loop AZ pole falls from 1.94 Hz at 15 deg EL to 1.75 Hz at 75 deg: the model's
numbers, not the book's, audit helper-164), and an LQG / H-inf designed on one
model relies on its modes (the estimator, eq 8.6; the H-inf, Ch. 9.4). Designed at 45 deg, the
default H-inf leaves a closed-loop spectral radius of 1.0019 at 80 deg and 1.0027 at 90 deg on
the elevation-dependent plant (:func:`~antenna_pointing.core.lqg.spectral_radius_over_elevations`):
slowly growing vibration. The book designs and tests at one elevation; the schedule here is
what a station does with it: one design per elevation band, switched as the antenna moves.

* :func:`schedule_elevations`: the design elevations, centres of equal bands over 0-90 deg
  no wider than ``az_schedule_step_deg`` (30 deg: designs at 15, 45 and 75 deg);
* :func:`schedule_index`: the band of an elevation, kept within ``hysteresis_deg`` beyond its
  edges so that an antenna parked on an edge does not switch back and forth;
* :func:`design_schedule`: the designs, each checked on the full elevation-dependent velocity
  loop at the edges and the centre of its band (widened by the hysteresis); a design that
  does not stabilize its whole band is refused with the elevation and the radius.

The switch itself is :class:`~antenna_pointing.core.switching.ControllerBank`'s: a hand-over
as at a type switch (the estimate restarts at the new model's steady state, the integral is
solved for the output, :func:`~antenna_pointing.core.switching.handover`).
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

#: elevation range the schedule covers, deg
EL_RANGE_DEG = (0.0, 90.0)
#: the narrowest band (the finest schedule: 18 designs)
MIN_STEP_DEG = 5.0
#: spectral radius a scheduled design must stay below over its band
RHO_MAX = 1.0


def schedule_elevations(step_deg: float) -> list[float]:
    """Design elevations (deg) of bands no wider than ``step_deg`` over :data:`EL_RANGE_DEG`:
    the band centres; ``[]`` for ``step_deg`` 0 (no schedule)."""
    if not math.isfinite(step_deg) or step_deg < 0.0:
        raise ValueError(f"az_schedule_step_deg must be 0 (off) or >= {MIN_STEP_DEG} "
                         f"(got {step_deg})")
    if step_deg == 0.0:
        return []
    if step_deg < MIN_STEP_DEG:
        raise ValueError(f"az_schedule_step_deg must be 0 (off) or >= {MIN_STEP_DEG} "
                         f"(got {step_deg})")
    lo, hi = EL_RANGE_DEG
    n = max(1, math.ceil((hi - lo) / step_deg - 1e-9))
    w = (hi - lo) / n
    return [lo + w * (i + 0.5) for i in range(n)]


def band_edges(els: list[float], i: int) -> tuple[float, float]:
    """Elevation band ``[lo, hi]`` (deg) of design ``i`` of :func:`schedule_elevations`."""
    lo, hi = EL_RANGE_DEG
    w = (hi - lo) / len(els)
    return lo + w * i, lo + w * (i + 1)


def schedule_index(els: list[float], el_deg: float, current: int | None = None,
                   hysteresis_deg: float = 1.0) -> int:
    """Index of the design for elevation ``el_deg``: ``current`` while ``el_deg`` is inside its
    band widened by ``hysteresis_deg`` on both sides, else the band ``el_deg`` lies in (below
    0 deg the lowest, above 90 the highest)."""
    if not els:
        raise ValueError("no schedule")
    if not math.isfinite(el_deg):
        return 0 if current is None else current
    if current is not None and 0 <= current < len(els):
        lo, hi = band_edges(els, current)
        if lo - hysteresis_deg <= el_deg <= hi + hysteresis_deg:
            return current
    w = (EL_RANGE_DEG[1] - EL_RANGE_DEG[0]) / len(els)
    return int(np.clip(math.floor((el_deg - EL_RANGE_DEG[0]) / w), 0, len(els) - 1))


def check_elevations(els: list[float], i: int, hysteresis_deg: float) -> list[float]:
    """Elevations at which design ``i`` is checked: its band's edges widened by the
    hysteresis (within the range) and its centre."""
    lo, hi = band_edges(els, i)
    lo = max(EL_RANGE_DEG[0], lo - hysteresis_deg)
    hi = min(EL_RANGE_DEG[1], hi + hysteresis_deg)
    return sorted({lo, els[i], hi})


def design_schedule(kind: str, els: list[float], design: Callable, model_at: Callable,
                    radius_at: Callable, hysteresis_deg: float = 1.0) -> list:
    """``[(el_deg, model, gains), ...]``: ``design(model) -> gains`` on ``model_at(el_deg)``
    for each design elevation, each checked with ``radius_at(gains, [el, ...]) -> {el: rho}``
    (the full velocity loop at those elevations) over its band. Raises ValueError naming the
    design elevation, the elevation and the radius where a design does not stabilize its
    band."""
    out = []
    for i, el in enumerate(els):
        model = model_at(el)
        gains = design(model)
        rho = radius_at(gains, check_elevations(els, i, hysteresis_deg))
        worst = max(rho, key=rho.get)
        if not rho[worst] < RHO_MAX:
            lo, hi = band_edges(els, i)
            raise ValueError(
                f"the AZ {kind} designed at {el:g} deg EL does not stabilize its band "
                f"{lo:g}-{hi:g} deg (closed-loop |z| {rho[worst]:.6f} at {worst:g} deg on the "
                "elevation-dependent velocity loop); use a smaller az_schedule_step_deg")
        out.append((el, model, gains))
    return out
