"""Inspection reports: a JSON file and a PNG with the coverage curve and the chosen views;
in a robot cell also the time of every view (motion + capture) and the cycle time."""
from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def report_files(out_dir: str | Path) -> dict[str, Path]:
    """The files an inspection report in ``out_dir`` is: ``inspection.json``, ``.png``."""
    return {"json": Path(out_dir) / "inspection.json", "png": Path(out_dir) / "inspection.png"}


def write_inspection_report(
    summary: dict, out_dir: str | Path, object_points: np.ndarray | None = None
) -> dict[str, Path]:
    """Write :func:`report_files` into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    json_path, png_path = report_files(out).values()
    json_path.write_text(json.dumps(summary, indent=2) + "\n")
    views = summary.get("views", [])
    cell = summary.get("cell")
    panels = 3 if cell else 2
    fig = plt.figure(figsize=(5.5 * panels, 4.5))
    ax = fig.add_subplot(1, panels, 1)
    coverages = [v["coverage"] for v in views]
    ax.plot(range(1, len(coverages) + 1), coverages, "o-", label=summary.get("policy", "policy"))
    ax.axhline(summary.get("target_coverage", 90.0), color="grey", ls="--", label="target")
    if cell and cell.get("reachable_coverage") is not None:
        ax.axhline(cell["reachable_coverage"], color="tab:red", ls=":",
                   label=f"reachable in {cell['name']}: {cell['reachable_coverage']:.1f} %")
    ax.set_xlabel("views (acquisitions)")
    ax.set_ylabel("coverage Ψ [%]")
    ax.set_ylim(0, 100)
    ax.set_xticks(range(1, max(len(coverages), 1) + 1))
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(f"{summary.get('object_name', '')}: {summary.get('task', '')} inspection")
    ax3 = fig.add_subplot(1, panels, 2, projection="3d")
    if object_points is not None and len(object_points):
        pts = object_points[:: max(1, len(object_points) // 3000)]
        ax3.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=0.5, c="0.6")
    if views:
        pos = np.array([v["position"] for v in views])
        ax3.scatter(pos[:, 0], pos[:, 1], pos[:, 2], c=np.arange(len(pos)), cmap="viridis", s=30)
        ax3.plot(pos[:, 0], pos[:, 1], pos[:, 2], c="tab:blue", lw=0.8)
        for i, (p, v) in enumerate(zip(pos, views), start=1):
            ax3.text(p[0], p[1], p[2], f"{i}*" if v.get("replaced") else str(i), fontsize=8)
        lim = float(np.abs(pos).max()) * 1.05
        ax3.set_xlim(-lim, lim)
        ax3.set_ylim(-lim, lim)
        ax3.set_zlim(-lim, lim)
    ax3.set_title("camera positions (object frame, m)" + ("; * moved to be feasible"
                                                          if cell else ""))
    if cell:
        _cycle_panel(fig.add_subplot(1, panels, 3), cell)
    fig.tight_layout()
    fig.savefig(png_path, dpi=110)
    plt.close(fig)
    return {"json": json_path, "png": png_path}


def _cycle_panel(ax, cell: dict) -> None:
    """Per view: the move to it and its capture, stacked; the totals in the title."""
    moves = cell.get("move_times_s", [])
    capture = cell["capture_time_s"] / max(cell["views"], 1)
    index = np.arange(1, len(moves) + 1)
    ax.bar(index, moves, color="tab:blue", label="motion")
    ax.bar(index, [capture] * len(moves), bottom=moves, color="tab:orange", label="capture")
    ax.set_xticks(index)
    ax.set_xlabel("view")
    ax.set_ylabel("time [s]")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    blocked = f", {len(cell['blocked_moves'])} moves blocked" if cell.get("blocked_moves") else ""
    ax.set_title(f"cycle {cell['cycle_time_s']:.1f} s = motion {cell['motion_time_s']:.1f} s + "
                 f"capture {cell['capture_time_s']:.1f} s\njoint path "
                 f"{cell['joint_path_length_rad']:.2f} rad ({cell['name']}){blocked}",
                 fontsize=9)
