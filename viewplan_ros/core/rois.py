"""Regions of interest: connected surface patches on the ground truth, or given from outside."""
from __future__ import annotations

import heapq

import numpy as np
from scipy.spatial import cKDTree


def grow_rois(
    gt_points: np.ndarray,
    num_rois: int,
    points_per_roi: int,
    rng: np.random.Generator,
    neighbours: int = 10,
) -> list[np.ndarray]:
    """Grow ``num_rois`` patches of ``points_per_roi`` ground-truth points each.

    Each patch is a Dijkstra ball over the k-nearest-neighbour graph from a random seed
    point, so it is a connected piece of surface (it cannot jump across thin walls the way
    a Euclidean ball would). Later patches avoid points already taken; only where the
    surface has no room left does a patch reuse taken points to reach its size.
    """
    n = len(gt_points)
    if num_rois < 0 or points_per_roi <= 0:
        raise ValueError("need num_rois >= 0 and points_per_roi > 0, "
                         f"got {num_rois}, {points_per_roi}")
    if num_rois * points_per_roi > n:
        raise ValueError(
            f"{num_rois} RoIs of {points_per_roi} points do not fit {n} ground-truth points"
        )
    tree = cKDTree(gt_points)
    dist, nbr = tree.query(gt_points, k=min(neighbours + 1, n))
    taken = np.zeros(n, dtype=bool)
    rois: list[np.ndarray] = []
    for _ in range(num_rois):
        free = np.flatnonzero(~taken)
        seed = int(rng.choice(free))
        patch = _dijkstra_ball(seed, dist, nbr, points_per_roi, blocked=taken)
        if len(patch) < points_per_roi:  # the free component is too small: allow overlap
            patch = _dijkstra_ball(seed, dist, nbr, points_per_roi, blocked=None)
        patch = np.asarray(patch, dtype=np.int64)
        taken[patch] = True
        rois.append(patch)
    return rois


def _dijkstra_ball(
    seed: int, dist: np.ndarray, nbr: np.ndarray, size: int, blocked: np.ndarray | None
) -> list[int]:
    best = {seed: 0.0}
    heap = [(0.0, seed)]
    done: list[int] = []
    closed: set[int] = set()
    while heap and len(done) < size:
        d, i = heapq.heappop(heap)
        if i in closed:
            continue
        closed.add(i)
        done.append(i)
        for dj, j in zip(dist[i, 1:], nbr[i, 1:]):
            j = int(j)
            if j in closed or (blocked is not None and blocked[j]):
                continue
            nd = d + float(dj)
            if nd < best.get(j, np.inf):
                best[j] = nd
                heapq.heappush(heap, (nd, j))
    return done


def rois_from_points(
    gt_points: np.ndarray, roi_points: np.ndarray, radius: float
) -> np.ndarray:
    """Ground-truth indices within ``radius`` of externally given RoI points (a detector's)."""
    pts = np.asarray(roi_points, dtype=np.float64).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        return np.zeros(0, dtype=np.int64)
    dist, _ = cKDTree(pts).query(gt_points, k=1, distance_upper_bound=radius)
    return np.flatnonzero(np.isfinite(dist))
