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
    from contextlib import nullcontext

    from .policies import scan_gains
    from .visibility import build_cache

    folder = (nullcontext(cache_dir) if cache_dir
              else tempfile.TemporaryDirectory(prefix="viewplan_cache_"))  # gone after
    with folder as where:
        start = time.perf_counter()
        cache = build_cache(mesh, cache_dir=where)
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


def bench_cell(mesh: trimesh.Trimesh, cell_path: str | None = None, views: int = 200,
               seed: int = 0) -> dict:
    """Feasibility checks of a robot cell with the object on it: median and p90 ms of
    ``Cell.feasible`` over random views around the object (each from the previous feasible
    configuration, as an inspection moves), the share feasible, IK success (a configuration
    reaching the view was found, colliding or not), the reached pose's error, path planning
    and motion time between consecutive feasible views, and the share of the coverage
    cache candidates that are reachable (``Cell.feasible_mask``)."""
    from .cell import Cell
    from .cell_planning import load_cell
    from .inspection import COVERAGE_MAX_RADIUS
    from .motion import PathError, plan_path, time_parameterize
    from .poses import position_error
    from .visibility import CandidateSpec, view_pose

    start = time.perf_counter()
    base = load_cell(cell_path) if cell_path else Cell.default()
    cell = base.with_object(mesh)
    load_s = time.perf_counter() - start
    start = time.perf_counter()
    cell.feasible(spherical_pose(0.0, 0.0, 0.45))   # builds the IK seed library
    library_s = time.perf_counter() - start
    current = cell.home
    results, feasible_configs, iterations = [], [current], []
    for phi, theta, r in _varied_views(views, seed):
        view = spherical_pose(phi, theta, r)
        before = cell.ik_iterations
        result = cell.feasible(view, current)
        iterations.append(cell.ik_iterations - before)
        results.append((view, result))
        if result.ok:
            current = result.config
            feasible_configs.append(current)
    ms = np.array([1e3 * r.seconds for _, r in results])
    ok = np.array([r.ok for _, r in results])
    # IK success: a configuration reaching the view was found (it may collide); a camera
    # body that collides at any roll never gets that far.
    ik_ok = np.array([r.ok or r.reason.startswith("outside joint limits") or (
        r.reason.startswith("collision:") and "any roll" not in r.reason) for _, r in results])
    # Time per IK iteration (collision checks included): the work count ik_iterations_median
    # does not depend on the machine's load, this figure shows the load.
    ms_per_iteration = float(np.sum(ms)) / max(int(np.sum(iterations)), 1)
    pos_mm = [1e3 * position_error(r.camera, v) for v, r in results if r.ok]
    axis_deg = [float(np.degrees(np.arccos(np.clip(r.camera.optical_axis @ v.optical_axis,
                                                   -1.0, 1.0)))) for v, r in results if r.ok]
    plan_ms, motion_s, path_errors = [], [], 0
    for a, b in zip(feasible_configs[:-1], feasible_configs[1:]):
        start = time.perf_counter()
        try:
            waypoints = plan_path(cell, a, b)
        except PathError:
            path_errors += 1
            continue
        plan_ms.append(1e3 * (time.perf_counter() - start))
        motion_s.append(time_parameterize(cell, waypoints).duration)
    candidates = CandidateSpec.for_task("coverage", COVERAGE_MAX_RADIUS).views(
        mesh.vertices, SensorModel())
    start = time.perf_counter()
    mask = cell.feasible_mask([view_pose(p) for p in candidates])
    mask_s = time.perf_counter() - start
    return {
        "cell": cell.name,
        "views": int(views),
        "cell_load_s": round(load_s, 3),
        "ik_seed_library_s": round(library_s, 3),
        "feasibility_median_ms": round(float(np.median(ms)), 2),
        "feasibility_p90_ms": round(float(np.percentile(ms, 90)), 2),
        "feasibility_median_ms_feasible": round(float(np.median(ms[ok])), 2) if ok.any() else None,
        "feasibility_median_ms_infeasible": (round(float(np.median(ms[~ok])), 2)
                                             if (~ok).any() else None),
        "ik_iterations_median": float(np.median(iterations)),
        "feasibility_ms_per_ik_iteration": round(ms_per_iteration, 4),
        "share_feasible": round(float(ok.mean()), 3),
        "ik_success": round(float(ik_ok.mean()), 3),
        "reached_position_error_max_mm": round(max(pos_mm), 4) if pos_mm else None,
        "reached_axis_error_max_deg": round(max(axis_deg), 4) if axis_deg else None,
        "plan_path_median_ms": round(float(np.median(plan_ms)), 2) if plan_ms else None,
        "motion_time_median_s": round(float(np.median(motion_s)), 3) if motion_s else None,
        "path_errors": path_errors,
        "coverage_candidates": int(len(candidates)),
        "coverage_candidates_reachable": round(float(mask.mean()), 3),
        "feasible_mask_s": round(mask_s, 2),
        "targets": {"feasibility_median_ms": 5.0},
    }
