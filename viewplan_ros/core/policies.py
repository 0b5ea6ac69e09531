"""Next-view policies on the core: the paper's random benchmark, a greedy simulation
reference, and a mesh-free heuristic. Learned policies (rl, sl) share the same interface.

A policy sees a :class:`PlanningRequest` only: the tracker's state and uncovered cloud,
never the tracker object, so the planner node can call it with what arrives on topics.
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

from .poses import (
    CameraPose, ParameterBox, angles_from_direction, fibonacci_sphere, spherical_box,
    spherical_pose,
)
from .encodings import NOT_REQUIRED, SEEN, UNSEEN
from .sensor import SensorModel

if TYPE_CHECKING:
    from .cell import Cell
    from .cell_planning import FeasibleCandidates
    from .scanner import Scanner


@dataclass
class PlanningRequest:
    """What a planner knows when asked for the next view."""

    state: np.ndarray
    uncovered: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    seen_threshold: float = 0.0015
    centre: np.ndarray = field(default_factory=lambda: np.zeros(3))
    views_taken: int = 0
    sensor: SensorModel = field(default_factory=SensorModel)
    box: ParameterBox = field(default_factory=spherical_box)
    rois: list[np.ndarray] = field(default_factory=list)
    start_position: np.ndarray | None = None
    joints: np.ndarray | None = None  # the robot's joint configuration, in a cell when known

    def __post_init__(self) -> None:
        """Refuse what no policy can plan from, by name (a NaN would surface as some
        policy's numpy warning or a NaN pose)."""
        state = np.asarray(self.state, dtype=np.float64)
        if state.ndim != 2:
            raise ValueError(f"planning state must be an (m, 3|4) array, got shape {state.shape}")
        if state.shape[1] == 4:  # V2 (another tracker's may send d as a score): a label
            odd = ~np.isin(state[:, 3], (NOT_REQUIRED, UNSEEN, SEEN))
            if odd.any():
                raise ValueError(f"planning state: {int(odd.sum())} of {len(odd)} points have "
                                 f"d = {state[odd, 3][0]!r}; V2 needs -1 (unseen), 0 (not "
                                 f"required) or 1 (seen)")
        bad = ~np.all(np.isfinite(state), axis=1)
        if bad.any():
            raise ValueError(f"planning state has {int(bad.sum())} of {len(state)} rows with "
                             f"NaN or inf values (e.g. {state[bad][0].tolist()})")
        for name in ("centre", "start_position"):
            value = getattr(self, name)
            if value is not None and not np.all(np.isfinite(np.asarray(value, dtype=float))):
                raise ValueError(f"planning request {name} must be finite, got {value}")


class Policy(ABC):
    """Proposes the next camera pose(s); several where a policy plans a sequence."""

    name = "policy"

    @property
    def label(self) -> str:
        """Name in reports (a learned policy adds how it acts, e.g. ``rl-critic``)."""
        return self.name

    def reset(self) -> None:
        """A new inspection starts: forget what was planned in the last one."""

    @abstractmethod
    def plan(self, request: PlanningRequest) -> list[CameraPose]:
        """Return at least one pose in the world frame."""

    def restrict(self, candidates: FeasibleCandidates) -> bool:
        """Plan only among the views ``candidates`` allows (a robot cell's feasible views),
        so the choice is the policy's best feasible one. False where the policy has no
        candidate set of its own: the cell wrapper then moves its proposals instead."""
        return False


class RandomPolicy(Policy):
    """Uniform actions in [-1, 1]^3 mapped onto the view box: the paper's random agent."""

    name = "random"

    def __init__(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def plan(self, request: PlanningRequest) -> list[CameraPose]:
        phi, theta, r = request.box.to_params(self.rng.uniform(-1.0, 1.0, size=3))
        return [spherical_pose(phi, theta, r, request.centre)]


def candidate_views(
    sensor: SensorModel, box: ParameterBox, directions: int = 64
) -> list[tuple[float, float, float]]:
    """Even directions at two radii inside the working range (and the box)."""
    radii = [0.5 * (sensor.near + sensor.far), sensor.far - 0.05 * (sensor.far - sensor.near)]
    views = []
    for direction in fibonacci_sphere(directions):
        phi, theta = angles_from_direction(direction)
        for r in radii:
            views.append((phi, theta, float(np.clip(r, box.low[2], box.high[2]))))
    return views


class GreedyPolicy(Policy):
    """Simulation reference: takes the candidate view with the largest gain.

    Knows the mesh (through its scanner), so it is an upper reference, not a deployable
    policy. With a visibility cache of this mesh and sensor whose ground truth is the
    tracker's (``cache_dir``; see core.visibility), a decision is a popcount over the cached
    full-resolution seen masks: the same choice as scanning every cached candidate, and over
    50x faster. Without one, candidates are scanned at reduced resolution, the seen
    threshold widened to that resolution's pixel footprint so gains rank as they would at
    full resolution.
    """

    name = "greedy"

    def __init__(self, scanner: Scanner, directions: int = 64, resolution_factor: float = 0.25,
                 cache_dir: str | None = None, use_cache: bool = True) -> None:
        self.scanner = scanner
        self.directions = directions
        self.resolution_factor = resolution_factor
        self.cache_dir = cache_dir
        self.use_cache = use_cache
        self.cache = None  # the VisibilityCache in use, once one fits the tracker's truth
        self._caches: list | None = None
        self.candidates: FeasibleCandidates | None = None  # a cell's feasible views only

    def restrict(self, candidates: FeasibleCandidates) -> bool:
        self.candidates = candidates
        return True

    def _cache_for(self, request: PlanningRequest):
        """A cache whose ground truth holds the uncovered points, and their indices."""
        if not self.use_cache:
            return None, None
        if self._caches is None:
            from .visibility import find_caches

            self._caches = find_caches(self.scanner.mesh, self.scanner.sensor, self.cache_dir,
                                       occluders=self.scanner.occluders)
        for cache in ([self.cache] if self.cache is not None else []) + self._caches:
            if abs(cache.seen_threshold - request.seen_threshold) > 1e-9:
                continue
            index = cache.indices_of(request.uncovered)
            if index is not None:
                self.cache = cache
                return cache, index
        return None, None

    def plan(self, request: PlanningRequest) -> list[CameraPose]:
        if len(request.uncovered) == 0:
            raise ValueError("greedy policy needs the uncovered cloud; it is empty")
        cache, index = self._cache_for(request)
        if cache is not None:
            wanted = np.zeros(cache.num_points, dtype=bool)
            wanted[index] = True
            gains = cache.gains(wanted)
            if self.candidates is not None:
                allowed = self.candidates.mask(cache)
                if not allowed.any():
                    raise ValueError("greedy policy: no candidate view is feasible in the cell")
                gains = np.where(allowed, gains, -1)
            return [cache.pose(int(np.argmax(gains)))]
        return [self._scan_choice(request)]

    def _scan_choice(self, request: PlanningRequest) -> CameraPose:
        from .coverage import seen_mask

        sensor = request.sensor.scaled(self.resolution_factor)
        footprint = sensor.far * math.radians(sensor.fov_x_deg) / sensor.width
        threshold = max(request.seen_threshold, 0.75 * footprint)
        best_gain, best_pose = -1, None
        for phi, theta, r in candidate_views(sensor, request.box, self.directions):
            pose = spherical_pose(phi, theta, r, request.centre)
            if self.candidates is not None and not self.candidates.allows(pose):
                continue
            scan = self.scanner.scan(pose, sensor, images=False).points
            gain = int(np.count_nonzero(seen_mask(scan, request.uncovered, threshold)))
            if gain > best_gain:
                best_gain, best_pose = gain, pose
        if best_pose is None:
            raise ValueError("greedy policy: no candidate view is feasible in the cell")
        return best_pose


def scan_gains(scanner: Scanner, poses: list[CameraPose], wanted: np.ndarray,
               threshold: float) -> np.ndarray:
    """Gain of every pose by scanning it at full resolution (the cache's reference)."""
    from .coverage import seen_mask

    return np.array([np.count_nonzero(seen_mask(scanner.scan(p, images=False).points, wanted,
                                                threshold)) for p in poses], dtype=np.int64)


class HeuristicPolicy(Policy):
    """Mesh-free: faces the densest cone of unseen state points (V2 d = -1).

    Looks from the direction whose 35-degree cone around the centre holds the most unseen
    points, at a radius that puts the nearest surface in that direction just beyond the
    near bound. Directions near views it already proposed in this inspection (since the
    last :meth:`reset`) count less, so points hidden from one side (occluded) do not trap
    it in one view. Needs only the tracker's V2 state, so it runs on a real cell too.
    """

    name = "heuristic"

    def __init__(self, directions: int = 128, cone_deg: float = 35.0,
                 revisit_weight: float = 0.3) -> None:
        self.directions = fibonacci_sphere(directions)
        self.cos_cone = math.cos(math.radians(cone_deg))
        self.revisit_weight = revisit_weight
        self._tried: list[np.ndarray] = []

    def reset(self) -> None:
        self._tried = []

    def plan(self, request: PlanningRequest) -> list[CameraPose]:
        state = np.asarray(request.state)
        if state.ndim != 2 or state.shape[1] < 4:
            raise ValueError("heuristic policy needs the V2 state (x, y, z, d); got V1 or none")
        rel = state[:, :3] - request.centre
        unit = rel / np.maximum(np.linalg.norm(rel, axis=1, keepdims=True), 1e-9)
        unseen = state[:, 3] < -0.5
        if not np.any(unseen):
            unseen = np.ones(len(state), dtype=bool)
        scores = ((unit[unseen] @ self.directions.T) > self.cos_cone).sum(axis=0).astype(float)
        for tried in self._tried:
            scores[self.directions @ tried > self.cos_cone] *= self.revisit_weight
        direction = self.directions[int(np.argmax(scores))]
        self._tried.append(direction)
        height = float(np.max(rel @ direction)) if len(rel) else 0.0
        sensor = request.sensor
        r = height + sensor.near + 0.45 * (sensor.far - sensor.near)
        r = float(np.clip(r, request.box.low[2], request.box.high[2]))
        phi, theta = angles_from_direction(direction)
        return [spherical_pose(phi, theta, r, request.centre)]


#: How the learned (rl) policy turns a state into an action; see learning.policy_io.RLPolicy.
RL_ACTION_MODES = ("mean", "sample", "critic")
#: The rl stall rule (learning.policy_io.RLPolicy; chosen on validation objects, README): a
#: view that turned fewer than this share of the required state points seen stalled, and no
#: later view of the inspection looks from within this cone of its direction (0: no rule).
RL_STALL_GAIN = 0.01
RL_STALL_CONE_DEG = 75.0
RL_STALL = (RL_STALL_CONE_DEG, RL_STALL_GAIN)  # (cone, gain), as options take them
#: Actor draws that rl's critic serving ranks beside the mean, where neither the caller nor
#: the checkpoint's ``policy.yaml`` (``critic_draws``, chosen on validation) says otherwise;
#: and the most a caller or a checkpoint may ask for (one critic batch each plan).
CRITIC_DRAWS = 16
MAX_CRITIC_DRAWS = 1024
#: What the sl policy takes of its regressed pose; see learning.sl_policy.
SL_MODES = ("regress", "aim", "search")
DEFAULT_SL_MODE = "search"


@dataclass(frozen=True)
class PolicyOptions:
    """Everything a policy factory may need; each entry uses only what it declares.

    :param task: ``coverage`` or ``roi``: picks the shipped checkpoint of learned policies.
    :param scanner: a simulated scanner over the object (entries with ``needs_scanner``).
    :param cache_dir: where visibility caches are looked up (greedy; None: the default).
    :param checkpoint: weights to serve (empty/None: the shipped one for the task).
    :param action_mode: rl only: ``mean``, ``sample``, ``critic`` or None (as shipped).
    :param sl_mode: sl only: ``regress``, ``aim``, ``search`` or None (search).
    :param rl_stall: rl only: the stall rule's (cone in degrees, gain share); 0 degrees: off.
    :param critic_draws: rl, critic serving only: actor draws the critics rank (0: as the
        checkpoint's policy.yaml says, else 16).
    :param cell: a robot cell with the object's collision body (``Cell.with_object``): the
        policy is wrapped so every proposal is feasible there (core.cell_planning).
    :param feasible: that cell's feasible candidates: greedy plans among them only.
    """

    task: str = "coverage"
    seed: int = 0
    scanner: Scanner | None = None
    cache_dir: str | None = None
    checkpoint: str | None = None
    action_mode: str | None = None
    sl_mode: str | None = None
    rl_stall: tuple[float, float] = RL_STALL
    critic_draws: int = 0
    target_coverage: float = 90.0
    cell: Cell | None = None
    feasible: FeasibleCandidates | None = None


@dataclass(frozen=True)
class PolicyEntry:
    """One registered policy: how to build it and what it needs."""

    factory: Callable[[PolicyOptions], Policy]
    description: str
    needs_scanner: bool = False
    needs_checkpoint: bool = False
    tasks: tuple[str, ...] = ("coverage", "roi")
    #: plans on the object's visibility cache where one fits (else a coarser scan):
    #: evaluation builds the cache first, so a reference is the same whatever was cached
    plans_on_cache: bool = False
    #: the serving choices of :data:`SERVING_OPTIONS` it reads; a choice given for
    #: policies none of which reads it is refused, not ignored
    serving: tuple[str, ...] = ()


def _rl(options: PolicyOptions) -> Policy:
    from ..learning.policy_io import DEFAULT_CHECKPOINTS, RLPolicy  # torch: only when asked

    return RLPolicy(options.checkpoint or DEFAULT_CHECKPOINTS[options.task], seed=options.seed,
                    mode=options.action_mode, stall_cone_deg=options.rl_stall[0],
                    stall_gain=options.rl_stall[1], candidates=options.critic_draws,
                    task=options.task)


def _sl(options: PolicyOptions) -> Policy:
    from ..learning.sl_policy import DEFAULT_SL_CHECKPOINT, SLPolicy

    return SLPolicy(options.checkpoint or DEFAULT_SL_CHECKPOINT, options.target_coverage,
                    mode=options.sl_mode)


def _nbv(options: PolicyOptions) -> Policy:
    from ..learning.nbv import (  # torch: only when asked
        DEFAULT_NBV_CHECKPOINT, DEFAULT_NBV_ROI_CHECKPOINT, NBVPolicy,
    )

    shipped = DEFAULT_NBV_ROI_CHECKPOINT if options.task == "roi" else DEFAULT_NBV_CHECKPOINT
    return NBVPolicy(options.checkpoint or shipped)


def _greedy(options: PolicyOptions) -> Policy:
    if options.scanner is None:
        raise ValueError("greedy policy needs a scanner over the object's mesh")
    return GreedyPolicy(options.scanner, cache_dir=options.cache_dir)


#: The one list of policies: planner node, ``viewplan inspect`` and ``viewplan evaluate``
#: all build through it. Adding a policy = one Policy class + one entry here.
POLICIES: dict[str, PolicyEntry] = {
    "rl": PolicyEntry(_rl, "shipped SAC policy (or --checkpoint)", needs_checkpoint=True,
                      serving=("action_mode", "critic_draws", "rl_stall")),
    "sl": PolicyEntry(_sl, "supervised pose regression, one view per RoI",
                      needs_checkpoint=True, tasks=("roi",), serving=("sl_mode",)),
    "heuristic": PolicyEntry(lambda o: HeuristicPolicy(), "mesh-free: faces the unseen points"),
    "nbv": PolicyEntry(_nbv, "view-gain network over candidate views (DAgger on the cache "
                       "oracle)", needs_checkpoint=True),
    "greedy": PolicyEntry(_greedy, "simulation reference: knows the mesh", needs_scanner=True,
                          plans_on_cache=True),
    "random": PolicyEntry(lambda o: RandomPolicy(o.seed), "uniform actions (paper benchmark)"),
}
POLICY_NAMES = tuple(POLICIES)
#: What plans when nobody chose a policy (the planner node, its parameter files,
#: ``viewplan inspect``): the view-gain policy, the best of the shipped planners on every
#: family measured (README, limits tables). A test checks the files say the same.
DEFAULT_POLICY = "nbv"


#: The PolicyOptions fields that choose how a policy serves (entries list those they read).
SERVING_OPTIONS = ("action_mode", "critic_draws", "rl_stall", "sl_mode")


def serving_readers(option: str) -> tuple[str, ...]:
    """The policies that read the serving choice ``option``."""
    return tuple(name for name, entry in POLICIES.items() if option in entry.serving)


def policy_entry(name: str) -> PolicyEntry:
    """The registry entry of ``name``; a clear error that lists the known names."""
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; choose one of {POLICY_NAMES}")
    return POLICIES[name]


def check_policy_task(name: str, task: str) -> None:
    """ValueError unless policy ``name`` plans ``task``."""
    tasks = policy_entry(name).tasks
    if task not in tasks:
        raise ValueError(f"policy {name!r} plans only the {' / '.join(tasks)} task, "
                         f"not {task!r}")


def make_policy(name: str, options: PolicyOptions | None = None) -> Policy:
    """Build a registered policy by name (the only way callers build one); with
    ``options.cell`` wrapped so that it plans feasible views of that cell."""
    options = options or PolicyOptions()
    policy = policy_entry(name).factory(options)
    if options.cell is None:
        return policy
    from .cell_planning import CellPolicy

    return CellPolicy(policy, options.cell, options.feasible)
