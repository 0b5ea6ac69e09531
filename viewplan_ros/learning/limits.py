"""The limits report: every object set's optimum next to every policy (README, limits.json).

For each set (test motors, test parts, the shared real meshes) and each policy the same
episodes are run with :class:`evaluation.Limits`, so each row says how far the policy is
from the best possible plan for those objects, and which targets no plan reaches.

The cell report (:func:`cell_report`, ``viewplan limits --cell``) runs the same episodes in
free space and under a robot cell: the cell's own optimum and reachable coverage (feasible
candidates only, scanned among the cell's occluders), each policy's views, coverage and
cycle time, and whether greedy stays within GREEDY_TOLERANCE points of what the cell
reaches (reports/cell_<task>.*).
"""
from __future__ import annotations

import json
import os
import time
from contextlib import contextmanager
from pathlib import Path

from ..core.inspection import STATE_POINTS, TaskConfig
from .evaluation import Limits, evaluate_policy
from .objects import ObjectSpec

#: Figures of a policy's result that go into the table (and limits.json).
COLUMNS = ("success_rate", "success_rate_reachable", "mean_views", "mean_optimum_views",
           "mean_free_optimum_views", "mean_views_over_optimum", "unreachable_episodes",
           "mean_final_coverage", "mean_reachable_coverage", "optimum_proven_share",
           "mean_first_view_roi_coverage", "mean_best_first_view_roi_coverage")  # RoIs only


def set_files(out: Path, set_name: str) -> tuple[Path, Path]:
    """A limits or cell report's results and figure for one set: ``out_<set>.json``, ``.png``."""
    return (out.with_name(f"{out.stem}_{set_name}.json"),
            out.with_name(f"{out.stem}_{set_name}.png"))


def limits_files(out: Path, set_names: list[str]) -> list[Path]:
    """Every file a limits or cell report at ``out`` writes: ``out``, ``out.md`` and each
    set's ``set_files``; a ValueError where two would be one file (``--out r.md``: the
    table was written over the JSON report)."""
    files = [out, out.with_suffix(".md"),
             *(f for name in set_names for f in set_files(out, name))]
    twice = sorted({str(f) for f in files if files.count(f) > 1})
    if twice:
        raise ValueError(f"report {out}: {', '.join(twice)} would be written twice (the JSON "
                         f"report at {out}, its table at {out.with_suffix('.md')}): give a "
                         f".json name")
    return files


@contextmanager
def staged(paths: list[Path]):
    """Temporary names for ``paths``, moved into place together once the block ends: an
    interrupted report leaves no part of itself, nor a mix with the earlier one it was to
    replace (its first sets new, the rest and the table old)."""
    temps = {p: p.with_name(f".{p.stem}.part{p.suffix}") for p in paths}
    try:
        yield temps
    except BaseException:
        for temp in temps.values():
            temp.unlink(missing_ok=True)
        raise
    for path, temp in temps.items():
        if temp.exists():
            os.replace(temp, path)


def limits_report(sets: dict[str, list[ObjectSpec]], policies: list[str], config: TaskConfig,
                  episodes: dict[str, int], out: Path, cache_dir: str | None = None,
                  time_limit: float = 30.0, progress=None) -> dict:
    """Run every policy on every set; write ``out`` (JSON), ``out.md`` (table) and one PNG
    per set (coverage per view with the optimum as the floor), all at the end together
    (:func:`staged`)."""
    limits = Limits(config, cache_dir, time_limit)
    out.parent.mkdir(parents=True, exist_ok=True)
    report = {"task": config.task, "target_coverage": config.reward.target_coverage,
              "max_views": config.reward.max_views, "state_points": config.state_points,
              "sets": {}}
    start = time.perf_counter()
    with staged(limits_files(out, list(sets))) as temp:
        _limits_sets(sets, policies, config, episodes, limits, report, temp, out, progress)
        report["seconds"] = round(time.perf_counter() - start, 1)
        temp[out].write_text(json.dumps(report, indent=1) + "\n")
        temp[out.with_suffix(".md")].write_text(limits_table(report))
    return report


