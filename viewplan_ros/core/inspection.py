"""One inspection episode as pure logic: object, ground truth, RoIs, coverage, state, reward.

The gymnasium environments, the tracker node and ``viewplan inspect`` all drive this one
class, so the figures they report are computed in one place.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from .coverage import CoverageConfig, CoverageTracker, CoverageUpdate, GroundTruth
from .encodings import encode_v1, encode_v2, exact_count_indices, state_indices
from .poses import INITIAL_VIEW, CameraPose, ParameterBox, spherical_box, spherical_pose
from .reward import RewardConfig
from .rois import grow_rois
from .sensor import ROI_RANGE, SensorModel

if TYPE_CHECKING:  # trimesh costs 0.7 s to import: nodes that only plan never pay for it
    import trimesh

TASKS = ("coverage", "roi")
#: Seeds every entry point takes (ROS parameters, command line): numpy and gymnasium refuse
#: negative ones; int32 for other tools.
SEED_RANGE = (0, 2**31 - 1)
#: Seeds of single generated objects: a set's per-object seeds are uint32
#: (``motors.files.motor_seed``), which ``--motor-seed`` must take as its manifest says them.
OBJECT_SEED_RANGE = (0, 2**32 - 1)
STATES = ("v1", "v2")
# The tasks' constants, here and nowhere else (the sensor's RoI range is sensor.ROI_RANGE,
# the RoI view budget reward.roi_view_budget).
#: RoI task ground truth: 1024 points, so a 150-point RoI is about 15 % of the surface
#: (the paper's 14.6 %); RoI sizes are counted in ground-truth points.
ROI_GT_POINTS = 1024
#: Largest view radius R around the object centre [m]: overall inspection, RoI inspection.
COVERAGE_MAX_RADIUS = 1.0
ROI_MAX_RADIUS = 0.5
#: m of the V2 state every policy is sent: the tracker node's (graph YAML ``state_points``),
#: and so the default of ``viewplan evaluate|limits``, which measure what the nodes serve.
STATE_POINTS = 2048


@dataclass(frozen=True)
class TaskConfig:
    """What is inspected and how the policy sees it (paper defaults)."""

    task: str = "coverage"
    state: str = "v2"
    state_points: int = STATE_POINTS
    num_rois: int = 1
    roi_points: int = 150
    max_radius: float = COVERAGE_MAX_RADIUS
    initial_view: tuple[float, float, float] | None = INITIAL_VIEW
    sensor: SensorModel = field(default_factory=SensorModel)
    coverage: CoverageConfig = field(default_factory=CoverageConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ValueError(f"unknown task {self.task!r}; choose one of {TASKS}")
        if self.state not in STATES:
            raise ValueError(f"unknown state encoding {self.state!r}; choose one of {STATES}")
        if self.state_points < 1:
            raise ValueError(f"state_points must be >= 1, got {self.state_points}")
        if self.task == "roi" and (self.num_rois < 1 or self.roi_points < 1):
            raise ValueError("the RoI task needs num_rois >= 1 and roi_points >= 1")

    @classmethod
    def roi_task(cls, num_rois: int = 1, roi_points: int = 150, **kwargs) -> "TaskConfig":
        """RoI defaults: working range ROI_RANGE (unless a sensor is given), R =
        ROI_MAX_RADIUS, RoI reward and budget, ground truth of ROI_GT_POINTS.

        No fixed initial acquisition: from r = 0.47 m nothing lies in the 0.15-0.30 m range,
        and the RoIs come from an overall inspection already made, so every view is planned.
        """
        sensor = kwargs.pop("sensor", None) or SensorModel().with_range(*ROI_RANGE)
        kwargs.setdefault("initial_view", None)
        kwargs.setdefault("coverage", CoverageConfig(gt_points=ROI_GT_POINTS))
        return cls(
            task="roi",
            num_rois=num_rois,
            roi_points=roi_points,
            max_radius=ROI_MAX_RADIUS,
            sensor=sensor,
            reward=RewardConfig.roi(num_rois),
            **kwargs,
        )

    @classmethod
    def from_flat(cls, task: str = "coverage", state: str = "v2", state_points: int = STATE_POINTS,
                  gt_points: int = 0, n_rois: int = 1, roi_points: int = 150,
                  max_views: int | None = None, target_coverage: float | None = None,
                  sensor: SensorModel | None = None, **kwargs) -> "TaskConfig":
        """The task from the flat values that node parameters, command lines and training
        configs hold; 0 or None means the task's default (ground truth, budget, target,
        sensor range). The one constructor all of them call, so they cannot disagree."""
        if task not in TASKS:
            raise ValueError(f"unknown task {task!r}; choose one of {TASKS}")
        if gt_points:
            kwargs["coverage"] = CoverageConfig(gt_points=int(gt_points))
        if sensor is not None:
            kwargs["sensor"] = sensor
        common = dict(state=state, state_points=int(state_points), **kwargs)
        if task == "roi":
            config = cls.roi_task(int(n_rois), int(roi_points), **common)
        else:
            config = cls(task=task, **common)
        if max_views is not None and max_views != 0:
            config = config.with_budget(int(max_views))
        if target_coverage is not None:
            config = config.with_target(float(target_coverage))
        return config

    @property
    def action_box(self) -> ParameterBox:
        return spherical_box(self.max_radius)

    def with_budget(self, max_views: int) -> "TaskConfig":
        """The same task with another view budget (>= 1, checked by RewardConfig)."""
        return replace(self, reward=replace(self.reward, max_views=max_views))

    def with_target(self, target_coverage: float) -> "TaskConfig":
        return replace(self, reward=replace(self.reward, target_coverage=target_coverage))


@dataclass(frozen=True)
class StepResult:
    update: CoverageUpdate
    reward: float
    terminated: bool
    truncated: bool


class InspectionEpisode:
    """Bookkeeping of SPEC §3 for one object: P_GT, poses, Ψ per view, RoIs, V1/V2 state."""

    def __init__(
        self,
        ground_truth: GroundTruth,
        config: TaskConfig | None = None,
        rois: list[np.ndarray] | None = None,
    ) -> None:
        self.config = config or TaskConfig()
        self.ground_truth = ground_truth
        self.tracker = CoverageTracker(ground_truth, voxel_size=self.config.coverage.voxel_size)
        self._given_rois = rois
        self.reset(seed=0)

    @property
    def rois_given(self) -> bool:
        """True when the RoIs came from outside (a detector), not grown per episode: a reset
        keeps them."""
        return self._given_rois is not None

    @classmethod
    def from_mesh(
        cls, mesh: trimesh.Trimesh, config: TaskConfig | None = None, seed: int = 0
    ) -> "InspectionEpisode":
        config = config or TaskConfig()
        return cls(GroundTruth.from_mesh(mesh, config.coverage, seed=seed), config)

    @property
    def centre(self) -> np.ndarray:
        """Views are planned around the origin: objects are loaded centred there."""
        return np.zeros(3)

    def reset(self, seed: int | None = None, rois: list[np.ndarray] | None = None) -> None:
        """New episode: fresh coverage, new RoIs (task roi) and a new state subset."""
        self.rng = np.random.default_rng(seed)
        if rois is not None:
            self._given_rois = rois
        n = len(self.ground_truth)
        if self.config.task == "roi":
            self.rois = self._given_rois or grow_rois(
                self.ground_truth.points, self.config.num_rois, self.config.roi_points, self.rng
            )
            required = np.zeros(n, dtype=bool)
            for roi in self.rois:
                required[roi] = True
        else:
            self.rois = []
            required = None
        self.tracker.set_required(required)
        self.tracker.reset()
        self.state_index = state_indices(n, self.config.state_points, self.rng, required)
        self.poses: list[CameraPose | None] = []
        self.coverages: list[float] = []
        self.rewards: list[float] = []

    @property
    def views(self) -> int:
        return len(self.poses)

    @property
    def coverage(self) -> float:
        return self.tracker.coverage

    def initial_pose(self) -> CameraPose | None:
        """The fixed first view, or None where the task has none (RoI inspection)."""
        if self.config.initial_view is None:
            return None
        return spherical_pose(*self.config.initial_view, centre=self.centre)

    def record(self, pose: CameraPose | None, points: np.ndarray) -> StepResult:
        """Book one acquisition taken from ``pose`` (None: unknown, e.g. a world-frame cloud
        from a driver that reports no pose); returns ΔΨ, reward and end flags."""
        update = self.tracker.update(points)
        reward = self.config.reward.reward(update.gain, update.coverage)
        self.poses.append(pose)
        self.coverages.append(update.coverage)
        self.rewards.append(reward)
        terminated = self.config.reward.target_reached(update.coverage)
        truncated = not terminated and self.config.reward.budget_spent(self.views)
        return StepResult(update, reward, terminated, truncated)

    @property
    def done(self) -> bool:
        return self.config.reward.target_reached(self.coverage) or self.config.reward.budget_spent(
            self.views
        )

    def observation(self) -> np.ndarray:
        """The policy's state (V1: m x 3, V2: m x 4), float32."""
        if self.config.state == "v1":
            return encode_v1(self.tracker.covered_cloud, self.config.state_points, self.rng)
        return encode_v2(
            self.ground_truth.points, self.tracker.required, self.tracker.seen, self.state_index
        )

    def v2_state(self) -> np.ndarray:
        """V2 whatever the configured state: mesh-free planners read unseen points from it."""
        return encode_v2(
            self.ground_truth.points, self.tracker.required, self.tracker.seen, self.state_index
        )

    def uncovered_required(self) -> np.ndarray:
        return self.ground_truth.points[self.tracker.required & ~self.tracker.seen]


def subsample(points: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """At most ``count`` rows of ``points`` (for publishing or planning)."""
    if len(points) <= count:
        return points
    return points[exact_count_indices(len(points), count, rng)]
