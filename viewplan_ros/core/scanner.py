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


def raycasting_scene(mesh: trimesh.Trimesh, *others: trimesh.Trimesh
                     ) -> o3d.t.geometry.RaycastingScene:
    """Open3D scene of the mesh (float32 vertices; geometry id 0) and of ``others`` (ids
    1, 2, ...); its BVH is built on the first cast."""
    scene = o3d.t.geometry.RaycastingScene()
    for body in (mesh, *others):
        scene.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(body.vertices, dtype=np.float32)),
            o3d.core.Tensor(np.ascontiguousarray(body.faces, dtype=np.uint32)),
        )
    return scene


class _RayGrid:
    """Per-optics ray setup, built once: camera-frame directions with a homogeneous 1 column
    (one 4 x 6 product then writes origins and directions of every ray) and the ray buffer,
    whose last rows are the inside-object probes, so that one cast serves both."""

    def __init__(self, sensor: SensorModel, probe_dirs: np.ndarray) -> None:
        dirs = sensor.ray_directions().astype(np.float32)
        self.pixels = len(dirs)
        self.dirs_h = np.ones((self.pixels, 4), dtype=np.float32)
        self.dirs_h[:, :3] = dirs
        self.z_of_direction = dirs[:, 2].astype(np.float64)
        self.rays = np.empty((self.pixels + len(probe_dirs), 6), dtype=np.float32)
        self.rays[self.pixels:, 3:] = probe_dirs
        self.transform = np.zeros((4, 6), dtype=np.float32)

    def set_pose(self, pose: CameraPose) -> np.ndarray:
        """Fill the buffer for ``pose``: pixel rays [o, R d], probes from the same origin."""
        self.transform[:3, 3:] = pose.rotation.T
        self.transform[3, :3] = pose.position
        np.matmul(self.dirs_h, self.transform, out=self.rays[: self.pixels])
        self.rays[self.pixels:, :3] = pose.position
        return self.rays


