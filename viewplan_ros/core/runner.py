"""The inspection loop on the core alone: initial view, then policy -> scan -> coverage."""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Callable

import numpy as np

from .inspection import InspectionEpisode
from .policies import PlanningRequest, Policy
from .poses import CameraPose, pose_to_five_parameters
from .scanner import Scanner


@dataclass
class ViewRecord:
    """One acquisition of an inspection, JSON-ready."""

    index: int
    position: list[float]
    quaternion_xyzw: list[float]
    spherical: list[float]
    coverage: float
    gain: float
    points: int
    seconds: float

    @classmethod
    def make(cls, index: int, pose: CameraPose, coverage: float, gain: float, points: int,
             seconds: float) -> "ViewRecord":
        phi, theta, r = pose_to_five_parameters(pose)[:3]
        return cls(index, [round(float(v), 6) for v in pose.position],
                   [round(float(v), 6) for v in pose.quaternion_xyzw()],
                   [round(float(phi), 5), round(float(theta), 5), round(float(r), 5)],
                   round(coverage, 3), round(gain, 3), points, round(seconds, 4))


@dataclass
class InspectionSummary:
    """What an inspection reports: views, Ψ after each, poses and times."""

    object_name: str
    policy: str
    task: str
    target_coverage: float
    max_views: int
    views: list[ViewRecord] = field(default_factory=list)
    error: str | None = None

    @property
    def coverages(self) -> list[float]:
        return [v.coverage for v in self.views]

    @property
    def final_coverage(self) -> float:
        return self.views[-1].coverage if self.views else 0.0

    @property
    def target_reached(self) -> bool:
        return self.final_coverage >= self.target_coverage - 1e-9

    def to_dict(self) -> dict:
        out = asdict(self)
        out.update(
            num_views=len(self.views),
            coverage_per_view=self.coverages,
            final_coverage=self.final_coverage,
            target_reached=self.target_reached,
        )
        return out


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
        object_name, policy.name, config.task, config.reward.target_coverage,
        config.reward.max_views,
    )
    pending: list[CameraPose] = [episode.initial_pose()]
    while not episode.done:
        start = time.perf_counter()
        if not pending:
            pending = list(policy.plan(planning_request(episode)))
            if not pending:
                break
        pose = pending.pop(0)
        scan = scanner.scan(pose)
        step = episode.record(pose, scan.points)
        record = ViewRecord.make(
            episode.views, pose, step.update.coverage, step.update.gain, scan.num_points,
            time.perf_counter() - start,
        )
        summary.views.append(record)
        if on_view is not None:
            on_view(record)
    return summary


def coverage_curve(summary: InspectionSummary, max_views: int) -> np.ndarray:
    """Ψ after views 1..max_views, held at its last value once the inspection stopped."""
    values = summary.coverages or [0.0]
    return np.array([values[min(i, len(values) - 1)] for i in range(max_views)])
