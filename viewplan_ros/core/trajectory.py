"""Ordering several views into a short path: nearest neighbour, then 2-opt, over any cost.

Robot time between views grows with how far the robot moves, so the per-RoI poses of the SL
planner are visited in the order that makes the open path shortest, from where the robot
is, when known. In free space the cost is the distance between camera positions
(:func:`order_views`); in a robot cell it is the motion time between the views' joint
configurations (:func:`order_by_cost` with the matrix from ``core.cell_planning``).
"""
from __future__ import annotations

import itertools

import numpy as np

#: Up to this many views every order is tried (7! = 5040 sums); beyond, NN + 2-opt.
EXACT_ORDER_MAX = 7


def _distance_costs(points: np.ndarray, start: np.ndarray | None
                    ) -> tuple[np.ndarray, np.ndarray | None]:
    """Euclidean cost matrix between points, and from the start (None: no start)."""
    pts = np.asarray(points, dtype=np.float64)
    cost = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
    start_cost = None if start is None else np.linalg.norm(pts - np.asarray(start), axis=1)
    return cost, start_cost


def order_cost(cost: np.ndarray, order: list[int], start_cost: np.ndarray | None = None
               ) -> float:
    """Length of the open path ``order`` under ``cost[i, j]`` (from the start when given)."""
    total = float(start_cost[order[0]]) if start_cost is not None and order else 0.0
    return total + float(sum(cost[a, b] for a, b in zip(order[:-1], order[1:])))


def path_length(points: np.ndarray, order: list[int], start: np.ndarray | None = None) -> float:
    seq = [points[i] for i in order]
    if start is not None:
        seq = [np.asarray(start)] + seq
    return float(sum(np.linalg.norm(b - a) for a, b in zip(seq[:-1], seq[1:])))


def nearest_neighbour_by_cost(cost: np.ndarray, start_cost: np.ndarray | None = None
                              ) -> list[int]:
    """Greedy open path: from the start (else element 0), always the cheapest next one."""
    remaining = list(range(len(cost)))
    if not remaining:
        return []
    if start_cost is None:
        current = 0
        remaining.remove(0)
        order = [0]
    else:
        current = min(remaining, key=lambda i: float(start_cost[i]))
        remaining.remove(current)
        order = [current]
    while remaining:
        current = min(remaining, key=lambda i: float(cost[current, i]))
        order.append(current)
        remaining.remove(current)
    return order


def nearest_neighbour_order(points: np.ndarray, start: np.ndarray | None = None) -> list[int]:
    pts = np.asarray(points, dtype=np.float64)
    if start is None and len(pts):  # from the first point, which is then visited first
        return nearest_neighbour_by_cost(*_distance_costs(pts, pts[0]))
    return nearest_neighbour_by_cost(*_distance_costs(pts, start))


def two_opt_by_cost(cost: np.ndarray, order: list[int], start_cost: np.ndarray | None = None,
                    max_rounds: int = 50) -> list[int]:
    """Reverse segments while that shortens the open path (first-improvement 2-opt); an
    asymmetric cost is fine, each candidate is summed in full."""
    best = list(order)
    best_len = order_cost(cost, best, start_cost)
    for _ in range(max_rounds):
        improved = False
        for i in range(len(best) - 1):
            for j in range(i + 1, len(best)):
                candidate = best[:i] + best[i:j + 1][::-1] + best[j + 1:]
                length = order_cost(cost, candidate, start_cost)
                if length < best_len - 1e-12:
                    best, best_len, improved = candidate, length, True
        if not improved:
            break
    return best


def two_opt(points: np.ndarray, order: list[int], start: np.ndarray | None = None,
            max_rounds: int = 50) -> list[int]:
    """Reverse segments while that shortens the open path (first-improvement 2-opt)."""
    cost, start_cost = _distance_costs(np.asarray(points, dtype=np.float64), start)
    return two_opt_by_cost(cost, order, start_cost, max_rounds)


def order_views(positions: np.ndarray, start: np.ndarray | None = None) -> tuple[list[int], float]:
    """Visiting order of camera positions and the resulting path length [m] (free space)."""
    pts = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    order = two_opt(pts, nearest_neighbour_order(pts, start), start)
    return order, path_length(pts, order, start)


def order_by_cost(cost: np.ndarray, start_cost: np.ndarray | None = None,
                  seeds: tuple[list[int], ...] = ()) -> tuple[list[int], float]:
    """The cheapest open path through all elements under ``cost`` and its cost: exact up to
    EXACT_ORDER_MAX elements, else the best 2-opt result from nearest neighbour and from
    every order in ``seeds`` (e.g. the Cartesian order, so the result is never worse).

    :param cost: (n, n) cost of going from element i to j (e.g. motion time [s]).
    :param start_cost: (n,) cost from where the robot is to each element (None: free start).
    """
    cost = np.asarray(cost, dtype=np.float64)
    n = len(cost)
    if n == 0:
        return [], 0.0
    if n <= EXACT_ORDER_MAX:
        best = min((list(p) for p in itertools.permutations(range(n))),
                   key=lambda o: order_cost(cost, o, start_cost))
        return best, order_cost(cost, best, start_cost)
    tries = [nearest_neighbour_by_cost(cost, start_cost), *(list(s) for s in seeds)]
    results = [two_opt_by_cost(cost, t, start_cost) for t in tries]
    best = min(results, key=lambda o: order_cost(cost, o, start_cost))
    return best, order_cost(cost, best, start_cost)
