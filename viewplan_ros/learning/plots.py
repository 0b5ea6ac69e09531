"""Figures of evaluation results: coverage-vs-views curves and chosen view directions."""
from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


#: What every result of ``viewplan evaluate --out`` holds that the figure reads.
RESULT_KEYS = ("policy", "task", "episodes", "mean_coverage_per_view", "success_rate",
               "mean_views", "rows", "target_coverage")


def evaluation_results(file: Path) -> list[dict]:
    """The results of one ``evaluate --out`` file; ValueError naming the file (and what it
    lacks) for anything else, e.g. the limits report."""
    try:
        data = json.loads(file.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{file} is not JSON: {exc}") from exc
    results = data.get("results", [data]) if isinstance(data, dict) else None
    if not isinstance(results, list) or not all(isinstance(r, dict) for r in results):
        raise ValueError(f"{file} is not an 'evaluate --out' result")
    for r in results:
        missing = [k for k in RESULT_KEYS if k not in r]
        if missing:
            raise ValueError(f"{file} is not an 'evaluate --out' result (no "
                             f"{', '.join(missing)}); a limits report plots as its "
                             f"<report>_<set>.json files")
    return results


def plot_evaluations(files: list[Path], out: Path) -> Path:
    """One PNG: mean coverage after each view per policy (left), the (φ, θ) of every view
    the policies chose (right, as the paper's pose figure)."""
    results = []
    for file in files:
        for r in evaluation_results(Path(file)):
            label = r["policy"] + (f" ({_checkpoint_name(r)})" if r["policy"].startswith("rl")
                                   else "")
            results.append((label, r))
    if not results:
        raise ValueError("no evaluation results in the given files")
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.8))
    for label, r in results:
        curve = r["mean_coverage_per_view"]
        ax.plot(range(1, len(curve) + 1), curve, "o-", ms=4,
                label=f"{label}: {100 * r['success_rate']:.0f} % success, "
                      f"{r['mean_views']:.2f} views")
        acts = np.array([a for row in r["rows"] for a in row["actions"]]) if r["rows"] else []
        if len(acts):
            ax2.scatter(np.degrees(acts[:, 0]), np.degrees(acts[:, 1]), s=8, alpha=0.5,
                        label=label)
    ax.axhline(results[0][1]["target_coverage"], color="grey", ls="--", lw=1)
    floor = results[0][1].get("mean_optimum_views")
    if floor is not None:  # the set-cover optimum: no plan needs fewer views
        ax.axvline(floor, color="black", ls=":", lw=1.5,
                   label=f"optimum (set cover): {floor:.2f} views")
    ax.set_xlabel("views (acquisitions)")
    ax.set_ylabel("mean coverage Ψ [%]")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(f"{results[0][1]['task']} inspection, {results[0][1]['episodes']} episodes")
    ax2.set_xlim(0, 360)
    ax2.set_ylim(180, 0)
    ax2.set_xlabel("azimuth φ [deg]")
    ax2.set_ylabel("polar angle θ [deg] (0 = above)")
    ax2.set_title("chosen view directions")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _checkpoint_name(result: dict) -> str:
    """Which trained policy: its checkpoint folder (sac_coverage_v2, …), else the state."""
    return Path(result["checkpoint"]).parent.name if result.get("checkpoint") else (
        f"shipped, {result['state']}")
