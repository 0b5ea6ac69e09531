"""Evaluate policies on the core: success rate, views to target, coverage per view.

Every policy runs through the same :class:`InspectionEnv` on the same objects and seeds, so
learned and baseline policies are compared on identical episodes; each plans camera poses
through the policy registry, exactly as it would in the planner node.
"""
from __future__ import annotations

import statistics
import time
from dataclasses import replace

import numpy as np

from ..core.coverage import chamfer, seen_mask
from ..core.inspection import TaskConfig
from ..core.policies import PolicyOptions, make_policy, policy_entry
from ..core.poses import pose_to_five_parameters
from ..core.runner import planning_request
from .envs import InspectionEnv
from .objects import ObjectSpec


def evaluate_policy(name: str, objects: list[ObjectSpec], config: TaskConfig, episodes: int,
                    seed: int = 0, checkpoint: str | None = None, progress=None,
                    action_mode: str | None = None) -> dict:
    """Run ``episodes`` episodes (objects in turn) and summarise them.

    Every policy comes from the registry and plans poses from the same planning request
    the planner node builds; ``action_mode`` (rl only): mean, sample or critic (see
    RLPolicy), None: as the checkpoint says. The result's policy name is the policy's label
    (``rl-critic``).
    """
    if episodes < 1:
        raise ValueError(f"need at least one episode, got {episodes}")
    entry = policy_entry(name)
    if config.task not in entry.tasks:
        raise ValueError(f"policy {name!r} plans only the {' / '.join(entry.tasks)} task, "
                         f"not {config.task!r}")
    env = InspectionEnv(objects, config)
    env.reset(seed=seed)
    options = PolicyOptions(task=config.task, seed=seed, checkpoint=checkpoint,
                            action_mode=action_mode,
                            target_coverage=config.reward.target_coverage)
    policy, built_for = None, None
    budget = config.reward.max_views
    rows = []
    start = time.perf_counter()
    for k in range(episodes):
        obs, info = env.reset(seed=seed + k, options={"object_index": k % len(objects)})
        if policy is None or (entry.needs_scanner and built_for is not env.scanner):
            policy = make_policy(name, replace(options, scanner=env.scanner))
            built_for = env.scanner
        policy.reset()
        coverages, views = [info["coverage"]], []
        pending: list = []
        done = False
        while not done:
            if not pending:
                pending = list(policy.plan(planning_request(env.episode)))
                if not pending:
                    break
            pose = pending.pop(0)
            obs, _, terminated, truncated, info = env.step_pose(pose)
            coverages.append(info["coverage"])
            views.append([round(float(v), 4)
                          for v in pose_to_five_parameters(pose, env.episode.centre)[:3]])
            done = terminated or truncated
        first_view = first_view_metrics(env) if config.task == "roi" else {}
        positions = [p.position for p in env.episode.poses if p is not None]
        length = float(sum(np.linalg.norm(b - a) for a, b in zip(positions[:-1], positions[1:])))
        rows.append({"episode": k, "object": info["object"], "success": bool(info["is_success"]),
                     "views": info["views"], "coverage_per_view": [round(c, 3) for c in coverages],
                     "final_coverage": round(coverages[-1], 3), "actions": views,
                     "path_length_m": round(length, 4), "rois": len(env.episode.rois),
                     **first_view})
        if progress is not None:
            progress(k + 1, episodes)
    curve = np.array([[r["coverage_per_view"][min(i, len(r["coverage_per_view"]) - 1)]
                       for i in range(budget)] for r in rows])
    successes = [r["views"] for r in rows if r["success"]]
    return {
        "policy": policy.label,
        "checkpoint": checkpoint,
        "task": config.task,
        "state": config.state,
        "episodes": episodes,
        "objects": sorted({o.name for o in objects}),
        "target_coverage": config.reward.target_coverage,
        "max_views": budget,
        "success_rate": round(float(np.mean([r["success"] for r in rows])), 4),
        "mean_views": round(float(np.mean([r["views"] for r in rows])), 3),
        "median_views": float(statistics.median([r["views"] for r in rows])),
        "mean_views_successful": round(float(np.mean(successes)), 3) if successes else None,
        "mean_final_coverage": round(float(np.mean([r["final_coverage"] for r in rows])), 3),
        "mean_path_length_m": round(float(np.mean([r["path_length_m"] for r in rows])), 4),
        "mean_coverage_per_view": [round(float(v), 3) for v in curve.mean(axis=0)],
        **_first_view_summary(rows),
        "seconds": round(time.perf_counter() - start, 2),
        "rows": rows,
    }


def first_view_metrics(env: InspectionEnv) -> dict:
    """RoI task: what the first view alone reaches (SL's single-shot metrics, SPEC §6), for
    every policy on the same RoIs: RoI coverage [%] and Chamfer distance [mm] between the RoI
    points (target) and the ground-truth points that view acquires."""
    pose = next((p for p in env.episode.poses if p is not None), None)
    truth = env.episode.ground_truth
    roi = np.unique(np.concatenate(env.episode.rois)) if env.episode.rois else np.zeros(0, int)
    if pose is None or len(roi) == 0:
        return {"first_view_roi_coverage": 0.0, "first_view_chamfer_mm": None}
    seen = seen_mask(env.scanner.scan(pose, images=False).points, truth.points,
                     truth.seen_threshold)
    distance = chamfer(truth.points[roi], truth.points[seen])
    return {"first_view_roi_coverage": round(100.0 * float(seen[roi].mean()), 2),
            "first_view_chamfer_mm": round(1e3 * distance, 2) if np.isfinite(distance) else None}


def _first_view_summary(rows: list[dict]) -> dict:
    if not rows or "first_view_roi_coverage" not in rows[0]:
        return {}
    finite = [r["first_view_chamfer_mm"] for r in rows if r["first_view_chamfer_mm"] is not None]
    return {"mean_first_view_roi_coverage": round(float(np.mean(
                [r["first_view_roi_coverage"] for r in rows])), 2),
            "mean_first_view_chamfer_mm": round(float(np.mean(finite)), 2) if finite else None}