def _limits_sets(sets, policies, config, episodes, limits, report, temp, out,
                 progress) -> None:
    """limits_report's episodes per set, each set's files written under ``temp`` names."""
    from .plots import plot_evaluations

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
        set_file, set_png = (temp[f] for f in set_files(out, set_name))
        set_file.write_text(json.dumps({"task": config.task, "results": results}, indent=1))
        plot_evaluations([set_file], set_png)


def limits_table(report: dict) -> str:
    """Markdown: per set and policy, success, views, optimum, views over it, unreachable; for
    RoIs also the first view's RoI coverage next to the best any one candidate reaches."""
    roi = report.get("task") == "roi"
    state = _state_line(report)
    lines = (state + [""] if state else []) + [
        "| set | policy | success (reachable) | mean views | optimum (free) | over optimum "
        "| unreachable | final coverage | reachable coverage |"
        + (" first view RoI coverage (best) |" if roi else ""),
        "|---|---|---|---|---|---|---|---|---|" + ("---|" if roi else "")]
    for set_name, data in report["sets"].items():
        for policy, r in data["policies"].items():
            lines.append(
                f"| {set_name} | {policy} | {_pct(r['success_rate'])} "
                f"({_pct(r['success_rate_reachable'])}) | {r['mean_views']:.2f} | "
                f"{_num(r['mean_optimum_views'])} ({_num(r['mean_free_optimum_views'])}) | "
                f"{_num(r['mean_views_over_optimum'])} | {r['unreachable_episodes']} | "
                f"{r['mean_final_coverage']:.1f} % | {r['mean_reachable_coverage']:.1f} % |"
                + (f" {_num(r.get('mean_first_view_roi_coverage'), 1)} % "
                   f"({_num(r.get('mean_best_first_view_roi_coverage'), 1)} %) |" if roi else ""))
    return "\n".join(lines) + "\n"


def _state_line(report: dict, lead: str = "") -> list[str]:
    """The state size the figures were made with, where the report says (older ones do not):
    the same policy plans differently on another."""
    points = report.get("state_points")
    return [] if points is None else [
        f"{lead}Every policy was sent a V2 state of {points} points (the tracker node's: "
        f"{STATE_POINTS})."]


def _pct(value) -> str:
    return "–" if value is None else f"{100 * value:.0f} %"


def _num(value, digits: int = 2) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


# -- under a robot cell -----------------------------------------------------------------------
#: Figures of a policy in free space and under the cell that go into the cell report.
FREE_COLUMNS = ("success_rate", "mean_views", "mean_final_coverage", "mean_reachable_coverage",
                "mean_optimum_views", "executable_share")
CELL_COLUMNS = ("success_rate", "success_rate_reachable", "mean_views", "mean_final_coverage",
                "mean_reachable_coverage", "mean_optimum_views", "unreachable_episodes",
                "mean_coverage_short_of_reachable", "max_coverage_short_of_reachable",
                "mean_motion_time_s", "mean_capture_time_s", "mean_cycle_time_s",
                "mean_joint_path_length_rad", "replaced_share", "blocked_moves")
#: The issue's bar: greedy's coverage within this many points of what the cell reaches.
GREEDY_TOLERANCE = 2.0


