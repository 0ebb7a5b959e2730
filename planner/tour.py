"""Lane tour: the GTSP over directed sweep lanes (thesis section 4.4) solved as a symmetric TSP.

Each lane is a cluster of its two traversal directions. Because Dubins lengths are flip-symmetric
(len(p -> q) == len(rev q -> rev p)), a transition can be named by the two lane *endpoints* it
joins: leaving lane i through endpoint u and entering lane j through endpoint v costs the same as
leaving j through v and entering i through u. So the GTSP is a symmetric TSP on the 2K endpoints
(endpoint 2i = a_i, 2i + 1 = b_i) in which every lane's own edge (a_i, b_i) is forced, plus two
depot nodes, start and end, joined by a forced edge so that the cycle reads as a path from the
start pose to the end pose (or to nowhere: an open end costs 0 everywhere).

Solving: K <= 7 is enumerated exactly. Larger K goes to `fast_tsp` (integer costs, forced edges by
a uniform offset on all other edges) and every tour it returns is polished on the exact float
costs by a deterministic local search (2-opt on the endpoint sequence, which also flips lanes;
Or-opt moves of chains of up to 3 lanes, either way round; neighbour lists and don't-look bits)
and an exact orientation dynamic programme for the resulting order; the best polished tour is
kept, ties going to the lexicographically smallest. `fast_tsp` cannot be seeded, so above 9 lanes
repeated solves may differ slightly. With a zero time budget, or when `fast_tsp` is missing or
fails, a greedy nearest-neighbour tour from the start goes through the same polish and a seeded
iterated local search (segment-swap kicks): fully deterministic, a little longer.

Transitions leave lanes through run-out poses and enter them through lead-in poses; if lead-in and
run-out differ the costs are not flip-symmetric, so fast_tsp sees their symmetric part and the
polish the exact directed costs.
"""

from __future__ import annotations

import itertools
import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.errors import PlanningError, UnreachableLane
from planner.path import Point, Pose, Segment, as_pose
from planner.progress import report
from planner.route import Route, Transect
from planner.tolerance import LENGTH_EPS

# Up to this many lanes every order is tried (7! = 5040 orders, orientations by DP).
_BRUTE_FORCE_MAX_LANES = 7
# Neighbour-list length of the local search.
_NEIGHBOURS = 10
# Longest chain of lanes an Or-opt move relocates.
_OR_OPT_MAX = 3
# Heuristic fast_tsp runs: scaled costs lie in [0, _QMAX] and non-forced edges get
# 65535 - _QMAX on top. An offset of ~9 % of the cost range keeps every lane edge in fast_tsp's
# tours on survey instances (checked and repaired anyway) while letting its moves pass through
# tours that break one: measured 0.3-0.5 % shorter tours than with an offset of the whole range.
_QMAX = 60000
# fast_tsp solves up to this many nodes exactly (Held-Karp).
_FAST_TSP_EXACT_NODES = 20
# fast_tsp runs per solve: the best polished one is kept (it cannot be seeded). Above
# _FAST_TSP_MULTI_RUN_MAX_LANES one run with the whole budget finds better tours.
_FAST_TSP_RUNS = 2
_FAST_TSP_MULTI_RUN_MAX_LANES = 500
# fast_tsp wall time per lane (s), before the caller's cap: 0.24 s for 200 lanes, where
# longer runs gain < 0.3 %.
_FAST_TSP_S_PER_LANE = 1.2e-3
_FAST_TSP_MIN_S = 0.04
# Deterministic iterated local search (no fast_tsp): kicks per lane, at most _MAX_KICKS (about
# 1 ms each at 2000 lanes), and the longest segment a kick moves. On survey instances this
# ends 0.3-1 % above fast_tsp's tours, against 5-6 % for the local search alone.
_KICKS_PER_LANE = 10
_MAX_KICKS = 6000
_KICK_MAX_LANES = 30
_REPORT_EVERY = 256  # kicks between progress reports
# Rounds of (local search, orientation DP) before giving up on further gains.
_POLISH_ROUNDS = 6


@dataclass(frozen=True)
class _Tour:
    """A solved tour with its exact cost and provenance."""

    order: list[int]
    reversed: list[bool]
    cost: float
    solver: str


# --------------------------------------------------------------------------------------------
# Core on abstract costs
# --------------------------------------------------------------------------------------------


