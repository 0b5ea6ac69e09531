"""The limits report: every object set's optimum next to every policy (README, limits.json).

For each set (test motors, test parts, the shared real meshes) and each policy the same
episodes are run with :class:`evaluation.Limits`, so each row says how far the policy is
from the best possible plan for those objects, and which targets no plan reaches.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

from ..core.inspection import TaskConfig
from .evaluation import Limits, evaluate_policy
from .objects import ObjectSpec

#: Figures of a policy's result that go into the table (and limits.json).
COLUMNS = ("success_rate", "success_rate_reachable", "mean_views", "mean_optimum_views",
           "mean_free_optimum_views", "mean_views_over_optimum", "unreachable_episodes",
           "mean_final_coverage", "mean_reachable_coverage", "optimum_proven_share")


def limits_report(sets: dict[str, list[ObjectSpec]], policies: list[str], config: TaskConfig,
                  episodes: dict[str, int], out: Path, cache_dir: str | None = None,
                  time_limit: float = 30.0, progress=None) -> dict:
    """Run every policy on every set; write ``out`` (JSON), ``out.md`` (table) and one PNG
    per set (coverage per view with the optimum as the floor)."""
    from .plots import plot_evaluations

    limits = Limits(config, cache_dir, time_limit)
    out.parent.mkdir(parents=True, exist_ok=True)
    report = {"task": config.task, "target_coverage": config.reward.target_coverage,
              "max_views": config.reward.max_views, "sets": {}}
    start = time.perf_counter()
    for set_name, objects in sets.items():
        results = []
        for policy in policies:
            if progress:
                progress(set_name, policy)
            result = evaluate_policy(policy, objects, config, episodes[set_name], limits=limits)
            results.append(result)
        per_object = {}
        for row in results[0]["rows"]:
            per_object.setdefault(row["object"], {
                k: row[k] for k in ("optimum_views", "optimum_lower_bound", "optimum_proven",
                                    "free_optimum_views", "reachable_coverage",
                                    "target_reachable", "candidates", "cache_build_s")})
        report["sets"][set_name] = {
            "objects": per_object,
            "episodes": episodes[set_name],
            "policies": {r["policy"]: {k: r.get(k) for k in COLUMNS} for r in results},
        }
        set_file = out.with_name(f"{out.stem}_{set_name}.json")
        set_file.write_text(json.dumps({"task": config.task, "results": results}, indent=1))
        plot_evaluations([set_file], out.with_name(f"{out.stem}_{set_name}.png"))
    report["seconds"] = round(time.perf_counter() - start, 1)
    out.write_text(json.dumps(report, indent=1) + "\n")
    out.with_suffix(".md").write_text(limits_table(report))
    return report


def limits_table(report: dict) -> str:
    """Markdown: per set and policy, success, views, optimum, views over it, unreachable."""
    lines = ["| set | policy | success (reachable) | mean views | optimum (free) | over optimum "
             "| unreachable | final coverage | reachable coverage |",
             "|---|---|---|---|---|---|---|---|---|"]
    for set_name, data in report["sets"].items():
        for policy, r in data["policies"].items():
            lines.append(
                f"| {set_name} | {policy} | {_pct(r['success_rate'])} "
                f"({_pct(r['success_rate_reachable'])}) | {r['mean_views']:.2f} | "
                f"{_num(r['mean_optimum_views'])} ({_num(r['mean_free_optimum_views'])}) | "
                f"{_num(r['mean_views_over_optimum'])} | {r['unreachable_episodes']} | "
                f"{r['mean_final_coverage']:.1f} % | {r['mean_reachable_coverage']:.1f} % |")
    return "\n".join(lines) + "\n"


def _pct(value) -> str:
    return "–" if value is None else f"{100 * value:.0f} %"


def _num(value) -> str:
    return "–" if value is None else f"{value:.2f}"
