"""``viewplan cache build``: visibility caches of object sets, once, for greedy and optimum."""
from __future__ import annotations

import argparse
import json

from .common import (
    add_object_set_args, add_task_args, object_set, positive_int, ray_address, task_from_args,
)


def register(sub) -> None:
    cache = sub.add_parser("cache", help="visibility caches (candidate views x seen points)",
                           description="Build the visibility caches of motors, parts and mesh "
                           "files: reused afterwards by greedy, the optimum and evaluate.")
    verbs = cache.add_subparsers(dest="verb", required=True, metavar="VERB")
    build = verbs.add_parser("build", help="build (or find) the caches of an object set")
    add_object_set_args(build, motors=0)
    add_task_args(build)
    build.add_argument("--workers", type=positive_int, default=2, help="local processes")
    build.add_argument("--ray", type=ray_address, default=None, metavar="ADDRESS",
                       help="build on a Ray cluster: 'auto' or host:port (needs ray)")
    build.add_argument("--cache-dir", default=None,
                       help="folder (default $VIEWPLAN_CACHE or ~/.cache/viewplan/visibility)")
    build.add_argument("--cell", default=None,
                       help="robot cell YAML ('default': the shipped UR5 + turntable): the "
                       "caches as scanned among the cell's occluders, and which candidates "
                       "the cell reaches, as evaluate/limits --cell use them")
    build.add_argument("--json", action="store_true", help="one JSON line per object")
    build.set_defaults(func=run_build)


def run_build(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..core.visibility import CandidateSpec, build_cache
    from ..learning.objects import object_assets

    config = task_from_args(args)
    spec = CandidateSpec.for_task(config.task, config.max_radius)
    cell = None
    if args.cell:
        from ..core.cell_planning import CellObjects, load_cell

        cell = CellObjects(load_cell(args.cell), args.cache_dir)
    for obj in object_set(args):
        scanner, _ = object_assets(obj, config.sensor, config.coverage)
        if cell is not None:  # the turntable hides what it covers, as evaluate --cell scans
            scanner = cell.scanner(obj.name, scanner.mesh, config.sensor)
        bar = None if args.json else tqdm(desc=obj.name, unit="view", leave=True)

        def progress(done: int, total: int) -> None:
            if bar is not None:
                bar.total = total
                bar.update(done - bar.n)

        cache = build_cache(scanner.mesh, config.sensor, config.coverage, spec, gt_seed=0,
                            cache_dir=args.cache_dir, workers=args.workers, progress=progress,
                            ray_address=args.ray, occluders=scanner.occluders)
        if bar is not None:
            bar.close()
        row = {"object": obj.name, "candidates": len(cache), "points": cache.num_points,
               "build_s": cache.build_seconds,
               "reachable_coverage": round(cache.reachable_coverage(), 2)}
        text = (f"{obj.name}: {row['candidates']} views x {row['points']} points, built in "
                f"{row['build_s']} s, reachable coverage {row['reachable_coverage']} %")
        if cell is not None:
            mask = cell.candidates(obj.name, scanner.mesh).mask(cache)
            row.update(feasible=int(mask.sum()),
                       cell_reachable_coverage=round(cache.reachable_coverage(
                           candidates=mask), 2))
            text += (f"; the cell reaches {row['feasible']} views, coverage "
                     f"{row['cell_reachable_coverage']} %")
        print(json.dumps(row) if args.json else text)
    return 0
