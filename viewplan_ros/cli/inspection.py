"""``viewplan inspect``: one whole inspection, through the node graph or on the core."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..core.inspection import TASKS
from ..core.policies import DEFAULT_POLICY, POLICIES, POLICY_NAMES, RL_ACTION_MODES, SL_MODES
from .common import (
    add_object_args, add_rl_serving_args, check_checkpoint_options, check_serving_options,
    output_dir, percent, positive_float, positive_int, refuse_existing, seed_int,
)


#: The graph backend's waits: for the nodes to come up, for the whole inspection [s].
READY_TIMEOUT_S, INSPECT_TIMEOUT_S = 60.0, 600.0


def register(sub) -> None:
    inspect = sub.add_parser("inspect", help="run one whole simulated inspection",
                             description="Run one simulated inspection and report coverage.")
    add_object_args(inspect)
    inspect.add_argument("--policy", default=None, choices=POLICY_NAMES,
                         help="; ".join(f"{n}: {e.description}" for n, e in POLICIES.items())
                         + f" (default: the --params file's, else {DEFAULT_POLICY})")
    inspect.add_argument("--checkpoint", default=None,
                         help="rl/sl/nbv: weights (default: shipped for the task)")
    inspect.add_argument("--action-mode", choices=RL_ACTION_MODES, default=None,
                         help="rl: how the policy acts (default: as the checkpoint says)")
    inspect.add_argument("--sl-mode", choices=SL_MODES, default=None,
                         help="sl: the regressed pose, aimed at the RoI, or the best aimed "
                         "view around it (default search)")
    add_rl_serving_args(inspect)
    inspect.add_argument("--task", choices=TASKS, default="coverage")
    inspect.add_argument("--n-rois", type=positive_int, default=None,
                         help="RoIs for --task roi (default 1)")
    inspect.add_argument("--roi-points", type=positive_int, default=None,
                         help="points per RoI (default 150)")
    inspect.add_argument("--budget", type=positive_int, default=None,
                         help="view budget, initial view included (default: 10; roi: 4+2(n-1))")
    inspect.add_argument("--target", type=percent, default=None,
                         help="target coverage Ψ* [%%] (default: the --params file's, else 90)")
    inspect.add_argument("--backend", choices=("graph", "core"), default="graph",
                         help="graph: the four ROS nodes as processes (default); core: in-process")
    inspect.add_argument("--params", default=None,
                         help="graph: nav2-style parameter file (default: "
                         "viewplan_ros/config/graph/<task>.yaml)")
    inspect.add_argument("--log-dir", default=None,
                         help="graph: folder for the nodes' logs (default: a temporary folder, "
                         "kept only when something failed)")
    inspect.add_argument("--ready-timeout", type=positive_float, default=None,
                         help=f"graph: longest wait for the nodes to come up [s] (default "
                         f"{READY_TIMEOUT_S:g})")
    inspect.add_argument("--inspect-timeout", type=positive_float, default=None,
                         help=f"graph: longest wait for the whole inspection [s] (default "
                         f"{INSPECT_TIMEOUT_S:g})")
    inspect.add_argument("--cache-dir", default=None,
                         help="greedy: visibility caches (default $VIEWPLAN_CACHE or "
                         "~/.cache/viewplan/visibility; see viewplan cache build)")
    inspect.add_argument("--cell", default=None,
                         help="robot cell YAML (viewplan_ros/config/cells/; 'default': the "
                         "shipped UR5 + turntable): every view feasible in it; reports motion, "
                         "capture and cycle time, joint path and the reachable coverage")
    inspect.add_argument("--seed", type=seed_int, default=None,
                         help="seed of sampling, RoIs and policy (default: the --params "
                         "file's, else 0)")
    inspect.add_argument("--report-dir", type=output_dir, default=None,
                         help="write inspection.json/.png here")
    inspect.add_argument("--overwrite", action="store_true",
                         help="replace a report that --report-dir holds (refused without)")
    inspect.add_argument("--json", action="store_true", help="print the summary as JSON")
    inspect.set_defaults(func=run_inspect)


def show_view(view: dict) -> None:
    print(f"view {view['index']:2d}: coverage {view['coverage']:6.2f} % (+{view['gain']:5.2f}) "
          f"from r={view['spherical'][2]:.3f} m, {view['seconds'] * 1e3:.0f} ms"
          + (" (moved to be feasible)" if view.get("replaced") else ""), flush=True)


#: Options only the graph backend reads (None: not given).
GRAPH_ONLY = ("params", "log_dir", "ready_timeout", "inspect_timeout")


#: inspect's options that a --params file may set instead, with their defaults.
FILE_DEFAULTS = {"policy": DEFAULT_POLICY, "target": 90.0, "seed": 0}


def _take_file_defaults(args: argparse.Namespace) -> None:
    """Options left out take the --params file's values (planner_node's), then the defaults,
    as ``ros2 launch ... params_file:=`` does; ``args.given`` keeps which the user gave,
    the only ones put over the file. The file's target and policy were overridden by the
    defaults (an inspection to 90 % where the file said 50)."""
    args.given = {k for k in FILE_DEFAULTS if getattr(args, k) is not None}
    planner, scanner = {}, {}
    if args.params and args.backend == "graph":  # core refuses --params (GRAPH_ONLY)
        from ..nodes.graph_params import load_params_file

        params = load_params_file(args.params)
        planner, scanner = params.get("planner_node", {}), params.get("scanner_node", {})
    for option, key in (("policy", "policy"), ("target", "target_coverage"), ("seed", "seed")):
        if getattr(args, option) is None:
            setattr(args, option, planner.get(key, FILE_DEFAULTS[option]))
    if args.mesh is None and args.motor_seed is None:  # the file's object, named and drawn
        if scanner.get("mesh"):
            args.mesh = str(scanner["mesh"])
        elif int(scanner.get("motor_seed", -1)) >= 0:
            args.motor_seed = int(scanner["motor_seed"])
    if args.target_size is None and float(scanner.get("target_size", 0) or 0) > 0:
        args.target_size = float(scanner["target_size"])


def run_inspect(args: argparse.Namespace) -> int:
    _take_file_defaults(args)
    if args.task == "coverage" and (args.n_rois is not None or args.roi_points is not None):
        raise ValueError("--n-rois and --roi-points apply to --task roi")  # not ignored
    check_serving_options([args.policy], args)
    check_checkpoint_options([args.policy], args.checkpoint, sl_separate=False)
    if args.overwrite and not args.report_dir:
        raise ValueError("--overwrite replaces a --report-dir report; none given")
    if args.report_dir:  # before the inspection: an earlier one's report is not lost after it
        from ..core.report import report_files

        refuse_existing(list(report_files(args.report_dir).values()), args.overwrite,
                        "--report-dir")
    if args.backend == "graph":
        return _inspect_graph(args)
    given = [f"--{k.replace('_', '-')}" for k in GRAPH_ONLY if getattr(args, k) is not None]
    if given:  # a core inspection would silently run without them
        raise ValueError(f"{', '.join(given)} only apply to --backend graph")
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
        if summary.get("cell"):
            show_cell(summary["cell"], _cache_hint(args))
        if args.report_dir:
            print(f"report: {summary['report']['json']}, plot: {summary['report']['png']}")
    return 0 if not summary.get("error") else 1


def _cache_hint(args: argparse.Namespace) -> str:
    """The command that builds the cache an inspection's cell figures need."""
    if args.motor_seed is not None:
        return "a generated motor's cache: viewplan evaluate --optimum --cell builds those"
    from ..core.objects import DEFAULT_MOTOR

    return (f"viewplan cache build --motors 0 --mesh {args.mesh or DEFAULT_MOTOR} "
            f"--target-size {args.target_size or 0} --cell {args.cell} --task {args.task} "
            "builds it")