def solve_lane_tour(
    cost: np.ndarray,
    start_cost: np.ndarray,
    end_cost: np.ndarray | None,
    *,
    time_budget_s: float = 1.0,
) -> tuple[list[int], list[bool]]:
    """Lane order and per-lane reversal (b -> a) minimising the total transition cost.

    `cost` (2K, 2K): cost[u, v] is the transition leaving lane u // 2 through endpoint u and
    entering lane v // 2 through endpoint v (endpoint 2i = a_i, 2i + 1 = b_i); it should be
    symmetric (flip-symmetric Dubins costs). An asymmetric matrix is accepted: the TSP solver
    sees its symmetric part and the polish works on the exact entries. Entries between the two
    endpoints of one lane and the diagonal are ignored; +inf marks a forbidden transition.
    `start_cost` (2K,): from the start pose entering through v. `end_cost` (2K,): leaving
    through u to the end pose; None for an open end.

    `time_budget_s` caps the wall time given to `fast_tsp` (the polish always runs to
    convergence). Up to 7 lanes every order is tried; for 8-9 lanes fast_tsp solves exactly on
    costs quantised to 1/6000 of their range; both are reproducible. Above that `fast_tsp`
    cannot be seeded and repeated calls may return different tours of nearly equal cost.
    `time_budget_s=0` skips `fast_tsp` for the seeded local search alone: byte-for-byte
    reproducible, typically 0.3-1 % more transition cost, slower (about 10 s at 2000 lanes).
    """
    tour = _solve(cost, start_cost, end_cost, time_budget_s)
    return tour.order, tour.reversed


def _solve(
    cost: np.ndarray,
    start_cost: np.ndarray,
    end_cost: np.ndarray | None,
    time_budget_s: float,
    *,
    use_fast_tsp: bool = True,
    polish: bool = True,
) -> _Tour:
    """Solve and report which solver produced the kept tour (see `solve_lane_tour`)."""
    dx, k = _extended_matrix(cost, start_cost, end_cost)
    if k == 0:
        return _Tour([], [], 0.0, "exact")
    if k <= _BRUTE_FORCE_MAX_LANES:
        order, rev = _brute_force(dx, k)
        return _finish(dx, k, order, rev, "exact")

    raw = dx
    finite = np.isfinite(dx)
    cap = None
    if not finite.all():
        # A forbidden transition gets a penalty no tour with allowed transitions reaches, so
        # the search avoids it when it can and the caller learns (inf cost) when it cannot.
        cap = float(np.max(np.abs(dx[finite]), initial=0.0))
        dx = np.where(finite, dx, 4.0 * (k + 1) * (cap + 1.0))
    del finite
    asym = _asymmetric(dx)
    sym = _symmetric(dx, asym)
    search = _LocalSearch(dx, sym, k, asym)

    starts: list[tuple[list[int], str]] = []
    if use_fast_tsp and time_budget_s > 0:
        budget = min(time_budget_s, max(_FAST_TSP_MIN_S, _FAST_TSP_S_PER_LANE * k))
        starts += [(t, "fast_tsp") for t in _fast_tsp_tours(sym, k, budget, cap)]
    if not starts:
        starts.append((_sequence(*_greedy(dx, k)), "local"))
    del sym

    best: _Tour | None = None
    for seq, solver in starts:
        if polish and solver == "local":
            seq = search.polish(
                search.kick(search.polish(seq), min(_MAX_KICKS, _KICKS_PER_LANE * k))
            )
        elif polish:
            seq = search.polish(seq)
        order, rev = _order_of(seq)
        cand = _Tour(order, rev, _sequence_cost(dx, seq), solver)
        if best is None or _better(cand, best):
            best = cand
    assert best is not None
    return _finish(raw, k, best.order, best.reversed, best.solver)


_TILE = 512  # square tiles keep transposed reads cache-friendly


def _tiles(size: int) -> list[tuple[slice, slice]]:
    """Upper-triangular square tiles (i <= j) covering a size x size matrix."""
    cuts = range(0, size, _TILE)
    return [(slice(i, i + _TILE), slice(j, j + _TILE)) for i in cuts for j in cuts if j >= i]


def _asymmetric(dx: np.ndarray) -> bool:
    """Whether dx differs from its transpose by more than rounding."""
    tol = 1e-10 * max(1.0, float(np.abs(dx).max()))
    return any(float(np.abs(dx[r, c] - dx[c, r].T).max()) > tol for r, c in _tiles(len(dx)))


def _symmetric(dx: np.ndarray, asym: bool) -> np.ndarray:
    """The TSP's symmetric matrix: dx itself if symmetric, else the mean of both directions."""
    if not asym:
        return dx
    sym = np.empty_like(dx)
    for r, c in _tiles(len(dx)):
        block = 0.5 * (dx[r, c] + dx[c, r].T)
        sym[r, c] = block
        sym[c, r] = block.T
    return sym


