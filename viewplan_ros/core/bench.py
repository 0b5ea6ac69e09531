"""Benchmarks that print figures (not timed tests): scan simulation and state updates."""
from __future__ import annotations

import statistics
import time

import numpy as np
import open3d as o3d
import trimesh

from .inspection import InspectionEpisode, TaskConfig
from .poses import spherical_pose
from .scanner import EmbreeScanner, Scanner, raycasting_scene
from .sensor import SensorModel


def _varied_views(count: int, seed: int) -> list[tuple[float, float, float]]:
    rng = np.random.default_rng(seed)
    return [
        (float(rng.uniform(0, 2 * np.pi)), float(np.arccos(rng.uniform(-1, 1))),
         float(rng.uniform(0.36, 0.48)))
        for _ in range(count)
    ]


class _BareCast:
    """Open3D's cast alone on the scan's rays (built outside the timing): the floor a scan
    cannot beat, measured beside it so that a loaded machine moves both figures alike."""

    def __init__(self, mesh: trimesh.Trimesh, sensor: SensorModel) -> None:
        self._scene = raycasting_scene(mesh)
        self._dirs = sensor.ray_directions().astype(np.float32)
        self._rays = np.empty((len(self._dirs), 6), dtype=np.float32)
        self.ms(np.zeros(3), np.eye(3))  # builds the BVH

    def ms(self, position: np.ndarray, rotation: np.ndarray) -> float:
        self._rays[:, :3] = position
        self._rays[:, 3:] = self._dirs @ rotation.T.astype(np.float32)
        start = time.perf_counter()
        self._scene.cast_rays(o3d.core.Tensor.from_numpy(self._rays))
        return 1e3 * (time.perf_counter() - start)


def bench_scan(mesh: trimesh.Trimesh, repeats: int = 30, seed: int = 0) -> dict:
    """Median ms of one full-resolution scan (Open3D and trimesh+embreex, same rays, points
    only; Open3D also with depth and shading images, and its bare cast on the same rays) and
    of one coverage-and-state update (V2, m = 2048)."""
    scanner = Scanner(mesh)
    bare = _BareCast(mesh, scanner.sensor)
    views = [spherical_pose(*v) for v in _varied_views(repeats, seed)]
    open3d_ms, with_images_ms, cast_ms, points = [], [], [], []
    scans = []
    for pose in views:
        start = time.perf_counter()
        scan = scanner.scan(pose, images=False)
        open3d_ms.append(1e3 * (time.perf_counter() - start))
        start = time.perf_counter()
        scanner.scan(pose, images=True)
        with_images_ms.append(1e3 * (time.perf_counter() - start))
        cast_ms.append(bare.ms(pose.position, pose.rotation))
        points.append(scan.num_points)
        scans.append(scan)
    result = {
        "mesh_triangles": int(len(mesh.faces)),
        "rays_per_scan": scanner.sensor.width * scanner.sensor.height,
        "repeats": repeats,
        "median_points_per_scan": int(statistics.median(points)),
        "scan_open3d_ms": round(statistics.median(open3d_ms), 2),
        "scan_open3d_with_images_ms": round(statistics.median(with_images_ms), 2),
        "cast_open3d_only_ms": round(statistics.median(cast_ms), 2),
    }
    try:
        embree = EmbreeScanner(mesh)
    except ImportError as exc:
        result["scan_trimesh_embree_ms"] = None
        result["embree_error"] = str(exc)
    else:
        embree_ms = []
        for pose in views:
            start = time.perf_counter()
            embree.scan_points(pose)
            embree_ms.append(1e3 * (time.perf_counter() - start))
        result["scan_trimesh_embree_ms"] = round(statistics.median(embree_ms), 2)
        result["speedup_vs_embree"] = round(
            result["scan_trimesh_embree_ms"] / result["scan_open3d_ms"], 2
        )
    episode = InspectionEpisode.from_mesh(mesh, TaskConfig())
    update_ms = []
    for i, scan in enumerate(scans):
        if i % 10 == 0:
            episode.reset(seed=i)
        start = time.perf_counter()
        episode.record(scan.pose, scan.points)
        episode.observation()
        update_ms.append(1e3 * (time.perf_counter() - start))
    result["ground_truth_points"] = len(episode.ground_truth)
    result["update_coverage_and_state_ms"] = round(statistics.median(update_ms), 2)
    result["targets"] = {"scan_ms": 12.0, "speedup_vs_embree": 2.5, "update_ms": 15.0}
    return result


def bench_greedy(mesh: trimesh.Trimesh, cache_dir: str | None = None, decisions: int = 3,
                 seed: int = 0) -> dict:
    """Visibility-cache build time for one object and one greedy decision from the cache
    against scanning every candidate at full resolution (same candidates, same rule, same
    choice), on states a greedy inspection passes through."""
    import tempfile

    from .policies import scan_gains
    from .visibility import build_cache

    folder = cache_dir or tempfile.mkdtemp(prefix="viewplan_cache_")
    start = time.perf_counter()
    cache = build_cache(mesh, cache_dir=folder)
    build_s = time.perf_counter() - start
    scanner = Scanner(mesh)
    poses = [cache.pose(j) for j in range(len(cache))]
    rng = np.random.default_rng(seed)
    cache_ms, scan_ms, same = [], [], 0
    seen = cache.seen(int(rng.integers(len(cache))))
    for _ in range(decisions):
        wanted = ~seen
        start = time.perf_counter()
        fast = int(np.argmax(cache.gains(wanted)))
        cache_ms.append(1e3 * (time.perf_counter() - start))
        start = time.perf_counter()
        slow = int(np.argmax(scan_gains(scanner, poses, cache.gt_points[wanted],
                                        cache.seen_threshold)))
        scan_ms.append(1e3 * (time.perf_counter() - start))
        same += fast == slow
        seen |= cache.seen(fast)
    return {
        "mesh_triangles": int(len(mesh.faces)),
        "candidates": len(cache),
        "ground_truth_points": cache.num_points,
        "cache_build_s": round(build_s, 2),
        "cache_file_build_s": cache.build_seconds,
        "decision_cache_ms": round(statistics.median(cache_ms), 3),
        "decision_scan_all_ms": round(statistics.median(scan_ms), 1),
        "speedup": round(statistics.median(scan_ms) / statistics.median(cache_ms), 1),
        "same_choice": f"{same}/{decisions}",
        "targets": {"speedup": 50.0},
    }
