"""Evaluate policies on the core: success rate, views to target, coverage per view.

Every policy runs through the same :class:`InspectionEnv` on the same objects and seeds, so
learned and baseline policies are compared on identical episodes. Baselines that plan
poses (greedy, heuristic) are turned into the env's (φ, θ, r) actions exactly (their poses
are look-at views).
"""
from __future__ import annotations

import statistics
import time

import numpy as np

from ..core.coverage import chamfer, seen_mask
from ..core.inspection import TaskConfig
from ..core.policies import BASELINE_POLICIES, make_baseline_policy
from ..core.poses import pose_to_five_parameters
from ..core.runner import planning_request
from .envs import InspectionEnv
from .objects import ObjectSpec

EVAL_POLICIES = BASELINE_POLICIES + ("rl", "sl")


def policy_function(name: str, env: InspectionEnv, checkpoint: str | None, seed: int,
                    action_mode: str | None = None):
    """``obs -> action`` for a policy name; baselines read what they need from the env."""
    if name == "sl":
        from .sl_policy import DEFAULT_SL_CHECKPOINT, SLPolicy

        planner = SLPolicy(checkpoint or DEFAULT_SL_CHECKPOINT,
                           env.config.reward.target_coverage)
        queue: list = []

        def plan_pose(_obs: np.ndarray):
            if not queue:
                queue.extend(planner.plan(planning_request(env.episode)))
            return queue.pop(0)

        plan_pose.reset = queue.clear  # a new episode drops what is left of the old plan
        return plan_pose
    if name == "rl":
        from .policy_io import DEFAULT_CHECKPOINTS, RLPolicy

        policy = RLPolicy(checkpoint or DEFAULT_CHECKPOINTS[env.config.task], seed=seed,
                          mode=action_mode)
        return policy.action
    if name not in BASELINE_POLICIES:
        raise ValueError(f"unknown policy {name!r}; choose one of {EVAL_POLICIES}")
    holder: dict = {}

    def act(obs: np.ndarray) -> np.ndarray:
        if name == "random":
            return env.np_random.uniform(-1, 1, 3)
        if holder.get("scanner") is not env.scanner:
            holder["scanner"] = env.scanner
            holder["policy"] = make_baseline_policy(name, env.scanner, seed=seed)
        pose = holder["policy"].plan(planning_request(env.episode))[0]
        return env.box.to_unit(pose_to_five_parameters(pose, env.episode.centre)[:3])

    return act


def evaluate_policy(name: str, objects: list[ObjectSpec], config: TaskConfig, episodes: int,
                    seed: int = 0, checkpoint: str | None = None, progress=None,
                    action_mode: str | None = None) -> dict:
    """Run ``episodes`` episodes (objects in turn) and summarise them.

    ``action_mode`` (rl only): mean, sample or critic (see RLPolicy); None: as the checkpoint
    says. The result's policy name carries the mode (``rl-critic``).
    """
    env = InspectionEnv(objects, config)
    env.reset(seed=seed)
    act = policy_function(name, env, checkpoint, seed, action_mode)
    budget = config.reward.max_views
    rows = []
    start = time.perf_counter()
    for k in range(episodes):
        obs, info = env.reset(seed=seed + k, options={"object_index": k % len(objects)})
        if hasattr(act, "reset"):
            act.reset()
        coverages, views = [info["coverage"]], []
        done = False
        while not done:
            if name == "sl":
                pose = act(obs)
                obs, _, terminated, truncated, info = env.step_pose(pose)
                params = pose_to_five_parameters(pose, env.episode.centre)[:3]
            else:
                action = act(obs)
                obs, _, terminated, truncated, info = env.step(action)
                params = env.box.to_params(action)
            coverages.append(info["coverage"])
            views.append([round(float(v), 4) for v in params])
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
        "policy": f"rl-{act.__self__.mode}" if name == "rl" else name,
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