def _extended_matrix(
    cost: np.ndarray, start_cost: np.ndarray, end_cost: np.ndarray | None
) -> tuple[np.ndarray, int]:
    """(2K + 2)² directed costs with start node 2K and end node 2K + 1.

    Row 2K holds the start costs and column 2K + 1 the end costs; they are mirrored into
    column 2K and row 2K + 1 (never read as transitions), so that flip-symmetric lane costs
    give a symmetric matrix that the TSP can use as it is.
    """
    cost = np.asarray(cost, dtype=float)
    start_cost = np.asarray(start_cost, dtype=float)
    n = cost.shape[0] if cost.ndim == 2 else -1
    if cost.ndim != 2 or cost.shape[1] != n or n % 2:
        raise ValueError(f"cost must be (2K, 2K), got {cost.shape}")
    if start_cost.shape != (n,):
        raise ValueError(f"start_cost must be ({n},), got {start_cost.shape}")
    if end_cost is not None:
        end_cost = np.asarray(end_cost, dtype=float)
        if end_cost.shape != (n,):
            raise ValueError(f"end_cost must be ({n},), got {end_cost.shape}")
    for name, arr in (("cost", cost), ("start_cost", start_cost), ("end_cost", end_cost)):
        if arr is not None and (np.isnan(arr).any() or (arr == -np.inf).any()):
            raise ValueError(f"{name} contains NaN or -inf")
    dx = np.zeros((n + 2, n + 2))
    dx[:n, :n] = cost
    dx[n, :n] = dx[:n, n] = start_cost
    if end_cost is not None:
        dx[:n, n + 1] = dx[n + 1, :n] = end_cost
    # Same-lane entries and the diagonal are never a transition; zero them so that they
    # cannot poison the scaling of the TSP matrix.
    i = np.arange(n)
    dx[i, i] = 0.0
    dx[i, i ^ 1] = 0.0
    return dx, n // 2


def _better(a: _Tour, b: _Tour) -> bool:
    """Strictly lower cost, or equal cost (to rounding) and lexicographically smaller tour."""
    tol = 1e-9 * max(1.0, abs(a.cost), abs(b.cost))
    if a.cost < b.cost - tol:
        return True
    if a.cost > b.cost + tol:
        return False
    return (a.order, a.reversed) < (b.order, b.reversed)


def _finish(dx: np.ndarray, k: int, order: list[int], rev: list[bool], solver: str) -> _Tour:
    """Check the tour is a permutation and price it on the caller's (unpenalised) costs."""
    if sorted(order) != list(range(k)) or len(rev) != k:
        raise AssertionError("lane tour is not a permutation of the lanes")
    seq = _sequence(order, rev)
    return _Tour(list(order), [bool(r) for r in rev], _sequence_cost(dx, seq), solver)


def _sequence(order: Sequence[int], rev: Sequence[bool]) -> list[int]:
    """Node sequence [start, entry_0, exit_0, ..., entry_{K-1}, exit_{K-1}, end]."""
    k = len(order)
    seq = [2 * k]
    for lane, r in zip(order, rev, strict=True):
        entry = 2 * lane + (1 if r else 0)
        seq.append(entry)
        seq.append(entry ^ 1)
    seq.append(2 * k + 1)
    return seq


def _positions(seq: Sequence[int]) -> list[int]:
    """Inverse permutation: pos[node] = index of node in seq."""
    pos = [0] * len(seq)
    for p, x in enumerate(seq):
        pos[x] = p
    return pos


def _order_of(seq: Sequence[int]) -> tuple[list[int], list[bool]]:
    """Inverse of `_sequence`."""
    return [x >> 1 for x in seq[1:-1:2]], [bool(x & 1) for x in seq[1:-1:2]]


def _sequence_cost(dx: np.ndarray, seq: Sequence[int]) -> float:
    """Sum of the K + 1 transitions of a node sequence."""
    s = np.asarray(seq)
    return float(dx[s[0::2], s[1::2]].sum())


def _brute_force(dx: np.ndarray, k: int) -> tuple[list[int], list[bool]]:
    """Exact optimum: every order (lexicographic, so ties keep the smallest), DP orientations."""
    perms = np.array(list(itertools.permutations(range(k))), dtype=np.intp)
    n = 2 * k
    # acc[:, o]: best cost so far with the current lane flown in orientation o (1 = reversed).
    acc = np.stack((dx[n, 2 * perms[:, 0]], dx[n, 2 * perms[:, 0] + 1]), axis=1)
    choice = np.zeros((len(perms), k, 2), dtype=np.int8)
    for step in range(1, k):
        prev, cur = perms[:, step - 1], perms[:, step]
        new = np.empty_like(acc)
        for o in (0, 1):
            entry = 2 * cur + o
            # Leaving the previous lane: through b (2p + 1) if it was flown forward, else a.
            via_fwd = acc[:, 0] + dx[2 * prev + 1, entry]
            via_rev = acc[:, 1] + dx[2 * prev, entry]
            pick = via_rev < via_fwd
            new[:, o] = np.where(pick, via_rev, via_fwd)
            choice[:, step, o] = pick
        acc = new
    last = perms[:, k - 1]
    tail = np.stack((acc[:, 0] + dx[2 * last + 1, n + 1], acc[:, 1] + dx[2 * last, n + 1]), 1)
    o_last = (tail[:, 1] < tail[:, 0]).astype(np.int8)
    total = tail[np.arange(len(perms)), o_last]
    best = int(np.argmin(total))
    rev = [False] * k
    o = int(o_last[best])
    for step in range(k - 1, -1, -1):
        rev[step] = bool(o)
        o = int(choice[best, step, o])
    return [int(x) for x in perms[best]], rev