def cell_report(sets: dict[str, list[ObjectSpec]], policies: list[str], config: TaskConfig,
                cell, episodes: dict[str, int], out: Path, cache_dir: str | None = None,
                time_limit: float = 30.0, progress=None) -> dict:
    """Every policy on every set in free space and under ``cell`` (a ``core.cell.Cell``),
    on the same episodes: views, coverage, the optimum and reachable coverage of each, the
    cycle time under the cell, and whether greedy stays within GREEDY_TOLERANCE points of
    what the cell reaches. Writes ``out`` (JSON), ``out.md`` (table), and per set the
    results (``out_<set>.json``) and a PNG (``out_<set>.png``)."""
    free_limits = Limits(config, cache_dir, time_limit)
    cell_limits = Limits(config, cache_dir, time_limit, cell=cell)
    out.parent.mkdir(parents=True, exist_ok=True)
    report = {"task": config.task, "target_coverage": config.reward.target_coverage,
              "max_views": config.reward.max_views, "state_points": config.state_points,
              "cell": cell.name,
              "cell_file": str(cell.path) if cell.path else None,
              "capture_time_s": cell.capture_time, "sets": {}}
    start = time.perf_counter()
    with staged(limits_files(out, list(sets))) as temp:
        for set_name, objects in sets.items():
            results = {"free": [], "cell": []}
            for policy in policies:
                if progress:
                    progress(set_name, policy)
                results["free"].append(evaluate_policy(policy, objects, config, episodes[set_name],
                                                       limits=free_limits, audit_cell=cell))
                results["cell"].append(evaluate_policy(policy, objects, config, episodes[set_name],
                                                       limits=cell_limits, cell=cell))
            per_object: dict = {}
            for free_row, cell_row in zip(results["free"][0]["rows"], results["cell"][0]["rows"]):
                per_object.setdefault(cell_row["object"], {
                    "free_reachable_coverage": free_row["reachable_coverage"],
                    "cell_reachable_coverage": cell_row["reachable_coverage"],
                    "free_optimum_views": free_row["optimum_views"],
                    "cell_optimum_views": cell_row["optimum_views"],
                    "candidates": cell_row["candidates"],
                    "feasible_candidates": cell_row["feasible_candidates"]})
            policies_out = {}
            for free, in_cell in zip(results["free"], results["cell"]):
                policies_out[free["policy"]] = {
                    "free": {k: free.get(k) for k in FREE_COLUMNS},
                    "cell": {k: in_cell.get(k) for k in CELL_COLUMNS}}
            greedy = policies_out.get("greedy", {}).get("cell")
            report["sets"][set_name] = {
                "objects": per_object, "episodes": episodes[set_name], "policies": policies_out,
                "greedy_within_tolerance": None if greedy is None else bool(
                    greedy["max_coverage_short_of_reachable"] is not None
                    and greedy["max_coverage_short_of_reachable"] <= GREEDY_TOLERANCE)}
            set_file, set_png = (temp[f] for f in set_files(out, set_name))
            set_file.write_text(json.dumps({"task": config.task, "cell": cell.name,
                                            "results": results}, indent=1))
            plot_cell_set(report["sets"][set_name], f"{set_name}, {config.task} task, "
                          f"{episodes[set_name]} episodes, cell {cell.name}", set_png)
        report["seconds"] = round(time.perf_counter() - start, 1)
        temp[out].write_text(json.dumps(report, indent=1) + "\n")
        temp[out.with_suffix(".md")].write_text(cell_table(report))
    return report


