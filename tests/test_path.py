"""The one planned-path geometry: arc length, points, projection and distance, exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auvcommon.path import Path, point_segment_distance

L_PATH = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 10.0, 0.0]])


def test_arc_length_points_and_segments_of_an_l_with_a_repeated_vertex():
    path = Path(L_PATH)
    assert path.length == 20.0 and list(path.s_vertex) == [0.0, 10.0, 10.0, 20.0]
    assert list(path.live) == [0, 2]  # the zero-length segment 1 has no direction
    assert path.point_at(4.0) == (4.0, 0.0, 0.0)
    assert path.point_at(13.0) == (10.0, 3.0, 0.0)
    assert path.point_at(-5.0) == (0.0, 0.0, 0.0) and path.point_at(99.0) == (10.0, 10.0, 0.0)
    assert path.segment_at(10.0) == 2  # a vertex belongs to the next live segment
    assert path.direction_at(15.0) == (0.0, 1.0, 0.0)
    np.testing.assert_array_equal(path.segments_at([0.0, 9.9, 10.0, 20.0]), [0, 0, 2, 2])


def test_nearest_distance_exact_values():
    path = Path(L_PATH)
    assert path.nearest(np.array([5.0, 3.0, 4.0])) == (5.0, 0)
    assert path.nearest(np.array([13.0, 4.0, 0.0]))[0] == pytest.approx(3.0)
    # beyond the end: distance to the end point; a zero-length segment gives no NaN
    d_end, seg = path.nearest(np.array([10.0, 13.0, 4.0]))
    assert d_end == pytest.approx(5.0) and seg == 2
    assert path.nearest(np.array([13.0, -4.0, 0.0]))[0] == pytest.approx(5.0)
    assert np.all(np.isfinite(path.distances(np.array([1.0, 2.0, 3.0]))))


def test_windowed_projection_picks_the_segment_inside_the_window():
    # out and back along x: the same point projects onto the way out or the way back
    path = Path([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    p = (3.0, 1.0, 0.0)
    s, d, k = path.project(p, 0.0, 10.0)
    assert (s, k) == (3.0, 0) and d == pytest.approx(1.0)
    s, d, k = path.project(p, 12.0, 20.0)
    assert k == 1 and s == pytest.approx(17.0) and d == pytest.approx(1.0)


def test_a_single_waypoint_is_a_point():
    path = Path([[1.0, 2.0, 3.0]])
    assert path.length == 0.0 and not path.has_live_segment
    assert path.point_at(5.0) == (1.0, 2.0, 3.0)
    assert path.nearest(np.array([1.0, 2.0, 7.0])) == (4.0, 0)
    assert path.nearest_cache()(np.array([4.0, 6.0, 3.0])) == (5.0, 0)


@pytest.mark.parametrize("bad", [np.zeros((3, 2)), np.zeros((0, 3)), [[0, 0, 0], [1, np.nan, 0]]])
def test_bad_waypoints_are_refused(bad):
    with pytest.raises(ValueError, match="waypoints"):
        Path(bad)


coords = st.floats(-50.0, 50.0, allow_nan=False)
points = st.tuples(coords, coords, coords)


@settings(max_examples=200, deadline=None)
@given(st.lists(points, min_size=2, max_size=6), points)
def test_distance_and_projection_match_dense_sampling(waypoints, q):
    """The exact distance is a true minimum over the polyline and no more than 1e-3 off."""
    path = Path(waypoints)
    W = path.waypoints
    t = np.linspace(0.0, 1.0, 4001)[:, None, None]
    samples = (W[:-1] + t * (W[1:] - W[:-1])).reshape(-1, 3)
    brute = float(np.min(np.linalg.norm(samples - np.asarray(q), axis=1)))
    exact, k = path.nearest(np.asarray(q))
    assert exact <= brute + 1e-9
    assert exact == pytest.approx(brute, abs=2e-3 * max(1.0, float(path.segment_lengths.max())))
    # the segment kernel of the per-step paths agrees with the vectorized distance
    assert path.segment_distance(k, q)[1] == pytest.approx(exact, abs=1e-9)
    if path.has_live_segment:
        s, d, _ = path.project(q, 0.0, path.length)
        assert d == pytest.approx(exact, abs=1e-9)
        assert math.dist(path.point_at(s), q) == pytest.approx(d, abs=1e-6)


def test_point_segment_distance_broadcasts_and_handles_a_degenerate_segment():
    P = np.array([[0.0, 1.0, 0.0], [5.0, -2.0, 0.0]])
    d = point_segment_distance(P[:, None, :], [[0.0, 0.0, 0.0]], [[4.0, 0.0, 0.0]])
    np.testing.assert_allclose(d[:, 0], [1.0, math.hypot(1.0, 2.0)])
    assert point_segment_distance([3.0, 4.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]) == 5.0


arc = st.floats(-5.0, 400.0, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(st.lists(points, min_size=1, max_size=6), st.lists(st.integers(0, 5), max_size=3),
       st.lists(arc, min_size=1, max_size=6), points)
def test_scalar_lookups_are_the_vectorized_ones_bit_for_bit(waypoints, repeats, ss, q):
    """The per-step scalar methods (plain floats on per-segment tuples) give exactly the
    numpy formulas: segment, point and direction at arc length s (also at vertices, past
    the ends and on repeated waypoints), ``locate`` = both at once, and ``project`` = the
    first nearest of ``segment_distance`` over the window's live segments."""
    for i in sorted(repeats, reverse=True):  # zero-length segments
        if i < len(waypoints):
            waypoints.insert(i, waypoints[i])
    path = Path(waypoints)
    ss = [*ss, *path._s]  # every vertex too
    if not path.has_live_segment:
        for s in ss:
            assert path.locate(s) == (0, path.point_at(s)) == (0, path._W[0])
        return
    for s in ss:
        sc = min(max(s, 0.0), path.length)
        k = int(path.segments_at(sc))
        ref = path.waypoints[k] + (sc - path.s_vertex[k]) * path.unit[k]
        assert path.segment_at(sc) == k
        assert path.point_at(s) == tuple(ref.tolist())
        assert path.locate(s) == (k, path.point_at(s))
        assert path.direction_at(s) == tuple(path.unit[k].tolist())
    lo, hi = sorted(ss[:2])
    s_p, d_p, k_p = path.project(q, lo, hi)
    j0 = int(np.searchsorted(path.s_vertex[path.live + 1], lo - 1e-9, side="left"))
    j1 = int(np.searchsorted(path.s_vertex[path.live], hi + 1e-9, side="right")) - 1
    window = list(path.live[j0 : j1 + 1]) or [path.segment_at(lo)]
    best = (math.inf, 0.0, int(window[0]))
    for k in window:
        t, d = path.segment_distance(int(k), q)
        if d < best[0]:
            best = (d, path._s[k] + t * path._len[k], int(k))
    assert (d_p, s_p, k_p) == best