def _greedy(dx: np.ndarray, k: int) -> tuple[list[int], list[bool]]:
    """Nearest neighbour from the start: always enter the cheapest unflown lane next."""
    n = 2 * k
    done = np.zeros(n, dtype=bool)
    cur = n
    order: list[int] = []
    rev: list[bool] = []
    for _ in range(k):
        row = np.where(done, np.inf, dx[cur, :n])
        v = int(np.argmin(row))
        order.append(v >> 1)
        rev.append(bool(v & 1))
        done[v] = done[v ^ 1] = True
        cur = v ^ 1
    return order, rev


def _orient(dx: np.ndarray, order: Sequence[int]) -> tuple[list[bool], float]:
    """Exact best orientations for a fixed lane order (2 states per lane) and the tour cost."""
    k = len(order)
    n = 2 * k
    size = n + 2
    # numpy's stubs give ndarray its buffer protocol (__buffer__) only from Python 3.12 on
    flat: memoryview[float] = memoryview(np.ascontiguousarray(dx).reshape(-1))  # type: ignore[arg-type]
    first = order[0]
    acc0, acc1 = flat[n * size + 2 * first], flat[n * size + 2 * first + 1]
    choice: list[tuple[bool, bool]] = [(False, False)]
    for prev, cur in itertools.pairwise(order):
        out_fwd = (2 * prev + 1) * size  # previous lane flown a -> b leaves through b
        out_rev = (2 * prev) * size
        e0, e1 = 2 * cur, 2 * cur + 1
        f0, r0 = acc0 + flat[out_fwd + e0], acc1 + flat[out_rev + e0]
        f1, r1 = acc0 + flat[out_fwd + e1], acc1 + flat[out_rev + e1]
        c0, c1 = r0 < f0, r1 < f1
        acc0, acc1 = (r0 if c0 else f0), (r1 if c1 else f1)
        choice.append((c0, c1))
    last = order[-1]
    t0 = acc0 + flat[(2 * last + 1) * size + n + 1]
    t1 = acc1 + flat[(2 * last) * size + n + 1]
    o, total = (1, t1) if t1 < t0 else (0, t0)
    rev = [False] * k
    for step in range(k - 1, -1, -1):
        rev[step] = bool(o)
        o = int(choice[step][o])
    return rev, total


# --------------------------------------------------------------------------------------------
# fast_tsp
# --------------------------------------------------------------------------------------------


def _fast_tsp_tours(
    sym: np.ndarray, k: int, budget_s: float, cap: float | None = None
) -> list[list[int]]:
    """Node sequences from `fast_tsp` on the quantised symmetric costs ([] if unavailable)."""
    try:
        import fast_tsp
    except ImportError:
        return []
    dist = _quantise(sym, k, cap)
    runs = _FAST_TSP_RUNS if k <= _FAST_TSP_MULTI_RUN_MAX_LANES else 1
    tours: list[list[int]] = []
    for _ in range(runs):
        try:
            cycle = fast_tsp.find_tour(dist, budget_s / runs)
        except Exception:  # noqa: BLE001 - any solver failure falls back to the local search
            continue
        seq = _cycle_to_sequence(list(cycle), k)
        if seq is not None:
            tours.append(seq)
    return tours


def _quantise(sym: np.ndarray, k: int, cap: float | None = None) -> np.ndarray:
    """uint16 TSP matrix: forced edges (a_i b_i, start end) 0, all others offset and scaled.

    Costs above `cap` (penalised forbidden transitions) are clipped to it, so that they do not
    squeeze the resolution of the allowed ones; the exact polish still sees the penalty.
    """
    size = 2 * k + 2
    # fast_tsp solves small instances exactly: there an offset above K + 1 times the cost
    # range makes a tour that drops a forced edge lose to every tour that keeps them.
    qmax = 65534 // (k + 2) if size <= _FAST_TSP_EXACT_NODES else _QMAX
    idx = np.arange(size)
    q = sym.copy()
    # Forced entries must not set the scale: give them an ordinary value first.
    q[idx, idx] = q[idx, idx ^ 1] = sym[0, 2 * k]
    if cap is not None:
        np.minimum(q, cap, out=q)
    lo, hi = float(q.min()), float(q.max())
    # Every valid tour has exactly K + 1 non-forced edges, so shifting them by `lo` and a
    # uniform offset change all valid tours by the same constant.
    q -= lo
    q *= qmax / (hi - lo) if hi > lo else 0.0
    np.rint(q, out=q)
    q += 65535 - qmax
    q[idx, idx] = q[idx, idx ^ 1] = 0.0
    return q.astype(np.uint16)