def show_cell(cell: dict, cache_hint: str = "viewplan cache build --cell builds it") -> None:
    """The cell's figures of an inspection (``summary['cell']``)."""
    if cell.get("error"):
        print(f"cell {cell['name']}: no cycle time: {cell['error']}")
        return
    reach = cell.get("reachable_coverage")
    why = cell.get("reachable_unknown") or (f"no visibility cache among the cell's "
                                            f"occluders; {cache_hint}")
    print(f"cell {cell['name']}: reachable coverage "
          + (f"{reach:.2f} %" if reach is not None else f"unknown ({why})")
          + f", motion {cell['motion_time_s']:.2f} s + capture {cell['capture_time_s']:.2f} s "
          f"= cycle {cell['cycle_time_s']:.2f} s, joint path {cell['joint_path_length_rad']:.2f} "
          f"rad"
          + (f", {cell['replaced_views']} views moved to be feasible"
             if "replaced_views" in cell else "")
          + (f", {len(cell['blocked_moves'])} moves without a path"
             if cell.get("blocked_moves") else ""))


def _graph_cell(args: argparse.Namespace, summary: dict, mesh) -> None:
    """The reachable coverage under the cell, and the cycle-time model over the views a
    graph inspection took when its nodes did not report one (robot_node does; an external
    arm may not): the views as camera poses, each reached from the one before."""
    import numpy as np

    from ..core.cell_planning import NoFeasibleView, load_cell, task_reachable_coverage, \
        views_cycle_time
    from ..core.inspection import TaskConfig
    from ..core.poses import CameraPose

    cell = load_cell(args.cell).with_object(mesh)
    out = {"name": cell.name, "path": str(cell.path or "")}
    if not (summary.get("cell") or {}).get("cycle_time_s"):
        poses = [CameraPose.from_position_quaternion(np.array(v["position"]),
                                                     np.array(v["quaternion_xyzw"]))
                 for v in summary.get("views", [])]
        try:
            out.update(views_cycle_time(cell, poses).to_dict())
        except NoFeasibleView as exc:
            out["error"] = str(exc)
    if args.task == "roi":  # of the RoIs' points, which the tracker node drew: not known here
        out["reachable_coverage"] = None
        out["reachable_unknown"] = ("the RoIs' share is known to the core backend only: "
                                    "--backend core")
    else:
        config = TaskConfig.from_flat(args.task)
        out["reachable_coverage"] = task_reachable_coverage(cell, mesh, config,
                                                            cache_dir=args.cache_dir)
    summary["cell"] = {**out, **(summary.get("cell") or {})}


