"""``viewplan train / evaluate / plot / encoders``: RL training and every policy's evaluation."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..core.inspection import STATES
from ..core.policies import (
    POLICY_NAMES, RL_ACTION_MODES, RL_STALL, SL_MODES,
)
from .common import (
    add_object_set_args, add_rl_serving_args, add_state_points_arg, add_task_args,
    check_checkpoint_options, check_serving_options, figure_file, object_set, output_file,
    positive_float, positive_int, preload_tcmalloc, refuse_existing, seed_int, task_from_args,
)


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
    train.add_argument("--seed", type=seed_int, default=None,
                       help="override seed: the same config trained again from other random "
                       "draws (networks, environments, demonstrations), to see how much a "
                       "figure owes to one run; not with --resume")
    train.add_argument("--quiet", action="store_true", help="no progress bar")
    train.set_defaults(func=run_train)

    val = sub.add_parser("validate", help="validate every checkpoint of a run again in a "
                         "serving mode", description="Each saved checkpoint of RUN on its "
                         "config's validation objects (same episodes and seeds as training), "
                         "acting as --action-mode; writes validation_<mode>.csv and exports "
                         "the best to best_<mode>/ (policy.yaml names the mode).")
    val.add_argument("--run-dir", required=True, help="a training run folder")
    val.add_argument("--action-mode", choices=RL_ACTION_MODES, default="critic")
    val.add_argument("--episodes", type=positive_int, default=None,
                     help="default: the config's eval.episodes")
    val.add_argument("--threads", type=positive_int, default=None,
                     help="torch threads (default: the run's torch_threads)")
    val.add_argument("--overwrite", action="store_true",
                     help="redo a validation in that mode the run already holds (refused "
                     "without)")
    val.add_argument("--quiet", action="store_true")
    val.set_defaults(func=run_validate)

    ev = sub.add_parser("evaluate", help="evaluate policies on test objects and meshes",
                        description="Episodes on the core; success rate, views, coverage; "
                        "with --optimum also each object's set-cover optimum.")
    ev.add_argument("--policy", action="append", choices=POLICY_NAMES,
                    help="policy to evaluate (repeat for several; default rl)")
    ev.add_argument("--checkpoint", default=None,
                    help="rl/nbv: policy.pt (default: shipped for the task)")
    ev.add_argument("--checkpoint-sl", default=None, help="sl: model.pt (default: shipped)")
    ev.add_argument("--action-mode", choices=RL_ACTION_MODES, default=None,
                    help="rl: mean action, sample, or the candidate the critic values most "
                    "(default: as the checkpoint says)")
    ev.add_argument("--sl-mode", choices=SL_MODES, default=None,
                    help="sl: the regressed pose (the paper), aimed at the RoI, or the best "
                    "aimed view around it by the cloud's visibility (default search)")
    add_rl_serving_args(ev, RL_STALL)
    add_object_set_args(ev)
    add_task_args(ev)
    ev.add_argument("--state", choices=STATES, default="v2")
    add_state_points_arg(ev)
    ev.add_argument("--optimum", action="store_true",
                    help="also the set-cover optimum of every episode from the objects' "
                    "visibility caches (built when missing), views over optimum, and "
                    "episodes whose target is unreachable")
    ev.add_argument("--optimum-time-limit", type=positive_float, default=30.0,
                    help="seconds per optimum before best plan and bound are reported")
    ev.add_argument("--cache-dir", default=None,
                    help="visibility caches (default $VIEWPLAN_CACHE or "
                    "~/.cache/viewplan/visibility)")
    ev.add_argument("--cell", default=None,
                    help="robot cell YAML ('default': the shipped UR5 + turntable): every "
                    "policy's views made feasible there, greedy and the optimum among the "
                    "feasible candidates; adds cycle time, joint path and the coverage left "
                    "below what the cell reaches")
    ev.add_argument("--episodes", type=positive_int, default=20)
    ev.add_argument("--seed", type=seed_int, default=0)
    ev.add_argument("--policy-seed", type=seed_int, default=None, metavar="SEED",
                    help="seed of the policy's own draws (rl, random) on the same episodes "
                    "(default: --seed): how much of a figure is the draws'")
    ev.add_argument("--out", type=output_file, default=None, help="also write the JSON here")
    ev.add_argument("--overwrite", action="store_true",
                    help="replace an --out that exists (refused without)")
    ev.add_argument("--json", action="store_true", help="print JSON")
    ev.set_defaults(func=run_evaluate)

    lim = sub.add_parser("limits", help="optimum vs every policy per object set (limits.json)",
                         description="Test motors, test parts and mesh files: each object's "
                         "set-cover optimum and reachable coverage next to each policy's "
                         "views; writes OUT (JSON), OUT.md (table) and one PNG per set.")
    lim.add_argument("--motors", type=int, default=20, help="test motors (0: none)")
    lim.add_argument("--parts", type=int, default=10, help="test parts (0: none)")
    lim.add_argument("--mesh", action="append", help="mesh file(s): the 'meshes' set")
    lim.add_argument("--target-size", type=positive_float, default=0.2)
    lim.add_argument("--policy", action="append", choices=POLICY_NAMES,
                     help="policies (default: greedy, heuristic, random, rl)")
    lim.add_argument("--min-episodes", type=positive_int, default=8,
                     help="episodes per set: one per object, at least this many")
    lim.add_argument("--optimum-time-limit", type=positive_float, default=30.0)
    lim.add_argument("--cache-dir", default=None)
    lim.add_argument("--out", type=output_file, default=None,
                     help="JSON report (default viewplan_ros/checkpoints/reports/limits.json; "
                     "with --cell viewplan_ros/checkpoints/reports/cell_<task>.json)")
    lim.add_argument("--overwrite", action="store_true",
                     help="replace the report files that exist (refused without)")
    lim.add_argument("--cell", default=None,
                     help="robot cell YAML ('default': the shipped one): every policy in free "
                     "space and under the cell on the same episodes, with the cell's optimum, "
                     "reachable coverage and cycle times (OUT.md, one PNG per set)")
    add_state_points_arg(lim)
    add_task_args(lim)
    lim.set_defaults(func=run_limits, state="v2")

    plot = sub.add_parser("plot", help="plot evaluation results (PNG)",
                          description="Coverage-vs-views curves and chosen view directions.")
    plot.add_argument("--evals", nargs="+", required=True, help="JSON files of evaluate --out")
    plot.add_argument("--out", type=figure_file, required=True,
                      help="figure file (.png if no suffix; .pdf, .svg, ...)")
    plot.add_argument("--overwrite", action="store_true",
                      help="replace an --out that exists (refused without)")
    plot.set_defaults(func=run_plot)

    enc = sub.add_parser("encoders", help="print encoder parameter counts",
                         description="Parameter counts of PointNet, PCN and PointNet++.")
    enc.add_argument("--channels", type=positive_int, default=4, help="input channels (V2: 4)")
    enc.add_argument("--json", action="store_true")
    enc.set_defaults(func=run_encoders)


def run_validate(args: argparse.Namespace) -> int:
    preload_tcmalloc()
    from ..learning.training import revalidate

    result = revalidate(args.run_dir, args.action_mode, args.episodes, progress=not args.quiet,
                        threads=args.threads, overwrite=args.overwrite)
    for row in result["rows"]:
        print(f"{row['timesteps']:>7} steps: success {100 * row['success_rate']:5.1f} %, "
              f"{row['mean_views']:.2f} views, {row['final_coverage']:.1f} %")
    print(f"best ({args.action_mode}): {result['best_timesteps']} steps -> {result['best']}; "
          f"{result['csv']}")
    return 0


def run_train(args: argparse.Namespace) -> int:
    preload_tcmalloc()
    from ..learning.training import load_config, train

    if args.seed is not None and args.resume:
        raise ValueError("--seed starts a new run; --resume goes on with the seed the run "
                         "was started with")
    cfg = load_config(args.config)
    if args.threads:
        cfg["torch_threads"] = args.threads
    if args.seed is not None:
        cfg["seed"] = args.seed
    run_dir = args.run_dir or str(Path("runs") / Path(args.config).stem)
    out = train(cfg, run_dir, device=args.device, resume=args.resume, overwrite=args.overwrite,
                total_timesteps=args.timesteps, progress=not args.quiet)
    best = Path(run_dir) / "best"
    print(f"policy exported to {out}" + (f" (best on validation: {best})" if best.is_dir()
                                         else " (no best/: no validation ran)"))
    return 0


def run_evaluate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..learning.evaluation import Limits, check_policies, evaluate_policy

    policies = args.policy or ["rl"]
    check_checkpoint_options(policies, args.checkpoint, args.checkpoint_sl)
    check_serving_options(policies, args, RL_STALL)
    if args.overwrite and not args.out:
        raise ValueError("--overwrite replaces an --out file; none given")
    if args.out:
        refuse_existing([Path(args.out)], args.overwrite)
    objects = object_set(args)
    config = task_from_args(args)
    cell = None
    if args.cell:
        from ..core.cell_planning import load_cell

        cell = load_cell(args.cell)
    limits = None
    bars: dict = {}

    def cache_progress(name: str, done: int, total: int) -> None:
        """A bar per visibility cache built (the optimum's, greedy's)."""
        if args.json or (done >= total and name not in bars):  # read, not built
            return
        bar = bars.setdefault(name, tqdm(total=total, desc=f"cache {name}", unit="view"))
        bar.update(done - bar.n)
        if done >= total:
            bar.close()

    checkpoints = {name: args.checkpoint_sl if name == "sl" else args.checkpoint
                   for name in policies}
    serving = dict(action_mode=args.action_mode, sl_mode=args.sl_mode,
                   rl_stall=tuple(args.rl_stall), critic_draws=args.critic_draws or 0)
    check_policies(policies, config, checkpoints, **serving)
    if args.optimum:
        limits = Limits(config, args.cache_dir, args.optimum_time_limit, cache_progress,
                        cell=cell)
    results = []
    for name in policies:
        bar = None if args.json else tqdm(total=args.episodes, desc=name, unit="episode")
        result = evaluate_policy(name, objects, config, args.episodes, seed=args.seed,
                                 checkpoint=checkpoints[name], **serving,
                                 policy_seed=args.policy_seed,
                                 progress=(lambda k, n: bar.update(1)) if bar else None,
                                 limits=limits, cache_dir=args.cache_dir, cell=cell,
                                 cache_progress=cache_progress)
        if bar:
            bar.close()
        results.append(result)
    output = {"task": config.task, "split": args.split, "results": results}
    if cell is not None:
        output["cell"] = cell.describe()
    if args.json:
        print(json.dumps(output))
    else:
        for r in results:
            line = (f"{r['policy']:>9}: success {100 * r['success_rate']:5.1f} %, mean views "
                    f"{r['mean_views']:.2f} (median {r['median_views']:.1f}), final coverage "
                    f"{r['mean_final_coverage']:.1f} %, {r['episodes']} episodes")
            if r.get("mean_optimum_views") is not None:
                line += (f"; optimum {r['mean_optimum_views']:.2f} views, over it "
                         f"{r['mean_views_over_optimum']:.2f}, unreachable "
                         f"{r['unreachable_episodes']}")
            if r.get("mean_cycle_time_s") is not None:
                line += (f"; cell {r['cell']}: cycle {r['mean_cycle_time_s']:.1f} s (motion "
                         f"{r['mean_motion_time_s']:.1f} + capture {r['mean_capture_time_s']:.1f}"
                         f"), joint path {r['mean_joint_path_length_rad']:.1f} rad, "
                         f"{100 * r['replaced_share']:.0f} % of views moved")
                if r.get("mean_coverage_short_of_reachable") is not None:
                    line += (f", reachable {r['mean_reachable_coverage']:.1f} %, short of it "
                             f"{r['mean_coverage_short_of_reachable']:.2f} (max "
                             f"{r['max_coverage_short_of_reachable']:.2f})")
            print(line)
    if args.out:  # after the figures are out: a write that fails still leaves them seen
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(output, indent=1) + "\n")
    return 0


def run_limits(args: argparse.Namespace) -> int:
    from ..learning.evaluation import check_policies
    from ..learning.limits import cell_report, limits_files, limits_report
    from ..learning.objects import mesh_objects, object_split

    sets = {}  # named as the report's files are (limits_files)
    if args.motors:
        sets["test_motors"] = object_split("motor", "test", args.motors)
    if args.parts:
        sets["test_parts"] = object_split("part", "test", args.parts)
    if args.mesh:
        sets["shared_meshes"] = mesh_objects(args.mesh, args.target_size)
    if not sets:
        raise ValueError("no objects: give --motors, --parts and/or --mesh")
    episodes = {name: max(len(objects), args.min_episodes) for name, objects in sets.items()}
    config = task_from_args(args)
    out = Path(args.out or ("viewplan_ros/checkpoints/reports/"
                            + (f"cell_{config.task}.json" if args.cell else "limits.json")))
    refuse_existing(limits_files(out, list(sets)), args.overwrite)
    policies = args.policy or ["greedy", "heuristic", "random", "rl"]
    check_policies(policies, config)
    if args.cell:
        from ..core.cell_planning import load_cell

        report = cell_report(
            sets, policies, config, load_cell(args.cell), episodes, out, args.cache_dir,
            args.optimum_time_limit,
            progress=lambda s, p: print(f"{s}: {p} (free space and cell) ...", flush=True))
    else:
        report = limits_report(
            sets, policies, config, episodes, out, args.cache_dir, args.optimum_time_limit,
            progress=lambda s, p: print(f"{s}: {p} ...", flush=True))
    print(out.with_suffix(".md").read_text())
    print(f"wrote {out} in {report['seconds']} s")
    return 0


def run_plot(args: argparse.Namespace) -> int:
    from ..learning.plots import plot_evaluations

    refuse_existing([Path(args.out)], args.overwrite)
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
