"""Camera poses: spherical view parameters, the look-at heuristic and pose errors.

Conventions (SPEC §4, REP 103): a view is (φ, θ, r) around the object centre with
position ``c + r (sinθ cosφ, sinθ sinφ, cosθ)``; world z is up. The camera's optical frame
looks along +z, x right, y down. The look-at heuristic points +z at the centre with roll 0:
optical x is the azimuth tangent (-sinφ, cosφ, 0), so image "down" is world down for side
views and the pose is defined everywhere, also straight above or below the object.

The 5-parameter SL form (φ, θ, r, α, β) adds a tilt α about optical x and a pan β about
optical y, applied after the look-at rotation, so a camera can aim off-centre at an RoI.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation


class InvalidPoseError(ValueError):
    """A pose that cannot be used: NaN/inf entries, a zero or non-unit quaternion, ..."""


@dataclass(frozen=True)
class CameraPose:
    """Camera optical frame in the world: ``p_world = rotation @ p_cam + position``."""

    position: np.ndarray
    rotation: np.ndarray

    def __post_init__(self) -> None:
        position = np.asarray(self.position, dtype=np.float64).reshape(3)
        rotation = np.asarray(self.rotation, dtype=np.float64).reshape(3, 3)
        if not (np.all(np.isfinite(position)) and np.all(np.isfinite(rotation))):
            raise InvalidPoseError(f"camera pose has non-finite entries: position {position}")
        if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) or np.linalg.det(
            rotation
        ) < 0:
            raise InvalidPoseError("camera rotation is not a proper rotation matrix")
        object.__setattr__(self, "position", position)
        object.__setattr__(self, "rotation", rotation)

    @property
    def optical_axis(self) -> np.ndarray:
        return self.rotation[:, 2]

    def to_world(self, points: np.ndarray) -> np.ndarray:
        """Points (n x 3) in the camera's optical frame, in the world."""
        return np.asarray(points) @ self.rotation.T + self.position

    def matrix(self) -> np.ndarray:
        """4x4 homogeneous transform world <- camera."""
        out = np.eye(4)
        out[:3, :3] = self.rotation
        out[:3, 3] = self.position
        return out

    def quaternion_xyzw(self) -> np.ndarray:
        return Rotation.from_matrix(self.rotation).as_quat()

    @classmethod
    def from_position_quaternion(
        cls, position: np.ndarray, quaternion_xyzw: np.ndarray, unit_tolerance: float = 1e-3
    ) -> "CameraPose":
        """Build from a geometry_msgs-style pose; a non-unit quaternion is an error, not renormed.

        A quaternion far from unit length usually means a bug upstream (e.g. Euler angles put
        into the fields), so it is refused with a message rather than silently fixed.
        """
        q = np.asarray(quaternion_xyzw, dtype=np.float64).reshape(4)
        p = np.asarray(position, dtype=np.float64).reshape(3)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(p))):
            raise InvalidPoseError(f"pose has NaN/inf: position {p}, quaternion {q}")
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > unit_tolerance:
            raise InvalidPoseError(f"quaternion {q} is not unit length (norm {norm:.6f})")
        return cls(p, Rotation.from_quat(q / norm).as_matrix())


def direction_from_angles(phi: float, theta: float) -> np.ndarray:
    return np.array(
        [math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)]
    )


def angles_from_direction(direction: np.ndarray) -> tuple[float, float]:
    """(φ in [0, 2π), θ in [0, π]) of a direction from the centre."""
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    theta = math.acos(float(np.clip(d[2], -1.0, 1.0)))
    phi = math.atan2(float(d[1]), float(d[0])) % (2.0 * math.pi)
    return phi, theta


def look_at_rotation(phi: float, theta: float) -> np.ndarray:
    """Optical frame at angles (φ, θ) looking at the centre, roll 0 (see module docstring)."""
    z_axis = -direction_from_angles(phi, theta)
    x_axis = np.array([-math.sin(phi), math.cos(phi), 0.0])
    y_axis = np.cross(z_axis, x_axis)
    return np.stack([x_axis, y_axis, z_axis], axis=1)