def _inspect_graph(args: argparse.Namespace) -> int:
    """Through the node graph: four processes, standard interfaces."""
    import trimesh

    from ..core.objects import load_object
    from ..nodes.graph import GraphConfig, NodeGraph

    mesh, name = load_object(args.mesh, args.motor_seed, args.target_size)  # fail early
    cone, gain = args.rl_stall or (None, None)  # None: as the planner's parameter file says
    config = GraphConfig(
        task=args.task, mesh=str(Path(args.mesh).resolve()) if args.mesh else None,
        motor_seed=args.motor_seed, target_size=args.target_size,
        policy=args.policy if "policy" in args.given else None,
        checkpoint=str(Path(args.checkpoint).resolve()) if args.checkpoint else None,
        action_mode=args.action_mode, sl_mode=args.sl_mode,
        seed=args.seed if "seed" in args.given else None,
        rl_stall_cone_deg=cone, rl_stall_gain=gain, critic_draws=args.critic_draws,
        target_coverage=args.target if "target" in args.given else None,
        max_views=args.budget, n_rois=args.n_rois,
        roi_points=args.roi_points, object_name=name, params_file=args.params,
        cache_dir=str(Path(args.cache_dir).resolve()) if args.cache_dir else None,
        cell=_cell_choice(args.cell))
    config.parameters()  # a bad parameter file or choice fails here, before any process
    graph = NodeGraph(config, log_dir=args.log_dir)
    try:
        ready = graph.start(timeout=args.ready_timeout or READY_TIMEOUT_S)
        if not args.json:
            where = f"; logs in {graph.log_dir}" if args.log_dir else ""
            print(f"graph ready ({', '.join(f'{k} {v:.2f} s' for k, v in ready.items())})"
                  f"{where}", flush=True)
            graph.follow_progress(show_view)
        summary = graph.inspect(timeout=args.inspect_timeout or INSPECT_TIMEOUT_S)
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
    if args.cell:
        _graph_cell(args, summary, mesh)
    points = trimesh.sample.sample_surface(mesh, 3000, seed=0)[0]
    return _finish(args, summary, name, points)


def _cell_choice(cell: str | None) -> str | None:
    """``default`` as it is (the graph resolves it), a file as an absolute path; a file that
    does not load fails here, before any process starts."""
    if not cell:
        return None
    from ..core.cell_planning import DEFAULT_CELL_CHOICE, load_cell

    load_cell(cell)
    return cell if cell == DEFAULT_CELL_CHOICE else str(Path(cell).resolve())


def _inspect_core(args: argparse.Namespace) -> int:
    """In one process on the core: no ROS, same loop and figures."""
    from ..core.cell_planning import cell_scanner
    from ..core.inspection import InspectionEpisode, TaskConfig
    from ..core.objects import load_object
    from ..core.policies import RL_STALL, PolicyOptions, check_policy_task, make_policy
    from ..core.runner import run_inspection

    mesh, name = load_object(args.mesh, args.motor_seed, args.target_size)
    config = TaskConfig.from_flat(args.task, n_rois=args.n_rois or 1,
                                  roi_points=args.roi_points or 150, max_views=args.budget,
                                  target_coverage=args.target)
    episode = InspectionEpisode.from_mesh(mesh, config, seed=args.seed)
    episode.reset(seed=args.seed)
    check_policy_task(args.policy, config.task)
    cell = feasible = None
    if args.cell:  # the object on the cell's turntable: scanned among its occluders
        from ..core.cell_planning import FeasibleCandidates, load_cell

        cell = load_cell(args.cell).with_object(mesh)
        feasible = FeasibleCandidates(cell, mesh, args.cache_dir)
    scanner = cell_scanner(cell, mesh, config.sensor)
    policy = make_policy(args.policy, PolicyOptions(
        task=config.task, seed=args.seed, scanner=scanner, checkpoint=args.checkpoint,
        action_mode=args.action_mode, sl_mode=args.sl_mode, target_coverage=args.target,
        cache_dir=args.cache_dir, critic_draws=args.critic_draws or 0,
        rl_stall=tuple(args.rl_stall or RL_STALL),
        cell=cell, feasible=feasible))
    show = None if args.json else (lambda view: show_view(view.__dict__))
    summary = run_inspection(episode, scanner, policy, name, on_view=show).to_dict()
    if cell is not None:
        from ..core.cell_planning import task_reachable_coverage

        summary["cell"]["reachable_coverage"] = task_reachable_coverage(
            cell, mesh, config, episode.tracker.required, episode.ground_truth.points,
            args.cache_dir)
    return _finish(args, summary, name, episode.ground_truth.points)
