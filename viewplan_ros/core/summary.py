"""What an inspection reports, JSON-ready: one record per view and the whole summary.

Kept apart from the loop so the executive node can use it without the geometry stack.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

from .poses import CameraPose, pose_to_five_parameters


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
    joints: list[float] | None = None   # in a robot cell: the joint configuration it took
    replaced: bool = False              # in a robot cell: the proposal was not feasible

    @classmethod
    def make(cls, index: int, pose: CameraPose, coverage: float, gain: float, points: int,
             seconds: float, joints=None, replaced: bool = False) -> "ViewRecord":
        phi, theta, r = pose_to_five_parameters(pose)[:3]
        return cls(index, [round(float(v), 6) for v in pose.position],
                   [round(float(v), 6) for v in pose.quaternion_xyzw()],
                   [round(float(phi), 5), round(float(theta), 5), round(float(r), 5)],
                   round(coverage, 3), round(gain, 3), points, round(seconds, 4),
                   None if joints is None else [round(float(q), 6) for q in joints],
                   bool(replaced))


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
    #: In a robot cell: its name, cycle time (core.cell_planning.CycleTime.to_dict), views
    #: replaced by their nearest feasible one, reachable coverage; None in free space.
    cell: dict | None = None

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
