"""Evaluate policies on the core: success rate, views to target, coverage per view.

Every policy runs through the same :class:`InspectionEnv` on the same objects and seeds, so
learned and baseline policies are compared on identical episodes; each plans camera poses
through the policy registry, exactly as it would in the planner node.

Under a robot cell (``cell=``) every policy is wrapped as the planner node wraps it
(``core.cell_planning.CellPolicy``), every view is scanned among the cell's occluders (its
turntable), the optimum and greedy are restricted to the feasible candidates, and each
episode also reports its cycle time (motion + capture), joint path length, replaced views
and how far its coverage stays below what the cell can reach.
"""
from __future__ import annotations

import statistics
import time
from dataclasses import replace

import numpy as np

from ..core.cell_planning import CellObjects, CellPolicy, FeasibleCandidates, cycle_time
from ..core.coverage import chamfer, seen_mask
from ..core.inspection import TaskConfig
from ..core.policies import (
    RL_STALL, PolicyOptions, check_policy_task, make_policy, policy_entry,
)
from ..core.poses import pose_to_five_parameters
from ..core.runner import planning_request
from .envs import InspectionEnv
from .objects import ObjectSpec


class Limits:
    """The optimum of every episode, from each object's visibility cache (built once).

    Coverage task: per object, the fewest views that reach the target given the fixed first
    view every policy must take (and the free optimum without it); RoI task: per episode,
    for its RoIs. Memoised, so several policies on the same episodes cost one solve each.

    :param time_limit: seconds per optimum; beyond it the best plan and the proven bound
        are reported with their gap.
    :param cell: a robot cell (``core.cell.Cell``): the optimum among its feasible
        candidates only, and the coverage they reach, from caches built among the cell's
        occluders as the env scans (the env must run under the same cell).
    """

    def __init__(self, config: TaskConfig, cache_dir: str | None = None,
                 time_limit: float = 30.0, progress=None, cell=None) -> None:
        self.config, self.cache_dir, self.time_limit = config, cache_dir, time_limit
        self.progress = progress
        self.cell = cell
        self._caches: dict = {}
        self._solved: dict = {}
        self._feasible: dict[str, FeasibleCandidates] = {}

    def candidates(self, env: InspectionEnv) -> FeasibleCandidates:
        """The feasible candidates of the env's current object in its cell (built once)."""
        name = env.object.name
        if name not in self._feasible:
            self._feasible[name] = FeasibleCandidates(env.object_cell, env.scanner.mesh,
                                                      self.cache_dir)
        return self._feasible[name]

    @property
    def cached_objects(self) -> list[str]:
        """Objects whose cache is loaded (each built or read once)."""
        return list(self._caches)

    def cache(self, env: InspectionEnv):
        """The visibility cache of the env's current object (its ground truth, checked)."""
        from ..core.visibility import CandidateSpec, build_cache

        name = env.object.name
        if name not in self._caches:
            config = self.config
            cache = build_cache(env.scanner.mesh, config.sensor, config.coverage,
                                CandidateSpec.for_task(config.task, config.max_radius),
                                gt_seed=0, cache_dir=self.cache_dir,
                                progress=self.progress and (lambda d, n: self.progress(name, d, n)),
                                occluders=env.scanner.occluders)
            if not np.array_equal(cache.gt_points, env.episode.ground_truth.points):
                raise RuntimeError(f"visibility cache of {name} has another ground truth")
            self._caches[name] = cache
        return self._caches[name]

    def of_episode(self, env: InspectionEnv) -> dict:
        """Optimum of the episode env was just reset to (before any planned view)."""
        from ..core.optimum import minimum_views

        cache = self.cache(env)
        episode = env.episode
        required = episode.tracker.required
        target = episode.config.reward.target_coverage
        given = [episode.tracker.seen.copy()] if episode.views else []
        mask = None
        if self.cell is not None:
            if env.object_cell is None:
                raise ValueError("limits under a cell need the episodes run under that cell")
            mask = self.candidates(env).mask(cache)
        key = (cache.key, target, required.tobytes(), given[0].tobytes() if given else b"",
               b"" if mask is None else np.packbits(mask).tobytes())
        if key not in self._solved:
            best = minimum_views(cache, target, required=required, given=given,
                                 time_limit=self.time_limit, candidates=mask)
            free = best if not given else minimum_views(cache, target, required=required,
                                                        time_limit=self.time_limit,
                                                        candidates=mask)
            self._solved[key] = {"optimum": best.to_dict(), "free": free.to_dict()}
        solved = self._solved[key]
        best, budget = solved["optimum"], episode.config.reward.max_views
        reachable = best["reachable"] and best["lower_bound"] <= budget
        out = {"optimum_views": best["best_views"], "optimum_lower_bound": best["lower_bound"],
               "optimum_proven": best["proven"], "free_optimum_views": solved["free"][
                   "best_views"], "reachable_coverage": best["reachable_coverage"],
               "target_reachable": bool(reachable), "candidates": len(cache),
               "cache_build_s": cache.build_seconds}
        if episode.rois:  # the limit of SL's single-shot metric: the best one candidate
            gains = cache.gains(required)  # required: the union of the RoIs
            gains = gains if mask is None else gains[mask]
            out["best_first_view_roi_coverage"] = round(
                100.0 * float(gains.max()) / float(required.sum()), 2) if len(gains) else 0.0
        if mask is not None:
            out.update(feasible_candidates=int(mask.sum()),
                       free_space_reachable_coverage=round(cache.reachable_coverage(required), 3))
        return out


