"""gymnasium environments for the overall and the RoI inspection (SPEC §4), on the core.

Observation: the policy state (V1 m x 3 or V2 m x 4, float32). Action: (φ, θ, r) in
[-1, 1]^3, mapped linearly onto the task's view box; the camera looks at the centre. Each
episode draws an object from the set, takes the fixed initial acquisition (it counts toward
the budget) and ends at Ψ* (terminated) or when the budget is spent (truncated).
"""
from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..core.inspection import InspectionEpisode, TaskConfig
from ..core.poses import InvalidPoseError, spherical_pose
from ..core.reward import roi_view_budget
from .objects import ObjectSpec, object_assets


class InspectionEnv(gym.Env):
    """One environment for both tasks; ``config.task`` selects coverage or roi."""

    metadata = {"render_modes": []}

    def __init__(self, objects: list[ObjectSpec], config: TaskConfig | None = None,
                 roi_counts: tuple[int, ...] | None = None) -> None:
        """``roi_counts``: RoI task only, draw the number of RoIs per episode from these
        (budget 4 + 2(n - 1) follows), so one policy learns n = 1, 2 and 3."""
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

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        index = int(self.np_random.integers(len(self.objects)))
        if options and "object_index" in options:
            index = int(options["object_index"])
        self.object = self.objects[index]
        self.scanner, truth = object_assets(self.object, self.config.sensor,
                                            self.config.coverage)
        config = self.config
        if self.roi_counts:
            n = int(self.np_random.choice(self.roi_counts))
            if options and "num_rois" in options:
                n = int(options["num_rois"])
            config = replace(config, num_rois=n, reward=replace(
                config.reward, max_views=roi_view_budget(n)))
        self.episode = InspectionEpisode(truth, config)
        self.episode.reset(seed=int(self.np_random.integers(2**31)))
        pose = self.episode.initial_pose()
        gain = 0.0
        if pose is not None:
            gain = self.episode.record(pose, self.scanner.scan(pose, images=False).points
                                       ).update.gain
        return self._obs(), self._info(gain)

    def step(self, action):
        try:
            phi, theta, r = self.box.to_params(np.asarray(action, dtype=np.float64))
            pose = spherical_pose(phi, theta, r, self.episode.centre)
            points = self.scanner.scan(pose, images=False).points
        except InvalidPoseError:  # NaN actions: a view that sees nothing
            pose, points = None, np.zeros((0, 3))
        step = self.episode.record(pose, points)
        return self._obs(), step.reward, step.terminated, step.truncated, self._info(
            step.update.gain)

    def step_pose(self, pose):
        """Like :meth:`step` for a full camera pose (SL plans aim off-centre, beyond the
        look-at actions); for evaluation, not part of the gymnasium interface."""
        step = self.episode.record(pose, self.scanner.scan(pose, images=False).points)
        return self._obs(), step.reward, step.terminated, step.truncated, self._info(
            step.update.gain)

    def _obs(self) -> np.ndarray:
        return np.clip(self.episode.observation(), -2.0, 2.0)

    def _info(self, gain: float) -> dict:
        return {"coverage": self.episode.coverage, "gain": gain, "views": self.episode.views,
                "object": self.object.name, "is_success": self.episode.config.reward
                .target_reached(self.episode.coverage)}
