"""The inspection loop on the core alone: initial view, then policy -> scan -> coverage.

Under a robot cell (the policy is a ``cell_planning.CellPolicy``) every view, the fixed
initial one included, is taken as the cell reaches it, from the configuration of the view
before, and the summary adds the cycle time.
"""
from __future__ import annotations

import time
from typing import Callable

import numpy as np

from .cell_planning import CellPolicy, Realised, cycle_time
from .inspection import InspectionEpisode
from .policies import PlanningRequest, Policy
from .scanner import Scanner
from .summary import InspectionSummary, ViewRecord


def planning_request(episode: InspectionEpisode, joints: np.ndarray | None = None
                     ) -> PlanningRequest:
    """What the planner node would receive from the tracker, built from the episode
    (``joints``: the robot's configuration, in a cell)."""
    return PlanningRequest(
        state=episode.v2_state() if episode.config.state == "v2" else episode.observation(),
        uncovered=episode.uncovered_required(),
        seen_threshold=episode.ground_truth.seen_threshold,
        centre=episode.centre,
        views_taken=episode.views,
        sensor=episode.config.sensor,
        box=episode.config.action_box,
        rois=[episode.ground_truth.points[r] for r in episode.rois],
        start_position=next((p.position for p in reversed(episode.poses) if p is not None),
                            None),
        joints=joints,
    )


def run_inspection(
    episode: InspectionEpisode,
    scanner: Scanner,
    policy: Policy,
    object_name: str = "object",
    on_view: Callable[[ViewRecord], None] | None = None,
) -> InspectionSummary:
    """Initial acquisition, then views from ``policy`` until Ψ* or the budget."""
    config = episode.config
    summary = InspectionSummary(
        object_name, policy.label, config.task, config.reward.target_coverage,
        config.reward.max_views,
    )
    policy.reset()
    cell = policy if isinstance(policy, CellPolicy) else None
    joints = None if cell is None else np.array(cell.cell.home, dtype=np.float64)
    configs: list[np.ndarray] = []
    initial = episode.initial_pose()
    pending: list[Realised] = []
    if initial is not None:
        pending = [cell.realise(initial, planning_request(episode, joints)) if cell
                   else Realised(initial, initial, np.zeros(0))]
    while not episode.done:
        start = time.perf_counter()
        if not pending:
            request = planning_request(episode, joints)
            pending = (cell.plan_realised(request) if cell else
                       [Realised(p, p, np.zeros(0)) for p in policy.plan(request)])
            if not pending:
                break
        view = pending.pop(0)
        scan = scanner.scan(view.camera, images=False)
        step = episode.record(view.camera, scan.points)
        if cell is not None:
            joints = view.config
            configs.append(view.config)
        record = ViewRecord.make(
            episode.views, view.camera, step.update.coverage, step.update.gain, scan.num_points,
            time.perf_counter() - start, joints=None if cell is None else view.config,
            replaced=view.replaced,
        )
        summary.views.append(record)
        if on_view is not None:
            on_view(record)
    if cell is not None:
        summary.cell = {"name": cell.cell.name, "path": str(cell.cell.path or ""),
                        "replaced_views": sum(v.replaced for v in summary.views),
                        **cycle_time(cell.cell, configs).to_dict()}
    return summary
