"""The shared flight model: trapezoid legs, obstacle-avoiding paths, corner stops."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmlink.flightmodel import (PathOracle, leg_position, leg_time, path_length, path_time, segments_blocked,
                                   shortest_path)

pos = st.floats(0.1, 2000.0)
speed = st.floats(1.0, 30.0)
accel = st.floats(0.3, 10.0)


def test_trapezoid_and_triangle():
    # 12 m/s, 3 m/s^2: ramps take 4 s and 24 m each way -> 48 m to reach cruise and stop
    assert leg_time(100.0, 12.0, 3.0) == pytest.approx(100 / 12 + 4)
    assert leg_time(48.0, 12.0, 3.0) == pytest.approx(8.0)        # just reaches cruise
    assert leg_time(12.0, 12.0, 3.0) == pytest.approx(2 * math.sqrt(12 / 3))   # triangle
    assert leg_time(0.0, 12.0, 3.0) == 0.0


@settings(derandomize=True)
@given(pos, pos, speed, accel)
def test_leg_time_properties(d1, d2, v, a):
    lo, hi = sorted((d1, d2))
    assert leg_time(lo, v, a) <= leg_time(hi, v, a) + 1e-9          # monotone
    assert leg_time(hi, v, a) >= hi / v - 1e-9                      # never faster than cruise
    assert leg_time(hi, v, a) >= 2 * math.sqrt(hi / a) - 1e-9       # never faster than bang-bang
    t = leg_time(hi, v, a)
    assert leg_position(hi, v, a, t) == pytest.approx(hi)
    assert leg_position(hi, v, a, t / 2) == pytest.approx(hi / 2, rel=1e-6, abs=1e-6)   # symmetric profile


def test_continuity_at_cruise_threshold():
    v, a = 7.0, 1.5
    ramp = v * v / a
    assert leg_time(ramp * (1 - 1e-9), v, a) == pytest.approx(leg_time(ramp * (1 + 1e-9), v, a), rel=1e-6)


def test_straight_when_clear_and_around_when_blocked():
    box = ((330.0, 330.0, 0.0), (470.0, 470.0, 80.0))
    assert shortest_path((0, 0, 30), (100, 0, 30), [box]) == [(0.0, 0.0, 30.0), (100.0, 0.0, 30.0)]
    p = shortest_path((300, 400, 30), (500, 400, 30), [box])
    assert len(p) > 2 and p[0] == (300.0, 400.0, 30.0) and p[-1] == (500.0, 400.0, 30.0)
    pts = np.array(p)
    assert not segments_blocked(pts[:-1], pts[1:], np.array([box[0]]), np.array([box[1]])).any()
    assert path_length(p) > 200.0
    # every corner is a stop: time is the sum of rest-to-rest legs
    segs = [math.dist(a, b) for a, b in zip(p, p[1:])]
    assert path_time(p, 12.0, 3.0) == pytest.approx(sum(leg_time(s, 12.0, 3.0) for s in segs))
    assert path_time(p, 12.0, 3.0) > leg_time(path_length(p), 12.0, 3.0)


def _inside(p, box, tol=0.0):
    """Strictly inside, deeper than `tol` (the model treats faces within 1e-7 m as outside)."""
    return all(lo + tol < x < hi - tol for x, lo, hi in zip(p, box[0], box[1]))


boxes_st = st.lists(st.tuples(st.floats(0, 300), st.floats(0, 300), st.floats(10, 80), st.floats(10, 80),
                              st.floats(20, 90)), min_size=1, max_size=3)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(boxes_st, st.tuples(st.floats(-50, 400), st.floats(-50, 400), st.floats(5, 60)),
       st.tuples(st.floats(-50, 400), st.floats(-50, 400), st.floats(5, 60)))
def test_path_never_enters_a_box(raw, a, b):
    boxes = [((x, y, 0.0), (x + w, y + h, z)) for x, y, w, h, z in raw]
    if any(_inside(a, bx) or _inside(b, bx) for bx in boxes):
        return
    try:
        p = shortest_path(a, b, boxes)
    except ValueError:
        return          # boxed in (e.g. an endpoint enclosed): reported, never a path through a box
    assert p[0] == tuple(map(float, a)) and p[-1] == tuple(map(float, b))
    for u, v in zip(p, p[1:]):
        for s in np.linspace(0, 1, 41):
            q = tuple(np.add(u, np.multiply(s, np.subtract(v, u))))
            assert not any(_inside(q, bx, 1e-6) for bx in boxes)
    assert path_length(p) >= math.dist(a, b) - 1e-6
    # the oracle's distance matrix agrees with the polyline it returns
    o = PathOracle(boxes)
    assert o.distance_matrix([a], [b])[0, 0] == pytest.approx(path_length(o.path(a, b)), rel=1e-9)
