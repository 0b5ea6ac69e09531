"""``viewplan``: one command-line entry point with a subcommand per job."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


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

    if args.what == "scan":
        from .core.bench import bench_scan

        mesh, name = load_object(args.mesh, args.motor_seed, args.target_size)
        result = {"object": name, **bench_scan(mesh, repeats=args.repeats)}
    else:
        from .nodes.graph_bench import bench_graph

        result = bench_graph(args)
    _print_result(result, args.json)
    return 0


def _cmd_inspect(args: argparse.Namespace) -> int:
    from .core.inspection import InspectionEpisode, TaskConfig
    from .core.objects import load_object
    from .core.policies import make_baseline_policy
    from .core.report import write_inspection_report
    from .core.runner import run_inspection
    from .core.scanner import Scanner

    mesh, name = load_object(args.mesh, args.motor_seed, args.target_size)
    if args.task == "roi":
        config = TaskConfig.roi_task(args.n_rois, args.roi_points)
    else:
        config = TaskConfig()
    if args.budget is not None:
        config = config.with_budget(args.budget)
    scanner = Scanner(mesh, config.sensor)
    episode = InspectionEpisode.from_mesh(mesh, config, seed=args.seed)
    episode.reset(seed=args.seed)
    policy = make_baseline_policy(args.policy, scanner, seed=args.seed)

    def show(view) -> None:
        if not args.json:
            print(f"view {view.index:2d}: coverage {view.coverage:6.2f} % "
                  f"(+{view.gain:5.2f}) from r={view.spherical[2]:.3f} m, {view.seconds*1e3:.0f} ms",
                  flush=True)

    summary = run_inspection(episode, scanner, policy, name, on_view=show).to_dict()
    if args.report_dir:
        paths = write_inspection_report(summary, args.report_dir, episode.ground_truth.points)
        summary["report"] = {k: str(v) for k, v in paths.items()}
    if args.json:
        print(json.dumps(summary))
    else:
        verdict = "reached" if summary["target_reached"] else "NOT reached"
        print(f"{name}: {summary['num_views']} views, final coverage "
              f"{summary['final_coverage']:.2f} % (target {summary['target_coverage']} % {verdict})")
        if args.report_dir:
            print(f"report: {summary['report']['json']}, plot: {summary['report']['png']}")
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
    inspect.add_argument("--policy", default="heuristic", help="random, greedy or heuristic")
    inspect.add_argument("--task", choices=("coverage", "roi"), default="coverage")
    inspect.add_argument("--n-rois", type=int, default=1, help="RoIs for --task roi")
    inspect.add_argument("--roi-points", type=int, default=150, help="points per RoI")
    inspect.add_argument("--budget", type=int, default=None, help="view budget (default: task's)")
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
    bench.add_argument("what", choices=("scan", "graph"), help="scan: simulation core; "
                       "graph: through the running node graph")
    _add_object_args(bench)
    bench.add_argument("--repeats", type=int, default=30, help="scans / views to time")
    bench.add_argument("--json", action="store_true", help="print JSON")
    bench.set_defaults(func=_cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as exc:
        print(f"viewplan {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
