"""``viewplan dataset / train-sl / sl-report``: the supervised pose-regression pipeline."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from .common import positive_int, preload_tcmalloc, ray_address, seed_int

SL_ENCODERS = ("pointnet", "pcn", "pointnet2")


def register(sub) -> None:
    ds = sub.add_parser("dataset", help="generate the SL dataset (random poses -> scans)",
                        description="Sharded .npz dataset with a manifest; resumable (Ctrl-C "
                        "keeps finished shards; the same command goes on).")
    ds.add_argument("--motors", type=positive_int, default=20, help="generated motors of --split")
    ds.add_argument("--parts", type=int, default=0,
                    help="generated parts of --split as well (the wider object set)")
    ds.add_argument("--gt-points", type=positive_int, default=None,
                    help="ground-truth points (default 1024; 2048: the paper's RoI size)")
    ds.add_argument("--split", choices=("train", "val", "test"), default="train")
    ds.add_argument("--seed", type=seed_int, default=0)
    ds.add_argument("--samples", type=positive_int, default=4000)
    ds.add_argument("--state-points", type=positive_int, default=512, help="m points per sample")
    ds.add_argument("--shard-size", type=positive_int, default=250)
    ds.add_argument("--workers", type=positive_int, default=2, help="local processes")
    ds.add_argument("--ray", type=ray_address, default=None, metavar="ADDRESS",
                    help="build the shards on a Ray cluster: 'auto' or host:port (needs ray)")
    ds.add_argument("--out", required=True)
    ds.add_argument("--quiet", action="store_true")
    ds.set_defaults(func=run_dataset)

    tsl = sub.add_parser("train-sl", help="train an SL pose regressor",
                         description="Huber loss, Adam 1e-3 linear decay, batch 32.")
    tsl.add_argument("--encoder", choices=SL_ENCODERS, required=True)
    tsl.add_argument("--config", default="sl_cpu.yaml", help="YAML (default sl_cpu.yaml)")
    tsl.add_argument("--data", default=None, help="dataset folder (overrides the config)")
    tsl.add_argument("--run-dir", default=None)
    tsl.add_argument("--seed", type=seed_int, default=None)
    tsl.add_argument("--overwrite", action="store_true",
                     help="replace the model already in --run-dir (refused without)")
    tsl.add_argument("--json", action="store_true")
    tsl.add_argument("--quiet", action="store_true")
    tsl.set_defaults(func=run_train_sl)

    rep = sub.add_parser("sl-report", help="train SL encoders N times each and report metrics",
                         description="Pose errors, RoI coverage from the predicted pose and "
                         "Chamfer distance, mean ± std over runs (report.md/.json).")
    rep.add_argument("--data", required=True, help="training dataset folder")
    rep.add_argument("--test-data", required=True, help="dataset of test motors")
    rep.add_argument("--encoders", nargs="+", choices=SL_ENCODERS, default=list(SL_ENCODERS))
    rep.add_argument("--runs", type=positive_int, default=3)
    rep.add_argument("--epochs", type=positive_int, default=None)
    rep.add_argument("--roi-motors", type=positive_int, default=10,
                     help="test motors for RoI metrics")
    rep.add_argument("--out", required=True)
    rep.add_argument("--overwrite", action="store_true",
                     help="replace the report and runs already in --out (refused without)")
    rep.add_argument("--quiet", action="store_true")
    rep.set_defaults(func=run_sl_report)


def run_dataset(args: argparse.Namespace) -> int:
    from ..learning.sl_dataset import DatasetConfig, generate_dataset

    cfg = DatasetConfig(motors=args.motors, parts=args.parts, seed=args.seed,
                        samples=args.samples, state_points=args.state_points,
                        shard_size=args.shard_size, split=args.split,
                        **({"gt_points": args.gt_points} if args.gt_points else {}))
    manifest = generate_dataset(args.out, cfg, workers=args.workers, progress=not args.quiet,
                                ray_address=args.ray)
    print(f"dataset of {cfg.samples} samples in {args.out} ({manifest})")
    return 0


def run_train_sl(args: argparse.Namespace) -> int:
    preload_tcmalloc()
    from ..learning.sl_training import load_sl_config, train_sl

    cfg = load_sl_config(args.config)
    data = args.data or cfg.pop("data", None)
    if not data:
        raise ValueError("no dataset: give --data DIR or 'data:' in the config")
    cfg.pop("data", None)
    if args.seed is not None:
        cfg["seed"] = args.seed
    run = args.run_dir or str(Path("runs") / f"sl_{args.encoder}")
    metrics = train_sl(data, args.encoder, run, cfg, progress=not args.quiet,
                       overwrite=args.overwrite)
    print(json.dumps(metrics) if args.json else
          "\n".join(f"{k}: {v}" for k, v in metrics.items()))
    return 0


def run_sl_report(args: argparse.Namespace) -> int:
    preload_tcmalloc()
    from ..learning.sl_eval import sl_report
    from ..learning.sl_training import load_sl_config

    cfg = load_sl_config("sl_cpu.yaml")
    cfg.pop("data", None)
    if args.epochs:
        cfg["epochs"] = args.epochs
    report = sl_report(Path(args.data), Path(args.test_data), Path(args.out), args.encoders,
                       args.runs, cfg, roi_motors=args.roi_motors, progress=not args.quiet,
                       overwrite=args.overwrite)
    print((Path(args.out) / "report.md").read_text())
    return 0 if report else 1
