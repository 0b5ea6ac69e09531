"""The limit of an object: the fewest candidate views that reach a target coverage.

A partial set cover over the visibility cache. What makes it solvable (SPEC §11: the raw
256 x 8191 integer program proves nothing in 90 s):

- points seen by exactly the same candidates merge into one weighted row, only points not
  yet seen count, and views already taken (e.g. the fixed first view) are given;
- a candidate whose seen set lies inside another's is dropped (never needed in an optimum);
- greedy gives the first plan; then "is there a plan of one view fewer?" is decided, again
  and again, by an exact depth-first search pruned by residual gains (up to 3 views) or by
  scipy's HiGHS ``milp`` as a max-coverage program with k views (beyond), whose proven upper
  bound below the need is the proof that k views are too few;
- the counting bound (the k largest sets together fall short) proves small k impossible.

The result is the best plan found and the proven lower bound; where the time limit ends the
search first, both are reported with the gap, never only the plan.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from .visibility import VisibilityCache


@dataclass
class Optimum:
    """What the set cover says about one object and target."""

    target_coverage: float
    reachable_coverage: float      # best any number of candidates reaches [%]
    reachable: bool                # target <= reachable coverage
    greedy_views: int | None       # greedy from the cache (None: unreachable)
    best_views: int | None         # best plan found (<= greedy)
    lower_bound: int | None        # proven: no plan of fewer views exists
    proven: bool                   # best_views == lower_bound
    chosen: list[int] = field(default_factory=list)   # candidate indices of the best plan
    given: int = 0                 # views counted in, already taken (e.g. the initial view)
    seconds: float = 0.0
    message: str = ""

    @property
    def gap(self) -> int | None:
        if self.best_views is None or self.lower_bound is None:
            return None
        return self.best_views - self.lower_bound

    def to_dict(self) -> dict:
        return {**asdict(self), "gap": self.gap}


def greedy_plan(cache: VisibilityCache, wanted: np.ndarray, need: int,
                seen: np.ndarray | None = None) -> list[int]:
    """Greedy over the cache until ``need`` of the ``wanted`` points are seen (lowest index
    wins a tie, as in GreedyPolicy); [] is returned with no views when nothing is needed."""
    seen = np.zeros(cache.num_points, bool) if seen is None else seen.copy()
    chosen: list[int] = []
    while np.count_nonzero(seen & wanted) < need:
        gains = cache.gains(wanted & ~seen)
        best = int(np.argmax(gains))
        if gains[best] == 0:
            raise ValueError("greedy stalled: the target is not reachable from the candidates")
        chosen.append(best)
        seen |= cache.seen(best)
    return chosen


def minimum_views(cache: VisibilityCache, target_coverage: float = 90.0,
                  required: np.ndarray | None = None, given: list[np.ndarray] | None = None,
                  time_limit: float = 60.0, candidates: np.ndarray | None = None) -> Optimum:
    """The fewest candidates that, with the ``given`` views' seen masks, see
    ``target_coverage`` % of the ``required`` points (default all). Counts in the result
    include the given views. ``candidates``: a bool mask of the candidates allowed (a robot
    cell's feasible views; default all); ``chosen`` indexes the whole cache either way."""
    if candidates is not None:
        index = np.flatnonzero(np.asarray(candidates, dtype=bool))
        result = minimum_views(cache.subset(candidates), target_coverage, required, given,
                               time_limit)
        result.chosen = [int(index[j]) for j in result.chosen]
        return result
    start = time.perf_counter()
    n_points = cache.num_points
    required = np.ones(n_points, bool) if required is None else np.asarray(required, bool)
    total = int(np.count_nonzero(required))
    need = math.ceil(target_coverage / 100.0 * total - 1e-9)
    seen0 = np.zeros(n_points, bool)
    for mask in given or []:
        seen0 |= np.asarray(mask, bool)
    n_given = len(given or [])
    reachable = cache.reachable_coverage(required)
    union = (cache.union() | seen0) & required
    result = Optimum(target_coverage, round(max(reachable, 100.0 * np.count_nonzero(
        union) / max(total, 1)), 3), False, None, None, None, False, given=n_given)
    if np.count_nonzero(union) < need:
        result.message = (f"target {target_coverage} % is not reachable: every candidate "
                          f"together sees {result.reachable_coverage:.1f} % of the points")
        result.seconds = round(time.perf_counter() - start, 3)
        return result
    result.reachable = True
    have = int(np.count_nonzero(seen0 & required))
    plan = greedy_plan(cache, required, need, seen0)
    result.greedy_views = n_given + len(plan)
    result.best_views, result.chosen = n_given + len(plan), plan
    if len(plan) <= 1:  # none or one more view: greedy's first pick is optimal
        result.lower_bound, result.proven = result.best_views, True
        result.seconds = round(time.perf_counter() - start, 3)
        return result

    # -- reduce: open points only, identical rows merged, dominated candidates dropped
    open_points = required & ~seen0
    masks = cache.masks()[:, open_points]                     # (N, P)
    keep = _undominated(masks)
    candidates = np.flatnonzero(keep)
    rows, weights = np.unique(masks[keep].T, axis=0, return_counts=True)  # (R, N') patterns
    coverable = rows.any(axis=1)
    problem = _Reduced(candidates, rows[coverable], weights[coverable], need - have)
    deadline = start + time_limit
    lower = n_given + problem.counting_bound()
    k = len(plan) - 1  # is there a plan of one view fewer than the best so far?
    while n_given + k >= lower:
        found, proven = problem.plan_of(k, deadline)
        if found is not None:
            result.best_views, result.chosen = n_given + k, found
            k -= 1
            continue
        if proven:
            lower = n_given + k + 1
        break
    result.lower_bound = min(lower, result.best_views)
    result.proven = result.lower_bound == result.best_views
    if not result.proven:
        result.message = (f"time limit {time_limit} s: best {result.best_views}, proven "
                          f">= {result.lower_bound}")
    result.seconds = round(time.perf_counter() - start, 3)
    return result


class _Reduced:
    """The reduced problem: weighted point groups (rows) over undominated candidates."""

    #: Up to this many views the exact search decides; beyond it the integer program does.
    SEARCH_DEPTH = 3

    def __init__(self, candidates: np.ndarray, rows: np.ndarray, weights: np.ndarray,
                 need: int) -> None:
        self.candidates, self.rows, self.need = candidates, rows, int(need)
        self.weights = weights.astype(np.int64)
        self.cover = rows.T.copy()                            # (N', R) bool

    def counting_bound(self) -> int:
        """k views see at most the k largest weighted sets: the fewest k that could."""
        sizes = np.sort(self.cover.astype(np.int64) @ self.weights)[::-1]
        reach = np.cumsum(sizes)
        return int(np.searchsorted(reach, self.need) + 1)

    def plan_of(self, k: int, deadline: float) -> tuple[list[int] | None, bool]:
        """(candidate indices of a plan of ``k`` views, True) or (None, proven_none)."""
        if k <= 0:
            return None, True
        if k <= self.SEARCH_DEPTH:
            return self._search(k, deadline)
        return self._milp(k, deadline)

    def _search(self, k: int, deadline: float) -> tuple[list[int] | None, bool]:
        """Depth-first over view sets in a fixed order, pruned by the residual bound: what
        is covered plus the largest residual gains of the views still to pick."""
        import time

        cover, w = self.cover, self.weights
        order = np.argsort(-(cover.astype(np.int64) @ w), kind="stable")
        cover = cover[order]

        def dfs(start: int, covered: np.ndarray, got: int, left: int) -> list[int] | None:
            if got >= self.need:
                return []
            if left == 0 or start >= len(cover) or time.perf_counter() > deadline:
                return None
            gains = (cover[start:] & ~covered).astype(np.int64) @ w   # residual gains
            top = np.sort(gains)[::-1][:left]
            if got + int(top.sum()) < self.need:
                return None
            if left == 1:
                best = int(np.argmax(gains))
                return [start + best] if got + int(gains[best]) >= self.need else None
            for offset in np.argsort(-gains, kind="stable"):
                j = start + int(offset)
                if got + int(gains[offset]) + int(np.sort(gains)[::-1][:left - 1].sum()) \
                        < self.need:
                    break  # later ones gain even less
                found = dfs(j + 1, covered | cover[j], got + int(gains[offset]), left - 1)
                if found is not None:
                    return [j] + found
            return None

        found = dfs(0, np.zeros(cover.shape[1], bool), 0, k)
        if found is not None:
            return [int(self.candidates[order[j]]) for j in found], True
        return None, time.perf_counter() <= deadline

    def _milp(self, k: int, deadline: float) -> tuple[list[int] | None, bool]:
        """Max coverage with k views on HiGHS: infeasible when even its proven upper bound
        stays below the need."""
        import time

        from scipy.optimize import Bounds, LinearConstraint, milp
        from scipy.sparse import csr_matrix

        left = deadline - time.perf_counter()
        if left <= 0:
            return None, False
        n_cand, n_rows = self.cover.shape
        r_idx, c_idx = np.nonzero(self.rows)
        link = csr_matrix(
            (np.concatenate([-np.ones(len(r_idx)), np.ones(n_rows)]),
             (np.concatenate([r_idx, np.arange(n_rows)]),
              np.concatenate([c_idx, n_cand + np.arange(n_rows)]))),
            shape=(n_rows, n_cand + n_rows))
        count = csr_matrix(np.concatenate([np.ones(n_cand), np.zeros(n_rows)])[None])
        objective = -np.concatenate([np.zeros(n_cand), self.weights.astype(float)])
        res = milp(objective, integrality=np.concatenate([np.ones(n_cand), np.zeros(n_rows)]),
                   constraints=[LinearConstraint(link, -np.inf, 0.0),
                                LinearConstraint(count, k, k)],
                   bounds=Bounds(np.zeros(n_cand + n_rows), np.ones(n_cand + n_rows)),
                   options={"time_limit": float(left), "disp": False, "mip_rel_gap": 0.0})
        if res.x is not None:
            chosen = np.flatnonzero(res.x[:n_cand] > 0.5)
            covered = self.cover[chosen].any(axis=0)  # recount: never trust the solver's sum
            if int(self.weights[covered].sum()) >= self.need:
                return [int(self.candidates[i]) for i in chosen], True
        bound = getattr(res, "mip_dual_bound", None)
        # proof only from the proven bound itself (a relative gap could hide a short plan)
        proven = bound is not None and np.isfinite(bound) and -bound < self.need - 1e-6
        return None, bool(proven)


def _undominated(masks: np.ndarray) -> np.ndarray:
    """Candidates whose seen set is not inside another's (of equal sets, the first stays)."""
    packed = np.packbits(masks, axis=1)
    counts = masks.sum(axis=1)
    keep = counts > 0
    order = np.argsort(-counts, kind="stable")
    kept: list[int] = []
    for j in order:
        if not keep[j]:
            continue
        if kept:
            others = packed[kept]
            inside = np.all((packed[j] & ~others) == 0, axis=1)
            if inside.any():
                keep[j] = False
                continue
        kept.append(int(j))
    return keep
