"""Pinhole model of the simulated RGBD camera (defaults: Zivid One+ S, SPEC §2)."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

#: Largest image side [px]: beyond any depth camera we model; a bigger value is a typo.
MAX_WIDTH = 4096
MAX_HEIGHT = 4096
#: Largest image [px]: 2448 x 2048, the biggest common industrial structured-light camera
#: (Zivid 2+). Rays cost time and memory per pixel (width 100000 took 10 s and 1.9 GB per
#: scan), so a bad parameter is refused rather than stalling every node that scans.
MAX_PIXELS = 2448 * 2048
#: Farthest working-range end [m] (also bounds ``near``): inspection cells are a few metres.
MAX_FAR = 10.0
#: Largest Gaussian range noise [m]: a depth camera this noisy would not be used to inspect.
MAX_DEPTH_NOISE_STD = 0.05


@dataclass(frozen=True)
class SensorModel:
    """Resolution, opening angles and working range of a depth camera.

    Angles are full opening angles in degrees; ranges are metres measured along each ray
    (distance from the focal point to the hit), so a hit counts as in range when
    ``near <= distance <= far``. ``depth_noise_std`` is the standard deviation [m] of a
    Gaussian error added to each returned range (0: ideal sensor), applied by the scanner
    after the range test. Limits: the module's ``MAX_*`` constants (nodes declare
    their parameter ranges from them).
    """

    width: int = 430
    height: int = 300
    fov_x_deg: float = 27.0
    fov_y_deg: float = 25.0
    near: float = 0.30
    far: float = 0.50
    depth_noise_std: float = 0.0

    def __post_init__(self) -> None:
        for name, limit in (("width", MAX_WIDTH), ("height", MAX_HEIGHT)):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value <= 0:
                raise ValueError(f"sensor {name} must be a positive integer, got {value!r}")
            if value > limit:
                raise ValueError(f"sensor {name} must be <= {limit} px (MAX_{name.upper()}), "
                                 f"got {value!r}")
        if self.width * self.height > MAX_PIXELS:
            raise ValueError(f"sensor {self.width} x {self.height} = {self.width * self.height} "
                             f"px exceeds MAX_PIXELS = {MAX_PIXELS} (2448 x 2048)")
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
        if self.far > MAX_FAR:
            raise ValueError(f"sensor far must be <= {MAX_FAR} m (MAX_FAR), got {self.far!r}")
        noise = self.depth_noise_std
        if isinstance(noise, bool) or not isinstance(noise, (int, float, np.integer,
                                                             np.floating)):
            raise ValueError(f"sensor depth_noise_std must be a number [m], got {noise!r}")
        if not (math.isfinite(noise) and 0.0 <= noise <= MAX_DEPTH_NOISE_STD):
            raise ValueError(f"sensor depth_noise_std must be finite and in [0, "
                             f"{MAX_DEPTH_NOISE_STD}] m (MAX_DEPTH_NOISE_STD), got {noise!r}")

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
        """Same optics (and noise) at a lower resolution: cheap candidate scans for planners."""
        return replace(self, width=max(1, int(round(self.width * factor))),
                       height=max(1, int(round(self.height * factor))))

    def with_range(self, near: float, far: float) -> "SensorModel":
        """Same camera with another working range (e.g. the RoI task's closer views)."""
        return replace(self, near=near, far=far)

    def to_dict(self) -> dict:
        return asdict(self)


#: Working range used by the paper's RoI experiments (closer, finer views).
ROI_RANGE = (0.15, 0.30)
