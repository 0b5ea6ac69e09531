"""Pinhole model of the simulated RGBD camera (defaults: Zivid One+ S, SPEC §2)."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class SensorModel:
    """Resolution, opening angles and working range of a depth camera.

    Angles are full opening angles in degrees; ranges are metres measured along each ray
    (distance from the focal point to the hit), so a hit counts as in range when
    ``near <= distance <= far``.
    """

    width: int = 430
    height: int = 300
    fov_x_deg: float = 27.0
    fov_y_deg: float = 25.0
    near: float = 0.30
    far: float = 0.50

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value <= 0:
                raise ValueError(f"sensor {name} must be a positive integer, got {value!r}")
        for name in ("fov_x_deg", "fov_y_deg"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 < value < 180.0):
                raise ValueError(f"sensor {name} must lie in (0, 180) degrees, got {value!r}")
        if not (math.isfinite(self.near) and math.isfinite(self.far)):
            raise ValueError(f"sensor near/far must be finite, got {self.near!r}, {self.far!r}")
        if self.near < 0.0:
            raise ValueError(f"sensor near must be >= 0 m, got {self.near!r}")
        if not self.near < self.far:
            raise ValueError(f"sensor near ({self.near} m) must be smaller than far ({self.far} m)")

    @property
    def fx(self) -> float:
        return (self.width / 2.0) / math.tan(math.radians(self.fov_x_deg) / 2.0)

    @property
    def fy(self) -> float:
        return (self.height / 2.0) / math.tan(math.radians(self.fov_y_deg) / 2.0)

    @property
    def cx(self) -> float:
        return (self.width - 1) / 2.0

    @property
    def cy(self) -> float:
        return (self.height - 1) / 2.0

    @property
    def intrinsic_matrix(self) -> np.ndarray:
        """3x3 K as in sensor_msgs/CameraInfo."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def ray_directions(self) -> np.ndarray:
        """Unit ray directions in the optical frame (z forward, x right, y down), (H*W, 3).

        Row-major over the image so that ``reshape(height, width)`` gives pixel order.
        """
        u = (np.arange(self.width, dtype=np.float64) - self.cx) / self.fx
        v = (np.arange(self.height, dtype=np.float64) - self.cy) / self.fy
        uu, vv = np.meshgrid(u, v)
        dirs = np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)], axis=1)
        return dirs / np.linalg.norm(dirs, axis=1, keepdims=True)

    def scaled(self, factor: float) -> "SensorModel":
        """Same optics at a lower resolution: cheap candidate scans for planners."""
        return SensorModel(
            width=max(1, int(round(self.width * factor))),
            height=max(1, int(round(self.height * factor))),
            fov_x_deg=self.fov_x_deg,
            fov_y_deg=self.fov_y_deg,
            near=self.near,
            far=self.far,
        )

    def with_range(self, near: float, far: float) -> "SensorModel":
        return SensorModel(self.width, self.height, self.fov_x_deg, self.fov_y_deg, near, far)

    def to_dict(self) -> dict:
        return asdict(self)


#: Working range used by the paper's RoI experiments (closer, finer views).
ROI_RANGE = (0.15, 0.30)
