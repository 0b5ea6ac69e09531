"""Planning under a robot cell: every proposal feasible, candidates restricted, cycle time.

The planners propose camera views in the object frame as if the camera flew free. In a cell
(``core.cell``) only the views an arm (and turntable) reaches without collision can be
taken, so:

- :class:`CellPolicy` wraps any registered policy. A policy with a candidate set of its own
  (greedy) is restricted to the feasible candidates, so its choice is its best feasible one;
  any other proposal that is not feasible is replaced by the nearest feasible view
  (:class:`ViewSearch`: the proposal turned about the object centre and moved along its
  ray, nearest first, the first feasible one wins). Several views at once (SL: one per RoI)
  are visited in the order with the least motion time in joint space.
- :class:`FeasibleCandidates` is the feasible mask over a visibility cache's candidates,
  computed once per (cell, object, candidate set) and kept beside the cache on disk, so
  greedy, the set-cover optimum and :func:`reachable_coverage` see the same feasible views.
- :func:`cell_scanner` is the scanner of an object in the cell: the cell's turntable in its
  scene hides what it covers (``Cell.occluders``), and the visibility caches under the cell
  are built among the same occluders (``visibility.build_cache(occluders=...)``).
- :func:`cycle_time` is the cycle-time model: motion time of every move (``core.motion``:
  collision-checked path, trapezoidal timing) plus the cell's capture time per view, and the
  joint-space path length.

ROS-free; Pinocchio is only imported by ``core.cell`` when a cell is loaded.
"""
from __future__ import annotations

import hashlib
import math
import os
import uuid
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterator, Sequence

import numpy as np

from .policies import PlanningRequest, Policy
from .poses import CameraPose
from .trajectory import order_by_cost, order_views

if TYPE_CHECKING:
    import trimesh

    from .cell import Cell, Feasibility
    from .scanner import Scanner
    from .sensor import SensorModel
    from .visibility import VisibilityCache

#: Bumped when what makes a view feasible changes (IK, collision rules): masks on disk that
#: were computed before are then recomputed. 2: the search from home alone, no camera below
#: the table top; keyed by the cell's content and the candidate views.
MASK_FORMAT = 2
#: How often a policy is asked again when no feasible view lies near its proposal.
REPLANS = 3


#: The collision body name of the object in a cell (``Cell.with_object``).
OBJECT_BODY = "object"


class NoFeasibleView(RuntimeError):
    """Neither a proposal nor any view the search tried near it can be reached."""


