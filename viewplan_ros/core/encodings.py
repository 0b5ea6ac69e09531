"""Policy state encodings (SPEC §4): V1 (m x 3), V2 (m x 4), SL (m x 4, binary d).

Every encoding has exactly ``m`` rows, deterministic under the generator passed in:
larger clouds are subsampled without replacement, smaller ones padded by repeating points
(an empty cloud gives zeros), so networks always see a fixed-size input.
"""
from __future__ import annotations

import numpy as np

#: d values of V2.
NOT_REQUIRED, UNSEEN, SEEN = 0.0, -1.0, 1.0


def exact_count_indices(n: int, m: int, rng: np.random.Generator) -> np.ndarray:
    """m indices into n items: a subset when n >= m, every item plus repeats otherwise."""
    if m <= 0:
        raise ValueError(f"state size m must be positive, got {m}")
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    if n >= m:
        return np.sort(rng.choice(n, size=m, replace=False))
    return np.concatenate([np.arange(n), rng.choice(n, size=m - n, replace=True)])


def state_indices(
    n: int, m: int, rng: np.random.Generator, priority: np.ndarray | None = None
) -> np.ndarray:
    """Fixed ground-truth subset for V2/SL; ``priority`` points (RoIs) are kept first."""
    if priority is None or not np.any(priority):
        return exact_count_indices(n, m, rng)
    first = np.flatnonzero(priority)
    if len(first) >= m:
        return first[exact_count_indices(len(first), m, rng)]
    rest = np.flatnonzero(~np.asarray(priority, dtype=bool))
    fill = rest[exact_count_indices(len(rest), m - len(first), rng)] if len(rest) else first[
        exact_count_indices(len(first), m - len(first), rng)
    ]
    return np.concatenate([first, fill])


def encode_v1(covered_cloud: np.ndarray, m: int, rng: np.random.Generator) -> np.ndarray:
    """V1: P_cov reduced to m x 3."""
    idx = exact_count_indices(len(covered_cloud), m, rng)
    if len(idx) == 0:
        return np.zeros((m, 3), dtype=np.float32)
    return covered_cloud[idx].astype(np.float32)


def encode_v2(
    gt_points: np.ndarray, required: np.ndarray, seen: np.ndarray, indices: np.ndarray
) -> np.ndarray:
    """V2: ground-truth points with d = 0 (not required), -1 (unseen), 1 (seen)."""
    d = np.where(required[indices], np.where(seen[indices], SEEN, UNSEEN), NOT_REQUIRED)
    return np.concatenate([gt_points[indices], d[:, None]], axis=1).astype(np.float32)


def encode_sl(gt_points: np.ndarray, seen_from_pose: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """SL input: ground-truth points with d = 1 where acquired from the pose, else 0."""
    d = seen_from_pose[indices].astype(np.float64)
    return np.concatenate([gt_points[indices], d[:, None]], axis=1).astype(np.float32)