def check_policies(names: list[str], config: TaskConfig,
                   checkpoints: dict[str, str | None] | None = None, **serving) -> None:
    """Before the first episode of several policies: each plans ``config``'s task, and each
    that reads a checkpoint (``checkpoints[name]``, else the shipped one) loads it with the
    ``serving`` options (action_mode, sl_mode, rl_stall, critic_draws), so a bad one fails
    at once, not after the other policies' episodes."""
    for name in names:
        check_policy_task(name, config.task)
        entry = policy_entry(name)
        if entry.needs_checkpoint and not entry.needs_scanner:
            make_policy(name, PolicyOptions(
                task=config.task, checkpoint=(checkpoints or {}).get(name),
                target_coverage=config.reward.target_coverage, **serving))


def evaluate_policy(name: str, objects: list[ObjectSpec], config: TaskConfig, episodes: int,
                    seed: int = 0, checkpoint: str | None = None, progress=None,
                    action_mode: str | None = None, limits: Limits | None = None,
                    cache_dir: str | None = None, cell=None, audit_cell=None,
                    sl_mode: str | None = None,
                    rl_stall: tuple[float, float] = RL_STALL, critic_draws: int = 0,
                    policy_seed: int | None = None, cache_progress=None) -> dict:
    """Run ``episodes`` episodes (objects in turn) and summarise them.

    Every policy comes from the registry and plans poses from the same planning request
    the planner node builds; ``action_mode`` (rl only): mean, sample or critic (see
    RLPolicy), None: as the checkpoint says; ``sl_mode`` (sl only): regress, aim or search
    (see SLPolicy); ``rl_stall`` (rl only): the stall rule's cone [deg] and gain;
    ``critic_draws`` (rl, critic serving): the actor draws ranked (0: as shipped);
    ``policy_seed``: the policy's own draws (rl, random; None: ``seed``), so that the same
    episodes can be run with other draws to see how much a figure owes to them. The
    result's policy name is the policy's label (``rl-critic``). With ``limits`` every
    episode also gets its optimum, and the summary the views over optimum and the
    episodes whose target no plan reaches (reported apart, not hidden in the
    success rate). ``cache_dir``: where greedy finds visibility caches; each object's is
    built first where missing (``cache_progress(name, done, total)`` reports it), so greedy
    is the same reference whatever the folder held (its coarser fallback scan took 3.84
    views on 160 validation parts, the caches 3.52).
    ``cell``: run under this robot cell (module docstring; ``limits`` must be of the same
    cell). ``audit_cell``: run in free space, but count the views this cell could take as
    proposed (``executable_share``).
    """
    if episodes < 1:
        raise ValueError(f"need at least one episode, got {episodes}")
    entry = policy_entry(name)
    check_policy_task(name, config.task)
    if limits is not None and limits.cell is not cell:
        raise ValueError("limits and the evaluation must be of the same cell (or both free)")
    env = InspectionEnv(objects, config, cell=cell)
    env.reset(seed=seed)
    # greedy plans on each object's full cache: build it where missing, as limits does
    caches = (limits or Limits(config, cache_dir, progress=cache_progress, cell=cell)
              if entry.plans_on_cache else None)
    feasible: dict[str, FeasibleCandidates] = {}
    audit = CellObjects(audit_cell) if audit_cell is not None else None
    options = PolicyOptions(task=config.task, seed=seed if policy_seed is None else policy_seed,
                            checkpoint=checkpoint,
                            cache_dir=limits.cache_dir if limits else cache_dir,
                            action_mode=action_mode, sl_mode=sl_mode, rl_stall=rl_stall,
                            critic_draws=critic_draws,
                            target_coverage=config.reward.target_coverage)
    policy, built_for = None, None
    budget = config.reward.max_views
    rows = []
    start = time.perf_counter()
    for k in range(episodes):
        obs, info = env.reset(seed=seed + k, options={"object_index": k % len(objects)})
        if caches is not None:
            caches.cache(env)  # built or read once per object; greedy finds it by its key
        if policy is None or (entry.needs_scanner and built_for is not env.scanner):
            policy = make_policy(name, replace(options, scanner=env.scanner))
            built_for = env.scanner
        planner = policy
        if cell is not None:  # as the planner node serves it: feasible views of this object
            if limits is not None:
                candidates = limits.candidates(env)
            else:
                if env.object.name not in feasible:
                    feasible[env.object.name] = FeasibleCandidates(
                        env.object_cell, env.scanner.mesh, options.cache_dir)
                candidates = feasible[env.object.name]
            planner = CellPolicy(policy, env.object_cell, candidates)
        planner.reset()
        limit = limits.of_episode(env) if limits is not None else {}
        coverages, views, replaced, executable = [info["coverage"]], [], 0, []
        pending: list = []
        done = False
        while not done:
            if not pending:
                request = planning_request(env.episode, env.joints)
                pending = (planner.plan_realised(request) if cell is not None
                           else list(planner.plan(request)))
                if not pending:
                    break
            item = pending.pop(0)
            pose, joints = (item.camera, item.config) if cell is not None else (item, None)
            replaced += bool(cell is not None and item.replaced)
            if audit is not None:
                body = audit.for_mesh(env.object.name, env.scanner.mesh)
                executable.append(body.feasible(pose).ok)
            obs, _, terminated, truncated, info = env.step_pose(pose, joints)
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
                     **first_view, **limit})
        if cell is not None:
            reach = min(config.reward.target_coverage, limit.get("reachable_coverage", 100.0))
            rows[-1].update(cycle=cycle_time(env.object_cell, env.configs).to_dict(),
                            replaced_views=replaced,
                            coverage_short_of_reachable=round(max(0.0, reach - coverages[-1]),
                                                              3) if limit else None)
        if audit is not None:
            rows[-1]["executable_views"] = int(sum(executable))
        if limit and limit["optimum_views"] is not None and info["is_success"]:
            # over the optimum only where the target was reached: a failed episode's views
            # are the budget, and failures are counted apart (success_rate_reachable)
            rows[-1]["views_over_optimum"] = info["views"] - limit["optimum_views"]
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
        "state_points": config.state_points,  # what the figures depend on: say it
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
        **_limits_summary(rows),
        **_cell_summary(rows, cell or audit_cell),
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


