"""``viewplan inspect``: one whole inspection, through the node graph or on the core."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..core.inspection import TASKS
from ..core.policies import POLICIES, POLICY_NAMES, RL_ACTION_MODES
from .common import add_object_args, percent, positive_float, positive_int


def register(sub) -> None:
    inspect = sub.add_parser("inspect", help="run one whole simulated inspection",
                             description="Run one simulated inspection and report coverage.")
    add_object_args(inspect)
    inspect.add_argument("--policy", default="rl", choices=POLICY_NAMES,
                         help="; ".join(f"{n}: {e.description}" for n, e in POLICIES.items())
                         + " (default rl)")
    inspect.add_argument("--checkpoint", default=None, help="rl/sl: weights (default: shipped)")
    inspect.add_argument("--action-mode", choices=RL_ACTION_MODES, default=None,
                         help="rl: how the policy acts (default: as the checkpoint says)")
    inspect.add_argument("--task", choices=TASKS, default="coverage")
    inspect.add_argument("--n-rois", type=positive_int, default=None,
                         help="RoIs for --task roi (default 1)")
    inspect.add_argument("--roi-points", type=positive_int, default=None,
                         help="points per RoI (default 150)")
    inspect.add_argument("--budget", type=positive_int, default=None,
                         help="view budget, initial view included (default: 10; roi: 4+2(n-1))")
    inspect.add_argument("--target", type=percent, default=90.0, help="target coverage Ψ* [%%]")
    inspect.add_argument("--backend", choices=("graph", "core"), default="graph",
                         help="graph: the four ROS nodes as processes (default); core: in-process")
    inspect.add_argument("--params", default=None,
                         help="graph: nav2-style parameter file (default: "
                         "viewplan_ros/config/graph/<task>.yaml)")
    inspect.add_argument("--log-dir", default=None,
                         help="graph: folder for the nodes' logs (default: a temporary folder, "
                         "kept only when something failed)")
    inspect.add_argument("--ready-timeout", type=positive_float, default=60.0,
                         help="graph: longest wait for the nodes to come up [s]")
    inspect.add_argument("--inspect-timeout", type=positive_float, default=600.0,
                         help="graph: longest wait for the whole inspection [s]")
    inspect.add_argument("--cache-dir", default=None,
                         help="greedy: visibility caches (default $VIEWPLAN_CACHE or "
                         "~/.cache/viewplan/visibility; see viewplan cache build)")
    inspect.add_argument("--seed", type=int, default=0, help="seed of sampling, RoIs and policy")
    inspect.add_argument("--report-dir", default=None, help="write inspection.json/.png here")
    inspect.add_argument("--json", action="store_true", help="print the summary as JSON")
    inspect.set_defaults(func=run_inspect)


def show_view(view: dict) -> None:
    print(f"view {view['index']:2d}: coverage {view['coverage']:6.2f} % (+{view['gain']:5.2f}) "
          f"from r={view['spherical'][2]:.3f} m, {view['seconds'] * 1e3:.0f} ms", flush=True)


def run_inspect(args: argparse.Namespace) -> int:
    if args.backend == "graph":
        return _inspect_graph(args)
    return _inspect_core(args)


def _finish(args: argparse.Namespace, summary: dict, name: str, points) -> int:
    from ..core.report import write_inspection_report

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
              f"{summary['final_coverage']:.2f} % (target {summary['target_coverage']} % "
              f"{verdict})")
        if args.report_dir:
            print(f"report: {summary['report']['json']}, plot: {summary['report']['png']}")
    return 0 if not summary.get("error") else 1


def _inspect_graph(args: argparse.Namespace) -> int:
    """Through the node graph: four processes, standard interfaces."""
    import trimesh

    from ..core.objects import load_object
    from ..nodes.graph import GraphConfig, NodeGraph

    mesh, name = load_object(args.mesh, args.motor_seed, args.target_size)  # fail early
    config = GraphConfig(
        task=args.task, mesh=str(Path(args.mesh).resolve()) if args.mesh else None,
        motor_seed=args.motor_seed, target_size=args.target_size, policy=args.policy,
        checkpoint=str(Path(args.checkpoint).resolve()) if args.checkpoint else None,
        action_mode=args.action_mode, seed=args.seed, target_coverage=args.target,
        max_views=args.budget, n_rois=args.n_rois, roi_points=args.roi_points,
        object_name=name, params_file=args.params,
        cache_dir=str(Path(args.cache_dir).resolve()) if args.cache_dir else None)
    config.parameters()  # a bad parameter file or choice fails here, before any process
    graph = NodeGraph(config, log_dir=args.log_dir)
    try:
        ready = graph.start(timeout=args.ready_timeout)
        if not args.json:
            where = f"; logs in {graph.log_dir}" if args.log_dir else ""
            print(f"graph ready ({', '.join(f'{k} {v:.2f} s' for k, v in ready.items())})"
                  f"{where}", flush=True)
            graph.follow_progress(show_view)
        summary = graph.inspect(timeout=args.inspect_timeout)
    finally:
        codes = graph.stop()
    summary.setdefault("views", [])
    summary.setdefault("num_views", len(summary["views"]))
    summary.setdefault("final_coverage", summary["views"][-1]["coverage"]
                       if summary["views"] else 0.0)
    summary.setdefault("target_coverage", args.target)
    summary.setdefault("target_reached", False)
    summary["node_exit_codes"] = codes
    summary["ready_seconds"] = graph.ready_seconds
    bad = {n: c for n, c in codes.items() if c != 0}
    if bad and not summary.get("error"):
        summary["error"] = f"nodes did not stop cleanly: {bad}"
    if summary.get("error") and graph.log_dir.exists():
        summary["error"] += f" (node logs in {graph.log_dir})"
    points = trimesh.sample.sample_surface(mesh, 3000, seed=0)[0]
    return _finish(args, summary, name, points)


def _inspect_core(args: argparse.Namespace) -> int:
    """In one process on the core: no ROS, same loop and figures."""
    from ..core.inspection import InspectionEpisode, TaskConfig
    from ..core.objects import load_object
    from ..core.policies import PolicyOptions, make_policy, policy_entry
    from ..core.runner import run_inspection
    from ..core.scanner import Scanner

    mesh, name = load_object(args.mesh, args.motor_seed, args.target_size)
    config = TaskConfig.from_flat(args.task, n_rois=args.n_rois or 1,
                                  roi_points=args.roi_points or 150, max_views=args.budget,
                                  target_coverage=args.target)
    scanner = Scanner(mesh, config.sensor)
    episode = InspectionEpisode.from_mesh(mesh, config, seed=args.seed)
    episode.reset(seed=args.seed)
    entry = policy_entry(args.policy)
    if config.task not in entry.tasks:
        raise ValueError(f"policy {args.policy!r} plans only the {'/'.join(entry.tasks)} task")
    policy = make_policy(args.policy, PolicyOptions(
        task=config.task, seed=args.seed, scanner=scanner, checkpoint=args.checkpoint,
        action_mode=args.action_mode, target_coverage=args.target, cache_dir=args.cache_dir))
    show = None if args.json else (lambda view: show_view(view.__dict__))
    summary = run_inspection(episode, scanner, policy, name, on_view=show).to_dict()
    return _finish(args, summary, name, episode.ground_truth.points)
