"""``viewplan train-nbv``: the view-gain policy (nbv), trained by DAgger on the cache oracle."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from .common import positive_int, preload_tcmalloc


def register(sub) -> None:
    train = sub.add_parser(
        "train-nbv", help="train the view-gain policy (nbv) by DAgger on the cache oracle",
        description="Roll out oracle and network on the training objects' visibility caches, "
        "label every visited state with the candidates' gains, aggregate, retrain; exports "
        "policy.pt + policy.yaml (best round on the validation objects).")
    train.add_argument("--config", required=True,
                       help="YAML file, or a name in viewplan_ros/config/ (nbv_coverage.yaml)")
    train.add_argument("--run-dir", default=None, help="output folder (default runs/<config>)")
    mode = train.add_mutually_exclusive_group()
    mode.add_argument("--resume", action="store_true",
                      help="continue after the last finished DAgger round")
    mode.add_argument("--overwrite", action="store_true",
                      help="start afresh in a run folder that holds an earlier run's results "
                      "(they are removed; the label caches are kept)")
    train.add_argument("--threads", type=positive_int, default=None,
                       help="override torch_threads")
    train.add_argument("--quiet", action="store_true", help="no progress bars")
    train.set_defaults(func=run_train_nbv)


def run_train_nbv(args: argparse.Namespace) -> int:
    preload_tcmalloc()
    from ..learning.nbv import load_nbv_config, train_nbv

    cfg = load_nbv_config(args.config)
    if args.threads:
        cfg["torch_threads"] = args.threads
    run_dir = Path(args.run_dir or Path("runs") / Path(args.config).stem)
    facts = train_nbv(cfg, run_dir, resume=args.resume, overwrite=args.overwrite,
                      progress=not args.quiet)
    print(json.dumps({k: facts[k] for k in ("best_round", "states", "seconds", "validation")}))
    print(f"policy exported to {run_dir / 'policy.pt'}")
    return 0
