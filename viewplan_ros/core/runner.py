"""The inspection loop on the core alone: initial view, then policy -> scan -> coverage."""
from __future__ import annotations

import time
from typing import Callable

from .inspection import InspectionEpisode
from .policies import PlanningRequest, Policy
from .poses import CameraPose
from .scanner import Scanner
from .summary import InspectionSummary, ViewRecord


def planning_request(episode: InspectionEpisode) -> PlanningRequest:
    """What the planner node would receive from the tracker, built from the episode."""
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
    initial = episode.initial_pose()
    pending: list[CameraPose] = [initial] if initial is not None else []
    while not episode.done:
        start = time.perf_counter()
        if not pending:
            pending = list(policy.plan(planning_request(episode)))
            if not pending:
                break
        pose = pending.pop(0)
        scan = scanner.scan(pose, images=False)
        step = episode.record(pose, scan.points)
        record = ViewRecord.make(
            episode.views, pose, step.update.coverage, step.update.gain, scan.num_points,
            time.perf_counter() - start,
        )
        summary.views.append(record)
        if on_view is not None:
            on_view(record)
    return summary