def _check_finite(**values: float) -> None:
    bad = {k: v for k, v in values.items() if not math.isfinite(float(v))}
    if bad:
        raise InvalidPoseError(f"view parameters must be finite, got {bad}")


def spherical_pose(
    phi: float, theta: float, r: float, centre: np.ndarray | None = None
) -> CameraPose:
    """Camera at (φ, θ, r) around ``centre`` looking at it (the paper's action)."""
    _check_finite(phi=phi, theta=theta, r=r)
    if r < 0:
        raise InvalidPoseError(f"view radius must be >= 0 m, got {r}")
    c = np.zeros(3) if centre is None else np.asarray(centre, dtype=np.float64)
    return CameraPose(c + r * direction_from_angles(phi, theta), look_at_rotation(phi, theta))


def aimed_pose(position: np.ndarray, target: np.ndarray) -> CameraPose:
    """Camera at ``position`` with its optical axis through ``target`` (roll 0, as the
    look-at views of the centre)."""
    position = np.asarray(position, dtype=np.float64)
    offset = position - np.asarray(target, dtype=np.float64)
    if not np.all(np.isfinite(offset)) or np.linalg.norm(offset) < 1e-9:
        raise InvalidPoseError(f"cannot aim from {position} at {target}: same point or NaN")
    return CameraPose(position, look_at_rotation(*angles_from_direction(offset)))


def aimed_views_around(phi: float, theta: float, r: float, target: np.ndarray,
                       offsets_deg: tuple[float, ...], radius_scales: tuple[float, ...],
                       radius_range: tuple[float, float] = (0.0, math.inf)
                       ) -> list[CameraPose]:
    """Views on a grid around the look-at view (φ, θ, r) of the origin: every φ and θ offset
    [deg] at every radius scale (clipped to ``radius_range``), each aimed at ``target``;
    the nearest to the given view first (smallest offsets, scale nearest 1)."""
    offsets = sorted((math.radians(o) for o in offsets_deg), key=abs)
    scales = sorted(radius_scales, key=lambda v: abs(v - 1.0))
    views = []
    for d_phi in offsets:
        for d_theta in offsets:
            for scale in scales:
                radius = float(np.clip(r * scale, *radius_range))
                position = radius * direction_from_angles(
                    phi + d_phi, float(np.clip(theta + d_theta, 1e-3, math.pi - 1e-3)))
                if np.linalg.norm(position - np.asarray(target, dtype=np.float64)) > 1e-9:
                    views.append(aimed_pose(position, target))
    return views


def five_parameter_pose(
    phi: float, theta: float, r: float, alpha: float, beta: float, centre: np.ndarray | None = None
) -> CameraPose:
    """SL pose: look-at view, then tilt α about optical x and pan β about optical y."""
    _check_finite(alpha=alpha, beta=beta)
    base = spherical_pose(phi, theta, r, centre)
    offset = Rotation.from_euler("xyz", [alpha, beta, 0.0]).as_matrix()
    return CameraPose(base.position, base.rotation @ offset)


def pose_to_five_parameters(pose: CameraPose, centre: np.ndarray | None = None) -> np.ndarray:
    """Inverse of :func:`five_parameter_pose` (α, β recovered from the residual rotation)."""
    c = np.zeros(3) if centre is None else np.asarray(centre, dtype=np.float64)
    offset = pose.position - c
    r = float(np.linalg.norm(offset))
    phi, theta = angles_from_direction(offset) if r > 1e-12 else (0.0, 0.0)
    residual = look_at_rotation(phi, theta).T @ pose.rotation
    alpha, beta, _ = Rotation.from_matrix(residual).as_euler("xyz")
    return np.array([phi, theta, r, alpha, beta])