class Scanner:
    """Simulated depth camera over one mesh (Open3D ``RaycastingScene``).

    The BVH is built lazily by Open3D on the first cast, so the constructor casts once to
    keep that cost (15-290 ms) out of the first real acquisition. ``seed`` seeds this
    scanner's own generator for the depth noise (``SensorModel.depth_noise_std``); see
    :meth:`seed`. One scanner reuses one ray buffer: do not scan from two threads at once.

    ``occluders`` (a mesh in the same frame, e.g. a robot cell's turntable,
    ``Cell.occluders``) are in the scene but are not the object: a ray whose first hit is
    an occluder returns nothing, as one that misses, so the object is seen only where the
    cell leaves it visible. The points are always object surface, whatever else is there.
    """

    #: Probe rays used to detect a camera placed inside a closed object.
    _INSIDE_PROBES = 26
    #: Ray grids kept for sensors other than the scanner's own (planners' scaled sensors).
    _GRID_CACHE = 4

    def __init__(self, mesh: trimesh.Trimesh, sensor: SensorModel | None = None,
                 seed: int | None = 0, occluders: trimesh.Trimesh | None = None) -> None:
        if len(mesh.faces) == 0:
            raise ValueError("cannot scan a mesh without triangles")
        if occluders is not None and (len(occluders.faces) == 0 or not np.all(
                np.isfinite(occluders.vertices))):
            raise ValueError("occluders need triangles with finite vertices")
        self.mesh = mesh
        self.occluders = occluders
        self.sensor = sensor or SensorModel()
        self._rng = np.random.default_rng(seed)
        self._scene = raycasting_scene(mesh, *(() if occluders is None else (occluders,)))
        self._probe_dirs = fibonacci_sphere(self._INSIDE_PROBES)
        self._grid = _RayGrid(self.sensor, self._probe_dirs)
        self._other_grids: dict[tuple, _RayGrid] = {}
        self.cast_rays(np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]))  # warm the BVH up

    def seed(self, seed: int | None) -> None:
        """Restart the depth-noise generator: the same seed gives the same noisy scans."""
        self._rng = np.random.default_rng(seed)

    def cast_rays(self, origins: np.ndarray, directions: np.ndarray) -> dict[str, np.ndarray]:
        """First hits of arbitrary unit rays in the scene (object and occluders): distance
        (inf on miss), normal, triangle id, and whether the hit is on the object (the
        triangle ids index the object's faces there)."""
        rays = np.empty((len(directions), 6), dtype=np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = directions
        hits = self._scene.cast_rays(o3d.core.Tensor(rays))
        return {
            "t_hit": hits["t_hit"].numpy(),
            "normals": hits["primitive_normals"].numpy(),
            "triangle": hits["primitive_ids"].numpy(),
            "object": hits["geometry_ids"].numpy() == 0,
        }

    def is_inside(self, position: np.ndarray) -> bool:
        """True when the point sees only back faces all around (inside a closed solid: the
        object or an occluder)."""
        origins = np.broadcast_to(np.asarray(position, dtype=np.float64), self._probe_dirs.shape)
        hits = self.cast_rays(origins, self._probe_dirs)
        return self._probes_inside(hits["t_hit"], hits["normals"])

    def _probes_inside(self, t_hit: np.ndarray, normals: np.ndarray) -> bool:
        """The inside test on the probe rays' hits (all hit, over 90 % of them back faces)."""
        if not np.all(np.isfinite(t_hit)):
            return False
        back = np.einsum("ij,ij->i", normals, self._probe_dirs) > 0.0
        return bool(np.mean(back) > 0.9)

    def _ray_grid(self, sensor: SensorModel) -> _RayGrid:
        """The ray setup of ``sensor``'s optics (noise and range do not change the rays)."""
        key = (sensor.width, sensor.height, sensor.fov_x_deg, sensor.fov_y_deg)
        own = self.sensor
        if key == (own.width, own.height, own.fov_x_deg, own.fov_y_deg):
            return self._grid
        grid = self._other_grids.pop(key, None) or _RayGrid(sensor, self._probe_dirs)
        self._other_grids[key] = grid  # most recently used last
        while len(self._other_grids) > self._GRID_CACHE:
            del self._other_grids[next(iter(self._other_grids))]
        return grid

    def scan(
        self, pose: CameraPose, sensor: SensorModel | None = None, images: bool = True
    ) -> ScanResult:
        """Acquire from ``pose``; a camera inside the object (or an occluder) returns an
        empty scan, and pixels whose ray hits an occluder first return nothing.

        ``images=False`` skips the depth and shading images (``None`` in the result): the
        learning environments and planners need only the points. With
        ``sensor.depth_noise_std > 0`` each returned range gets Gaussian noise from this
        scanner's generator (points and depth move along their rays; the range test uses
        the true range, so the set of returning pixels does not depend on the noise).

        One cast per scan (the inside-object probes ride in the same buffer, filled by one
        matrix product, see ``_RayGrid``); afterwards only the hits are touched. Open3D's
        cast is most of the time (about 11 ms of a 430 x 300 scan on 2 cores).
        """
        sensor = sensor or self.sensor
        grid = self._ray_grid(sensor)
        rays = grid.set_pose(pose)
        hits = self._scene.cast_rays(o3d.core.Tensor.from_numpy(rays))
        t_hit = hits["t_hit"].numpy()
        n = grid.pixels
        if self._probes_inside(t_hit[n:], hits["primitive_normals"].numpy()[n:]):
            return _empty_scan(pose, sensor, inside=True)
        distance = t_hit[:n]
        returns = (distance >= sensor.near) & (distance <= sensor.far)
        if self.occluders is not None:  # the occluders' surface is not the object's
            returns &= hits["geometry_ids"].numpy()[:n] == 0
        pixel_index = np.flatnonzero(returns)
        dist = distance[pixel_index].astype(np.float64)  # inf (miss) fails the test above
        if sensor.depth_noise_std > 0.0:
            dist += self._rng.normal(0.0, sensor.depth_noise_std, len(dist))
            np.maximum(dist, 0.0, out=dist)  # a range is never negative
        dirs_hit = rays[pixel_index, 3:].astype(np.float64)
        if not images:
            dirs_hit *= dist[:, None]  # in place: the directions are not needed any more
            dirs_hit += pose.position
            return ScanResult(pose, dirs_hit, None, None, pixel_index, sensor)
        points = dirs_hit * dist[:, None]
        points += pose.position
        shape = (sensor.height, sensor.width)
        depth = np.full(n, np.nan)
        depth[pixel_index] = dist * grid.z_of_direction[pixel_index]
        normals = hits["primitive_normals"].numpy()[pixel_index]
        cos = np.abs(np.einsum("ij,ij->i", normals, dirs_hit))
        intensity = np.zeros(n, dtype=np.uint8)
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
