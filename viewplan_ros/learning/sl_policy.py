"""The SL planner: one regressed pose per RoI, ordered into a short camera path.

For each RoI still short of the target, the regressor sees the object's state points with
d = 1 on that RoI (the SL encoding) and predicts a 5-parameter pose; the poses are then
ordered by nearest neighbour + 2-opt over the camera positions and returned together.
Calling it again after the views were taken re-plans only the RoIs that fell short, for
their still unseen points.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

from ..core.encodings import exact_count_indices
from ..core.policies import PlanningRequest, Policy
from ..core.poses import CameraPose, five_parameter_pose
from ..core.trajectory import order_views
from .policy_io import CHECKPOINT_DIR
from .sl_dataset import LABEL_BOX
from .sl_training import load_regressor, predict

DEFAULT_SL_CHECKPOINT = CHECKPOINT_DIR / "sl_pointnet" / "model.pt"  # best RoI coverage


class SLPolicy(Policy):
    name = "sl"

    def __init__(self, checkpoint: str | Path = DEFAULT_SL_CHECKPOINT,
                 target_coverage: float = 90.0) -> None:
        self.model, self.meta = load_regressor(checkpoint)
        self.points = int(self.meta.get("state_points", 512))
        self.target = target_coverage
        self.last_path_length = 0.0

    def predict_pose(self, cloud_xyz: np.ndarray, roi_mask: np.ndarray) -> CameraPose:
        """Pose that should see the points flagged in ``roi_mask`` (SL encoding)."""
        idx = exact_count_indices(len(cloud_xyz), self.points, np.random.default_rng(0))
        if roi_mask.any() and not roi_mask[idx].any():  # keep the target in the input
            idx[: min(roi_mask.sum(), self.points)] = np.flatnonzero(roi_mask)[: self.points]
        x = np.concatenate([cloud_xyz[idx], roi_mask[idx, None]], axis=1).astype(np.float32)
        unit = predict(self.model, torch.from_numpy(x)[None])[0].astype(np.float64)
        return five_parameter_pose(*LABEL_BOX.to_params(unit))

    def plan_rois(self, cloud_xyz: np.ndarray, roi_masks: list[np.ndarray],
                  start: np.ndarray | None = None) -> list[CameraPose]:
        poses = [self.predict_pose(cloud_xyz, m) for m in roi_masks if m.any()]
        if not poses:
            return []
        order, length = order_views(np.array([p.position for p in poses]), start)
        self.last_path_length = length
        return [poses[i] for i in order]

    def plan(self, request: PlanningRequest) -> list[CameraPose]:
        """RoIs come as ``request.rois`` (points per RoI); those already seen are skipped."""
        state = np.asarray(request.state)
        if state.ndim != 2 or state.shape[1] < 4:
            raise ValueError("sl policy needs the V2 state (x, y, z, d)")
        if not request.rois:
            raise ValueError("sl policy needs the RoIs (tracker/rois); none received")
        xyz, d = state[:, :3], state[:, 3]
        tree = cKDTree(xyz)
        masks = []
        for roi in request.rois:
            near = np.zeros(len(xyz), dtype=bool)
            hits = tree.query_ball_point(np.asarray(roi), r=max(request.seen_threshold, 1e-4))
            for h in hits:
                near[h] = True
            required = near & (d != 0)
            seen = np.count_nonzero(required & (d > 0.5))
            if required.any() and 100.0 * seen / required.sum() >= self.target:
                continue  # this RoI is done
            unseen = required & (d < -0.5)
            # Re-planning aims at what is still unseen: the whole RoI again would give the
            # same pose, and a view already taken gains nothing.
            masks.append(unseen if seen and unseen.any() else near)
        start = request.start_position
        return self.plan_rois(xyz, masks, start)
