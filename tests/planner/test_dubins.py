"""Dubins lengths and paths: analytic cases, symmetry, an independent reference, continuity."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planner.dubins as dubins
from planner.dubins import (
    dubins_lengths,
    dubins_pair_lengths,
    dubins_pair_parts,
    dubins_path,
    dubins_paths,
    dubins_words,
)
from planner.path import Arc, Straight, path_length

TAU = 2.0 * math.pi

coord = st.floats(-400.0, 400.0, allow_nan=False, allow_infinity=False)
# Axis-aligned headings and integer coordinates make exact ties and tangencies likely.
heading = st.one_of(
    st.floats(-2.0 * TAU, 2.0 * TAU, allow_nan=False),
    st.sampled_from([0.0, math.pi / 2, math.pi, -math.pi / 2, 3 * math.pi / 2, TAU]),
)
pose = st.tuples(coord, coord, heading) | st.tuples(
    st.integers(-300, 300).map(float), st.integers(-300, 300).map(float), heading
)
radius = st.sampled_from([1.0, 20.0, 50.0, 137.5])
# Where the circles of an inner tangent (LSR, RSL) nearly touch, the straight's length is
# sqrt(d^2 - 4R^2): an ulp of error in d^2 becomes up to ~1e-7 R in the length, whatever the formula.
# Elsewhere lengths agree to ~1e-12 relative. Paths also drop pieces shorter than 1e-6 m.
TANGENT_TOL = 1e-6


def tol(r: float) -> float:
    return TANGENT_TOL * r + 3e-6


def reverse(q: tuple[float, float, float]) -> tuple[float, float, float]:
    return (q[0], q[1], q[2] + math.pi)


def length(q0, q1, r: float) -> float:
    return float(dubins_lengths(np.array([q0]), np.array([q1]), r)[0, 0])


def segment_headings(s) -> tuple[float, float]:
    if isinstance(s, Straight):
        return s.heading, s.heading
    return s.start_heading, s.end_heading


def angle_diff(a: float, b: float) -> float:
    return abs((a - b + math.pi) % TAU - math.pi)


# Pieces shorter than LENGTH_EPS (1e-6 m) are dropped, leaving a gap of at most that.
GAP = 1e-6 * (1 + 1e-9)


def assert_flyable(path, q0, q1, r: float) -> None:
    """Each segment starts where and how the previous ended; ends match the poses."""
    point, head = (q0[0], q0[1]), q0[2]
    for s in path:
        assert math.dist(s.start, point) <= GAP
        h_in, h_out = segment_headings(s)
        assert angle_diff(h_in, head) < 1e-6
        if isinstance(s, Arc):
            assert s.radius == r
        assert s.length >= 1e-6
        point, head = s.end, h_out
    assert math.dist(point, (q1[0], q1[1])) <= GAP
    if path:
        assert angle_diff(head, q1[2]) < 1e-6


# --- analytic cases -------------------------------------------------------------------------

R = 50.0


@pytest.mark.parametrize(
    ("q1", "expected"),
    [
        ((300.0, 0.0, 0.0), 300.0),  # straight ahead
        ((0.0, 2 * R, math.pi), math.pi * R),  # U-turn to the lane 2R to the left
        ((0.0, -2 * R, -math.pi), math.pi * R),  # ... and to the right
        ((R, R, math.pi / 2), math.pi / 2 * R),  # quarter circle
        ((-R, R, 3 * math.pi / 2), 1.5 * math.pi * R),  # three quarters of a circle
        ((0.0, 0.0, math.pi), 7 * math.pi / 3 * R),  # turn round on the spot: CCC, 60 deg triangle
        ((-0.5, 0.0, 0.0), TAU * R + 0.5),  # just behind: a full loop and the gap
        ((0.0, 0.0, 0.0), 0.0),  # same pose
    ],
)
def test_analytic_lengths(q1, expected):
    q0 = (0.0, 0.0, 0.0)
    assert length(q0, q1, R) == pytest.approx(expected, abs=1e-9)
    path = dubins_path(q0, q1, R)
    assert path_length(path) == pytest.approx(expected, abs=1e-9)
    assert_flyable(path, q0, q1, R)


def test_same_pose_is_empty_path():
    assert dubins_path((3.0, 4.0, 1.0), (3.0, 4.0, 1.0 + TAU), R) == ()


def test_straight_ahead_is_one_straight():
    path = dubins_path((10.0, 20.0, math.pi / 4), (110.0, 120.0, math.pi / 4), R)
    assert len(path) == 1 and isinstance(path[0], Straight)
    assert path[0].length == pytest.approx(math.hypot(100, 100))


def test_translation_and_rotation_invariance():
    rng = np.random.default_rng(1)
    q0 = np.column_stack((rng.uniform(-300, 300, (50, 2)), rng.uniform(-7, 7, 50)))
    q1 = np.column_stack((rng.uniform(-300, 300, (40, 2)), rng.uniform(-7, 7, 40)))
    c, s = math.cos(0.7), math.sin(0.7)

    def move(q):
        x, y = q[:, 0] * c - q[:, 1] * s + 1000.0, q[:, 0] * s + q[:, 1] * c - 500.0
        return np.column_stack((x, y, q[:, 2] + 0.7))

    np.testing.assert_allclose(
        dubins_lengths(move(q0), move(q1), R), dubins_lengths(q0, q1, R), rtol=1e-9, atol=1e-7
    )


# --- properties -----------------------------------------------------------------------------


@settings(max_examples=300, deadline=None)
@given(pose, pose, radius)
def test_flip_symmetry(a, b, r):
    # Flying b -> a backwards: reversing the headings of both ends reverses the path.
    forward = length(a, b, r)
    assert length(reverse(b), reverse(a), r) == pytest.approx(forward, rel=1e-9, abs=1e-7)


@settings(max_examples=300, deadline=None)
@given(pose, pose, radius)
def test_path_is_flyable_and_matches_length(a, b, r):
    path = dubins_path(a, b, r)
    assert_flyable(path, a, b, r)
    expected = length(a, b, r)
    assert path_length(path) == pytest.approx(expected, rel=1e-9, abs=tol(r))
    # poses closer than the tolerance are the same pose (length 0)
    assert expected >= math.dist(a[:2], b[:2]) - 1e-6


@settings(max_examples=100, deadline=None)
@given(pose, pose, radius)
def test_every_candidate_is_flyable_and_no_shorter(a, b, r):
    paths = dubins_paths(a, b, r)
    lengths = [path_length(p) for p in paths]
    assert all(a <= b + tol(r) for a, b in zip(lengths, lengths[1:], strict=False))
    assert lengths[0] == pytest.approx(path_length(dubins_path(a, b, r)), abs=tol(r))
    for p in paths:
        assert_flyable(p, a, b, r)


def test_matrix_equals_per_pair_paths():
    rng = np.random.default_rng(7)
    # A tight cluster (every pair within 4R: CCC everywhere) and a spread-out set.
    for span in (60.0, 2000.0):
        q0 = np.column_stack((rng.uniform(-span, span, (40, 2)), rng.uniform(-7, 7, 40)))
        q1 = np.column_stack((rng.uniform(-span, span, (30, 2)), rng.uniform(-7, 7, 30)))
        q1[:5] = q0[:5]  # equal poses
        q1[5:10, :2] = q0[5:10, :2]  # same place, other heading
        matrix = dubins_lengths(q0, q1, R)
        for i in range(len(q0)):
            for j in range(len(q1)):
                expected = path_length(dubins_path(tuple(q0[i]), tuple(q1[j]), R))
                assert matrix[i, j] == pytest.approx(expected, rel=1e-9, abs=tol(R))
        pairs = dubins_pair_lengths(q0[:30], q1, R)
        np.testing.assert_allclose(pairs, np.diag(matrix[:30]), rtol=1e-12, atol=1e-9)


def test_tiles_and_threads_agree(monkeypatch):
    rng = np.random.default_rng(3)
    q0 = np.column_stack((rng.uniform(-300, 300, (37, 2)), rng.uniform(-7, 7, 37)))
    q1 = np.column_stack((rng.uniform(-300, 300, (53, 2)), rng.uniform(-7, 7, 53)))
    whole = dubins_lengths(q0, q1, R, workers=1)
    # Tiles smaller than a row exercise the column split, and several threads share them.
    monkeypatch.setattr(dubins, "_CHUNK_PAIRS", 16)
    np.testing.assert_array_equal(dubins_lengths(q0, q1, R, workers=3), whole)
    np.testing.assert_array_equal(dubins_pair_lengths(q0, q1[:37], R), np.diag(whole))


def test_pair_parts_describe_the_paths():
    rng = np.random.default_rng(2)
    k = 400
    span = np.where(rng.random(k) < 0.5, 60.0, 400.0)[:, None]  # CCC and CSC
    q0 = np.column_stack((rng.uniform(-1, 1, (k, 2)) * span, rng.uniform(-7, 7, k)))
    q1 = np.column_stack((rng.uniform(-1, 1, (k, 2)) * span, rng.uniform(-7, 7, k)))
    parts = dubins_pair_parts(q0, q1, R)
    np.testing.assert_allclose(parts.length, dubins_pair_lengths(q0, q1, R), rtol=1e-12)
    for n in range(k):
        path = dubins_path(tuple(q0[n]), tuple(q1[n]), R)
        arcs = [s for s in path if isinstance(s, Arc)]
        straights = [s for s in path if isinstance(s, Straight)]
        if isinstance(path[0], Arc):
            assert abs(path[0].sweep) == pytest.approx(parts.first_sweep[n], abs=1e-6)
            assert (path[0].sweep > 0) == parts.first_left[n]
        else:
            assert parts.first_sweep[n] * R < 1e-6
        if len(path) > 1 and isinstance(path[-1], Arc):
            assert abs(path[-1].sweep) == pytest.approx(parts.last_sweep[n], abs=1e-6)
            assert (path[-1].sweep > 0) == parts.last_left[n]
        if straights:
            ends = np.array([straights[0].start, straights[0].end])
            np.testing.assert_allclose(ends, parts.straight[n], atol=1e-6)
            assert np.isnan(parts.middle[n]).all()
        if len(arcs) == 3:
            np.testing.assert_allclose(arcs[1].center, parts.middle[n], atol=1e-6)


def test_words_are_lazy_candidates():
    q0, q1 = (0.0, 0.0, 0.2), (90.0, 30.0, 2.5)
    words = dubins_words(q0, q1, R)
    assert [length for length, _ in words] == sorted(length for length, _ in words)
    for (length, build), path in zip(words, dubins_paths(q0, q1, R), strict=True):
        assert build() == path
        assert path_length(path) == pytest.approx(length, rel=1e-9)


def test_bad_input():
    with pytest.raises(ValueError, match="radius"):
        dubins_lengths(np.zeros((1, 3)), np.zeros((1, 3)), 0.0)
    with pytest.raises(ValueError, match="shape"):
        dubins_lengths(np.zeros((3,)), np.zeros((1, 3)), 1.0)
    with pytest.raises(ValueError, match="same length"):
        dubins_pair_lengths(np.zeros((2, 3)), np.zeros((1, 3)), 1.0)
    assert dubins_lengths(np.zeros((0, 3)), np.zeros((4, 3)), 1.0).shape == (0, 4)


# --- an independent, slow reference ---------------------------------------------------------
#
# For each word, sweep the first arc angle t over [0, 2 pi) and solve for the t where the rest
# of the word closes (a tangent for CSC, circles 2R apart for CCC) by sign changes and
# bisection, then fly the word forward to confirm it ends at q1. Every path it keeps is valid;
# the shortest must equal the Dubins length (the kernel uses closed-form tangent geometry).


def _turn(x, y, h, side: str, t, r: float):
    """Pose after turning `side` by angle t >= 0 (arrays welcome)."""
    if side == "L":
        return x + r * (np.sin(h + t) - np.sin(h)), y - r * (np.cos(h + t) - np.cos(h)), h + t
    return x - r * (np.sin(h - t) - np.sin(h)), y + r * (np.cos(h - t) - np.cos(h)), h - t


def _centre(x, y, h, side: str, r: float):
    sign = 1.0 if side == "L" else -1.0
    return x - sign * r * np.sin(h), y + sign * r * np.cos(h)


def _fly(q0, word: str, params, r: float):
    x, y, h = q0
    for kind, p in zip(word, params, strict=True):
        if kind == "S":
            x, y = x + p * math.cos(h), y + p * math.sin(h)
        else:
            x, y, h = _turn(x, y, h, kind, p, r)
    return x, y, h


def _roots(f, n: int = 4096) -> list[float]:
    t = np.linspace(0.0, TAU, n + 1)
    v = f(t)
    lo, hi = t[:-1][v[:-1] * v[1:] <= 0.0], t[1:][v[:-1] * v[1:] <= 0.0]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        left = f(lo) * f(mid) <= 0.0
        hi = np.where(left, mid, hi)
        lo = np.where(left, lo, mid)
    return list(0.5 * (lo + hi))


def reference_lengths(q0, q1, r: float) -> list[float]:
    x1, y1, h1 = q1
    found = []
    for word in ("LSL", "RSR", "LSR", "RSL", "RLR", "LRL"):
        first, middle, last = word
        cx, cy = _centre(x1, y1, h1, last, r)
        if middle == "S":
            side = 1.0 if last == "L" else -1.0

            def f(t, first=first, cx=cx, cy=cy, side=side):
                x, y, h = _turn(*q0, first, t, r)
                return (cx - x) * -np.sin(h) + (cy - y) * np.cos(h) - side * r

        else:

            def f(t, first=first, middle=middle, cx=cx, cy=cy):
                x, y, h = _turn(*q0, first, t, r)
                mx, my = _centre(x, y, h, middle, r)
                return np.hypot(mx - cx, my - cy) - 2.0 * r

        for t in _roots(f):
            x, y, h = (float(v) for v in _turn(*q0, first, t, r))
            if middle == "S":
                p = (cx - x) * math.cos(h) + (cy - y) * math.sin(h)
                if p < -1e-9:
                    continue
                h_mid = h
            else:
                mx, my = (float(v) for v in _centre(x, y, h, middle, r))
                bx, by = 0.5 * (mx + cx), 0.5 * (my + cy)
                polar = math.atan2(by - my, bx - mx)
                h_mid = polar + (math.pi / 2 if middle == "L" else -math.pi / 2)
                p = (h_mid - h) % TAU if middle == "L" else (h - h_mid) % TAU
            q = (h1 - h_mid) % TAU if last == "L" else (h_mid - h1) % TAU
            end = _fly(q0, word, (t, p, q), r)
            if math.dist(end[:2], (x1, y1)) < 1e-6 * (1 + r) and angle_diff(end[2], h1) < 1e-6:
                found.append(r * t + (p if middle == "S" else r * p) + r * q)
    return found


def test_reference_agrees_on_random_pairs():
    rng = np.random.default_rng(11)
    for k in range(150):
        r = float(rng.choice([1.0, 30.0, 80.0]))
        span = float(rng.choice([1.5, 4.0, 12.0])) * r  # near (CCC), middle, far
        q0 = (*rng.uniform(-span, span, 2), rng.uniform(-math.pi, math.pi))
        q1 = (*rng.uniform(-span, span, 2), rng.uniform(-math.pi, math.pi))
        ref = reference_lengths(q0, q1, r)
        assert ref, k
        got = length(q0, q1, r)
        # Not longer than any valid path the reference finds, and the reference finds it.
        assert got == pytest.approx(min(ref), rel=1e-7, abs=1e-7), (k, q0, q1, r)
        # Each candidate the module offers is one of the reference's valid paths or longer.
        assert all(path_length(p) >= min(ref) - 1e-7 for p in dubins_paths(q0, q1, r))
