"""Reward and termination of SPEC §4: R = R1 + R2, episode ends at Ψ* or the view budget."""
from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class RewardConfig:
    """R1 = scale * (ΔΨ/100)^power if ΔΨ > 0 else no_gain_reward; R2 = completion_bonus at Ψ*.

    Overall inspection (defaults): R1 = ΔΨ/100, b = 0, E = 1, Ψ* = 90 %, 10 views.
    RoI inspection (:meth:`roi`): R1 = (ΔΨ/100)^3, b = -0.25, E = 5, budget 4 + 2(n - 1).
    """

    gain_power: float = 1.0
    gain_scale: float = 1.0
    no_gain_reward: float = 0.0
    completion_bonus: float = 1.0
    target_coverage: float = 90.0
    max_views: int = 10

    def __post_init__(self) -> None:
        if not 0.0 < self.target_coverage <= 100.0:
            raise ValueError(f"target coverage must lie in (0, 100] %, got {self.target_coverage}")
        if self.max_views < 1:
            raise ValueError(f"view budget must be >= 1, got {self.max_views}")

    @classmethod
    def roi(cls, num_rois: int = 1, target_coverage: float = 90.0) -> "RewardConfig":
        return cls(
            gain_power=3.0,
            no_gain_reward=-0.25,
            completion_bonus=5.0,
            target_coverage=target_coverage,
            max_views=roi_view_budget(num_rois),
        )

    def reward(self, gain: float, coverage: float) -> float:
        """Reward of one acquisition from its ΔΨ and the Ψ after it (both in percent)."""
        r1 = (self.gain_scale * (gain / 100.0) ** self.gain_power if gain > 0
              else self.no_gain_reward)
        r2 = self.completion_bonus if self.target_reached(coverage) else 0.0
        return float(r1 + r2)

    def target_reached(self, coverage: float) -> bool:
        return coverage >= self.target_coverage - 1e-9

    def budget_spent(self, views: int) -> bool:
        return views >= self.max_views

    def to_dict(self) -> dict:
        return asdict(self)


def roi_view_budget(num_rois: int) -> int:
    """4 + 2(n - 1) acquisitions for n RoIs (SPEC §4)."""
    if num_rois < 1:
        raise ValueError(f"need at least one RoI, got {num_rois}")
    return 4 + 2 * (num_rois - 1)