def cell_table(report: dict) -> str:
    """Markdown: per set and policy, free space next to the cell."""
    lines = [f"Cell `{report['cell']}`, {report['task']} task, target "
             f"{report['target_coverage']} %, budget {report['max_views']} views, capture "
             f"{report['capture_time_s']} s per view; in the cell every view is scanned "
             f"with the turntable in the scene, which hides what it covers (the object's "
             f"underside on the plate). Reachable: the coverage all feasible "
             f"candidates reach together (free: all candidates); short: how far the final "
             f"coverage stays below min(target, reachable), mean / max over episodes. Free "
             f"space has no cycle time: the cell could take only the executable share of its "
             f"views as proposed." + "".join(_state_line(report, " ")), "",
             "| set | policy | space | success | views | final coverage | reachable | "
             "optimum views | short of reachable | motion s | cycle s | joint path rad | "
             "replaced / executable |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for set_name, data in report["sets"].items():
        for policy, r in data["policies"].items():
            f, c = r["free"], r["cell"]
            lines.append(
                f"| {set_name} | {policy} | free | {_pct(f['success_rate'])} | "
                f"{f['mean_views']:.2f} | {f['mean_final_coverage']:.1f} % | "
                f"{_num(f['mean_reachable_coverage'], 1)} % | {_num(f['mean_optimum_views'])} | "
                f"– | – | – | – | {_pct(f['executable_share'])} executable |")
            lines.append(
                f"| {set_name} | {policy} | cell | {_pct(c['success_rate'])} | "
                f"{c['mean_views']:.2f} | {c['mean_final_coverage']:.1f} % | "
                f"{_num(c['mean_reachable_coverage'], 1)} % | {_num(c['mean_optimum_views'])} | "
                f"{_num(c['mean_coverage_short_of_reachable'])} / "
                f"{_num(c['max_coverage_short_of_reachable'])} | "
                f"{c['mean_motion_time_s']:.1f} | {c['mean_cycle_time_s']:.1f} | "
                f"{c['mean_joint_path_length_rad']:.2f} | {_pct(c['replaced_share'])} replaced |")
        verdict = data["greedy_within_tolerance"]
        if verdict is not None:
            lines.append(f"| {set_name} | greedy within {GREEDY_TOLERANCE:g} points of the "
                         f"reachable coverage | | {'yes' if verdict else 'NO'} | | | | | | | | | |")
    return "\n".join(lines) + "\n"


def plot_cell_set(data: dict, title: str, out: Path) -> Path:
    """One PNG per set: final coverage (free / cell, with the reachable coverage of each),
    views (with each optimum), and the cell's cycle time (motion + capture) per policy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    names = list(data["policies"])
    free = [data["policies"][n]["free"] for n in names]
    cell = [data["policies"][n]["cell"] for n in names]
    x = np.arange(len(names))
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    ax = axes[0]
    ax.bar(x - 0.2, [f["mean_final_coverage"] for f in free], 0.4, label="free space")
    ax.bar(x + 0.2, [c["mean_final_coverage"] for c in cell], 0.4, label="cell")
    for k, (f, c) in enumerate(zip(free, cell)):
        ax.plot([k - 0.4, k], [f["mean_reachable_coverage"]] * 2, "k:", lw=1.5)
        ax.plot([k, k + 0.4], [c["mean_reachable_coverage"]] * 2, "r:", lw=1.5)
    ax.plot([], [], "k:", label="reachable in free space")
    ax.plot([], [], "r:", label="reachable in the cell")
    ax.set_ylabel("mean final coverage Ψ [%]")
    ax.set_ylim(0, 125)
    ax.legend(fontsize=8, loc="upper center", ncol=2)
    ax = axes[1]
    ax.bar(x - 0.2, [f["mean_views"] for f in free], 0.4, label="free space")
    ax.bar(x + 0.2, [c["mean_views"] for c in cell], 0.4, label="cell")
    optimum = cell[0]["mean_optimum_views"]
    if optimum is not None:
        ax.axhline(optimum, color="r", ls=":", label=f"cell optimum {optimum:.2f} views")
    if free[0]["mean_optimum_views"] is not None:
        ax.axhline(free[0]["mean_optimum_views"], color="k", ls=":",
                   label=f"free optimum {free[0]['mean_optimum_views']:.2f} views")
    ax.set_ylabel("mean views")
    ax.legend(fontsize=8)
    ax = axes[2]
    motion = [c["mean_motion_time_s"] for c in cell]
    ax.bar(x, motion, 0.5, label="motion")
    ax.bar(x, [c["mean_capture_time_s"] for c in cell], 0.5, bottom=motion, label="capture")
    ax.set_ylabel("mean cycle time in the cell [s]")
    ax.legend(fontsize=8)
    for ax in axes:
        ax.set_xticks(x, names, rotation=20)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(title)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
