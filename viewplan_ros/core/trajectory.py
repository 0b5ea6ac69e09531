"""Ordering several views into a short camera path: nearest neighbour, then 2-opt.

Robot time between views grows with the distance the camera travels, so the per-RoI poses of
the SL planner are visited in the order that makes the open path through the camera
positions (from the current camera position, when known) shortest.
"""
from __future__ import annotations

import numpy as np


def path_length(points: np.ndarray, order: list[int], start: np.ndarray | None = None) -> float:
    seq = [points[i] for i in order]
    if start is not None:
        seq = [np.asarray(start)] + seq
    return float(sum(np.linalg.norm(b - a) for a, b in zip(seq[:-1], seq[1:])))


def nearest_neighbour_order(points: np.ndarray, start: np.ndarray | None = None) -> list[int]:
    remaining = list(range(len(points)))
    if not remaining:
        return []
    current = np.asarray(start) if start is not None else points[0]
    order: list[int] = []
    while remaining:
        nxt = min(remaining, key=lambda i: float(np.linalg.norm(points[i] - current)))
        order.append(nxt)
        remaining.remove(nxt)
        current = points[nxt]
    return order


def two_opt(points: np.ndarray, order: list[int], start: np.ndarray | None = None,
            max_rounds: int = 50) -> list[int]:
    """Reverse segments while that shortens the open path (first-improvement 2-opt)."""
    best = list(order)
    best_len = path_length(points, best, start)
    for _ in range(max_rounds):
        improved = False
        for i in range(len(best) - 1):
            for j in range(i + 1, len(best)):
                candidate = best[:i] + best[i:j + 1][::-1] + best[j + 1:]
                length = path_length(points, candidate, start)
                if length < best_len - 1e-12:
                    best, best_len, improved = candidate, length, True
        if not improved:
            break
    return best


def order_views(positions: np.ndarray, start: np.ndarray | None = None) -> tuple[list[int], float]:
    """Visiting order of camera positions and the resulting path length [m]."""
    pts = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    order = two_opt(pts, nearest_neighbour_order(pts, start), start)
    return order, path_length(pts, order, start)