def _cycle_to_sequence(cycle: list[int], k: int) -> list[int] | None:
    """Read a TSP cycle as a start-to-end node sequence; repair dropped forced edges."""
    n = 2 * k
    if sorted(cycle) != list(range(n + 2)):
        return None
    at = cycle.index(n)
    cyc = cycle[at:] + cycle[:at]
    if cyc[-1] != n + 1:
        cyc = [cyc[0]] + cyc[1:][::-1]
    body = cyc[1:]
    if body and body[-1] == n + 1 and all((body[j] ^ 1) == body[j + 1] for j in range(0, n, 2)):
        return cyc
    # A forced edge was dropped: fly lanes in order of first visit, entering where first seen.
    seen: set[int] = set()
    seq = [n]
    for x in cyc[1:]:
        if x < n and x >> 1 not in seen:
            seen.add(x >> 1)
            seq += [x, x ^ 1]
    return seq + [n + 1]


# --------------------------------------------------------------------------------------------
# Deterministic local search on exact costs
# --------------------------------------------------------------------------------------------


class _LocalSearch:
    """2-opt and Or-opt on the node sequence [s, entry_0, exit_0, ..., e], plus orientation DP.

    Positions: even ones hold the start and lane exits, odd ones lane entries and the end;
    transition t joins seq[2t] -> seq[2t + 1] (t = 0..K), so every node lies on exactly one
    transition. Reversing seq[2i + 1 : 2j + 1] reverses lanes i..j-1 and flips each of them.
    """

    def __init__(self, dx: np.ndarray, sym: np.ndarray, k: int, asym: bool) -> None:
        self.k = k
        self.size = 2 * k + 2
        self.dx = np.ascontiguousarray(dx)
        # as in _orient: a float64 buffer
        self.flat: memoryview[float] = memoryview(self.dx.reshape(-1))  # type: ignore[arg-type]
        self.asym = asym
        # Gains below this are rounding, not improvement (also guarantees termination).
        self.tol = 1e-10 * max(1.0, float(np.abs(self.dx).max()))
        self.nbrs = self._neighbours(sym)

    def _neighbours(self, sym: np.ndarray) -> list[list[tuple[float, int]]]:
        """For each node its nearest nodes of other lanes by symmetric cost, (cost, node)."""
        n = 2 * self.k
        size = self.size
        m = min(_NEIGHBOURS, size - 2)
        lane_of = np.arange(size) >> 1
        lane_of[n:] = -1  # s and e: never a move between the two depots
        out: list[list[tuple[float, int]]] = []
        chunk = max(1, 1_000_000 // size)
        for r0 in range(0, size, chunk):
            rows = np.arange(r0, min(size, r0 + chunk))
            block = sym[rows].copy()
            block[lane_of[rows][:, None] == lane_of[None, :]] = np.inf
            part = np.argpartition(block, m - 1, axis=1)[:, :m]
            vals = np.take_along_axis(block, part, axis=1)
            for j in range(len(rows)):
                idx = np.lexsort((part[j], vals[j]))  # by cost, then node: reproducible
                out.append(
                    [(float(vals[j, t]), int(part[j, t])) for t in idx if np.isfinite(vals[j, t])]
                )
        return out

    def polish(self, seq: list[int]) -> list[int]:
        """Local search and orientation DP, alternated until neither improves."""
        seq = list(seq)
        for _ in range(_POLISH_ROUNDS):
            self._search(seq, _positions(seq), list(seq))
            order, _ = _order_of(seq)
            rev, _ = _orient(self.dx, order)
            new = _sequence(order, rev)
            if _sequence_cost(self.dx, new) < _sequence_cost(self.dx, seq) - self.tol:
                seq = new
            else:
                break
        return seq

    def _asym_prefix(self, seq: list[int]) -> list[float]:
        """a[t] = sum over transitions < t of (reversed - forward) cost."""
        if not self.asym:
            return []
        s = np.asarray(seq)
        ev, od = s[0::2], s[1::2]
        delta = self.dx[od, ev] - self.dx[ev, od]
        delta[0] = delta[-1] = 0.0  # transitions touching the depots are never reversed
        return np.concatenate(([0.0], np.cumsum(delta))).tolist()

    def _search(self, seq: list[int], pos: list[int], nodes: Sequence[int]) -> float:
        """Apply each node's best improving move until no node has one (don't-look bits).

        Works in place on `seq` and its inverse `pos`, starting from `nodes`; returns the
        (negative) cost change.
        """
        size = self.size
        k = self.k
        flat = self.flat
        nbrs = self.nbrs
        asym = self.asym
        s_node = 2 * k
        e_node = s_node + 1
        pref = self._asym_prefix(seq)
        queue = deque(nodes)
        queued = [False] * size
        for x in nodes:
            queued[x] = True
        tol = self.tol
        gain = 0.0

        while queue:
            x = queue.popleft()
            queued[x] = False
            p = pos[x]
            tx = p >> 1  # x's only transition, and its cost
            own = flat[seq[p - 1] * size + x] if p & 1 else flat[x * size + seq[p + 1]]
            best = -tol
            move: tuple | None = None

            # Or-opt chains that have x at one end.
            chains: list[tuple[int, int]] = []
            if p & 1 and x != e_node:
                m = tx
                for ln in range(1, _OR_OPT_MAX + 1):
                    if m + ln - 1 <= k - 1:
                        chains.append((m, m + ln - 1))
            elif not p & 1 and x != s_node:
                m2 = (p - 2) >> 1
                for ln in range(1, _OR_OPT_MAX + 1):
                    if m2 - ln + 1 >= 0:
                        chains.append((m2 - ln + 1, m2))
            chain_info = []
            for m0, m1 in chains:
                f = seq[2 * m0 + 1]
                g = seq[2 * m1 + 2]
                pv = seq[2 * m0]
                nx = seq[2 * m1 + 3]
                rem = flat[pv * size + f] + flat[g * size + nx] - flat[pv * size + nx]
                inner = (pref[m1 + 1] - pref[m0 + 1]) if asym else 0.0
                chain_info.append((m0, m1, f, g, rem, inner))

            for dxy, y in nbrs[x]:
                if dxy >= own:
                    break
                q = pos[y]
                if (q & 1) == (p & 1):
                    # 2-opt joining x and y
                    ty = q >> 1
                    i, j = (tx, ty) if tx < ty else (ty, tx)
                    a = seq[2 * i]
                    b = seq[2 * i + 1]
                    c = seq[2 * j]
                    d = seq[2 * j + 1]
                    delta = (
                        flat[a * size + c]
                        + flat[b * size + d]
                        - flat[a * size + b]
                        - flat[c * size + d]
                    )
                    if asym:
                        delta += pref[j] - pref[i + 1]
                    if delta < best:
                        best = delta
                        move = (0, i, j)
                # Or-opt: put a chain ending in x next to y.
                for m0, m1, f, g, rem, inner in chain_info:
                    t = q >> 1
                    if m0 <= t <= m1 + 1:
                        continue
                    ev = seq[2 * t]
                    od = seq[2 * t + 1]
                    if x == f:
                        if q & 1:  # reversed chain just before y: ev -> g ... f -> y
                            add = flat[ev * size + g] + flat[f * size + od] + inner
                            flip = True
                        else:  # forward chain just after y: y -> f ... g -> od
                            add = flat[ev * size + f] + flat[g * size + od]
                            flip = False
                    else:
                        if q & 1:  # forward chain just before y: ev -> f ... g -> y
                            add = flat[ev * size + f] + flat[g * size + od]
                            flip = False
                        else:  # reversed chain just after y: y -> g ... f -> od
                            add = flat[ev * size + g] + flat[f * size + od] + inner
                            flip = True
                    delta = add - flat[ev * size + od] - rem
                    if delta < best:
                        best = delta
                        move = (1, m0, m1, t, flip)

            if move is None:
                continue
            gain += best
            if move[0] == 0:
                _, i, j = move
                lo, hi = 2 * i + 1, 2 * j + 1
                seq[lo:hi] = seq[lo:hi][::-1]
                touched: tuple[int, ...] = (seq[lo - 1], seq[lo], seq[hi - 1], seq[hi])
            else:
                _, m0, m1, t, flip = move
                cs, ce = 2 * m0 + 1, 2 * m1 + 3
                chain = seq[cs:ce]
                if flip:
                    chain.reverse()
                touched = (seq[cs - 1], seq[cs], seq[ce - 1], seq[ce], seq[2 * t], seq[2 * t + 1])
                if t < m0:
                    lo, hi = 2 * t + 1, ce
                    seq[lo:hi] = chain + seq[lo:cs]
                else:
                    lo, hi = cs, 2 * t + 1
                    seq[lo:hi] = seq[ce:hi] + chain
            for pp in range(lo, hi):
                pos[seq[pp]] = pp
            if asym:
                pref = self._asym_prefix(seq)
            for node in (x, *touched):
                if not queued[node]:
                    queued[node] = True
                    queue.append(node)
        return gain

    def kick(self, seq: list[int], kicks: int) -> list[int]:
        """Iterated local search: `kicks` seeded segment swaps, each kept only if it pays."""
        k = self.k
        if k < 4 or kicks <= 0:
            return seq
        seq = list(seq)
        pos = _positions(seq)
        flat = self.flat
        size = self.size
        rng = np.random.default_rng(0)  # fixed seed: the same tour every time
        starts = rng.integers(0, k - 1, kicks).tolist()
        lens = rng.integers(1, _KICK_MAX_LANES + 1, (kicks, 2)).tolist()
        for n, (i, (l1, l2)) in enumerate(zip(starts, lens, strict=True)):
            if n % _REPORT_EVERY == 0:
                report("tour", n, kicks)
            l2 = min(l2, k - i - l1)
            if l2 < 1:
                continue
            # Lanes i.. (B) and then (C) swap places: A B C D -> A C B D, orientations kept,
            # so only the three joins change (also with asymmetric costs).
            lo, mid, hi = 2 * i + 1, 2 * (i + l1) + 1, 2 * (i + l1 + l2) + 1
            a_end, b0, b1, c0, c1, d0 = (
                seq[lo - 1],
                seq[lo],
                seq[mid - 1],
                seq[mid],
                seq[hi - 1],
                seq[hi],
            )
            delta = (
                flat[a_end * size + c0]
                + flat[c1 * size + b0]
                + flat[b1 * size + d0]
                - flat[a_end * size + b0]
                - flat[b1 * size + c0]
                - flat[c1 * size + d0]
            )
            saved_seq, saved_pos = seq[:], pos[:]
            seq[lo:hi] = seq[mid:hi] + seq[lo:mid]
            for pp in range(lo, hi):
                pos[seq[pp]] = pp
            delta += self._search(seq, pos, (a_end, c0, c1, b0, b1, d0))
            if delta >= -self.tol:
                seq[:], pos[:] = saved_seq, saved_pos
        return seq


# --------------------------------------------------------------------------------------------
# Route planning with Dubins transitions
# --------------------------------------------------------------------------------------------


def _lane_arrays(lanes: Sequence[Any]) -> tuple[np.ndarray, np.ndarray, list[int], list[int]]:
    """Endpoints (K, 2) each, lane ids and cell ids from tuples or Lane-like objects."""
    a = np.empty((len(lanes), 2))
    b = np.empty((len(lanes), 2))
    ids: list[int] = []
    cells: list[int] = []
    for i, lane in enumerate(lanes):
        if hasattr(lane, "a") and hasattr(lane, "b"):
            pa, pb = lane.a, lane.b
            ids.append(i)
            cells.append(int(getattr(lane, "cell", 0)))
        else:
            pa, pb, lane_id, cell = lane
            ids.append(int(lane_id))
            cells.append(int(cell))
        a[i] = pa
        b[i] = pb
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise PlanningError("lane endpoints must be finite numbers")
    return a, b, ids, cells


def _angle_between(h0: np.ndarray, h1: np.ndarray) -> np.ndarray:
    """|h1 - h0| wrapped to [0, pi]."""
    return np.abs(np.angle(np.exp(1j * (h1 - h0))))


def plan_route(
    lanes: Sequence[Any],
    start: Pose,
    radius: float,
    *,
    lead_in: float = 30.0,
    run_out: float = 30.0,
    end: Pose | None = None,
    c2: float = 0.0,
    nofly: Any = None,
    time_budget_s: float = 1.0,
) -> Route:
    """Fly every lane once, from `start` (to `end` if given), minimising Dubins transitions.

    `lanes`: tuples (a, b, lane_id, cell) or objects with `.a`, `.b`, `.cell` (a
    `planner.sweep.Lane`; its position in `lanes` becomes the transect's lane id). Each lane is
    flown straight with `lead_in` metres before and `run_out` metres after it; transitions join
    run-out and lead-in poses with radius-`radius` Dubins paths (detours around `nofly` when
    given, via `planner.detour`). The objective per transition is its length plus `c2` times
    the heading change (radians, wrapped to [0, pi]) between the two poses it joins.
    """
    t0 = time.perf_counter()
    if not radius > 0 or not math.isfinite(radius):
        raise PlanningError(f"turn radius must be a positive number of metres, got {radius}")
    if lead_in < 0 or run_out < 0:
        raise PlanningError(f"lead-in and run-out must be >= 0 m, got {lead_in}, {run_out}")
    start_q = np.asarray(start, dtype=float).reshape(3)
    end_q = None if end is None else np.asarray(end, dtype=float).reshape(3)
    a, b, ids, cells = _lane_arrays(lanes)
    k = len(ids)

    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    theta = np.array(
        [
            math.atan2(d[i, 1], d[i, 0])
            if length[i] > LENGTH_EPS
            else float(getattr(lanes[i], "theta", 0.0))
            for i in range(k)
        ]
    )
    u = np.column_stack((np.cos(theta), np.sin(theta)))
    # Endpoint 2i = a_i, 2i + 1 = b_i. Leaving through a means flying b -> a (heading theta+pi).
    out_pose = np.empty((2 * k, 3))
    out_pose[0::2, :2] = a - run_out * u
    out_pose[0::2, 2] = theta + math.pi
    out_pose[1::2, :2] = b + run_out * u
    out_pose[1::2, 2] = theta
    in_pose = np.empty((2 * k, 3))
    in_pose[0::2, :2] = a - lead_in * u
    in_pose[0::2, 2] = theta
    in_pose[1::2, :2] = b + lead_in * u
    in_pose[1::2, 2] = theta + math.pi
    out_pose[:, 2] = np.angle(np.exp(1j * out_pose[:, 2]))
    in_pose[:, 2] = np.angle(np.exp(1j * in_pose[:, 2]))

    solver = "exact"
    order: list[int] = []
    rev: list[bool] = []
    tour_cost = 0.0
    if k:
        cost, start_cost, end_cost = _transition_costs(
            out_pose, in_pose, start_q, end_q, radius, nofly
        )
        if c2:
            cost = cost + c2 * _angle_between(out_pose[:, None, 2], in_pose[None, :, 2])
            start_cost = start_cost + c2 * _angle_between(start_q[2], in_pose[:, 2])
            if end_cost is not None and end_q is not None:
                end_cost = end_cost + c2 * _angle_between(out_pose[:, 2], end_q[2])
        tour = _solve(cost, start_cost, end_cost, time_budget_s)
        if not math.isfinite(tour.cost):
            raise UnreachableLane(
                "no tour avoids the no-fly zones: some lane cannot be reached",
                _unreachable(cost, start_cost, end_cost),
            )
        order, rev, tour_cost, solver = tour.order, tour.reversed, tour.cost, tour.solver
        del cost

    transects: list[Transect] = []
    poses_in: list[Pose] = []
    poses_out: list[Pose] = []
    for lane, r in zip(order, rev, strict=True):
        pa: Point = (float(a[lane, 0]), float(a[lane, 1]))
        pb: Point = (float(b[lane, 0]), float(b[lane, 1]))
        t = Transect(pa, pb, ids[lane], cells[lane])
        transects.append(t.reversed() if r else t)
        entry = 2 * lane + (1 if r else 0)
        poses_in.append(as_pose(in_pose[entry]))
        poses_out.append(as_pose(out_pose[entry ^ 1]))

    s_pose: Pose = (float(start_q[0]), float(start_q[1]), float(start_q[2]))
    e_pose: Pose | None = (
        None if end_q is None else (float(end_q[0]), float(end_q[1]), float(end_q[2]))
    )
    legs: list[tuple[Pose, Pose | None]] = []
    prev: Pose = s_pose
    for q_in, q_out in zip(poses_in, poses_out, strict=True):
        legs.append((prev, q_in))
        prev = q_out
    legs.append((prev, e_pose))
    transitions = tuple(
        () if q1 is None else _transition_path(q0, q1, radius, nofly) for q0, q1 in legs
    )

    route = Route(
        start=s_pose,
        transects=tuple(transects),
        transitions=transitions,
        lead_in=float(lead_in),
        run_out=float(run_out),
        turn_radius=float(radius),
        end=e_pose,
    )
    route.metrics.update(
        lanes=k,
        turns=max(0, len(transects) - 1),
        lane_length_m=route.imaging_length,
        transition_length_m=route.transition_length,
        total_length_m=route.total_length,
        tour_cost=float(tour_cost),
        solver=solver,
        runtime_s=time.perf_counter() - t0,
    )
    return route


def _unreachable(
    cost: np.ndarray, start_cost: np.ndarray, end_cost: np.ndarray | None
) -> tuple[int, ...]:
    """Lanes that no finite transition lets the tour fly either way: entered at one end (from
    the start or another lane) and left at the other (to another lane or the end)."""
    finite = np.isfinite(cost)
    enter = finite.any(axis=0) | np.isfinite(start_cost)
    leave = finite.any(axis=1) | (np.isfinite(end_cost) if end_cost is not None else True)
    forward = enter[0::2] & leave[1::2]  # in at a, out at b
    backward = enter[1::2] & leave[0::2]
    return tuple(int(k) for k in np.flatnonzero(~(forward | backward)))


def _transition_costs(
    out_pose: np.ndarray,
    in_pose: np.ndarray,
    start_q: np.ndarray,
    end_q: np.ndarray | None,
    radius: float,
    nofly: Any,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Endpoint-to-endpoint, start-to-endpoint and endpoint-to-end transition lengths."""
    from planner.dubins import dubins_lengths

    def lengths(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        plain = dubins_lengths(q0, q1, radius)
        if nofly is None:
            return plain
        from planner.detour import detour_lengths

        # Pairs whose Dubins path enters a zone become detour lengths (inf if none exists).
        return detour_lengths(q0, q1, radius, nofly, plain)

    cost = lengths(out_pose, in_pose)
    start_cost = lengths(start_q[None], in_pose)[0]
    end_cost = None if end_q is None else lengths(out_pose, end_q[None])[:, 0]
    return cost, start_cost, end_cost


def _transition_path(q0: Pose, q1: Pose, radius: float, nofly: Any) -> tuple[Segment, ...]:
    """The flown transition: a Dubins path, or a safe detour when no-fly zones are given."""
    if nofly is not None:
        from planner.detour import safe_transition

        return tuple(safe_transition(q0, q1, radius, nofly))
    from planner.dubins import dubins_path

    return tuple(dubins_path(q0, q1, radius))


__all__ = ["plan_route", "solve_lane_tour"]
