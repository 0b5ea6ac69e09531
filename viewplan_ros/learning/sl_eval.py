"""SL metrics (the paper's Table 5 rows for our set-up, plus the cloud metrics it asks for).

- Pose errors e_t, e_ξ on a held-out dataset of test motors.
- For single 150-point RoIs on test motors: the RoI coverage the predicted pose actually
  reaches (re-scanned in the simulator) and the Chamfer distance between the RoI (target)
  and the ground-truth points acquired from the predicted pose.
Each encoder is trained ``runs`` times (different seeds): mean and standard deviation.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from ..core.coverage import chamfer, seen_mask
from ..core.inspection import TaskConfig
from ..core.rois import grow_rois
from .objects import motor_split, object_assets
from .sl_dataset import dataset_shards, load_dataset
from .sl_policy import SLPolicy
from .sl_training import pose_errors, predict, sl_outputs, train_sl


def roi_metrics(model_path: Path, motors: int = 10, rois_per_motor: int = 3,
                roi_points: int = 150, seed: int = 0) -> dict:
    """RoI coverage and Chamfer from the predicted pose, single RoIs on test motors."""
    config = TaskConfig.roi_task(1, roi_points)
    policy = SLPolicy(model_path)
    coverage, distance = [], []
    for k, spec in enumerate(motor_split("test", motors)):
        scanner, truth = object_assets(spec, config.sensor, config.coverage)
        rng = np.random.default_rng([seed, k])
        for roi in grow_rois(truth.points, rois_per_motor, roi_points, rng):
            mask = np.zeros(len(truth.points), dtype=bool)
            mask[roi] = True
            pose = policy.predict_pose(truth.points, mask)
            scan = scanner.scan(pose, images=False).points
            seen = seen_mask(scan, truth.points, truth.seen_threshold)
            coverage.append(100.0 * seen[roi].mean())
            distance.append(chamfer(truth.points[roi], truth.points[seen]))
    finite = [d for d in distance if np.isfinite(d)]
    return {"roi_coverage_mean": round(float(np.mean(coverage)), 2),
            "roi_coverage_std": round(float(np.std(coverage)), 2),
            "roi_target_reached_share": round(float(np.mean(np.array(coverage) >= 90.0)), 3),
            "chamfer_mm_mean": round(1e3 * float(np.mean(finite)), 2) if finite else None,
            "empty_views": int(len(distance) - len(finite)), "rois": len(coverage)}


def sl_report(data: Path, test_data: Path, out: Path, encoders: list[str], runs: int = 3,
              config: dict | None = None, roi_motors: int = 10, progress: bool = True,
              overwrite: bool = False) -> dict:
    """Train every encoder ``runs`` times and evaluate; writes report.json and report.md.
    An ``out`` with an earlier report or run in it is refused unless ``overwrite``."""
    from .training import check_run_flags, clear_run_outputs

    check_run_flags(out, False, overwrite)
    dataset_shards(data)  # both datasets are found before anything is removed
    test = load_dataset(test_data)
    runs_in = [out / f"{e}_run{r}" for e in encoders for r in range(runs)]
    earlier = [p for p in (out / "report.json", out / "report.md") if p.exists()]
    earlier += [p for run in runs_in for p in sl_outputs(run)]
    clear_run_outputs(out, earlier, overwrite, resumable=False)
    out.mkdir(parents=True, exist_ok=True)
    rows: dict[str, list[dict]] = {}
    for encoder in encoders:
        for run in range(runs):
            run_dir = out / f"{encoder}_run{run}"
            metrics = train_sl(data, encoder, run_dir, {**(config or {}), "seed": run},
                               progress=progress)  # its folder was cleared above
            from .sl_training import load_regressor

            model, _ = load_regressor(run_dir / "model.pt")
            pred = predict(model, torch.from_numpy(test["clouds"]))
            e_t, e_r = pose_errors(pred, test["labels"])
            metrics.update(test_position_error_m=float(e_t.mean()),
                           test_rotation_error_rad=float(e_r.mean()),
                           **roi_metrics(run_dir / "model.pt", motors=roi_motors))
            rows.setdefault(encoder, []).append(metrics)
    summary = {}
    for encoder, items in rows.items():
        def stat(key: str) -> list[float]:
            values = [i[key] for i in items if i.get(key) is not None]
            return [round(float(np.mean(values)), 4), round(float(np.std(values)), 4)]
        summary[encoder] = {
            "parameters": items[0]["parameters"], "runs": len(items),
            "train_seconds": stat("train_seconds"),
            "position_error_m": stat("test_position_error_m"),
            "rotation_error_rad": stat("test_rotation_error_rad"),
            "roi_coverage_pct": stat("roi_coverage_mean"),
            "chamfer_mm": stat("chamfer_mm_mean"),
        }
    report = {"summary": summary, "runs": rows, "test_samples": int(len(test["labels"]))}
    (out / "report.json").write_text(json.dumps(report, indent=1) + "\n")
    lines = ["| encoder | parameters | train time [s] | e_t [mm] | e_ξ [deg] | RoI coverage from "
             "predicted pose [%] | Chamfer [mm] |", "|---|---|---|---|---|---|---|"]
    for encoder, s in summary.items():
        lines.append(
            f"| {encoder} | {s['parameters']:,} | {s['train_seconds'][0]:.0f} ± "
            f"{s['train_seconds'][1]:.0f} | {1e3 * s['position_error_m'][0]:.0f} ± "
            f"{1e3 * s['position_error_m'][1]:.0f} | "
            f"{np.degrees(s['rotation_error_rad'][0]):.1f} ± "
            f"{np.degrees(s['rotation_error_rad'][1]):.1f} | {s['roi_coverage_pct'][0]:.1f} ± "
            f"{s['roi_coverage_pct'][1]:.1f} | {s['chamfer_mm'][0]:.1f} ± "
            f"{s['chamfer_mm'][1]:.1f} |")
    (out / "report.md").write_text("\n".join(lines) + "\n")
    return report
