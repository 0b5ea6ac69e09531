"""gymnasium environments for the overall and the RoI inspection (SPEC §4), on the core.

Observation: the policy state (V1 m x 3 or V2 m x 4, float32). Action: (φ, θ, r) in
[-1, 1]^3, mapped linearly onto the task's view box; the camera looks at the centre. Each
episode draws an object from the set, takes the fixed initial acquisition (it counts toward
the budget) and ends at Ψ* (terminated) or when the budget is spent (truncated).

Under a robot cell (``cell=``) the views are taken as the cell reaches them, from the joint
configuration of the view before, the fixed initial one included, and scanned among the
cell's occluders (the turntable hides what it covers, ``cell_planning.cell_scanner``); the
ground truth stays the whole object. An action whose view the cell cannot reach is, by
``infeasible``:

- ``nearest`` (default): replaced by the nearest feasible view (``core.cell_planning``),
  exactly what the planner does when it serves the policy, so the policy trains on the views
  it will be given in deployment; ``replace_penalty`` (default 0) is taken off the reward.
- ``penalty``: not taken: the view counts toward the budget, sees nothing, and its reward
  is the no-gain reward minus ``penalty``; the policy learns to stay inside the cell.
"""
from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..core.cell_planning import CellObjects, CellPlanner, NoFeasibleView, ViewSearch
from ..core.inspection import InspectionEpisode, TaskConfig
from ..core.poses import CameraPose, InvalidPoseError, spherical_pose
from ..core.reward import roi_view_budget
from .objects import ObjectSpec, object_assets

#: What the environment does with an action the cell cannot reach (module docstring).
INFEASIBLE_MODES = ("nearest", "penalty")


