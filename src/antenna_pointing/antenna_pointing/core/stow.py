"""Wind stow: a hysteresis state machine on the mean wind speed (ROS-free).

Above ``stow_speed_m_s`` the antenna goes to its stow position and refuses to track; it is
released only after the mean wind has stayed below ``release_speed_m_s`` (lower than the stow
speed) for ``release_hold_s`` seconds. The book gives no stow speeds; the defaults follow the
DSN 34-m antennas' operating envelope (full operation in winds up to 72 km/h = 20 m/s), with
release at 15 m/s (54 km/h) held for 10 minutes: documented choices, all parameters.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

NORMAL = 'NORMAL'
#: the smallest gap between wind samples that starts a calm period over (s): a hold of a few
#: sample periods (5 s at 1 Hz) restarted at every sample and was never released
MIN_GAP_S = 2.0
#: a gap up to this many times the stream's own spacing (the shortest of its last
#: :data:`SPACING_GAPS` gaps) keeps a calm period going: a short hold over a sparse stream
#: (3-s samples, fresh for 5 s) started over at every sample and was never released
SPACING_FACTOR = 1.5
SPACING_GAPS = 3
#: sample gaps below this are the same reading delivered twice, not the stream's spacing (s)
DUPLICATE_GAP_S = 0.05
STOW = 'STOW'


@dataclass
class StowParams:
    enabled: bool = True
    stow_speed_m_s: float = 20.0
    release_speed_m_s: float = 15.0
    release_hold_s: float = 600.0


def validate_stow(p: dict) -> str | None:
    for k in ('stow_speed_m_s', 'release_speed_m_s', 'release_hold_s'):
        v = p[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            return f'{k} must be a finite number >= 0 (got {v!r})'
    if p['release_speed_m_s'] <= 0.0:
        # (no mean wind is below 0 m/s: the stow would never be released; audit helper-97)
        return (f'release_speed_m_s must be above 0 (got {p["release_speed_m_s"]!r}): no wind '
                'is below 0 m/s, the stow would never be released')
    if p['release_speed_m_s'] >= p['stow_speed_m_s']:
        return (f'release_speed_m_s ({p["release_speed_m_s"]:g}) must be below stow_speed_m_s '
                f'({p["stow_speed_m_s"]:g}) for hysteresis')
    return None


class WindStow:
    """``update(t_s, mean_speed_m_s) -> state``; ``state`` is NORMAL or STOW, ``reason`` says why."""

    def __init__(self, params: StowParams | None = None):
        self.params = params or StowParams()
        reason = validate_stow(vars(self.params))
        if reason:
            raise ValueError(reason)
        self.state = NORMAL
        self.reason = 'wind below the stow speed'
        self._calm_since: float | None = None
        self._last_sample_t: float | None = None
        self._gaps: list[float] = []        # the stream's last sample spacings (s)
        self.engagements = 0

    def validate(self, changes: dict) -> str | None:
        merged = {**vars(self.params), **changes}
        unknown = set(changes) - set(vars(self.params))
        if unknown:
            return f'unknown stow parameters {sorted(unknown)}'
        return validate_stow(merged)

    def set_params(self, **changes) -> None:
        reason = self.validate(changes)
        if reason:
            raise ValueError(reason)
        if any(k in changes and changes[k] != getattr(self.params, k)
               for k in ('release_speed_m_s', 'release_hold_s')):
            self._calm_since = None     # (a calm measured against the old release rule)
        for k, v in changes.items():
            setattr(self.params, k, v)

    def update(self, t_s: float, mean_speed_m_s: float | None,
               sample_t_s: float | None = None, max_gap_s: float = math.inf) -> str:
        """One tick; ``mean_speed_m_s=None``: no fresh wind data (the anemometer's stream
        stopped). Without data the state is kept: a stowed antenna is not released (the calm
        period must be observed, so it restarts when data return) and a tracking one is not
        stowed (the node reports the stale data instead). ``sample_t_s``: the time of the wind
        sample ``mean_speed_m_s`` is (default ``t_s``): the calm period is measured between
        samples, so one calm reading followed by silence is no calm period (the node re-uses
        its latest sample at every tick until it is stale, and that released the stow).

        The calm period is observed, sample by sample: it starts over when two samples are
        more than ``max_gap_s`` apart (the node passes its ``wind_timeout_s``: older data are
        stale) or when time goes back (a clock step, a lock-step restart). Within
        ``max_gap_s`` the gap may be a tenth of the hold time, at least :data:`MIN_GAP_S`, or
        :data:`SPACING_FACTOR` times the stream's own spacing (the shortest of its last
        :data:`SPACING_GAPS` gaps of at least :data:`DUPLICATE_GAP_S`), whichever is longest:
        a hold is watched at every sample the anemometer gives (a short hold over a sparse
        stream is released; a sparse stream, 200-s samples, releases a 600-s hold after four
        calm ones), and a single jump in a regular stream still starts it over. Two calm
        samples ``release_hold_s`` apart released the stow, with nothing seen between them,
        and a time that went back held it for the rewind as well (audit, helper-55). A speed that is not a finite
        number >= 0 counts as no data."""
        p = self.params
        ts = t_s if sample_t_s is None else sample_t_s
        if mean_speed_m_s is not None and not (math.isfinite(mean_speed_m_s)
                                               and mean_speed_m_s >= 0.0):
            mean_speed_m_s = None
        if mean_speed_m_s is not None:
            last, self._last_sample_t = self._last_sample_t, ts
            spacing = min(self._gaps) if self._gaps else 0.0
            gap = min(max_gap_s, max(0.1 * p.release_hold_s, MIN_GAP_S,
                                     SPACING_FACTOR * spacing))
            if last is not None and (ts < last or ts - last > gap):
                self._calm_since = None
            if last is not None and ts < last:
                self._gaps = []
            elif last is not None and ts - last >= DUPLICATE_GAP_S:
                # (the node re-offers a sample per tick: gap 0; a sample delivered twice, or
                # a burst after a stall, a few ms: not the spacing, which it made 2 s again,
                # and a 3-s stream was never released; review helper-62)
                self._gaps = (self._gaps + [ts - last])[-SPACING_GAPS:]
        if not p.enabled:
            if self.state == STOW:
                self.state, self.reason = NORMAL, 'wind stow disabled'
            return self.state
        if mean_speed_m_s is None:
            self._last_sample_t = None
            if self.state == STOW:
                self._calm_since = None
                self.reason = 'stowed: no fresh wind data, release waits for them'
            return self.state
        if self.state == NORMAL:
            if mean_speed_m_s > p.stow_speed_m_s:
                self.state = STOW
                self.engagements += 1
                self._calm_since = None
                self.reason = (f'wind {mean_speed_m_s:.1f} m/s above the stow speed '
                               f'{p.stow_speed_m_s:g} m/s')
            return self.state
        # STOW: release after the wind stayed below the release speed for the hold time
        if mean_speed_m_s < p.release_speed_m_s:
            if self._calm_since is None:
                self._calm_since = ts
            if ts - self._calm_since >= p.release_hold_s:
                self.state = NORMAL
                self.reason = (f'wind below {p.release_speed_m_s:g} m/s for '
                               f'{p.release_hold_s:g} s: released')
                return self.state
            self.reason = (f'stowed: wind {mean_speed_m_s:.1f} m/s below release speed for '
                           f'{ts - self._calm_since:.0f} of {p.release_hold_s:g} s')
        else:
            self._calm_since = None
            self.reason = f'stowed: wind {mean_speed_m_s:.1f} m/s'
        return self.state
