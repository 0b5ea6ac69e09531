"""``viewplan bench graph``: latency through the running node graph (not a timed test)."""
from __future__ import annotations

import statistics
import time

from .graph import GraphConfig, NodeGraph


def bench_graph(args) -> dict:
    """Start-to-ready per node, median per-view latency and full-inspection time.

    Per view = next_view + capture (scan, 2 MB cloud over DDS) + tracker update + report,
    as the executive measures it; the very first view of the run is left out (DDS and
    shared-memory warm-up), all later ones count.
    """
    config = GraphConfig(mesh=args.mesh, motor_seed=args.motor_seed,
                         target_size=args.target_size, policy=args.policy)
    graph = NodeGraph(config)
    per_view, per_inspection, views = [], [], []
    try:
        ready = graph.start(timeout=60)
        for i in range(args.inspections):
            start = time.perf_counter()
            summary = graph.inspect(timeout=300)
            per_inspection.append(time.perf_counter() - start)
            if not summary.get("success"):
                raise RuntimeError(f"inspection {i + 1} failed: {summary.get('error')}")
            seconds = [v["seconds"] for v in summary["views"]]
            per_view += seconds[1:] if i == 0 else seconds
            views.append(summary["num_views"])
    finally:
        codes = graph.stop()
    return {
        "policy": args.policy,
        "inspections": args.inspections,
        "views_per_inspection": views,
        "median_view_ms": round(1e3 * statistics.median(per_view), 1),
        "max_view_ms": round(1e3 * max(per_view), 1),
        "median_inspection_s": round(statistics.median(per_inspection), 3),
        "start_to_ready_s": ready,
        "max_start_to_ready_s": max(ready.values()),
        "node_exit_codes": codes,
        "targets": {"view_ms": 60.0, "start_to_ready_s": 3.0},
    }
