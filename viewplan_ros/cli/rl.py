"""``viewplan train / evaluate / plot / encoders``: RL training and every policy's evaluation."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..core.inspection import STATES, TASKS
from ..core.policies import POLICY_NAMES, RL_ACTION_MODES
from .common import percent, positive_float, positive_int, preload_tcmalloc


def register(sub) -> None:
    train = sub.add_parser("train", help="train an RL policy (SAC/PPO) from a YAML config",
                           description="Train with Stable-Baselines3; resumable; exports "
                           "policy.pt + policy.yaml. Run folders are trusted input: --resume "
                           "unpickles the SB3 checkpoint and replay buffer found there.")
    train.add_argument("--config", required=True,
                       help="YAML file, or a name in viewplan_ros/config/ (sac_coverage_v2.yaml)")
    train.add_argument("--run-dir", default=None, help="output folder (default runs/<config>)")
    mode = train.add_mutually_exclusive_group()
    mode.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    mode.add_argument("--overwrite", action="store_true",
                      help="start afresh in a run folder that holds an earlier run's results "
                      "(they are removed)")
    train.add_argument("--device", default="auto", help="torch device: cpu, cuda or auto")
    train.add_argument("--timesteps", type=positive_int, default=None,
                       help="override total_timesteps")
    train.add_argument("--threads", type=positive_int, default=None,
                       help="override torch_threads")
    train.add_argument("--quiet", action="store_true", help="no progress bar")
    train.set_defaults(func=run_train)

    ev = sub.add_parser("evaluate", help="evaluate policies on test motors and meshes",
                        description="Episodes on the core; success rate, views, coverage.")
    ev.add_argument("--task", choices=TASKS, default="coverage")
    ev.add_argument("--policy", action="append", choices=POLICY_NAMES,
                    help="policy to evaluate (repeat for several; default rl)")
    ev.add_argument("--checkpoint", default=None, help="rl: policy.pt (default: shipped)")
    ev.add_argument("--checkpoint-sl", default=None, help="sl: model.pt (default: shipped)")
    ev.add_argument("--action-mode", choices=RL_ACTION_MODES, default=None,
                    help="rl: mean action, sample, or the candidate the critic values most "
                    "(default: as the checkpoint says)")
    ev.add_argument("--motors", type=int, default=10,
                    help="generated motors of --split (0: meshes only)")
    ev.add_argument("--split", choices=("train", "val", "test"), default="test")
    ev.add_argument("--motor-set", type=int, default=0, help="seed of the motor set")
    ev.add_argument("--mesh", action="append", help="extra mesh file(s) to evaluate on")
    ev.add_argument("--target-size", type=positive_float, default=0.2,
                    help="scale meshes to this [m]")
    ev.add_argument("--n-rois", type=positive_int, default=1)
    ev.add_argument("--roi-points", type=positive_int, default=150)
    ev.add_argument("--state", choices=STATES, default="v2")
    ev.add_argument("--state-points", type=positive_int, default=512, help="m of the policy state")
    ev.add_argument("--gt-points", type=positive_int, default=None,
                    help="ground-truth points (default: 8192 coverage, 1024 roi)")
    ev.add_argument("--budget", type=positive_int, default=None)
    ev.add_argument("--target", type=percent, default=None, help="target coverage Ψ* [%%]")
    ev.add_argument("--episodes", type=positive_int, default=20)
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--out", default=None, help="also write the JSON here")
    ev.add_argument("--json", action="store_true", help="print JSON")
    ev.set_defaults(func=run_evaluate)

    plot = sub.add_parser("plot", help="plot evaluation results (PNG)",
                          description="Coverage-vs-views curves and chosen view directions.")
    plot.add_argument("--evals", nargs="+", required=True, help="JSON files of evaluate --out")
    plot.add_argument("--out", required=True, help="PNG file")
    plot.set_defaults(func=run_plot)

    enc = sub.add_parser("encoders", help="print encoder parameter counts",
                         description="Parameter counts of PointNet, PCN and PointNet++.")
    enc.add_argument("--channels", type=positive_int, default=4, help="input channels (V2: 4)")
    enc.add_argument("--json", action="store_true")
    enc.set_defaults(func=run_encoders)


def run_train(args: argparse.Namespace) -> int:
    preload_tcmalloc()
    from ..learning.training import load_config, train

    cfg = load_config(args.config)
    if args.threads:
        cfg["torch_threads"] = args.threads
    run_dir = args.run_dir or str(Path("runs") / Path(args.config).stem)
    out = train(cfg, run_dir, device=args.device, resume=args.resume, overwrite=args.overwrite,
                total_timesteps=args.timesteps, progress=not args.quiet)
    print(f"policy exported to {out} (best on validation: {Path(run_dir) / 'best'})")
    return 0


def run_evaluate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..core.inspection import TaskConfig
    from ..learning.evaluation import evaluate_policy
    from ..learning.objects import mesh_objects, motor_split

    if args.motors < 0:
        raise ValueError(f"--motors must be >= 0, got {args.motors}")
    policies = args.policy or ["rl"]
    objects = (motor_split(args.split, args.motors, args.motor_set) if args.motors else [])
    objects += mesh_objects(args.mesh or [], args.target_size)
    if not objects:
        raise ValueError("nothing to evaluate on: give --motors N and/or --mesh FILE")
    config = TaskConfig.from_flat(args.task, state=args.state, state_points=args.state_points,
                                  gt_points=args.gt_points or 0, n_rois=args.n_rois,
                                  roi_points=args.roi_points, max_views=args.budget,
                                  target_coverage=args.target)
    results = []
    for name in policies:
        bar = None if args.json else tqdm(total=args.episodes, desc=name, unit="episode")
        checkpoint = args.checkpoint_sl if name == "sl" else args.checkpoint
        result = evaluate_policy(name, objects, config, args.episodes, seed=args.seed,
                                 checkpoint=checkpoint, action_mode=args.action_mode,
                                 progress=(lambda k, n: bar.update(1)) if bar else None)
        if bar:
            bar.close()
        results.append(result)
    output = {"task": config.task, "split": args.split, "results": results}
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(output, indent=1) + "\n")
    if args.json:
        print(json.dumps(output))
    else:
        for r in results:
            print(f"{r['policy']:>9}: success {100 * r['success_rate']:5.1f} %, mean views "
                  f"{r['mean_views']:.2f} (median {r['median_views']:.1f}), final coverage "
                  f"{r['mean_final_coverage']:.1f} %, {r['episodes']} episodes")
    return 0


def run_plot(args: argparse.Namespace) -> int:
    from ..learning.plots import plot_evaluations

    out = plot_evaluations([Path(p) for p in args.evals], Path(args.out))
    print(f"wrote {out}")
    return 0


def run_encoders(args: argparse.Namespace) -> int:
    from ..learning.encoders import ENCODERS, build_encoder, count_parameters

    rows = {name: {sizes: count_parameters(build_encoder(name, args.channels, sizes))
                   for sizes in ("cpu", "paper")} for name in ENCODERS}
    if args.json:
        print(json.dumps(rows))
    else:
        print(f"{'encoder':>10} {'cpu sizes':>12} {'paper sizes':>12}  (input channels "
              f"{args.channels})")
        for name, counts in rows.items():
            print(f"{name:>10} {counts['cpu']:>12,} {counts['paper']:>12,}")
    return 0