class InspectionEnv(gym.Env):
    """One environment for both tasks; ``config.task`` selects coverage or roi."""

    metadata = {"render_modes": []}

    def __init__(self, objects: list[ObjectSpec], config: TaskConfig | None = None,
                 roi_counts: tuple[int, ...] | None = None, cell=None,
                 infeasible: str = "nearest", penalty: float = 0.1,
                 replace_penalty: float = 0.0, search: ViewSearch | None = None) -> None:
        """``roi_counts``: RoI task only, draw the number of RoIs per episode from these
        (budget 4 + 2(n - 1) follows), so one policy learns n = 1, 2 and 3. ``cell``: a
        ``core.cell.Cell`` (without object) the views must be feasible in; ``infeasible``,
        ``penalty``, ``replace_penalty``: see the module docstring."""
        if infeasible not in INFEASIBLE_MODES:
            raise ValueError(f"unknown infeasible mode {infeasible!r}; choose one of "
                             f"{INFEASIBLE_MODES}")
        if penalty < 0 or replace_penalty < 0:
            raise ValueError("penalties must be >= 0")
        if not objects:
            raise ValueError("an inspection environment needs at least one object")
        self.objects = list(objects)
        self.config = config or TaskConfig()
        self.roi_counts = tuple(roi_counts) if roi_counts else None
        if self.roi_counts and self.config.task != "roi":
            raise ValueError("roi_counts needs the roi task")
        channels = 3 if self.config.state == "v1" else 4
        self.observation_space = spaces.Box(-2.0, 2.0, (self.config.state_points, channels),
                                            np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.box = self.config.action_box
        self.episode: InspectionEpisode | None = None
        self.scanner = None
        self.object: ObjectSpec | None = None
        self.cells = CellObjects(cell) if cell is not None else None
        self.infeasible, self.penalty, self.replace_penalty = infeasible, penalty, replace_penalty
        self.search = search
        self.planner: CellPlanner | None = None   # the cell with this episode's object
        self.configs: list[np.ndarray] = []       # joint configuration of every view taken

    @property
    def object_cell(self):
        """The cell with the current object's collision body (None: free space)."""
        return self.planner.cell if self.planner is not None else None

    @property
    def joints(self) -> np.ndarray | None:
        """The robot's joint configuration now (None: free space)."""
        return self.planner.current if self.planner is not None else None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        index = int(self.np_random.integers(len(self.objects)))
        if options and "object_index" in options:
            index = int(options["object_index"])
        self.object = self.objects[index]
        self.scanner, truth = object_assets(self.object, self.config.sensor,
                                            self.config.coverage)
        if self.cells is not None:  # the same object, scanned among the cell's occluders
            self.scanner = self.cells.scanner(self.object.name, self.scanner.mesh,
                                              self.config.sensor)
        config = self.config
        if self.roi_counts:
            n = int(self.np_random.choice(self.roi_counts))
            if options and "num_rois" in options:
                n = int(options["num_rois"])
            config = replace(config, num_rois=n, reward=replace(
                config.reward, max_views=roi_view_budget(n)))
        self.episode = InspectionEpisode(truth, config)
        self.episode.reset(seed=int(self.np_random.integers(2**31)))
        self.configs = []
        if self.cells is not None:
            self.planner = CellPlanner(self.cells.for_mesh(self.object.name, self.scanner.mesh),
                                       self.search)
        pose = self.episode.initial_pose()
        gain = 0.0
        if pose is not None:
            gain = self._take(pose, nearest=True)[0].update.gain
        return self._obs(), self._info(gain)

    def _take(self, pose: CameraPose | None, config: np.ndarray | None = None,
              nearest: bool | None = None):
        """Scan and book one view: in a cell as it is reached (``config`` given: as the
        planner realised it). Returns the step and the reward adjustment."""
        if pose is None or self.planner is None:
            points = np.zeros((0, 3)) if pose is None else self.scanner.scan(
                pose, images=False).points
            return self.episode.record(pose, points), 0.0
        extra = 0.0
        if config is None:
            nearest = self.infeasible == "nearest" if nearest is None else nearest
            try:
                if nearest:
                    realised = self.planner.realise(
                        pose, centre=self.episode.centre,
                        radius_range=(self.box.low[2], self.box.high[2]),
                        avoid=[p for p in self.episode.poses if p is not None])
                    pose, config = realised.camera, realised.config
                    extra = -self.replace_penalty if realised.replaced else 0.0
                else:
                    result = self.object_cell.feasible(pose, self.planner.current)
                    pose, config = (result.camera, result.config) if result.ok else (None, None)
            except NoFeasibleView:
                pose = None
            if pose is None:  # not taken: counts, sees nothing
                return self.episode.record(None, np.zeros((0, 3))), -self.penalty
        self.planner.current = np.asarray(config, dtype=np.float64)
        self.configs.append(self.planner.current)
        return self.episode.record(pose, self.scanner.scan(pose, images=False).points), extra

    def step(self, action):
        try:
            phi, theta, r = self.box.to_params(np.asarray(action, dtype=np.float64))
            pose = spherical_pose(phi, theta, r, self.episode.centre)
        except InvalidPoseError:  # NaN actions: a view that sees nothing
            pose = None
        step, extra = self._take(pose)
        return self._obs(), step.reward + extra, step.terminated, step.truncated, self._info(
            step.update.gain)

    def step_pose(self, pose, config: np.ndarray | None = None):
        """Like :meth:`step` for a full camera pose (SL plans aim off-centre, beyond the
        look-at actions); for evaluation, not part of the gymnasium interface. In a cell,
        ``config`` is the joint configuration the planner realised ``pose`` with (None:
        realised here)."""
        step, extra = self._take(pose, config)
        return self._obs(), step.reward + extra, step.terminated, step.truncated, self._info(
            step.update.gain)

    def _obs(self) -> np.ndarray:
        return np.clip(self.episode.observation(), -2.0, 2.0)

    def _info(self, gain: float) -> dict:
        return {"coverage": self.episode.coverage, "gain": gain, "views": self.episode.views,
                "object": self.object.name, "is_success": self.episode.config.reward
                .target_reached(self.episode.coverage)}