@dataclass(frozen=True)
class ParameterBox:
    """Linear map between [-1, 1]^k (policy outputs) and intervals of view parameters."""

    low: tuple[float, ...]
    high: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.low) != len(self.high) or not self.low:
            raise ValueError("ParameterBox needs equally long, non-empty low and high")
        for lo, hi in zip(self.low, self.high):
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"ParameterBox interval [{lo}, {hi}] is empty or not finite")

    @property
    def dim(self) -> int:
        return len(self.low)

    def to_params(self, unit: np.ndarray) -> np.ndarray:
        """[-1, 1]^k -> parameters; inputs are clipped, NaN is an error."""
        a = np.asarray(unit, dtype=np.float64).reshape(self.dim)
        if not np.all(np.isfinite(a)):
            raise InvalidPoseError(f"action has NaN/inf entries: {a}")
        a = np.clip(a, -1.0, 1.0)
        lo, hi = np.asarray(self.low), np.asarray(self.high)
        return lo + (a + 1.0) * 0.5 * (hi - lo)

    def to_unit(self, params: np.ndarray) -> np.ndarray:
        p = np.asarray(params, dtype=np.float64).reshape(self.dim)
        lo, hi = np.asarray(self.low), np.asarray(self.high)
        return 2.0 * (p - lo) / (hi - lo) - 1.0


def spherical_box(max_radius: float = 1.0, min_radius: float = 0.0) -> ParameterBox:
    """φ in [0, 2π], θ in [0, π], r in [min, max]; public code: r in [0, 1.0] m."""
    return ParameterBox((0.0, 0.0, min_radius), (2.0 * math.pi, math.pi, max_radius))


def five_parameter_box(
    max_radius: float = 0.5, min_radius: float = 0.0, max_offset_angle: float = math.pi / 4
) -> ParameterBox:
    return ParameterBox(
        (0.0, 0.0, min_radius, -max_offset_angle, -max_offset_angle),
        (2.0 * math.pi, math.pi, max_radius, max_offset_angle, max_offset_angle),
    )


def position_error(a: CameraPose, b: CameraPose) -> float:
    """e_t = ||t_a - t_b|| in metres."""
    return float(np.linalg.norm(a.position - b.position))


def rotation_error(a: np.ndarray | CameraPose, b: np.ndarray | CameraPose) -> float:
    """e_ξ = arccos((trace(R_a R_b^T) - 1) / 2) in radians, clipped against rounding."""
    ra = a.rotation if isinstance(a, CameraPose) else np.asarray(a)
    rb = b.rotation if isinstance(b, CameraPose) else np.asarray(b)
    cos = (np.trace(ra @ rb.T) - 1.0) / 2.0
    return float(math.acos(float(np.clip(cos, -1.0, 1.0))))


#: The fixed first acquisition of every episode (public code: φ = 1.42, θ = 0.71, r = 0.47 m).
INITIAL_VIEW = (1.42, 0.71, 0.47)


def fibonacci_sphere(count: int) -> np.ndarray:
    """Nearly even unit directions, deterministic."""
    i = np.arange(count) + 0.5
    z = 1.0 - 2.0 * i / count
    radius = np.sqrt(1.0 - z * z)
    angle = np.pi * (1.0 + 5**0.5) * i
    return np.stack([radius * np.cos(angle), radius * np.sin(angle), z], axis=1)


def outside_cones(directions: np.ndarray, axes: np.ndarray, cos_cone: float) -> np.ndarray:
    """(N,) bool: which unit ``directions`` (N, 3) lie outside the cone around every unit
    ``axis`` (k, 3), i.e. farther than the half angle whose cosine is ``cos_cone``; all of
    them when there are no axes. The stall and revisit rules of the policies ask this."""
    directions = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    axes = np.asarray(axes, dtype=np.float64).reshape(-1, 3)
    if not len(axes):
        return np.ones(len(directions), dtype=bool)
    return (directions @ axes.T).max(axis=1) < cos_cone
