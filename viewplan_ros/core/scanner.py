"""Ray-casting scan simulation: one ray per pixel, first hit, working-range filter."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import open3d as o3d
import trimesh

from .poses import CameraPose, fibonacci_sphere
from .sensor import SensorModel


@dataclass
class ScanResult:
    """One acquisition. ``points`` are world-frame hits in range, row-major pixel order.

    ``depth`` is the optical-axis (z) depth per pixel in metres, NaN where nothing returns
    (REP 118); ``intensity`` is a Lambertian shading (uint8) standing in for the colour
    channel; ``pixel_index`` maps each point to its flat pixel index.
    """

    pose: CameraPose
    points: np.ndarray
    depth: np.ndarray | None
    intensity: np.ndarray | None
    pixel_index: np.ndarray
    sensor: SensorModel
    inside_object: bool = False
    info: dict = field(default_factory=dict)

    @property
    def num_points(self) -> int:
        return int(len(self.points))

    def points_in_camera_frame(self) -> np.ndarray:
        return (self.points - self.pose.position) @ self.pose.rotation


class Scanner:
    """Simulated depth camera over one mesh (Open3D ``RaycastingScene``).

    The BVH is built lazily by Open3D on the first cast, so the constructor casts once to
    keep that cost (15-290 ms) out of the first real acquisition.
    """

    #: Probe rays used to detect a camera placed inside a closed object.
    _INSIDE_PROBES = 26

    def __init__(self, mesh: trimesh.Trimesh, sensor: SensorModel | None = None) -> None:
        if len(mesh.faces) == 0:
            raise ValueError("cannot scan a mesh without triangles")
        self.mesh = mesh
        self.sensor = sensor or SensorModel()
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(mesh.vertices, dtype=np.float32)),
            o3d.core.Tensor(np.ascontiguousarray(mesh.faces, dtype=np.uint32)),
        )
        self._directions_cam32 = self.sensor.ray_directions().astype(np.float32)
        self._z_of_direction = self._directions_cam32[:, 2].astype(np.float64)
        self._rays = np.empty((len(self._directions_cam32), 6), dtype=np.float32)
        self._probe_dirs = fibonacci_sphere(self._INSIDE_PROBES)
        self.cast_rays(np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]))  # warm the BVH up

    def cast_rays(self, origins: np.ndarray, directions: np.ndarray) -> dict[str, np.ndarray]:
        """First hits of arbitrary unit rays: distance (inf on miss), normal, triangle id."""
        rays = np.empty((len(directions), 6), dtype=np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = directions
        hits = self._scene.cast_rays(o3d.core.Tensor(rays))
        return {
            "t_hit": hits["t_hit"].numpy(),
            "normals": hits["primitive_normals"].numpy(),
            "triangle": hits["primitive_ids"].numpy(),
        }

    def is_inside(self, position: np.ndarray) -> bool:
        """True when the point sees only back faces all around (inside a closed solid)."""
        origins = np.broadcast_to(np.asarray(position, dtype=np.float64), self._probe_dirs.shape)
        hits = self.cast_rays(origins, self._probe_dirs)
        hit = np.isfinite(hits["t_hit"])
        if not np.all(hit):
            return False
        back = np.einsum("ij,ij->i", hits["normals"], self._probe_dirs) > 0.0
        return bool(np.mean(back) > 0.9)

    def scan(
        self, pose: CameraPose, sensor: SensorModel | None = None, images: bool = True
    ) -> ScanResult:
        """Acquire from ``pose``; a camera inside the object returns an empty scan.

        ``images=False`` skips the depth and shading images (``None`` in the result): the
        learning environments and planners need only the points.

        Work stays in float32 on a preallocated ray buffer and touches only the hits: the
        cast itself is ~5 ms of a 430 x 300 scan, so array bookkeeping would dominate.
        """
        sensor = sensor or self.sensor
        if sensor == self.sensor:
            dirs_cam, z_of_dir, rays = self._directions_cam32, self._z_of_direction, self._rays
        else:
            dirs_cam = sensor.ray_directions().astype(np.float32)
            z_of_dir = dirs_cam[:, 2]
            rays = np.empty((len(dirs_cam), 6), dtype=np.float32)
        if self.is_inside(pose.position):
            return _empty_scan(pose, sensor, inside=True)
        np.matmul(dirs_cam, pose.rotation.T.astype(np.float32), out=rays[:, 3:])
        rays[:, :3] = pose.position
        hits = self._scene.cast_rays(o3d.core.Tensor.from_numpy(rays))
        distance = hits["t_hit"].numpy()
        valid = (distance >= sensor.near) & (distance <= sensor.far)  # inf (miss) fails too
        pixel_index = np.flatnonzero(valid)
        dist = distance[pixel_index].astype(np.float64)
        dirs_hit = rays[pixel_index, 3:].astype(np.float64)
        points = pose.position + dirs_hit * dist[:, None]
        shape = (sensor.height, sensor.width)
        if not images:
            return ScanResult(pose, points, None, None, pixel_index, sensor)
        depth = np.full(len(distance), np.nan)
        depth[pixel_index] = dist * z_of_dir[pixel_index]
        normals = hits["primitive_normals"].numpy()[pixel_index]
        cos = np.abs(np.einsum("ij,ij->i", normals, dirs_hit))
        intensity = np.zeros(len(distance), dtype=np.uint8)
        intensity[pixel_index] = (40.0 + 215.0 * cos).astype(np.uint8)
        return ScanResult(
            pose=pose,
            points=points,
            depth=depth.reshape(shape),
            intensity=intensity.reshape(shape),
            pixel_index=pixel_index,
            sensor=sensor,
        )


def _empty_scan(pose: CameraPose, sensor: SensorModel, inside: bool) -> ScanResult:
    shape = (sensor.height, sensor.width)
    return ScanResult(
        pose=pose,
        points=np.zeros((0, 3)),
        depth=np.full(shape, np.nan),
        intensity=np.zeros(shape, dtype=np.uint8),
        pixel_index=np.zeros(0, dtype=np.int64),
        sensor=sensor,
        inside_object=inside,
    )


class EmbreeScanner:
    """The same first-hit casting with trimesh + embreex: the paper code's path, for benchmarks."""

    def __init__(self, mesh: trimesh.Trimesh, sensor: SensorModel | None = None) -> None:
        from trimesh.ray.ray_pyembree import RayMeshIntersector  # needs embreex

        self.sensor = sensor or SensorModel()
        self._intersector = RayMeshIntersector(mesh)
        self._directions_cam = self.sensor.ray_directions()
        self._intersector.intersects_first(np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]))

    def scan_points(self, pose: CameraPose) -> np.ndarray:
        dirs = self._directions_cam @ pose.rotation.T
        origins = np.broadcast_to(pose.position, dirs.shape)
        locations, ray_index, _ = self._intersector.intersects_location(
            origins, dirs, multiple_hits=False
        )
        distance = np.linalg.norm(locations - pose.position, axis=1)
        keep = (distance >= self.sensor.near) & (distance <= self.sensor.far)
        return locations[keep]
