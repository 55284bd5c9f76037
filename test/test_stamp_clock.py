"""nodes.common.StampClock: the steps of the clock that stamps a stream, from its stamps and
their arrival on the steady clock (reviews helper-129, -130): a step back or forward of the
stamping clock is seen; a stream delayed from one message on, a stalled source, jitter, and a
stream delayed from its start are not steps."""
from __future__ import annotations

import random

from antenna_pointing.nodes.common import CLOCK_STEP_S, StampClock, command_lead_s


def _feed(clock: StampClock, n: int, t0: float, dt: float = 0.02, stamp_shift: float = 0.0,
          delay: float = 0.0, jitter: float = 0.0, rng=None) -> float:
    """n messages of a source at period dt from t0 (steady time), stamped on a clock
    `stamp_shift` off, delivered `delay` (+ jitter) later; returns the next t."""
    for k in range(n):
        t = t0 + k * dt
        j = rng.uniform(0.0, jitter) if rng else 0.0
        clock.update(1000.0 + t + stamp_shift, t + delay + j)
    return t0 + n * dt


def test_a_step_back_and_forward_of_the_stamping_clock_is_seen():
    c = StampClock()
    t = _feed(c, 100, 0.0)
    t = _feed(c, 100, t, stamp_shift=-2.0)       # the clock steps back 2 s
    assert abs(c.offset_s + 2.0) < 1e-9 and c.steps == 1
    _feed(c, 100, t, stamp_shift=-1.0)            # and forward 1 s (a leap second undone)
    assert abs(c.offset_s + 1.0) < 1e-9 and c.steps == 2


def test_delays_stalls_and_jitter_are_not_steps():
    rng = random.Random(1)
    for kwargs in ({'delay': 0.2}, {'jitter': 0.1}, {}):
        c = StampClock()
        t = _feed(c, 100, 0.0, rng=rng)
        t = _feed(c, 200, t, rng=rng, **kwargs)   # delayed from one message on / jitter
        assert c.offset_s == 0.0 and c.steps == 0, kwargs
    c = StampClock()
    t = _feed(c, 100, 0.0)
    _feed(c, 100, t + 5.0)                        # the source stalled 5 s, then goes on
    assert c.offset_s == 0.0 and c.steps == 0
    c = StampClock()                              # alternating 0.10 / 0.16 s late (rev6 C)
    t = 0.0
    for i in range(20):
        t = _feed(c, 25, t, delay=0.10 if i % 2 else 0.16)
    assert c.offset_s == 0.0, c.offset_s


def test_a_slow_stream_s_step_is_seen():
    c = StampClock()
    t = _feed(c, 10, 0.0, dt=1.0)
    _feed(c, 10, t, dt=1.0, stamp_shift=-0.5)
    assert abs(c.offset_s + 0.5) < 1e-9
    assert CLOCK_STEP_S < 0.5


def test_the_lead_of_two_streams_that_stepped_apart_and_together():
    # a command 0.2 s old at the sample, both clocks together: the stamp lead
    assert command_lead_s(0.2, 0.0, 0.5) == 0.2
    # the commands' clock stepped back 2 s, the plant's did not: 2.02 s of stamp lead is 0.02
    assert abs(command_lead_s(2.02, 0.0 - (-2.0), 0.5) - 0.02) < 1e-12
    assert command_lead_s(-1.0, 0.0, 0.5) == 0.0 and command_lead_s(3.0, 0.0, 0.5) == 0.5
