"""Inspection reports: a JSON file and a PNG with the coverage curve and the chosen views."""
from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def write_inspection_report(
    summary: dict, out_dir: str | Path, object_points: np.ndarray | None = None
) -> dict[str, Path]:
    """Write ``inspection.json`` and ``inspection.png`` into ``out_dir``; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    json_path = out / "inspection.json"
    json_path.write_text(json.dumps(summary, indent=2) + "\n")
    png_path = out / "inspection.png"
    views = summary.get("views", [])
    fig = plt.figure(figsize=(11, 4.5))
    ax = fig.add_subplot(1, 2, 1)
    coverages = [v["coverage"] for v in views]
    ax.plot(range(1, len(coverages) + 1), coverages, "o-", label=summary.get("policy", "policy"))
    ax.axhline(summary.get("target_coverage", 90.0), color="grey", ls="--", label="target")
    ax.set_xlabel("views (acquisitions)")
    ax.set_ylabel("coverage Ψ [%]")
    ax.set_ylim(0, 100)
    ax.set_xticks(range(1, max(len(coverages), 1) + 1))
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_title(f"{summary.get('object_name', '')}: {summary.get('task', '')} inspection")
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    if object_points is not None and len(object_points):
        pts = object_points[:: max(1, len(object_points) // 3000)]
        ax3.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=0.5, c="0.6")
    if views:
        pos = np.array([v["position"] for v in views])
        ax3.scatter(pos[:, 0], pos[:, 1], pos[:, 2], c=np.arange(len(pos)), cmap="viridis", s=30)
        ax3.plot(pos[:, 0], pos[:, 1], pos[:, 2], c="tab:blue", lw=0.8)
        for i, p in enumerate(pos, start=1):
            ax3.text(p[0], p[1], p[2], str(i), fontsize=8)
        lim = float(np.abs(pos).max()) * 1.05
        ax3.set_xlim(-lim, lim)
        ax3.set_ylim(-lim, lim)
        ax3.set_zlim(-lim, lim)
    ax3.set_title("camera positions (world frame, m)")
    fig.tight_layout()
    fig.savefig(png_path, dpi=110)
    plt.close(fig)
    return {"json": json_path, "png": png_path}
