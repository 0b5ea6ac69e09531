"""``viewplan bench``: benchmarks that print figures (medians), not timed tests."""
from __future__ import annotations

import argparse

from ..core.policies import POLICY_NAMES
from .common import add_object_args, positive_int, preload_tcmalloc, print_result


def register(sub) -> None:
    bench = sub.add_parser("bench", help="print speed figures",
                           description="Benchmarks that print figures (medians).")
    bench.add_argument("what", choices=("scan", "graph", "learn", "greedy", "cell"),
                       help="scan: simulation core; graph: through the running node graph; "
                       "learn: environment and training steps/s; greedy: visibility-cache "
                       "build and a greedy decision from it vs scanning every candidate; "
                       "cell: robot-cell feasibility checks (IK, collisions) and motions")
    add_object_args(bench)
    bench.add_argument("--repeats", type=positive_int, default=None,
                       help="scan: scans to time (default 30)")
    bench.add_argument("--inspections", type=positive_int, default=None,
                       help="graph: inspections to run (default 5)")
    bench.add_argument("--policy", default=None, choices=POLICY_NAMES,
                       help="graph: planner policy (default heuristic)")
    bench.add_argument("--decisions", type=positive_int, default=None,
                       help="greedy: decisions to time (default 3)")
    bench.add_argument("--cache-dir", default=None,
                       help="greedy: visibility cache folder (default: a fresh temporary one)")
    bench.add_argument("--cell", default=None,
                       help="cell: cell YAML (default: config/cells/ur5_turntable.yaml)")
    bench.add_argument("--views", type=positive_int, default=None,
                       help="cell: random views around the object to check (default 200)")
    bench.add_argument("--json", action="store_true", help="print JSON")
    bench.set_defaults(func=run_bench)


_OBJECT = ("scan", "graph", "greedy", "cell")
#: Each option: the benchmarks that read it and its default there.
OPTIONS = {"mesh": (_OBJECT, None), "motor_seed": (_OBJECT, None),
           "target_size": (_OBJECT, None), "repeats": (("scan",), 30),
           "inspections": (("graph",), 5), "policy": (("graph",), "heuristic"),
           "decisions": (("greedy",), 3), "cache_dir": (("greedy",), None),
           "cell": (("cell",), None), "views": (("cell",), 200)}


def _take_options(args: argparse.Namespace) -> None:
    """An option the chosen benchmark does not read is refused, not ignored (its figures
    would be said for a setting they were not run with); the others get their defaults."""
    ignored = [o for o, (readers, _) in OPTIONS.items()
               if getattr(args, o) is not None and args.what not in readers]
    if ignored:
        said = "; ".join(f"--{o.replace('_', '-')} is read by {', '.join(OPTIONS[o][0])}"
                         for o in ignored)
        raise ValueError(f"bench {args.what} does not read it: {said}")
    for option, (_, default) in OPTIONS.items():
        if getattr(args, option) is None:
            setattr(args, option, default)


def run_bench(args: argparse.Namespace) -> int:
    from ..core.objects import load_object

    _take_options(args)

    if args.what == "learn":
        preload_tcmalloc()
        from ..learning.bench import bench_learning

        print_result(bench_learning(), args.json)
        return 0
    if args.what in ("scan", "greedy", "cell"):
        from ..core.bench import bench_cell, bench_greedy, bench_scan

        mesh, name = load_object(args.mesh, args.motor_seed, args.target_size)
        if args.what == "scan":
            result = {"object": name, **bench_scan(mesh, repeats=args.repeats)}
        elif args.what == "cell":
            result = {"object": name, **bench_cell(mesh, args.cell, args.views)}
        else:
            result = {"object": name, **bench_greedy(mesh, args.cache_dir, args.decisions)}
    else:
        from ..nodes.graph_bench import bench_graph

        result = bench_graph(args)
    print_result(result, args.json)
    return 0