def _limits_summary(rows: list[dict]) -> dict:
    """Optimum, views over it and success on the episodes whose target is reachable."""
    if not rows or "target_reachable" not in rows[0]:
        return {}
    reachable = [r for r in rows if r["target_reachable"]]
    over = [r["views_over_optimum"] for r in reachable if "views_over_optimum" in r]
    return {
        "mean_optimum_views": round(float(np.mean([r["optimum_views"] for r in reachable])), 3)
        if reachable else None,
        "mean_free_optimum_views": round(float(np.mean(
            [r["free_optimum_views"] for r in reachable])), 3) if reachable else None,
        "optimum_proven_share": round(float(np.mean([r["optimum_proven"] for r in reachable])),
                                      3) if reachable else None,
        "mean_views_over_optimum": round(float(np.mean(over)), 3) if over else None,
        "reachable_episodes": len(reachable),
        "unreachable_episodes": len(rows) - len(reachable),
        "success_rate_reachable": round(float(np.mean([r["success"] for r in reachable])), 4)
        if reachable else None,
        "mean_reachable_coverage": round(float(np.mean([r["reachable_coverage"] for r in rows])),
                                         3),
    }


def _cell_summary(rows: list[dict], cell) -> dict:
    """Cycle time, joint path, replaced views and the coverage left below what the cell
    reaches (under a cell); the share of views a cell could take (a free-space audit)."""
    if not rows or cell is None:
        return {}
    out: dict = {"cell": cell.name}
    if "executable_views" in rows[0]:
        taken = sum(len(r["actions"]) for r in rows)
        out["executable_share"] = round(sum(r["executable_views"] for r in rows) / max(taken, 1),
                                        4)
        return out
    for key in ("motion_time_s", "capture_time_s", "cycle_time_s", "joint_path_length_rad"):
        out[f"mean_{key}"] = round(float(np.mean([r["cycle"][key] for r in rows])), 3)
    out["blocked_moves"] = sum(len(r["cycle"]["blocked_moves"]) for r in rows)
    views = sum(r["cycle"]["views"] for r in rows)
    out["replaced_share"] = round(sum(r["replaced_views"] for r in rows) / max(views, 1), 4)
    short = [r["coverage_short_of_reachable"] for r in rows
             if r.get("coverage_short_of_reachable") is not None]
    if short:
        out["mean_coverage_short_of_reachable"] = round(float(np.mean(short)), 3)
        out["max_coverage_short_of_reachable"] = round(float(np.max(short)), 3)
    return out


def _first_view_summary(rows: list[dict]) -> dict:
    if not rows or "first_view_roi_coverage" not in rows[0]:
        return {}
    finite = [r["first_view_chamfer_mm"] for r in rows if r["first_view_chamfer_mm"] is not None]
    best = [r["best_first_view_roi_coverage"] for r in rows
            if "best_first_view_roi_coverage" in r]
    return {"mean_first_view_roi_coverage": round(float(np.mean(
                [r["first_view_roi_coverage"] for r in rows])), 2),
            "mean_first_view_chamfer_mm": round(float(np.mean(finite)), 2) if finite else None,
            **({"mean_best_first_view_roi_coverage": round(float(np.mean(best)), 2)}
               if best else {})}