@dataclass(frozen=True)
class Realised:
    """A view as the cell takes it.

    :param requested: the policy's proposal.
    :param camera: the camera pose reached (object frame, roll chosen by the IK): what the
        scanner captures at and what the planner answers with.
    :param config: the joint configuration (arm joints, then the turntable).
    :param distance: how far the search moved from the proposal (0: feasible as proposed);
        rotation about the object centre [rad] plus ViewSearch.radius_weight * |Δr|.
    :param checks: feasibility checks spent on it.
    :param reason: why the proposal itself was not feasible ("" if it was).
    """

    requested: CameraPose
    camera: CameraPose
    config: np.ndarray
    distance: float = 0.0
    checks: int = 1
    reason: str = ""

    @property
    def replaced(self) -> bool:
        return self.distance > 0.0


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: rotation by ``angle`` about the unit ``axis``."""
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


@dataclass(frozen=True)
class ViewSearch:
    """Where the nearest feasible view of an infeasible proposal is looked for.

    Candidates are the proposal turned about the object centre by ``step_deg``, 2
    ``step_deg``, ... up to ``max_deg`` (in every direction, the one that raises the camera
    first) and moved along its ray by ``radius_steps``; each keeps the proposal's aim
    relative to the object. They are tried nearest first, distance = turn [rad] +
    ``radius_weight`` * |Δr| [m]; the first feasible one wins, after ``max_checks``
    infeasible ones the search gives up. Candidates below the table top (cell z < 0) are
    skipped unchecked, and with a turntable that turns fully so is the turn of an already
    failed candidate about the turntable axis (the turntable makes them the same view for
    the arm, up to its angle grid) when it failed for a reason the turn does not change
    (reach, limits, table, turntable, the arm itself; not the object or a path).
    """

    step_deg: float = 10.0
    max_deg: float = 120.0
    radius_steps: tuple[float, ...] = (0.0, -0.05, 0.05, -0.1, 0.1)
    radius_weight: float = 3.0
    max_checks: int = 200

    def __post_init__(self) -> None:
        if not (0.0 < self.step_deg <= self.max_deg <= 180.0):
            raise ValueError(f"need 0 < step_deg <= max_deg <= 180, got {self.step_deg}, "
                             f"{self.max_deg}")
        if self.max_checks < 1 or self.radius_weight < 0:
            raise ValueError("max_checks must be >= 1 and radius_weight >= 0")

    def neighbours(self, view: CameraPose, centre: np.ndarray,
                   radius_range: tuple[float, float] = (0.0, math.inf)
                   ) -> Iterator[tuple[float, CameraPose]]:
        """(distance, candidate) nearest first; the proposal itself is not among them."""
        centre = np.asarray(centre, dtype=np.float64)
        offset = view.position - centre
        r = float(np.linalg.norm(offset))
        d = offset / r if r > 1e-9 else -view.optical_axis
        up = np.array([0.0, 0.0, 1.0]) - d[2] * d   # turning towards it raises the camera
        if np.linalg.norm(up) < 1e-6:
            up = np.array([1.0, 0.0, 0.0]) - d[0] * d
        e1 = up / np.linalg.norm(up)
        e2 = np.cross(d, e1)
        step = math.radians(self.step_deg)
        rings = [k * step for k in range(int(math.floor(self.max_deg / self.step_deg + 1e-9))
                                         + 1)]
        tiers = sorted(((delta + self.radius_weight * abs(dr), delta, dr)
                        for delta in rings for dr in self.radius_steps),
                       key=lambda t: t[0])
        low, high = radius_range
        for distance, delta, dr in tiers:
            if distance == 0.0 or not low <= r + dr <= high or r + dr <= 1e-6:
                continue
            count = 1 if delta == 0.0 else max(4, math.ceil(2 * math.pi * math.sin(delta) / step))
            # towards "up" first, then alternately either side of it
            for j in sorted(range(count), key=lambda j: (min(j, count - j), j)):
                psi = 2 * math.pi * j / count
                axis = np.cross(d, math.cos(psi) * e1 + math.sin(psi) * e2)
                turn = _rotation(axis / np.linalg.norm(axis), delta) if delta else np.eye(3)
                direction = turn @ d
                yield distance, CameraPose(centre + (r + dr) * direction, turn @ view.rotation)


def _turntable_axis(cell: Cell) -> np.ndarray | None:
    """Point (x, y) in the object frame that the turntable turns the object about, or None
    where the cell has no turntable that turns fully (no symmetry to exploit)."""
    if not cell.has_turntable or cell.upper[-1] - cell.lower[-1] < 2 * math.pi - 1e-3:
        return None
    moved = np.linalg.inv(cell.object_pose_cell(0.0)) @ cell.object_pose_cell(math.pi / 2)
    if not np.allclose(moved[:3, 2], [0.0, 0.0, 1.0], atol=1e-6):
        return None
    rot, shift = moved[:2, :2], moved[:2, 3]
    return np.linalg.solve(np.eye(2) - rot, shift)


def _symmetry_key(view: CameraPose, axis: np.ndarray) -> tuple[int, ...]:
    """What a view is for the arm when the turntable may turn it about ``axis``: height,
    distance from the axis and the optical axis in cylindrical coordinates, quantised."""
    q = view.position - np.array([axis[0], axis[1], 0.0])
    rho = float(np.hypot(q[0], q[1]))
    radial = np.array([q[0], q[1], 0.0]) / rho if rho > 1e-9 else np.array([1.0, 0.0, 0.0])
    tangential = np.cross([0.0, 0.0, 1.0], radial)
    a = view.optical_axis
    return (round(rho / 0.005), round(q[2] / 0.005), round(float(a @ radial) / 0.02),
            round(float(a @ tangential) / 0.02), round(float(a[2]) / 0.02))


def same_view(a: CameraPose, b: CameraPose) -> bool:
    """Within 1 cm and 5 degrees of optical axis: the same view for coverage."""
    return bool(np.linalg.norm(a.position - b.position) < 0.01
                and a.optical_axis @ b.optical_axis > math.cos(math.radians(5.0)))


class CellPlanner:
    """Realises views in one cell (with its object): feasibility from the current joint
    configuration, else the nearest feasible view; and the joint-space order of several."""

    def __init__(self, cell: Cell, search: ViewSearch | None = None) -> None:
        self.cell = cell
        self.search = search or ViewSearch()
        self.current = np.array(cell.home, dtype=np.float64)
        self._axis = _turntable_axis(cell)
        self._object_cell = cell.object_pose_cell(0.0)

    def _below_table(self, view: CameraPose) -> bool:
        """The camera below the table top (``Cell.table_top``, from the cell file): never
        reachable. The turntable turns about a vertical axis, so its angle does not change
        the height."""
        height = float((self._object_cell @ np.append(view.position, 1.0))[2])
        return height < self.cell.table_top

    def reset(self) -> None:
        """A new inspection: the robot starts at home."""
        self.current = np.array(self.cell.home, dtype=np.float64)

    def realise(self, view: CameraPose, current: np.ndarray | None = None,
                centre: np.ndarray | None = None,
                radius_range: tuple[float, float] = (0.0, math.inf),
                avoid: Sequence[CameraPose] = (),
                excluded: Sequence[CameraPose] = ()) -> Realised:
        """``view`` if the cell reaches it from ``current`` (default: the last realised
        configuration) by a collision-free path (``core.motion.plan_path``, as the robot
        will move), else the nearest such view that is not one of the views in ``avoid``
        (those taken already: two infeasible proposals must not both become the same view,
        which would gain nothing); a view in ``excluded`` (the robot refused it) is never
        answered, not even as proposed. Raises NoFeasibleView naming why the proposal is
        not feasible."""
        current = self.current if current is None else np.asarray(current, dtype=np.float64)
        centre = np.zeros(3) if centre is None else np.asarray(centre, dtype=np.float64)
        first, symmetric = self._reach(view, current, excluded)
        if first.ok:
            return Realised(view, first.camera, first.config)
        failed = set()
        if self._axis is not None and symmetric:
            failed.add(_symmetry_key(view, self._axis))
        checks = 1
        for distance, candidate in self.search.neighbours(view, centre, radius_range):
            key = _symmetry_key(candidate, self._axis) if self._axis is not None else None
            if ((key is not None and key in failed) or self._below_table(candidate)
                    or any(same_view(candidate, taken) for taken in avoid)):
                continue
            result, symmetric = self._reach(candidate, current, excluded)
            checks += 1
            if result.ok:
                return Realised(view, result.camera, result.config, distance, checks,
                                first.reason)
            if key is not None and symmetric:
                failed.add(key)
            if checks > self.search.max_checks:
                break
        raise NoFeasibleView(
            f"view at {np.round(view.position, 3).tolist()} is not feasible in cell "
            f"{self.cell.name} ({first.reason}) and none of the {checks - 1} views tried "
            f"within {self.search.max_deg:.0f} deg of it is")

    def _reach(self, view: CameraPose, current: np.ndarray,
               excluded: Sequence[CameraPose] = ()) -> tuple[Feasibility, bool]:
        """(feasibility of ``view`` from ``current`` with a collision-free path to it, whether a
        failure holds for the view turned about the turntable axis too). That holds for the
        reach, the limits and collisions with the table, the turntable or the arm itself;
        not for collisions with the object alone (it is not symmetric), a path, or a view
        the robot refused (``excluded``, which fails as such)."""
        from .cell import Feasibility
        from .motion import PathError, plan_path

        if any(same_view(view, refused) for refused in excluded):
            return Feasibility(False, None, None, "refused by the robot before", (), 0.0), False
        result = self.cell.feasible(view, current)
        if not result.ok:
            pairs = result.collisions  # one pair without the object fails at every turn
            return result, not pairs or any(OBJECT_BODY not in pair for pair in pairs)
        try:
            plan_path(self.cell, current, result.config)
        except PathError as exc:
            return replace(result, ok=False, reason=f"no collision-free path: {exc}"), False
        return result, False

    def advance(self, realised: Realised) -> None:
        """The robot took ``realised``: later views are reached from its configuration."""
        self.current = np.array(realised.config, dtype=np.float64)

    def order(self, views: list[Realised], start: np.ndarray | None = None) -> list[Realised]:
        """``views`` in the order with the least total motion time from ``start`` (default
        the current configuration); exact for a few views, never worse than the order of
        the shortest Cartesian camera path."""
        if len(views) < 2:
            return list(views)
        start = self.current if start is None else np.asarray(start, dtype=np.float64)
        configs = np.array([v.config for v in views])
        cost, start_cost = move_time_matrix(self.cell, configs, start)
        first = self.cell.camera_pose(start).position
        cartesian, _ = order_views(np.array([v.camera.position for v in views]), first)
        order, _ = order_by_cost(cost, start_cost, seeds=(cartesian,))
        return [views[i] for i in order]


def move_time_matrix(cell: Cell, configs: np.ndarray, start: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray | None]:
    """Motion time [s] between every two configurations (and from ``start``) as the robot
    would move: ``core.motion.motion_time``, the collision-checked path with its detours,
    timed; a move without a path costs infinity. The cost of the joint-space order."""
    from .motion import PathError, motion_time

    def seconds(a: np.ndarray, b: np.ndarray) -> float:
        try:
            return float(motion_time(cell, a, b))
        except PathError:
            return math.inf

    n = len(configs)
    cost = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            if i != j:
                cost[i, j] = seconds(configs[i], configs[j])
    start_cost = None if start is None else np.array([seconds(start, q) for q in configs])
    return cost, start_cost


class FeasibleCandidates:
    """Which candidates of an object's visibility caches one cell reaches.

    Computed once per (cell file, object mesh, candidate set) with ``Cell.feasible_mask``
    and kept in memory and on disk beside the visibility caches (``feasible_*.npy``), so
    greedy, the optimum and the reachable coverage read the same mask. Also answers for
    single views (greedy without a cache scans its own candidates).

    :param cell: the cell with the object's collision body (``Cell.with_object(mesh)``).
    :param mesh: that object mesh (its content is part of the mask's key).
    :param cache_dir: where the masks are kept (None: the visibility cache folder; "" or
        a cell without a file: memory only).
    """

    def __init__(self, cell: Cell, mesh: trimesh.Trimesh, cache_dir: str | Path | None = None,
                 progress: Callable[[int, int], None] | None = None) -> None:
        self.cell = cell
        self.progress = progress
        self._digest = cell_digest(cell, mesh)
        self._folder = self._mask_folder(cell, cache_dir)
        self._masks: dict[str, np.ndarray] = {}
        self._views: dict[bytes, bool] = {}

    @staticmethod
    def _mask_folder(cell: Cell, cache_dir: str | Path | None) -> Path | None:
        if cache_dir == "" or cell.path is None:
            return None
        from .visibility import default_cache_dir

        return Path(cache_dir) if cache_dir else default_cache_dir()

    def mask(self, cache: VisibilityCache) -> np.ndarray:
        """(N,) bool: which of ``cache``'s candidates are feasible. Keyed by the candidate
        views themselves, so the free-space cache and the cell's cache (among occluders) of
        one candidate set share one mask."""
        if cache.key in self._masks:
            return self._masks[cache.key]
        digest = hashlib.sha256(f"{MASK_FORMAT}:{self._digest}:".encode())
        digest.update(np.ascontiguousarray(cache.views, dtype=np.float64).tobytes())
        key = digest.hexdigest()
        path = self._folder / f"feasible_{key[:24]}.npy" if self._folder else None
        mask = _load_mask(path, len(cache))
        if mask is None:
            views = [cache.pose(i) for i in range(len(cache))]
            mask = np.zeros(len(views), dtype=bool)
            chunk = 64
            for k in range(0, len(views), chunk):
                mask[k:k + chunk] = self.cell.feasible_mask(views[k:k + chunk])
                if self.progress:
                    self.progress(min(k + chunk, len(views)), len(views))
            if path is not None:
                _save_mask(path, mask)
        self._masks[cache.key] = mask
        return mask

    def allows(self, view: CameraPose) -> bool:
        """Whether the cell reaches ``view`` (from home), remembered per view."""
        key = view.matrix().tobytes()
        if key not in self._views:
            self._views[key] = bool(self.cell.feasible(view).ok)
        return self._views[key]


class ExcludingCandidates:
    """Feasible candidates less the views the robot refused (``CellPolicy.exclude``): what a
    restricted policy (greedy) plans among, so a refused candidate is not its choice again.

    :param candidates: the cell's feasible candidates.
    :param excluded: the refused views (a list the policy keeps and empties per inspection).
    """

    def __init__(self, candidates: FeasibleCandidates, excluded: list[CameraPose]) -> None:
        self.candidates = candidates
        self.excluded = excluded

    @property
    def cell(self) -> Cell:
        return self.candidates.cell

    def mask(self, cache: VisibilityCache) -> np.ndarray:
        """(N,) bool: feasible and not refused."""
        mask = self.candidates.mask(cache)
        if not self.excluded:
            return mask
        mask = mask.copy()
        for i in np.flatnonzero(mask):
            if any(same_view(cache.pose(int(i)), v) for v in self.excluded):
                mask[i] = False
        return mask

    def allows(self, view: CameraPose) -> bool:
        return (not any(same_view(view, v) for v in self.excluded)
                and self.candidates.allows(view))


def cell_digest(cell: Cell, mesh: trimesh.Trimesh | None = None) -> str:
    """Content hash of what feasibility depends on: the cell (its file's text and the robot
    files it names, ``Cell.fingerprint``: the same on every machine) and the object mesh."""
    digest = hashlib.sha256(cell.fingerprint().encode())
    if mesh is not None:
        digest.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
        digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return digest.hexdigest()


def _load_mask(path: Path | None, length: int) -> np.ndarray | None:
    if path is None or not path.exists():
        return None
    try:
        mask = np.load(path, allow_pickle=False)
    except (OSError, ValueError):
        return None
    return mask if mask.dtype == bool and mask.shape == (length,) else None


def _save_mask(path: Path, mask: np.ndarray) -> None:
    """Atomically, as the visibility caches (a reader never sees half a file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp.npy")
    np.save(tmp, mask)
    os.replace(tmp, path)


def reachable_coverage(cache: VisibilityCache, mask: np.ndarray,
                       required: np.ndarray | None = None) -> float:
    """Best coverage [%] of the required points (default all) that the feasible candidates
    (``mask``) reach together: the most any plan reaches in this cell."""
    return cache.reachable_coverage(required, candidates=mask)


class CellPolicy(Policy):
    """Any policy under a robot cell: proposals made feasible, several ordered in joint space.

    :param inner: the policy as registered (free space).
    :param cell: the cell with the object's collision body.
    :param candidates: the feasible candidates (greedy plans among them only); None: every
        proposal goes through the nearest-feasible search.
    """

    def __init__(self, inner: Policy, cell: Cell, candidates: FeasibleCandidates | None = None,
                 search: ViewSearch | None = None) -> None:
        self.inner = inner
        self.name = inner.name
        self.planner = CellPlanner(cell, search)
        self.excluded: list[CameraPose] = []  # views the robot refused in this inspection
        self._candidates = None if candidates is None else ExcludingCandidates(candidates,
                                                                               self.excluded)
        self.restricted = candidates is not None and inner.restrict(self._candidates)
        self.taken: list[CameraPose] = []  # views planned in this inspection

    @property
    def cell(self) -> Cell:
        return self.planner.cell

    @property
    def label(self) -> str:
        return self.inner.label

    def reset(self) -> None:
        self.inner.reset()
        self.planner.reset()
        self.taken = []
        self.excluded.clear()  # the list ExcludingCandidates reads

    def exclude(self, view: CameraPose) -> None:
        """The robot refused ``view`` (no path from where it was, a goal that failed): it is
        never planned again in this inspection, neither by greedy (its candidate leaves the
        feasible mask) nor as any policy's realised view."""
        if not any(same_view(view, v) for v in self.excluded):
            self.excluded.append(view)

    def realise(self, view: CameraPose, request: PlanningRequest | None = None) -> Realised:
        """One view made feasible from the request's joints (else the last realised); a
        replacement is never a view planned already in this inspection, and no view is
        one the robot refused."""
        request = request or PlanningRequest(state=np.zeros((0, 4)))
        low, high = request.box.low[2], request.box.high[2]
        realised = self.planner.realise(view, request.joints, request.centre, (low, high),
                                        avoid=self.taken + self.excluded,
                                        excluded=self.excluded)
        self.taken.append(realised.camera)
        return realised

    def plan_realised(self, request: PlanningRequest) -> list[Realised]:
        """The inner policy's proposals, each feasible, in joint-space order; the last one's
        configuration is where the next plan starts unless the request says otherwise."""
        start = self.planner.current if request.joints is None else np.asarray(request.joints)
        views = [self._realise_or_next(p, _with_joints(request, start))
                 for p in self.inner.plan(request)]
        views = self.planner.order(views, start)
        if views:
            self.planner.advance(views[-1])
        return views

    def _realise_or_next(self, proposal: CameraPose, request: PlanningRequest) -> Realised:
        """``proposal`` made feasible; where no feasible view lies near it (a random view
        inside the object, an rl action into a cavity), the policy's next choice instead
        (it plans again: nbv takes its next slot, random draws again), REPLANS times."""
        for attempt in range(REPLANS + 1):
            try:
                return self.realise(proposal, request)
            except NoFeasibleView:
                again = self.inner.plan(request) if attempt < REPLANS else []
                if not again:
                    raise
                proposal = again[0]
        raise AssertionError("unreachable")

    def plan(self, request: PlanningRequest) -> list[CameraPose]:
        return [v.camera for v in self.plan_realised(request)]


def _with_joints(request: PlanningRequest, joints: np.ndarray) -> PlanningRequest:
    return replace(request, joints=np.asarray(joints, dtype=np.float64))


@dataclass(frozen=True)
class CycleTime:
    """Cycle time of an inspection in a cell: motion plus capture time per view. Motion
    counts from the start (home) to the last view; the way back is the next part's."""

    views: int
    motion_time: float          # s, sum of the moves (from the start through every view)
    capture_time: float         # s, the cell's capture time per view
    joint_path_length: float    # rad, summed over the joints of every planned path
    move_times: tuple[float, ...] = ()
    blocked: tuple[str, ...] = ()   # moves without a collision-free path (the reasons)

    @property
    def cycle_time(self) -> float:
        return self.motion_time + self.capture_time

    def to_dict(self) -> dict:
        return {"views": self.views, "motion_time_s": round(self.motion_time, 3),
                "capture_time_s": round(self.capture_time, 3),
                "cycle_time_s": round(self.cycle_time, 3),
                "joint_path_length_rad": round(self.joint_path_length, 4),
                "move_times_s": [round(t, 3) for t in self.move_times],
                "blocked_moves": list(self.blocked)}


def cycle_time(cell: Cell, configs: Sequence[np.ndarray], start: np.ndarray | None = None
               ) -> CycleTime:
    """The cycle-time model: from ``start`` (default home) through every view's joint
    configuration, each move a collision-checked path timed within the cell's velocity and
    acceleration limits, plus ``cell.capture_time`` per view. A move without a path is
    listed in ``blocked`` and its view dropped, as robot_node refuses that goal: no motion,
    no capture, the next move from where the arm still is. (``CellPolicy`` checks the path
    when it realises a view, so its plans have no blocked move.)"""
    from .motion import PathError, joint_path_length, plan_path, time_parameterize

    previous = np.array(cell.home if start is None else start, dtype=np.float64)
    moves, blocked, length = [], [], 0.0
    for config in configs:
        config = np.asarray(config, dtype=np.float64)
        try:
            waypoints = plan_path(cell, previous, config)
        except PathError as exc:
            blocked.append(str(exc))
            continue
        moves.append(float(time_parameterize(cell, waypoints).duration))
        length += float(joint_path_length(waypoints))
        previous = config
    return CycleTime(len(moves), float(sum(moves)), cell.capture_time * len(moves), length,
                     tuple(moves), tuple(blocked))


def views_cycle_time(cell: Cell, views: Sequence[CameraPose],
                     start: np.ndarray | None = None) -> CycleTime:
    """:func:`cycle_time` of views known only as camera poses (e.g. a graph inspection's
    summary): each reached from the previous one's configuration; raises NoFeasibleView
    for a view the cell does not reach."""
    previous = np.array(cell.home if start is None else start, dtype=np.float64)
    configs = []
    for view in views:
        result = cell.feasible(view, previous)
        if not result.ok:
            raise NoFeasibleView(f"view at {np.round(view.position, 3).tolist()} is not "
                                 f"feasible in cell {cell.name}: {result.reason}")
        configs.append(result.config)
        previous = result.config
    return cycle_time(cell, configs, start)


def cell_scanner(cell: Cell | None, mesh: trimesh.Trimesh, sensor: SensorModel | None = None,
                 seed: int | None = 0) -> Scanner:
    """The scanner of ``mesh`` on ``cell``'s turntable: ``core.scanner.Scanner`` with the
    cell's occluders (``Cell.occluders``) in its scene, so a view that looks through the
    plate sees nothing there; without a cell (None) the object alone. Every scanner that
    nodes and commands build for a cell or none is built here."""
    from .scanner import Scanner

    return Scanner(mesh, sensor, seed=seed,
                   occluders=None if cell is None else cell.occluders(mesh))


class CellObjects:
    """One cell and its copies with each object's collision body, feasible candidates and
    scanner among the cell's occluders, built once per object (evaluation runs many
    episodes on a few objects)."""

    def __init__(self, cell: Cell, cache_dir: str | None = None) -> None:
        self.cell = cell
        self.cache_dir = cache_dir
        self._cells: dict[str, Cell] = {}
        self._candidates: dict[str, FeasibleCandidates] = {}
        self._scanners: dict[tuple[str, SensorModel], Scanner] = {}

    def scanner(self, name: str, mesh: trimesh.Trimesh, sensor: SensorModel) -> Scanner:
        """The scanner of object ``name`` in this cell (:func:`cell_scanner`)."""
        key = (name, sensor)
        if key not in self._scanners:
            self._scanners[key] = cell_scanner(self.cell, mesh, sensor)
        return self._scanners[key]

    def for_mesh(self, name: str, mesh: trimesh.Trimesh) -> Cell:
        """The cell with ``mesh`` (object ``name``) as its object body."""
        if name not in self._cells:
            self._cells[name] = self.cell.with_object(mesh)
        return self._cells[name]

    def candidates(self, name: str, mesh: trimesh.Trimesh) -> FeasibleCandidates:
        """The feasible candidates of object ``name`` in this cell."""
        if name not in self._candidates:
            self._candidates[name] = FeasibleCandidates(self.for_mesh(name, mesh), mesh,
                                                        self.cache_dir)
        return self._candidates[name]


#: The name that picks the shipped cell wherever a cell file is asked for.
DEFAULT_CELL_CHOICE = "default"


def cell_file(choice: str | Path) -> Path:
    """The cell file a command line or parameter names: ``default`` is the shipped UR5 +
    turntable, anything else a cell YAML (made absolute, so every process reads the same
    file). Empty means free space where a cell is optional, so it names no file here."""
    if not str(choice).strip():
        raise ValueError("no cell named (empty): give a cell YAML or "
                         f"'{DEFAULT_CELL_CHOICE}'")
    if str(choice) == DEFAULT_CELL_CHOICE:
        from .cell import DEFAULT_CELL

        return Path(DEFAULT_CELL)
    return Path(choice).expanduser().resolve()


def load_cell(choice: str | Path) -> Cell:
    """The cell a command line or parameter names (:func:`cell_file`); raises ``CellError``
    naming why a file does not load."""
    from .cell import Cell

    return Cell.load(cell_file(choice))


def task_reachable_coverage(cell: Cell, mesh: trimesh.Trimesh, config,
                            required: np.ndarray | None = None,
                            points: np.ndarray | None = None,
                            cache_dir: str | Path | None = None) -> float | None:
    """Reachable coverage [%] under ``cell`` (with the object) of the task's visibility
    cache of ``mesh`` among the cell's occluders, when that cache was built (``viewplan
    cache build --cell`` or ``evaluate --optimum --cell`` build it); None if not, or if
    ``points`` (the ground truth ``required`` indexes) is another sampling than its.

    :param config: the ``TaskConfig`` (sensor, coverage, candidate set of the task).
    :param required: the points that count (default all; the RoIs in the RoI task).
    """
    from .visibility import CandidateSpec, VisibilityCache, cache_key, cache_path, \
        default_cache_dir

    occluders = cell.occluders(mesh)
    key = cache_key(mesh, config.sensor, config.coverage, 0,
                    CandidateSpec.for_task(config.task, config.max_radius), occluders)
    path = cache_path(Path(cache_dir) if cache_dir else default_cache_dir(), mesh,
                      config.sensor, key, occluders)
    if not path.exists():
        return None
    try:
        cache = VisibilityCache.load(path, key)
    except ValueError:
        return None
    if points is not None and not np.array_equal(points, cache.gt_points):
        return None
    mask = FeasibleCandidates(cell, mesh, cache_dir).mask(cache)
    return round(reachable_coverage(cache, mask, required), 3)
