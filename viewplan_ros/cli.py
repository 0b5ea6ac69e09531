"""``viewplan``: one command-line entry point with a subcommand per job."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .core.policies import RL_ACTION_MODES


def _add_object_args(parser: argparse.ArgumentParser) -> None:
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--mesh", help="mesh file to inspect (STL, PLY, OBJ; default: bundled motor)")
    group.add_argument("--motor-seed", type=int, help="inspect a freshly generated starter motor")
    parser.add_argument(
        "--target-size", type=float, default=None,
        help="scale the object's largest extent to this many metres (real files: mm/inches)",
    )


def _cmd_generate_motors(args: argparse.Namespace) -> int:
    from .core.motors import write_motor_set

    manifest = write_motor_set(args.out, args.count, args.seed, args.variant_probability,
                               progress=not args.quiet)
    print(f"wrote {args.count} motors and {manifest}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from .core.objects import load_object

    if args.what == "learn":
        _preload_tcmalloc()
        from .learning.bench import bench_learning

        _print_result(bench_learning(), args.json)
        return 0
    if args.what == "scan":
        from .core.bench import bench_scan

        mesh, name = load_object(args.mesh, args.motor_seed, args.target_size)
        result = {"object": name, **bench_scan(mesh, repeats=args.repeats)}
    else:
        from .nodes.graph_bench import bench_graph

        result = bench_graph(args)
    _print_result(result, args.json)
    return 0


def _show_view(view: dict) -> None:
    print(f"view {view['index']:2d}: coverage {view['coverage']:6.2f} % (+{view['gain']:5.2f}) "
          f"from r={view['spherical'][2]:.3f} m, {view['seconds'] * 1e3:.0f} ms", flush=True)


def _finish_inspection(args: argparse.Namespace, summary: dict, name: str, points) -> int:
    from .core.report import write_inspection_report

    if args.report_dir:
        paths = write_inspection_report(summary, args.report_dir, points)
        summary["report"] = {k: str(v) for k, v in paths.items()}
    if args.json:
        print(json.dumps(summary))
    else:
        if summary.get("error"):
            print(f"{name}: inspection FAILED: {summary['error']}")
        verdict = "reached" if summary["target_reached"] else "NOT reached"
        print(f"{name}: {summary['num_views']} views, final coverage "
              f"{summary['final_coverage']:.2f} % (target {summary['target_coverage']} % {verdict})")
        if args.report_dir:
            print(f"report: {summary['report']['json']}, plot: {summary['report']['png']}")
    return 0 if not summary.get("error") else 1


def _cmd_inspect(args: argparse.Namespace) -> int:
    from .core.policies import BASELINE_POLICIES

    known = BASELINE_POLICIES + ("rl", "sl")
    if args.policy not in known:
        raise ValueError(f"unknown policy {args.policy!r}; choose one of {known}")
    if args.backend == "graph":
        return _inspect_graph(args)
    return _inspect_core(args)


def _inspect_graph(args: argparse.Namespace) -> int:
    """Through the node graph: four processes, standard interfaces."""
    import trimesh

    from .core.objects import load_object
    from .nodes.graph import GraphConfig, NodeGraph

    mesh, name = load_object(args.mesh, args.motor_seed, args.target_size)  # fail early
    config = GraphConfig(
        mesh=str(Path(args.mesh).resolve()) if args.mesh else "",
        motor_seed=-1 if args.motor_seed is None else args.motor_seed,
        target_size=args.target_size or 0.0, policy=args.policy, task=args.task,
        target_coverage=args.target, max_views=args.budget, n_rois=args.n_rois,
        roi_points=args.roi_points, seed=args.seed, object_name=name,
        checkpoint=str(Path(args.checkpoint).resolve()) if args.checkpoint else "")
    graph = NodeGraph(config, log_dir=args.log_dir)
    try:
        ready = graph.start(timeout=args.ready_timeout)
        if not args.json:
            print(f"graph ready ({', '.join(f'{k} {v:.2f} s' for k, v in ready.items())}); "
                  f"logs in {graph.log_dir}", flush=True)
            graph.follow_progress(_show_view)
        summary = graph.inspect(timeout=args.inspect_timeout)
    finally:
        codes = graph.stop()
    summary.setdefault("views", [])
    summary["node_exit_codes"] = codes
    summary["ready_seconds"] = graph.ready_seconds
    bad = {n: c for n, c in codes.items() if c != 0}
    if bad and not summary.get("error"):
        summary["error"] = f"nodes did not stop cleanly: {bad} (logs in {graph.log_dir})"
    points = trimesh.sample.sample_surface(mesh, 3000, seed=0)[0]
    return _finish_inspection(args, summary, name, points)


def _inspect_core(args: argparse.Namespace) -> int:
    """In one process on the core: no ROS, same loop and figures."""
    from .core.inspection import InspectionEpisode, TaskConfig
    from .core.objects import load_object
    from .core.policies import make_baseline_policy
    from .core.runner import run_inspection
    from .core.scanner import Scanner

    mesh, name = load_object(args.mesh, args.motor_seed, args.target_size)
    if args.task == "roi":
        config = TaskConfig.roi_task(args.n_rois, args.roi_points)
    else:
        config = TaskConfig()
    if args.budget is not None:
        config = config.with_budget(args.budget)
    if args.target != config.reward.target_coverage:
        config = config.with_target(args.target)
    scanner = Scanner(mesh, config.sensor)
    episode = InspectionEpisode.from_mesh(mesh, config, seed=args.seed)
    episode.reset(seed=args.seed)
    if args.policy == "rl":
        from .learning.policy_io import DEFAULT_CHECKPOINTS, RLPolicy

        policy = RLPolicy(args.checkpoint or DEFAULT_CHECKPOINTS[args.task], seed=args.seed)
    elif args.policy == "sl":
        from .learning.sl_policy import DEFAULT_SL_CHECKPOINT, SLPolicy

        policy = SLPolicy(args.checkpoint or DEFAULT_SL_CHECKPOINT, args.target)
    else:
        policy = make_baseline_policy(args.policy, scanner, seed=args.seed)

    show = None if args.json else (lambda view: _show_view(view.__dict__))
    summary = run_inspection(episode, scanner, policy, name, on_view=show).to_dict()
    return _finish_inspection(args, summary, name, episode.ground_truth.points)


def _preload_tcmalloc() -> None:
    """Re-exec under tcmalloc when present: it roughly doubles CPU training speed."""
    import os

    lib = "/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4"
    if "tcmalloc" in os.environ.get("LD_PRELOAD", "") or not Path(lib).exists():
        return
    if os.environ.get("VIEWPLAN_NO_TCMALLOC"):
        return
    env = dict(os.environ, LD_PRELOAD=(lib + " " + os.environ.get("LD_PRELOAD", "")).strip())
    os.execve(sys.executable, [sys.executable, "-m", "viewplan_ros.cli", *sys.argv[1:]], env)


def _cmd_train(args: argparse.Namespace) -> int:
    _preload_tcmalloc()
    from .learning.training import load_config, train

    cfg = load_config(args.config)
    if args.threads:
        cfg["torch_threads"] = args.threads
    run_dir = args.run_dir or str(Path("runs") / Path(args.config).stem)
    out = train(cfg, run_dir, device=args.device, resume=args.resume,
                total_timesteps=args.timesteps, progress=not args.quiet)
    print(f"policy exported to {out} (best on validation: {Path(run_dir) / 'best'})")
    return 0


def _task_from_args(args: argparse.Namespace):
    from .core.coverage import CoverageConfig
    from .core.inspection import TaskConfig

    extra = {"coverage": CoverageConfig(gt_points=args.gt_points)} if args.gt_points else {}
    if args.task == "roi":
        config = TaskConfig.roi_task(args.n_rois, args.roi_points, state_points=args.state_points,
                                     state=args.state, **extra)
    else:
        config = TaskConfig(state_points=args.state_points, state=args.state, **extra)
    if args.budget is not None:
        config = config.with_budget(args.budget)
    return config


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from .learning.evaluation import EVAL_POLICIES, evaluate_policy
    from .learning.objects import mesh_objects, motor_split

    policies = args.policy or ["rl"]
    for name in policies:
        if name not in EVAL_POLICIES:
            raise ValueError(f"unknown policy {name!r}; choose one of {EVAL_POLICIES}")
    objects = (motor_split(args.split, args.motors, args.motor_set) if args.motors else [])
    objects += mesh_objects(args.mesh or [], args.target_size)
    if not objects:
        raise ValueError("nothing to evaluate on: give --motors N and/or --mesh FILE")
    config = _task_from_args(args)
    results = []
    for name in policies:
        bar = None if args.json else tqdm(total=args.episodes, desc=name, unit="episode")
        checkpoint = args.checkpoint_sl if name == "sl" else args.checkpoint
        result = evaluate_policy(name, objects, config, args.episodes, seed=args.seed,
                                 checkpoint=checkpoint,
                                 action_mode=args.action_mode,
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


def _cmd_plot(args: argparse.Namespace) -> int:
    from .learning.plots import plot_evaluations

    out = plot_evaluations([Path(p) for p in args.evals], Path(args.out))
    print(f"wrote {out}")
    return 0


def _cmd_dataset(args: argparse.Namespace) -> int:
    from .learning.sl_dataset import DatasetConfig, generate_dataset

    cfg = DatasetConfig(motors=args.motors, seed=args.seed, samples=args.samples,
                        state_points=args.state_points, shard_size=args.shard_size,
                        split=args.split)
    manifest = generate_dataset(args.out, cfg, workers=args.workers, progress=not args.quiet)
    print(f"dataset of {cfg.samples} samples in {args.out} ({manifest})")
    return 0


def _cmd_train_sl(args: argparse.Namespace) -> int:
    _preload_tcmalloc()
    import yaml

    from .learning.sl_training import train_sl
    from .learning.training import CONFIG_DIR

    path = Path(args.config)
    if not path.exists() and (CONFIG_DIR / path).exists():
        path = CONFIG_DIR / path
    if not path.exists():
        raise FileNotFoundError(f"SL config not found: {args.config}")
    cfg = yaml.safe_load(path.read_text()) or {}
    data = args.data or cfg.pop("data", None)
    if not data:
        raise ValueError("no dataset: give --data DIR or 'data:' in the config")
    cfg.pop("data", None)
    if args.seed is not None:
        cfg["seed"] = args.seed
    run = args.run_dir or str(Path("runs") / f"sl_{args.encoder}")
    metrics = train_sl(data, args.encoder, run, cfg, progress=not args.quiet)
    print(json.dumps(metrics) if args.json else
          "\n".join(f"{k}: {v}" for k, v in metrics.items()))
    return 0


def _cmd_sl_report(args: argparse.Namespace) -> int:
    _preload_tcmalloc()
    import yaml

    from .learning.sl_eval import sl_report
    from .learning.training import CONFIG_DIR

    cfg = yaml.safe_load((CONFIG_DIR / "sl_cpu.yaml").read_text())
    if args.epochs:
        cfg["epochs"] = args.epochs
    report = sl_report(Path(args.data), Path(args.test_data), Path(args.out), args.encoders,
                       args.runs, cfg, roi_motors=args.roi_motors, progress=not args.quiet)
    print((Path(args.out) / "report.md").read_text())
    return 0 if report else 1


def _cmd_encoders(args: argparse.Namespace) -> int:
    from .learning.encoders import ENCODERS, build_encoder, count_parameters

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


def _print_result(result: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key}: {value}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="viewplan", description="View planning for the visual inspection of used products."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    inspect = sub.add_parser("inspect", help="run one whole simulated inspection",
                             description="Run one simulated inspection and report coverage.")
    _add_object_args(inspect)
    inspect.add_argument("--policy", default="rl", help="rl (shipped SAC policy, default), "
                         "sl (RoI task), heuristic, greedy or random")
    inspect.add_argument("--checkpoint", default=None, help="rl: policy.pt (default: shipped)")
    inspect.add_argument("--task", choices=("coverage", "roi"), default="coverage")
    inspect.add_argument("--n-rois", type=int, default=1, help="RoIs for --task roi")
    inspect.add_argument("--roi-points", type=int, default=150, help="points per RoI")
    inspect.add_argument("--budget", type=int, default=None,
                         help="view budget, initial view included (default: 10; roi: 4+2(n-1))")
    inspect.add_argument("--target", type=float, default=90.0, help="target coverage Ψ* [%%]")
    inspect.add_argument("--backend", choices=("graph", "core"), default="graph",
                         help="graph: the four ROS nodes as processes (default); core: in-process")
    inspect.add_argument("--log-dir", default=None, help="graph: folder for the nodes' logs")
    inspect.add_argument("--ready-timeout", type=float, default=60.0,
                         help="graph: longest wait for the nodes to come up [s]")
    inspect.add_argument("--inspect-timeout", type=float, default=600.0,
                         help="graph: longest wait for the whole inspection [s]")
    inspect.add_argument("--seed", type=int, default=0, help="seed of sampling, RoIs and policy")
    inspect.add_argument("--report-dir", default=None, help="write inspection.json/.png here")
    inspect.add_argument("--json", action="store_true", help="print the summary as JSON")
    inspect.set_defaults(func=_cmd_inspect)

    gen = sub.add_parser("generate-motors", help="write procedural starter motors as STL",
                         description="Generate starter motors (STL) and a manifest.json.")
    gen.add_argument("--count", type=int, required=True, help="number of motors")
    gen.add_argument("--seed", type=int, default=0, help="seed of the whole set")
    gen.add_argument("--out", required=True, help="output folder")
    gen.add_argument("--variant-probability", type=float, default=0.3,
                     help="share of damaged/incomplete motors (real returns)")
    gen.add_argument("--quiet", action="store_true", help="no progress bar")
    gen.set_defaults(func=_cmd_generate_motors)

    bench = sub.add_parser("bench", help="print speed figures",
                           description="Benchmarks that print figures (medians).")
    bench.add_argument("what", choices=("scan", "graph", "learn"),
                       help="scan: simulation core; graph: through the running node graph; "
                       "learn: environment and training steps/s")
    _add_object_args(bench)
    bench.add_argument("--repeats", type=int, default=30, help="scan: scans to time")
    bench.add_argument("--inspections", type=int, default=5, help="graph: inspections to run")
    bench.add_argument("--policy", default="heuristic", help="graph: planner policy")
    bench.add_argument("--json", action="store_true", help="print JSON")
    bench.set_defaults(func=_cmd_bench)
    train = sub.add_parser("train", help="train an RL policy (SAC/PPO) from a YAML config",
                           description="Train with Stable-Baselines3; resumable; exports "
                           "policy.pt + policy.yaml.")
    train.add_argument("--config", required=True,
                       help="YAML file, or a name in viewplan_ros/config/ (sac_coverage_v2.yaml)")
    train.add_argument("--run-dir", default=None, help="output folder (default runs/<config>)")
    train.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    train.add_argument("--device", default="auto", help="torch device: cpu, cuda or auto")
    train.add_argument("--timesteps", type=int, default=None, help="override total_timesteps")
    train.add_argument("--threads", type=int, default=None, help="override torch_threads")
    train.add_argument("--quiet", action="store_true", help="no progress bar")
    train.set_defaults(func=_cmd_train)

    ev = sub.add_parser("evaluate", help="evaluate policies on test motors and meshes",
                        description="Episodes on the core; success rate, views, coverage.")
    ev.add_argument("--task", choices=("coverage", "roi"), default="coverage")
    ev.add_argument("--policy", action="append", help="random, greedy, heuristic, rl or sl "
                    "(repeat for several; default rl)")
    ev.add_argument("--checkpoint", default=None, help="rl: policy.pt (default: shipped)")
    ev.add_argument("--checkpoint-sl", default=None, help="sl: model.pt (default: shipped)")
    ev.add_argument("--action-mode", choices=RL_ACTION_MODES, default=None,
                    help="rl: mean action, sample, or the candidate the critic values most "
                    "(default: as the checkpoint says)")
    ev.add_argument("--motors", type=int, default=10, help="generated motors of --split")
    ev.add_argument("--split", choices=("train", "val", "test"), default="test")
    ev.add_argument("--motor-set", type=int, default=0, help="seed of the motor set")
    ev.add_argument("--mesh", action="append", help="extra mesh file(s) to evaluate on")
    ev.add_argument("--target-size", type=float, default=0.2, help="scale meshes to this [m]")
    ev.add_argument("--n-rois", type=int, default=1)
    ev.add_argument("--roi-points", type=int, default=150)
    ev.add_argument("--state", choices=("v1", "v2"), default="v2")
    ev.add_argument("--state-points", type=int, default=512, help="m of the policy state")
    ev.add_argument("--gt-points", type=int, default=None,
                    help="ground-truth points (default: 8192 coverage, 1024 roi)")
    ev.add_argument("--budget", type=int, default=None)
    ev.add_argument("--episodes", type=int, default=20)
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--out", default=None, help="also write the JSON here")
    ev.add_argument("--json", action="store_true", help="print JSON")
    ev.set_defaults(func=_cmd_evaluate)

    plot = sub.add_parser("plot", help="plot evaluation results (PNG)",
                          description="Coverage-vs-views curves and chosen view directions.")
    plot.add_argument("--evals", nargs="+", required=True, help="JSON files of evaluate --out")
    plot.add_argument("--out", required=True, help="PNG file")
    plot.set_defaults(func=_cmd_plot)

    ds = sub.add_parser("dataset", help="generate the SL dataset (random poses -> scans)",
                        description="Sharded .npz dataset with a manifest; resumable.")
    ds.add_argument("--motors", type=int, default=20, help="generated motors of --split")
    ds.add_argument("--split", choices=("train", "val", "test"), default="train")
    ds.add_argument("--seed", type=int, default=0)
    ds.add_argument("--samples", type=int, default=4000)
    ds.add_argument("--state-points", type=int, default=512, help="m points per sample")
    ds.add_argument("--shard-size", type=int, default=250)
    ds.add_argument("--workers", type=int, default=2, help="processes")
    ds.add_argument("--out", required=True)
    ds.add_argument("--quiet", action="store_true")
    ds.set_defaults(func=_cmd_dataset)

    tsl = sub.add_parser("train-sl", help="train an SL pose regressor",
                         description="Huber loss, Adam 1e-3 linear decay, batch 32.")
    tsl.add_argument("--encoder", choices=("pointnet", "pcn", "pointnet2"), required=True)
    tsl.add_argument("--config", default="sl_cpu.yaml", help="YAML (default sl_cpu.yaml)")
    tsl.add_argument("--data", default=None, help="dataset folder (overrides the config)")
    tsl.add_argument("--run-dir", default=None)
    tsl.add_argument("--seed", type=int, default=None)
    tsl.add_argument("--json", action="store_true")
    tsl.add_argument("--quiet", action="store_true")
    tsl.set_defaults(func=_cmd_train_sl)

    rep = sub.add_parser("sl-report", help="train SL encoders N times each and report metrics",
                         description="Pose errors, RoI coverage from the predicted pose and "
                         "Chamfer distance, mean ± std over runs (report.md/.json).")
    rep.add_argument("--data", required=True, help="training dataset folder")
    rep.add_argument("--test-data", required=True, help="dataset of test motors")
    rep.add_argument("--encoders", nargs="+", default=["pointnet", "pcn", "pointnet2"])
    rep.add_argument("--runs", type=int, default=3)
    rep.add_argument("--epochs", type=int, default=None)
    rep.add_argument("--roi-motors", type=int, default=10, help="test motors for RoI metrics")
    rep.add_argument("--out", required=True)
    rep.add_argument("--quiet", action="store_true")
    rep.set_defaults(func=_cmd_sl_report)

    enc = sub.add_parser("encoders", help="print encoder parameter counts",
                         description="Parameter counts of PointNet, PCN and PointNet++.")
    enc.add_argument("--channels", type=int, default=4, help="input channels (V2: 4)")
    enc.add_argument("--json", action="store_true")
    enc.set_defaults(func=_cmd_encoders)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, TimeoutError, RuntimeError, OSError) as exc:
        print(f"viewplan {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
