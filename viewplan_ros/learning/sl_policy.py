"""The SL planner: one regressed pose per RoI, ordered into a short camera path.

For each RoI still short of the target, the regressor sees the object's state points with
d = 1 on that RoI (the SL encoding) and predicts a 5-parameter pose; the poses are then
ordered by nearest neighbour + 2-opt over the camera positions and returned together.
Calling it again after the views were taken re-plans only the RoIs that fell short, for
their still unseen points.

What is taken of the regression (``mode``, SL_MODES):

- ``regress``: the pose as regressed (the paper's method).
- ``aim``: the regressed camera position, aimed at the RoI's centroid. The regressor's
  orientation is where it errs most (e_ξ about 50 degrees: many poses see a RoI, and a
  label is one of them), and the RoI is known, so where to look need not be learnt.
- ``search`` (default): aimed views on a local grid around the regressed one, then on a
  finer grid around the best of those (``PoseSearch``), each scored by the RoI points it
  should see, estimated from the state cloud alone (in the frustum and range, not hidden by
  the cloud: hidden point removal); the best is taken. Mesh-free, like everything the
  planner sees.

On 20 validation motors (one 150-point RoI of 1024, first view): regress 82.3 %, aim 87.5 %,
search 91.1 % (one grid 91.0 %); on 10 validation parts 61.7 / 63.5 / 68.8 % (68.2 %). The
grids and the exponent were chosen there (no test object).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

from ..core.encodings import exact_count_indices
from ..core.policies import DEFAULT_SL_MODE, SL_MODES, PlanningRequest, Policy
from ..core.poses import (
    CameraPose, InvalidPoseError, aimed_pose, aimed_views_around, five_parameter_pose,
    pose_to_five_parameters,
)
from ..core.sensor import SensorModel
from ..core.trajectory import order_views
from .nbv import estimated_visible  # the one mesh-free visibility estimate
from .policy_io import CHECKPOINT_DIR
from .sl_dataset import LABEL_BOX
from .sl_training import load_regressor, predict

DEFAULT_SL_CHECKPOINT = CHECKPOINT_DIR / "sl_pointnet" / "model.pt"  # best RoI coverage


@dataclass(frozen=True)
class PoseSearch:
    """The grids of ``search`` mode (chosen on validation objects): φ and θ offsets of
    ``-steps..steps`` x ``step_deg`` around the regressed view, each at these radius scales,
    then the same at ``fine_step_deg`` around the best of those."""

    step_deg: float = 20.0
    steps: int = 2
    radius_scales: tuple[float, ...] = (0.85, 1.0, 1.15)
    hpr_gamma: float = 2.0
    fine_step_deg: float = 7.0  # > 0: a second grid of this step around the first's best


class SLPolicy(Policy):
    name = "sl"

    def __init__(self, checkpoint: str | Path = DEFAULT_SL_CHECKPOINT,
                 target_coverage: float = 90.0, mode: str | None = None,
                 search: PoseSearch = PoseSearch()) -> None:
        mode = mode or DEFAULT_SL_MODE
        if mode not in SL_MODES:
            raise ValueError(f"unknown sl mode {mode!r}; use one of {SL_MODES}")
        self.model, self.meta = load_regressor(checkpoint)
        self.points = int(self.meta.get("state_points", 512))
        self.target = target_coverage
        self.mode, self.search = mode, search
        self.last_path_length = 0.0

    @property
    def label(self) -> str:
        """``sl`` as served by default, ``sl-<mode>`` otherwise (the ablations)."""
        return self.name if self.mode == DEFAULT_SL_MODE else f"{self.name}-{self.mode}"

    def regress(self, cloud_xyz: np.ndarray, roi_mask: np.ndarray) -> np.ndarray:
        """The regressed (φ, θ, r, α, β) that should see the points flagged in ``roi_mask``."""
        idx = exact_count_indices(len(cloud_xyz), self.points, np.random.default_rng(0))
        if roi_mask.any() and not roi_mask[idx].any():  # keep the target in the input
            idx[: min(roi_mask.sum(), self.points)] = np.flatnonzero(roi_mask)[: self.points]
        x = np.concatenate([cloud_xyz[idx], roi_mask[idx, None]], axis=1).astype(np.float32)
        unit = predict(self.model, torch.from_numpy(x)[None])[0].astype(np.float64)
        return LABEL_BOX.to_params(unit)

    def predict_pose(self, cloud_xyz: np.ndarray, roi_mask: np.ndarray) -> CameraPose:
        """The pose as regressed (SL encoding; the paper's single-shot prediction)."""
        return five_parameter_pose(*self.regress(cloud_xyz, roi_mask))

    def choose_pose(self, cloud_xyz: np.ndarray, roi_mask: np.ndarray,
                    sensor: SensorModel | None = None,
                    radius_range: tuple[float, float] | None = None) -> CameraPose:
        """The view this policy takes for one RoI, as ``mode`` says (module docstring).
        ``radius_range``: the action box's radii, which the search stays within."""
        params = self.regress(cloud_xyz, roi_mask)
        if self.mode == "regress" or not roi_mask.any():
            return five_parameter_pose(*params)
        target = np.asarray(cloud_xyz, dtype=np.float64)[roi_mask].mean(axis=0)
        if self.mode == "aim":
            regressed = five_parameter_pose(*params)
            try:
                return aimed_pose(regressed.position, target)
            except InvalidPoseError:  # the camera on the centroid: nothing to aim
                return regressed
        sensor = sensor or SensorModel()
        radii = radius_range or (0.0, float(LABEL_BOX.high[2]))
        search = self.search
        best, best_score = five_parameter_pose(*params), -1
        around = params[:3]
        for step in (search.step_deg, search.fine_step_deg):
            if step <= 0:
                break
            offsets = tuple(np.arange(-search.steps, search.steps + 1) * step)
            for pose in aimed_views_around(*around, target, offsets, search.radius_scales,
                                           radii):
                score = int(np.count_nonzero(estimated_visible(
                    cloud_xyz, pose, sensor, search.hpr_gamma)[roi_mask]))
                if score > best_score:  # ties: the view nearest the regressed one
                    best, best_score = pose, score
            around = pose_to_five_parameters(best)[:3]
        return best

    def plan_rois(self, cloud_xyz: np.ndarray, roi_masks: list[np.ndarray],
                  start: np.ndarray | None = None, sensor: SensorModel | None = None,
                  radius_range: tuple[float, float] | None = None) -> list[CameraPose]:
        poses = [self.choose_pose(cloud_xyz, m, sensor, radius_range)
                 for m in roi_masks if m.any()]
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
        # the regressor learnt object-centred clouds and poses (SL dataset)
        centre = np.asarray(request.centre, dtype=np.float64)
        start = None if request.start_position is None else request.start_position - centre
        box = request.box
        poses = self.plan_rois(xyz - centre, masks, start, request.sensor,
                               (float(box.low[2]), float(box.high[2])))
        return [CameraPose(p.position + centre, p.rotation) for p in poses]
