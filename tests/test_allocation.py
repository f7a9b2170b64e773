"""The re-allocation of a law's moments to the healthy corners
(``control.allocation``) and the corner monitor's verdicts that feed it
(``safety.CornerMonitor``): properties over random laws, lost sets, stuck
torques, limits and ride heights (issue 18)."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from palsctl.control.allocation import allocate, body_loads
from palsctl.safety import DISAGREE_NM, DISAGREE_S, CornerMonitor
from test_daemon_node import CAL

F = CAL.facts
torque = st.floats(-273.0, 273.0, allow_nan=False)
heights = st.tuples(*[st.floats(-0.08, 0.08)] * 4)
lost_sets = st.sampled_from([{0}, {1}, {2}, {3}, {0, 3}, {1, 2}, {0, 1}, {2, 3}])


@settings(max_examples=300, deadline=None)
@given(law=st.tuples(*[st.floats(-900.0, 900.0)] * 4), h=heights, lost=lost_sets,
       stuck=st.tuples(*[torque] * 4), limits=st.tuples(*[st.floats(20.0, 273.0)] * 4))
def test_the_limits_are_never_exceeded_and_a_lost_corner_is_never_commanded(law, h, lost, stuck, limits):
    q = allocate(F, h, law, lost, stuck, limits)
    assert all(abs(x) <= lim + 1e-9 for x, lim in zip(q, limits)), (q, limits)
    assert all(q[i] == 0.0 for i in lost)


@settings(max_examples=300, deadline=None)
@given(law=st.tuples(*[st.floats(-60.0, 60.0)] * 4), h=heights, k=st.integers(0, 3), stuck=st.floats(-60.0, 60.0))
def test_a_stuck_corner_is_compensated_exactly_while_three_corners_can(law, h, k, stuck):
    """Three healthy corners, three body loads (heave, roll, pitch): while the
    square solution lies inside the limits it is the answer, so heave, roll
    and pitch with the stuck corner's torque counted are the law's own."""
    have = [0.0] * 4
    have[k] = stuck
    q = allocate(F, h, law, {k}, have, (273.0,) * 4)
    total = tuple(have[k] if i == k else q[i] for i in range(4))
    got, want = body_loads(F, h, total)[:3], body_loads(F, h, law)[:3]
    if max(map(abs, q)) < 273.0 - 1e-6:
        assert got == pytest.approx(want, abs=1e-3), (q, total)


@settings(max_examples=200, deadline=None)
@given(front=st.floats(0.0, 900.0), rear=st.floats(0.0, 900.0), h=heights, k=st.integers(0, 3),
       sign=st.sampled_from([1.0, -1.0]))
def test_a_pure_roll_demand_keeps_its_sign(front, rear, h, k, sign):
    """A law asking roll only (the bars' antisymmetric corner torques): the
    healthy corners never roll the body the wrong way, whatever is lost."""
    law = (-sign * front, sign * front, -sign * rear, sign * rear)
    want = body_loads(F, h, law)[1]
    q = allocate(F, h, law, {k}, (0.0,) * 4, (273.0,) * 4)
    assert body_loads(F, h, q)[1] * want >= 0.0


def _monitor(measure, n=40, cmd=(-273.0, 273.0, -273.0, 273.0), period=0.010, t0=0.0):
    """A CornerMonitor fed ``n`` Actuator_Status frames of ``measure(k, cmd)``
    (the four measured torques at frame k) against a steady command; returns it
    and the events, each with the frame it came in."""
    mon, events = CornerMonitor(), []
    for k in range(n):
        for _ in range(5):                               # the 2 ms commands between two 10 ms frames
            mon.note_command(cmd)
        meas = measure(k, cmd)
        events += [(k, e) for e in mon.update(t0 + k * period, (0,) * 4, meas, True)]
    return mon, events


def _follow(k, cmd):
    return [c + (0.2 if k % 2 else -0.2) for c in cmd]


def test_a_derated_corner_keeps_its_share_at_what_it_gives():
    """FR gives 136 of its 273 N m (a drive derating without reporting
    OVERTEMP, or the campaign's half-rated actuator): it stays in, at 136 N m,
    the others are unchanged; an open FR (0 N m) is lost."""
    def half(k, cmd):
        m = _follow(k, cmd)
        m[1] = 136.0 + (0.2 if k % 2 else -0.2)
        return m
    mon, events = _monitor(half)
    assert not mon.lost and set(mon.derated) == {1} and mon.derated[1] == pytest.approx(136.2)
    assert mon.limits((273.0,) * 4) == (273.0, pytest.approx(136.2), 273.0, 273.0)
    assert [e.message.split(":")[0] for _, e in events] == ["corner FR derated to 136 N m"]
    (k, _), = events
    assert k * 0.010 == pytest.approx(DISAGREE_S, abs=0.011), "a shortfall is not urgent: the full time"

    def open_(k, cmd):
        m = _follow(k, cmd)
        m[1] = 0.0 + (0.2 if k % 2 else -0.2)
        return m
    mon, _ = _monitor(open_)
    assert list(mon.lost) == [1] and not mon.derated


def test_a_corner_far_off_is_lost_sooner_than_one_just_beyond_the_bound():
    """Stuck against a reversed command (546 N m off) integrates the bound's
    excess (DISAGREE_IMPULSE) in a few frames; 20 N m beyond the bound takes
    the full DISAGREE_S."""
    def stuck(k, cmd):
        m = _follow(k, cmd)
        m[0] = 273.0                                    # FL pushes up where the command pulls down
        return m
    mon, events = _monitor(stuck)
    (k_far, e), = events
    assert list(mon.lost) == [0] and k_far * 0.010 <= 0.6 * DISAGREE_S, e.message

    def off(k, cmd):
        m = _follow(k, cmd)
        m[0] = -273.0 + DISAGREE_NM + 20.0
        return m
    mon, events = _monitor(off)
    (k_near, e), = events
    assert k_near * 0.010 == pytest.approx(DISAGREE_S, abs=0.011), e.message
